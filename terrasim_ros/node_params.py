"""Integer values for double parameters, as users type them: ``-p real_time_factor:=0``.

rclpy types a parameter by its default: ``real_time_factor`` (default 1.0) is
a DOUBLE, and ``--ros-args -p real_time_factor:=0`` or a YAML ``publish_rate:
100`` give an INTEGER, which rclpy refuses ("type INTEGER, expecting
DOUBLE").  ``initial_pose:=[1,2,0]`` is an INTEGER_ARRAY for a DOUBLE_ARRAY.
Most ROS 2 C++ nodes refuse them too, but a user reading "0 runs as fast as
possible" writes ``0``.  This module widens such values exactly (an integer
is a double; nothing else is converted):

- :func:`widen_overrides` rewrites the node's start-up overrides (the
  ``--ros-args -p`` / params-file values) before the parameters are declared;
- :func:`widening_pre_set_callback` does the same for ``ros2 param set`` at run
  time (an rclpy pre-set parameters callback runs before the type check).
"""
from __future__ import annotations

from typing import Iterable

from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

__all__ = ['widen', 'widen_overrides', 'widening_pre_set_callback']

_DOUBLE = ParameterType.PARAMETER_DOUBLE
_DOUBLE_ARRAY = ParameterType.PARAMETER_DOUBLE_ARRAY


def widen(param: Parameter, expected: int) -> Parameter:
    """``param`` as a DOUBLE (ARRAY) if it is an INTEGER (ARRAY) and ``expected`` is DOUBLE (ARRAY).

    Any other parameter is returned unchanged (rclpy's own type check then
    reports it).  ``expected`` is a ``ParameterType`` constant.
    """
    if expected == _DOUBLE and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if expected == _DOUBLE_ARRAY and param.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                         [float(v) for v in param.value])
    return param


def widen_overrides(node, types: dict) -> list:
    """Widen the node's start-up overrides of the parameters in ``types`` (name -> ParameterType).

    Call before declaring them.  Returns the names widened.  The overrides
    live in the rclpy Node's ``_parameter_overrides`` (filled from the
    command line and params files in ``Node.__init__``; there is no public
    setter); without that attribute nothing is changed.
    """
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        return []
    changed = []
    for name, expected in types.items():
        param = overrides.get(name)
        if param is None:
            continue
        new = widen(param, expected)
        if new is not param:
            overrides[name] = new
            changed.append(name)
    return changed


def widening_pre_set_callback(types: dict):
    """An rclpy pre-set parameters callback widening the parameters named in ``types``."""
    def callback(params: Iterable[Parameter]) -> list:
        return [widen(p, types[p.name]) if p.name in types else p for p in params]
    return callback
