"""Body-twist command limits as node parameters (diff_drive_controller's names).

The simulator node declares, per axis, ``linear.x.max_velocity``,
``linear.x.max_acceleration``, ``linear.x.max_deceleration``,
``linear.x.max_jerk`` and the same under ``angular.z`` (m/s, m/s^2, m/s^3;
rad/s, rad/s^2, rad/s^3).  Defaults are the rover file's ``command_limits``;
0 means no limit.  They apply to ``cmd_vel`` (through the engine's
``set_body_twist``); wheel and steering arrays bypass them, as in ros2_control.
Changeable at run time.
"""
from __future__ import annotations

import math

from terrasim_ros.core.commands import AxisLimits

__all__ = ['LIMIT_PARAMETERS', 'declare_limits', 'check_limit', 'apply_limits']

_AXES = (('linear.x', 'linear', 'm/s'), ('angular.z', 'angular', 'rad/s'))
_KEYS = (('max_velocity', ''), ('max_acceleration', '^2'), ('max_deceleration', '^2'),
         ('max_jerk', '^3'))
#: Every limit parameter name -> (engine axis, AxisLimits field, unit).
LIMIT_PARAMETERS = {f'{prefix}.{key}': (axis, key, unit + power)
                    for prefix, axis, unit in _AXES for key, power in _KEYS}


def declare_limits(node, sim, descriptor) -> None:
    """Declare the limit parameters on ``node`` with ``sim``'s limits as defaults and
    apply any overrides.  ``descriptor(description, float_range=...)`` builds a
    ParameterDescriptor."""
    lim = sim.command_limits
    for name, (axis, key, unit) in LIMIT_PARAMETERS.items():
        v = getattr(lim[axis], key)
        node.declare_parameter(name, 0.0 if math.isinf(v) else float(v), descriptor(
            f'cmd_vel limit ({unit}; 0 = none), as diff_drive_controller\'s {name}; '
            f'default: the rover file\'s command_limits.{axis}.{key}',
            float_range=(0.0, 1.0e6)))
    apply_limits(sim, {n: node.get_parameter(n).value for n in LIMIT_PARAMETERS})


def check_limit(name, value) -> str:
    """'' if ``value`` is a valid limit for parameter ``name``, else the reason."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f'{name} must be a number >= 0 (0 = no limit), got {value!r}'
    if not (math.isfinite(v) and v >= 0.0):
        return f'{name} must be a finite number >= 0 (0 = no limit), got {value!r}'
    return ''


def apply_limits(sim, values: dict) -> None:
    """Set the limits named in ``values`` (parameter name -> number) on ``sim``;
    the other limits stay as they are."""
    lim = sim.command_limits
    fields = {axis: {k: getattr(lim[axis], k) for k, _ in _KEYS} for _, axis, _ in _AXES}
    for name, value in values.items():
        axis, key, _ = LIMIT_PARAMETERS[name]
        v = float(value)
        fields[axis][key] = math.inf if v == 0.0 else v
    sim.set_command_limits(linear=AxisLimits(**fields['linear']),
                           angular=AxisLimits(**fields['angular']))
