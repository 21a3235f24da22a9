"""Which topics and joints of a bag hold what: the topic/joint map.

A terrasim bag (headless run or node recording, any namespace) needs no map:
:func:`default_map` finds ``<ns>/odom``, ``<ns>/joint_states``,
``<ns>/wheels/<wheel>/{wrench,sinkage,slip,skid_angle}``, ``<ns>/cmd_vel`` and
the wheel commands.  Another robot's bag needs a YAML map (docs/analysis.md)::

    rover: el_dorado_ii        # rover file (name or path): radii, r_s, kinematics
    odom: /robot/odom          # nav_msgs/Odometry: pose in the world, twist in child frame
    joint_states: /robot/joints   # sensor_msgs/JointState
    cmd_vel: /robot/cmd_vel    # optional: geometry_msgs/Twist or TwistStamped
    imu: /robot/imu            # optional: sensor_msgs/Imu (orientation -> tilt)
    terrain: flat              # optional: DEM spec for the contact frames
    joints:                    # rover joint name -> joint name in the bag
      wheel_1_joint: fl_drive
    wheels:                    # optional, per rover wheel
      wheel_1:
        wrench: /fl/ft         # geometry_msgs/WrenchStamped or Wrench
        axes: {drawbar_pull: -force.y, side: force.x, normal: -force.z,
               resistance_moment: torque.y}
        sinkage: /fl/sinkage   # std_msgs/Float64, m

``axes`` maps each wheel quantity to a signed wrench component (default:
the terrasim contact-frame convention, force = (F_DP, F_S, F_N) and
``resistance_moment: eq30``, i.e. M_R = r F_DP - torque.y).

:func:`check_map` verifies a map against a bag and a rover: every named topic
must exist with a usable type, every mapped joint must exist in the bag's
joint_states; errors (:class:`TopicMapError`) name the topic or joint.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ['TopicMap', 'WheelTopics', 'TopicMapError', 'load_map', 'default_map', 'check_map',
           'AXIS_KEYS', 'ODOM_TYPES', 'JOINT_TYPES', 'TWIST_TYPES', 'WRENCH_TYPES']

AXIS_KEYS = ('drawbar_pull', 'side', 'normal', 'resistance_moment')
DEFAULT_AXES = {'drawbar_pull': 'force.x', 'side': 'force.y', 'normal': 'force.z',
                'resistance_moment': 'eq30'}
ODOM_TYPES = ('nav_msgs/msg/Odometry',)
JOINT_TYPES = ('sensor_msgs/msg/JointState',)
TWIST_TYPES = ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped')
WRENCH_TYPES = ('geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/Wrench')
FLOAT_TYPES = ('std_msgs/msg/Float64', 'std_msgs/msg/Float32')
ARRAY_TYPES = ('std_msgs/msg/Float64MultiArray',)
IMU_TYPES = ('sensor_msgs/msg/Imu',)
_AXIS_RE = re.compile(r'^\s*([+-]?)\s*(force|torque)\.([xyz])\s*$')
_TOP_KEYS = {'rover', 'odom', 'joint_states', 'cmd_vel', 'imu', 'terrain', 'joints', 'wheels',
             'wheel_commands', 'mass'}
_WHEEL_KEYS = {'wrench', 'axes', 'sinkage', 'slip', 'skid_angle'}


class TopicMapError(ValueError):
    """A topic/joint map is malformed or does not fit the bag (names the topic/joint)."""


@dataclass(frozen=True)
class WheelTopics:
    """Topics of one wheel (None = not recorded) and the wrench axis map."""

    wrench: str | None = None
    axes: dict = field(default_factory=lambda: dict(DEFAULT_AXES))
    sinkage: str | None = None
    slip: str | None = None
    skid_angle: str | None = None


@dataclass(frozen=True)
class TopicMap:
    """Resolved map.  ``joints``: rover joint name -> bag joint name (identity
    for the unmapped ones); ``wheels``: rover wheel name -> :class:`WheelTopics`;
    ``rover``/``terrain``: specs or None; ``source``: the map file or
    ``'default (terrasim bag)'``; ``mass``: kg override or None."""

    odom: str
    joint_states: str
    cmd_vel: str | None = None
    imu: str | None = None
    wheel_commands: str | None = None
    rover: str | None = None
    terrain: str | None = None
    mass: float | None = None
    joints: dict = field(default_factory=dict)
    wheels: dict = field(default_factory=dict)
    source: str = ''

    def bag_joint(self, rover_joint: str) -> str:
        return self.joints.get(rover_joint, rover_joint)

    def topics(self) -> list:
        """Every topic the analysis reads."""
        out = [self.odom, self.joint_states, self.cmd_vel, self.imu, self.wheel_commands]
        for w in self.wheels.values():
            out += [w.wrench, w.sinkage, w.slip, w.skid_angle]
        return [t for t in out if t]


def _topic(value, where):
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise TopicMapError(f'{where}: a topic name must be a non-empty string, got {value!r}')
    v = value.strip()
    return v if v.startswith('/') else '/' + v


def parse_axis(spec: str, where: str):
    """``'-force.y'`` -> (sign -1.0, 'force', 1); ``'eq30'`` -> None."""
    if spec == 'eq30':
        return None
    m = _AXIS_RE.match(str(spec))
    if not m:
        raise TopicMapError(f"{where}: axis {spec!r} must look like '[-]force.x|y|z' or "
                            f"'[-]torque.x|y|z' (or 'eq30' for resistance_moment)")
    return (-1.0 if m.group(1) == '-' else 1.0, m.group(2), 'xyz'.index(m.group(3)))


def load_map(path) -> TopicMap:
    """Load a topic/joint map YAML file; errors name the file and key."""
    import yaml
    p = Path(path).expanduser()
    try:
        data = yaml.safe_load(p.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise TopicMapError(f'topic map {p} does not exist') from None
    except yaml.YAMLError as exc:
        raise TopicMapError(f'topic map {p}: not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise TopicMapError(f'topic map {p}: must be a mapping')
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise TopicMapError(f'topic map {p}: unknown key(s) {sorted(unknown)} '
                            f'(allowed: {sorted(_TOP_KEYS)})')
    for key in ('odom', 'joint_states'):
        if not data.get(key):
            raise TopicMapError(f'topic map {p}: "{key}" (the {key} topic) is required')
    joints = data.get('joints') or {}
    if not isinstance(joints, dict) or not all(isinstance(k, str) and (v is None or
                                                                       isinstance(v, str))
                                               for k, v in joints.items()):
        raise TopicMapError(f'topic map {p}: "joints" must map rover joint names to bag joint '
                            f'names (strings; null = not recorded, taken as 0)')
    wheels = {}
    for wname, wdata in (data.get('wheels') or {}).items():
        where = f'topic map {p}: wheels.{wname}'
        if not isinstance(wdata, dict):
            raise TopicMapError(f'{where}: must be a mapping')
        bad = set(wdata) - _WHEEL_KEYS
        if bad:
            raise TopicMapError(f'{where}: unknown key(s) {sorted(bad)}')
        axes = dict(DEFAULT_AXES)
        for k, v in (wdata.get('axes') or {}).items():
            if k not in AXIS_KEYS:
                raise TopicMapError(f'{where}.axes: unknown quantity {k!r} (allowed {AXIS_KEYS})')
            parse_axis(v, f'{where}.axes.{k}')
            if v == 'eq30' and k != 'resistance_moment':
                raise TopicMapError(f"{where}.axes.{k}: 'eq30' only applies to resistance_moment")
            axes[k] = str(v)
        wheels[str(wname)] = WheelTopics(
            wrench=_topic(wdata.get('wrench'), f'{where}.wrench'), axes=axes,
            sinkage=_topic(wdata.get('sinkage'), f'{where}.sinkage'),
            slip=_topic(wdata.get('slip'), f'{where}.slip'),
            skid_angle=_topic(wdata.get('skid_angle'), f'{where}.skid_angle'))
    mass = data.get('mass')
    if mass is not None and not (isinstance(mass, (int, float)) and mass > 0):
        raise TopicMapError(f'topic map {p}: mass must be a positive number (kg), got {mass!r}')
    return TopicMap(odom=_topic(data['odom'], f'topic map {p}: odom'),
                    joint_states=_topic(data['joint_states'], f'topic map {p}: joint_states'),
                    cmd_vel=_topic(data.get('cmd_vel'), f'topic map {p}: cmd_vel'),
                    imu=_topic(data.get('imu'), f'topic map {p}: imu'),
                    wheel_commands=_topic(data.get('wheel_commands'),
                                          f'topic map {p}: wheel_commands'),
                    rover=None if data.get('rover') is None else str(data['rover']),
                    terrain=None if data.get('terrain') is None else str(data['terrain']),
                    mass=None if mass is None else float(mass),
                    joints=dict(joints), wheels=wheels, source=str(p))


def default_map(topics: dict, wheel_names=None) -> TopicMap:
    """The map of a terrasim bag, from its topic table (``topic -> type``).

    Finds the namespace from the Odometry topic named ``<ns>/odom``.  Raises
    :class:`TopicMapError` if the bag has no such topic (then a map is needed).
    """
    odoms = [t for t, typ in topics.items() if t.endswith('/odom') and typ in ODOM_TYPES]
    if not odoms:
        raise TopicMapError(
            'bag has no <ns>/odom nav_msgs/msg/Odometry topic, so it is not a terrasim bag: '
            f'give a topic map (--map); its topics are {sorted(topics)}')
    odom = sorted(odoms, key=len)[0]
    ns = odom[:-len('odom')]
    wheels = {}
    pat = re.compile('^' + re.escape(ns) + r'wheels/([^/]+)/(wrench|sinkage|slip|skid_angle)$')
    for t in topics:
        m = pat.match(t)
        if m:
            wheels.setdefault(m.group(1), {})[m.group(2)] = t
    if wheel_names is not None:
        wheels = {w: v for w, v in wheels.items() if w in set(wheel_names)}

    def opt(name):
        return ns + name if ns + name in topics else None
    return TopicMap(odom=odom, joint_states=ns + 'joint_states', cmd_vel=opt('cmd_vel'),
                    wheel_commands=opt('wheel_velocity_controller/commands'),
                    wheels={w: WheelTopics(**v) for w, v in wheels.items()},
                    source='default (terrasim bag)')


def check_map(tmap: TopicMap, topics: dict, model, joint_names=None) -> None:
    """Check ``tmap`` against the bag's ``topics`` (name -> type) and the rover
    ``model``; ``joint_names``: the names in the bag's first JointState (None:
    not checked).  Raises :class:`TopicMapError` naming the topic or joint."""
    src = tmap.source

    def need(topic, types, what):
        if topic is None:
            return
        if topic not in topics:
            near = [t for t in topics if t.rsplit('/', 1)[-1] == topic.rsplit('/', 1)[-1]]
            hint = f' (did you mean {near[0]}?)' if near else ''
            raise TopicMapError(f'{src}: {what} topic {topic} is not in the bag{hint}')
        if topics[topic] not in types:
            raise TopicMapError(f'{src}: {what} topic {topic} has type {topics[topic]}, '
                                f'expected one of {list(types)}')
    need(tmap.odom, ODOM_TYPES, 'odom')
    need(tmap.joint_states, JOINT_TYPES, 'joint_states')
    need(tmap.cmd_vel, TWIST_TYPES, 'cmd_vel')
    need(tmap.imu, IMU_TYPES, 'imu')
    need(tmap.wheel_commands, ARRAY_TYPES, 'wheel_commands')
    wheel_names = set(model.wheel_names)
    for wname, w in tmap.wheels.items():
        if wname not in wheel_names:
            raise TopicMapError(f'{src}: wheel {wname} is not a wheel of rover {model.name} '
                                f'(its wheels: {sorted(wheel_names)})')
        need(w.wrench, WRENCH_TYPES, f'wheel {wname} wrench')
        need(w.sinkage, FLOAT_TYPES, f'wheel {wname} sinkage')
        need(w.slip, FLOAT_TYPES, f'wheel {wname} slip')
        need(w.skid_angle, FLOAT_TYPES, f'wheel {wname} skid_angle')
    rover_joints = set(model.joint_names)
    for rj in tmap.joints:
        if rj not in rover_joints:
            raise TopicMapError(f'{src}: joints: {rj} is not a joint of rover {model.name} '
                                f'(its joints: {sorted(rover_joints)})')
    if joint_names is not None:
        have = set(joint_names)
        for rj in model.coordinate_names:
            bj = tmap.bag_joint(rj)
            if bj is None and rj in set(model.wheels[i].joint for i in range(model.nw)):
                raise TopicMapError(f'{src}: joints: wheel joint {rj} cannot be unmapped (null)')
            if bj is not None and bj not in have:
                raise TopicMapError(
                    f'{src}: joint {bj} (rover joint {rj}) is not in {tmap.joint_states} '
                    f'(the bag\'s joints: {sorted(have)}); map it under "joints:"')
