"""The simulator node's parameters: the table and integer-to-double widening.

:data:`PARAMETERS` lists every parameter of the ``terrasim`` node (name,
default, descriptor: description, read-only, range); docs/node.md and the
README list them for users.

Integer values for double parameters, as users type them: ``-p real_time_factor:=0``.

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

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

__all__ = ['PARAMETERS', 'default_physics_rate', 'widen', 'widen_overrides', 'widening_pre_set_callback']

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


def _float_range(lo: float, hi: float) -> FloatingPointRange:
    return FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)


def _descriptor(description: str, *, read_only: bool = False, float_range=None,
                int_range=None, additional: str = '', type_=None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=additional)
    if type_ is not None:
        d.type = type_
    if float_range is not None:
        d.floating_point_range = [_float_range(*float_range)]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    return d


def default_physics_rate() -> float:
    """Physics rate (Hz) matching the engine's default time step."""
    import inspect
    from terrasim_ros.core import engine
    dt = getattr(engine, 'DEFAULT_DT', None)
    if dt is None:
        param = inspect.signature(engine.Simulator).parameters.get('dt')
        dt = param.default if param is not None and param.default is not inspect.Parameter.empty else 0.005
    return round(1.0 / float(dt), 6)


#: (name, default, descriptor kwargs).  ``physics_rate`` gets its default
#: from the engine at start-up; the joint-order parameters from the rover.
PARAMETERS = (
    ('rover', 'el_dorado_ii', dict(
        description='Rover: a shipped name (config/rovers/<name>.yaml) or a rover YAML path',
        read_only=True)),
    ('soil', 'toyoura_flat', dict(
        description='Soil: a shipped name (config/soils/<name>.yaml) or a soil YAML path',
        read_only=True)),
    ('terrain', 'random:0', dict(
        description="Terrain: 'flat', 'slope:<deg>', 'random:<seed>' or a DEM file path "
                    '(change it at run time with ~/load_dem)',
        read_only=True)),
    ('initial_pose', [0.0, 0.0, 0.0], dict(
        description='Initial pose [x m, y m, yaw rad] in odom_frame; the height comes from '
                    'the terrain. Used at start-up and by ~/reset',
        additional='3 finite numbers', type_=ParameterType.PARAMETER_DOUBLE_ARRAY)),
    ('physics_rate', None, dict(
        description='Physics steps per simulated second (Hz); the engine time step is '
                    '1/physics_rate (stable: 50-10000 Hz, dt 1e-4 to 0.02 s)', read_only=True,
        float_range=(50.0, 10000.0))),
    ('publish_rate', 50.0, dict(
        description='Publications per simulated second (Hz); rounded so that a whole number '
                    'of physics steps lies between publications',
        float_range=(1.0, 1000.0), additional='<= physics_rate')),
    ('real_time_factor', 1.0, dict(
        description='Simulated seconds per wall-clock second; 0 runs as fast as possible',
        float_range=(0.0, 100.0))),
    ('cmd_timeout', 0.5, dict(
        description='Seconds of simulated time without a new cmd_vel after which the wheels '
                    'are commanded to stop (steering holds; wheel and steering arrays never '
                    'time out, as with forward_command_controller); 0 disables the timeout',
        float_range=(0.0, 3600.0))),
    ('cmd_vel_stamped', False, dict(
        description='Subscribe to cmd_vel as geometry_msgs/TwistStamped instead of Twist',
        read_only=True)),
    ('odom_frame', 'odom', dict(description='Frame of the odometry pose', read_only=True)),
    ('base_frame', 'base_link', dict(
        description='Rover base frame (child frame of odometry)', read_only=True)),
    ('publish_link_tf', True, dict(
        description='Publish the URDF link transforms on /tf (movable joints) and /tf_static '
                    '(fixed joints) from the simulated joint positions; false when '
                    'robot_state_publisher does it', read_only=True)),
    ('imu', True, dict(
        description='Publish imu (sensor_msgs/Imu): specific force and angular rate at '
                    'base_link with the noise and bias of the rover YAML\'s sensors.imu',
        read_only=True)),
    ('wheel_odom', True, dict(
        description='Publish wheel_odom (nav_msgs/Odometry): dead reckoning from the wheel '
                    'encoders (sensors.wheel_encoders of the rover YAML); drifts with slip',
        read_only=True)),
    ('record', False, dict(
        description='Record a rosbag2 MCAP bag of everything published and every command '
                    'received (same as ~/set_recording)')),
    ('record_dir', 'bags', dict(
        description='Directory in which new bags are created (one subdirectory per bag)')),
    ('auto_reset', False, dict(
        description='After a simulation error, reset to initial_pose and go on by itself '
                    '(counted in diagnostics as auto_resets); false = stay in the error state '
                    'until ~/reset')),
)
