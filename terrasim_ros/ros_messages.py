"""ROS 2 messages from the engine's ``Snapshot``, and the topic table shared by the node and headless bags.

Imports the ROS message packages (not rclpy.init; no node needed); the core
engine stays ROS-free.  Everything here is a pure function of its inputs.

- :func:`topic_table` lists, for a rover's wheel names, every topic (name as
  the node uses it, message type, offered QoS); the node creates its
  publishers/subscriptions from it and :class:`~terrasim_ros.rosbag.BagWriter`
  gets the same entries (:func:`add_topics`), so a headless bag and a node
  bag hold the same topics.
- :func:`snapshot_messages` turns one Snapshot into the list of
  ``(topic, message)`` to publish or record.
- Builders: :func:`clock_message`, :func:`odometry_message`,
  :func:`joint_state_message`, :func:`wheel_wrench_messages`,
  :func:`float64_message`, :func:`transforms` (geometry_msgs/TransformStamped,
  no tf2_msgs needed), :func:`tf_message` (tf2_msgs/TFMessage or None),
  :func:`terrain_marker`, :func:`occupancy_grid_preview`,
  :func:`twist_message`, :func:`float64_array_message`.

Frames: poses are in ``odom_frame`` (the inertial frame); Odometry twist is in
``base_frame`` (the inertial velocities of the Snapshot rotated into it); a
wheel's wrench is in ``<wheel>_contact`` whose axes are the contact frame's
columns (x_e forward along the terrain, y_e, z_e the terrain normal).
"""
from __future__ import annotations

import importlib
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from builtin_interfaces.msg import Time
from geometry_msgs.msg import (Point, Quaternion, Transform, TransformStamped, Twist,
                               TwistStamped, Vector3, WrenchStamped)
from nav_msgs.msg import OccupancyGrid, Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Float64MultiArray, Header, String
from visualization_msgs.msg import Marker

from terrasim_ros.core.spatial import matrix_to_quat, quat_to_matrix
from terrasim_ros.rosbag import qos_profile

try:  # tf2_msgs is not among the PyPI wheels; present on any ros_base install.
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None

__all__ = [
    'SnapshotError', 'TopicSpec', 'TF_AVAILABLE', 'topic_table', 'add_topics',
    'resolve_topic', 'wheel_topic', 'contact_frame', 'to_nanoseconds', 'stamp',
    'clock_message', 'odometry_message', 'joint_state_message', 'wheel_wrench_messages',
    'float64_message', 'float64_array_message', 'twist_message', 'string_message',
    'transforms', 'tf_message', 'terrain_marker', 'occupancy_grid_preview',
    'snapshot_messages', 'base_twist_in_base_frame',
    'CLOCK', 'ODOM', 'JOINT_STATES', 'ROBOT_DESCRIPTION', 'TERRAIN', 'DIAGNOSTICS', 'TF',
    'TF_STATIC', 'CMD_VEL', 'WHEEL_COMMANDS', 'STEERING_COMMANDS',
]

TF_AVAILABLE = TFMessage is not None

# Topic names as the node uses them (relative names resolve in its namespace).
CLOCK = '/clock'
ODOM = 'odom'
JOINT_STATES = 'joint_states'
ROBOT_DESCRIPTION = 'robot_description'
TERRAIN = 'terrain'
DIAGNOSTICS = 'diagnostics'
TF = '/tf'
TF_STATIC = '/tf_static'
CMD_VEL = 'cmd_vel'
WHEEL_COMMANDS = 'wheel_velocity_controller/commands'
STEERING_COMMANDS = 'steering_position_controller/commands'
#: Per-wheel quantities: topic leaf -> message type.
WHEEL_TOPICS = {
    'wrench': 'geometry_msgs/msg/WrenchStamped',
    'slip': 'std_msgs/msg/Float64',
    'skid_angle': 'std_msgs/msg/Float64',
    'sinkage': 'std_msgs/msg/Float64',
}

_QOS_DEFAULT = qos_profile('default')
_QOS_CLOCK = qos_profile('clock')
_QOS_LATCHED = qos_profile('transient_local')
_QOS_TF = qos_profile({'history': 'keep_last', 'depth': 100, 'reliability': 'reliable',
                       'durability': 'volatile'})
#: tf2_ros StaticTransformBroadcaster's QoS: reliable, transient local, depth 1.
_QOS_TF_STATIC = qos_profile({'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
                              'durability': 'transient_local'})


class SnapshotError(ValueError):
    """A Snapshot (or DEM) field has the wrong shape or a non-finite value; names the field."""


@dataclass(frozen=True)
class TopicSpec:
    """One row of the topic table.

    ``name``: as the node uses it (relative names resolve in its namespace);
    ``type_name``: ``'pkg/msg/Type'``; ``qos``: complete rosbag2 QoS dict;
    ``direction``: ``'out'`` (published) or ``'in'`` (subscribed, recorded);
    ``wheel``: the wheel name for per-wheel topics; ``description``.
    """

    name: str
    type_name: str
    qos: Mapping[str, Any]
    direction: str
    description: str
    wheel: str | None = None

    @property
    def msg_class(self):
        """The Python message class of ``type_name``."""
        pkg, _, typ = self.type_name.split('/')
        return getattr(importlib.import_module(f'{pkg}.msg'), typ)

    def rclpy_qos(self):
        """An ``rclpy.qos.QoSProfile`` equal to ``qos`` (durations left at rclpy's defaults)."""
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                               ReliabilityPolicy)
        return QoSProfile(
            history=HistoryPolicy[self.qos['history'].upper()],
            depth=int(self.qos['depth']),
            reliability=ReliabilityPolicy[self.qos['reliability'].upper()],
            durability=DurabilityPolicy[self.qos['durability'].upper()])


def wheel_topic(wheel: str, leaf: str) -> str:
    """``wheels/<wheel>/<leaf>`` for leaf in wrench, slip, skid_angle, sinkage."""
    if leaf not in WHEEL_TOPICS:
        raise ValueError(f'unknown per-wheel topic {leaf!r} (known: {", ".join(WHEEL_TOPICS)})')
    return f'wheels/{wheel}/{leaf}'


def contact_frame(wheel: str) -> str:
    """Frame id of a wheel's contact frame: ``<wheel>_contact``."""
    return f'{wheel}_contact'


def resolve_topic(name: str, namespace: str = '/') -> str:
    """Fully qualified name of a table topic in ``namespace`` (``'odom'`` -> ``'/odom'``)."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def topic_table(wheel_names: Sequence[str], *, cmd_vel_stamped: bool = False,
                include_tf: bool | None = None, link_tf: bool = True,
                extra: Sequence[TopicSpec] = ()) -> tuple[TopicSpec, ...]:
    """Every topic of the simulator for a rover with ``wheel_names`` (in order).

    ``cmd_vel_stamped`` picks TwistStamped instead of Twist for ``cmd_vel``;
    ``/tf`` is listed only when ``include_tf`` (default: tf2_msgs importable),
    and with it ``/tf_static`` when ``link_tf`` (the URDF's fixed joints).
    ``extra`` rows (e.g. sensor topics) are listed before the inputs.
    """
    names = [str(w) for w in wheel_names]
    if len(set(names)) != len(names) or any(not w or '/' in w for w in names):
        raise ValueError(f'wheel names must be unique, non-empty and without "/": {names}')
    if include_tf is None:
        include_tf = TF_AVAILABLE
    rows = [
        TopicSpec(CLOCK, 'rosgraph_msgs/msg/Clock', _QOS_CLOCK, 'out', 'simulation time'),
        TopicSpec(ODOM, 'nav_msgs/msg/Odometry', _QOS_DEFAULT, 'out',
                  'ground-truth pose in odom_frame, twist in base_frame'),
        TopicSpec(JOINT_STATES, 'sensor_msgs/msg/JointState', _QOS_DEFAULT, 'out',
                  'every movable joint: position, velocity, effort'),
        TopicSpec(ROBOT_DESCRIPTION, 'std_msgs/msg/String', _QOS_LATCHED, 'out', 'URDF'),
    ]
    for wheel in names:
        rows += [
            TopicSpec(wheel_topic(wheel, 'wrench'), WHEEL_TOPICS['wrench'], _QOS_DEFAULT, 'out',
                      'wheel-soil wrench in <wheel>_contact: force (F_DP, F_S, F_N) N, '
                      'moment (Eq. 30) N m', wheel),
            TopicSpec(wheel_topic(wheel, 'slip'), WHEEL_TOPICS['slip'], _QOS_DEFAULT, 'out',
                      'slip ratio (1)', wheel),
            TopicSpec(wheel_topic(wheel, 'skid_angle'), WHEEL_TOPICS['skid_angle'],
                      _QOS_DEFAULT, 'out', 'skid angle (rad)', wheel),
            TopicSpec(wheel_topic(wheel, 'sinkage'), WHEEL_TOPICS['sinkage'], _QOS_DEFAULT,
                      'out', 'sinkage (m)', wheel),
        ]
    rows += [
        TopicSpec(TERRAIN, 'visualization_msgs/msg/Marker', _QOS_LATCHED, 'out',
                  'terrain mesh (TRIANGLE_LIST), republished when the DEM changes'),
        TopicSpec(DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', _QOS_DEFAULT, 'out',
                  'real-time factor, step time, command age, per-wheel summary (1 Hz)'),
    ]
    if include_tf:
        rows.append(TopicSpec(TF, 'tf2_msgs/msg/TFMessage', _QOS_TF, 'out',
                              'odom -> base_link, odom -> <wheel>_contact and the movable '
                              'URDF joints (parent link -> child link)' if link_tf else
                              'odom -> base_link and odom -> <wheel>_contact'))
        if link_tf:
            rows.append(TopicSpec(TF_STATIC, 'tf2_msgs/msg/TFMessage', _QOS_TF_STATIC, 'out',
                                  'the fixed URDF joints (parent link -> child link), latched'))
    rows += list(extra)
    rows += [
        TopicSpec(CMD_VEL, 'geometry_msgs/msg/TwistStamped' if cmd_vel_stamped
                  else 'geometry_msgs/msg/Twist', _QOS_DEFAULT, 'in',
                  'body twist command (vx m/s, wz rad/s)'),
        TopicSpec(WHEEL_COMMANDS, 'std_msgs/msg/Float64MultiArray', _QOS_DEFAULT, 'in',
                  'wheel speeds (rad/s) in wheel_joints order'),
        TopicSpec(STEERING_COMMANDS, 'std_msgs/msg/Float64MultiArray', _QOS_DEFAULT, 'in',
                  'steering angles (rad) in steering_joints order'),
    ]
    return tuple(rows)


def add_topics(writer, table: Iterable[TopicSpec]) -> None:
    """Add every topic of ``table`` to a :class:`~terrasim_ros.rosbag.BagWriter`."""
    for spec in table:
        writer.add_topic(spec.name, spec.type_name, dict(spec.qos))


# ---------------------------------------------------------------------------
# Small builders
# ---------------------------------------------------------------------------

def to_nanoseconds(time_s: float) -> int:
    """Seconds (float) -> integer nanoseconds, rounded; raises SnapshotError if negative or non-finite."""
    t = float(time_s)
    if not math.isfinite(t) or t < 0.0:
        raise SnapshotError(f'time must be finite and >= 0 s, got {time_s!r}')
    return int(round(t * 1e9))


def stamp(time_s: float) -> Time:
    """builtin_interfaces/Time of a simulation time in seconds."""
    sec, nanosec = divmod(to_nanoseconds(time_s), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _header(time_s: float, frame_id: str) -> Header:
    return Header(stamp=stamp(time_s), frame_id=frame_id)


def clock_message(time_s: float) -> Clock:
    """rosgraph_msgs/Clock at ``time_s`` (s)."""
    return Clock(clock=stamp(time_s))


def float64_message(value: float) -> Float64:
    """std_msgs/Float64."""
    return Float64(data=float(value))


def float64_array_message(values: Sequence[float]) -> Float64MultiArray:
    """std_msgs/Float64MultiArray with empty layout (as forward_command_controller expects)."""
    msg = Float64MultiArray()
    msg.data = [float(v) for v in values]
    return msg


def string_message(text: str) -> String:
    """std_msgs/String (robot_description)."""
    return String(data=str(text))


def twist_message(vx: float, wz: float, *, stamped: bool = False, time_s: float = 0.0,
                  frame_id: str = 'base_link'):
    """A body twist command: Twist, or TwistStamped stamped ``time_s`` in ``frame_id``."""
    twist = Twist(linear=Vector3(x=float(vx)), angular=Vector3(z=float(wz)))
    if not stamped:
        return twist
    return TwistStamped(header=_header(time_s, frame_id), twist=twist)


# ---------------------------------------------------------------------------
# Snapshot checks and messages
# ---------------------------------------------------------------------------

def _field(snapshot, name: str, shape: tuple) -> np.ndarray:
    try:
        value = np.asarray(getattr(snapshot, name), dtype=float)
    except AttributeError:
        raise SnapshotError(f'snapshot has no field {name!r}') from None
    except (TypeError, ValueError) as exc:
        raise SnapshotError(f'snapshot.{name} is not numeric: {exc}') from None
    if value.shape != shape:
        raise SnapshotError(f'snapshot.{name} has shape {value.shape}, expected {shape}')
    if not np.all(np.isfinite(value)):
        bad = np.argwhere(~np.isfinite(value))[0]
        raise SnapshotError(
            f'snapshot.{name}{bad.tolist()} is not finite (value {value[tuple(bad)]})')
    return value


def _nw(snapshot) -> int:
    return len(snapshot.wheel_names)


def base_twist_in_base_frame(snapshot) -> tuple[np.ndarray, np.ndarray]:
    """(linear (3,), angular (3,)) base velocity expressed in the base frame: R^T v, R^T w."""
    q = _field(snapshot, 'base_quaternion', (4,))
    rot = quat_to_matrix(q / np.linalg.norm(q))
    v = _field(snapshot, 'base_linear_velocity', (3,))
    w = _field(snapshot, 'base_angular_velocity', (3,))
    return rot.T @ v, rot.T @ w


def odometry_message(snapshot, *, odom_frame: str = 'odom',
                     base_frame: str = 'base_link') -> Odometry:
    """nav_msgs/Odometry: pose of base_frame in odom_frame, twist in base_frame (ground truth).

    Covariances are zero (exact).
    """
    p = _field(snapshot, 'base_position', (3,))
    q = _field(snapshot, 'base_quaternion', (4,))
    q = q / np.linalg.norm(q)
    v, w = base_twist_in_base_frame(snapshot)
    msg = Odometry(header=_header(snapshot.time, odom_frame), child_frame_id=base_frame)
    msg.pose.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
    msg.pose.pose.orientation = Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                           w=float(q[3]))
    msg.twist.twist.linear = Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))
    msg.twist.twist.angular = Vector3(x=float(w[0]), y=float(w[1]), z=float(w[2]))
    return msg


def joint_state_message(snapshot) -> JointState:
    """sensor_msgs/JointState of every movable joint (positions rad|m, velocities, efforts N m|N)."""
    names = [str(n) for n in snapshot.joint_names]
    n = len(names)
    msg = JointState(header=_header(snapshot.time, ''))
    msg.name = names
    msg.position = _field(snapshot, 'joint_positions', (n,)).tolist()
    msg.velocity = _field(snapshot, 'joint_velocities', (n,)).tolist()
    msg.effort = _field(snapshot, 'joint_efforts', (n,)).tolist()
    return msg


def wheel_wrench_messages(snapshot) -> list[WrenchStamped]:
    """One geometry_msgs/WrenchStamped per wheel, in ``<wheel>_contact``.

    force = (F_DP, F_S, F_N) N, torque = the Eq. 30 moment (N m), from
    ``snapshot.wheel_wrenches`` (nw, 6).
    """
    nw = _nw(snapshot)
    wrenches = _field(snapshot, 'wheel_wrenches', (nw, 6)).tolist()
    out = []
    header_stamp = stamp(snapshot.time)
    for wheel, (fx, fy, fz, mx, my, mz) in zip(snapshot.wheel_names, wrenches):
        msg = WrenchStamped(header=Header(stamp=header_stamp, frame_id=contact_frame(wheel)))
        msg.wrench.force = Vector3(x=fx, y=fy, z=fz)
        msg.wrench.torque = Vector3(x=mx, y=my, z=mz)
        out.append(msg)
    return out


def _transform(header_stamp: Time, parent: str, child: str, p, q) -> TransformStamped:
    return TransformStamped(
        header=Header(stamp=header_stamp, frame_id=parent), child_frame_id=child,
        transform=Transform(
            translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))


def transforms(snapshot, *, odom_frame: str = 'odom',
               base_frame: str = 'base_link') -> list[TransformStamped]:
    """TransformStamped list: odom -> base_frame, then odom -> ``<wheel>_contact`` per wheel.

    A contact frame's rotation has the columns of ``snapshot.contact_frames[i]``
    (x_e, y_e, z_e in the inertial frame); its origin is ``contact_points[i]``.
    """
    nw = _nw(snapshot)
    p = _field(snapshot, 'base_position', (3,))
    q = _field(snapshot, 'base_quaternion', (4,))
    points = _field(snapshot, 'contact_points', (nw, 3))
    frames = _field(snapshot, 'contact_frames', (nw, 3, 3))
    header_stamp = stamp(snapshot.time)
    out = [_transform(header_stamp, odom_frame, base_frame, p, q / np.linalg.norm(q))]
    for i, wheel in enumerate(snapshot.wheel_names):
        out.append(_transform(header_stamp, odom_frame, contact_frame(wheel), points[i],
                              matrix_to_quat(frames[i])))
    return out


def tf_message(transform_list: Sequence[TransformStamped]):
    """tf2_msgs/TFMessage holding ``transform_list``, or None if tf2_msgs is not installed."""
    if TFMessage is None:
        return None
    return TFMessage(transforms=list(transform_list))


def snapshot_messages(snapshot, *, odom_frame: str = 'odom', base_frame: str = 'base_link',
                      include_tf: bool | None = None, include_commands: bool = False,
                      link_tree=None) -> list[tuple[str, Any]]:
    """The ``(topic, message)`` pairs to publish/record for one Snapshot, in table order.

    /clock, odom, joint_states, then per wheel wrench, slip, skid_angle,
    sinkage; /tf when ``include_tf`` (default: tf2_msgs importable), which
    also holds the movable URDF joints when ``link_tree`` (a
    :class:`~terrasim_ros.core.link_frames.LinkTree`) is given; with
    ``include_commands`` also the commanded wheel speeds and steering angles
    as Float64MultiArray on the two controller command topics (headless runs
    record the inputs applied this way).  Topic names are the table's.
    Raises SnapshotError on a malformed or non-finite field.
    """
    nw = _nw(snapshot)
    slip = _field(snapshot, 'slip', (nw,)).tolist()
    skid = _field(snapshot, 'skid', (nw,)).tolist()
    sinkage = _field(snapshot, 'sinkage', (nw,)).tolist()
    out: list[tuple[str, Any]] = [
        (CLOCK, clock_message(snapshot.time)),
        (ODOM, odometry_message(snapshot, odom_frame=odom_frame, base_frame=base_frame)),
        (JOINT_STATES, joint_state_message(snapshot)),
    ]
    wrenches = wheel_wrench_messages(snapshot)
    for i, wheel in enumerate(snapshot.wheel_names):
        out += [
            (f'wheels/{wheel}/wrench', wrenches[i]),
            (f'wheels/{wheel}/slip', Float64(data=slip[i])),
            (f'wheels/{wheel}/skid_angle', Float64(data=skid[i])),
            (f'wheels/{wheel}/sinkage', Float64(data=sinkage[i])),
        ]
    if include_tf is None:
        include_tf = TF_AVAILABLE
    if include_tf:
        tfs = transforms(snapshot, odom_frame=odom_frame, base_frame=base_frame)
        if link_tree is not None:
            from terrasim_ros.tf_frames import link_transforms
            try:
                tfs += link_transforms(link_tree, snapshot, base_frame=base_frame)
            except ValueError as exc:
                raise SnapshotError(f'snapshot.joint_positions: {exc}') from None
        msg = tf_message(tfs)
        if msg is None:
            raise RuntimeError('include_tf=True but tf2_msgs is not importable')
        out.append((TF, msg))
    if include_commands:
        wheels = np.asarray(snapshot.commanded_wheel_speeds, dtype=float).ravel()
        steer = np.asarray(snapshot.commanded_steering, dtype=float).ravel()
        for name, arr in (('commanded_wheel_speeds', wheels), ('commanded_steering', steer)):
            if not np.all(np.isfinite(arr)):
                raise SnapshotError(f'snapshot.{name} is not finite: {arr.tolist()}')
        out.append((WHEEL_COMMANDS, float64_array_message(wheels.tolist())))
        out.append((STEERING_COMMANDS, float64_array_message(steer.tolist())))
    return out


# ---------------------------------------------------------------------------
# Terrain
# ---------------------------------------------------------------------------

def _dem_arrays(dem) -> tuple[np.ndarray, float, float, float]:
    heights = np.asarray(dem.heights, dtype=float)
    if heights.ndim != 2 or heights.shape[0] < 2 or heights.shape[1] < 2:
        raise SnapshotError(f'DEM {getattr(dem, "source", "")}: heights must be (ny, nx) with '
                            f'ny, nx >= 2, got shape {heights.shape}')
    if not np.all(np.isfinite(heights)):
        raise SnapshotError(f'DEM {getattr(dem, "source", "")}: heights are not all finite')
    x0, y0 = (float(v) for v in dem.origin)
    return heights, x0, y0, float(dem.resolution)


def terrain_marker(dem, *, frame_id: str = 'odom', time_s: float = 0.0,
                   max_triangles: int = 20_000, color_by_height: bool = True,
                   ns: str = 'terrain', marker_id: int = 0) -> Marker:
    """visualization_msgs/Marker TRIANGLE_LIST of a DEM surface.

    The grid is decimated by the smallest integer stride that keeps the
    triangle count (2 per grid cell) at or below ``max_triangles``; the last
    row and column are always kept so the mesh spans the whole extent.
    Vertices sit on the DEM samples (``x = x0 + i res``, ``y = y0 + j res``),
    triangles wind counter-clockwise seen from above.  With
    ``color_by_height`` each vertex is coloured from low (brown) to high
    (sand); otherwise ``color`` alone is used.
    """
    if not isinstance(max_triangles, int) or max_triangles < 2:
        raise ValueError(f'max_triangles must be an integer >= 2, got {max_triangles!r}')
    heights, x0, y0, res = _dem_arrays(dem)
    ny, nx = heights.shape
    stride = 1
    while True:
        rows = np.unique(np.r_[np.arange(0, ny, stride), ny - 1])
        cols = np.unique(np.r_[np.arange(0, nx, stride), nx - 1])
        if 2 * (len(rows) - 1) * (len(cols) - 1) <= max_triangles or (len(rows) == 2 and
                                                                       len(cols) == 2):
            break
        stride += 1
    sub = heights[np.ix_(rows, cols)]
    mx, my = len(cols), len(rows)
    xs = x0 + cols * res
    ys = y0 + rows * res
    # One Point per vertex, referenced by every triangle that uses it.
    vertex_points = [Point(x=x, y=y, z=z) for (y, x), z in
                     zip(((y, x) for y in ys.tolist() for x in xs.tolist()), sub.ravel().tolist())]
    index = np.arange(my * mx).reshape(my, mx)
    a = index[:-1, :-1].ravel()
    b = index[:-1, 1:].ravel()
    c = index[1:, 1:].ravel()
    d = index[1:, :-1].ravel()
    tri = np.stack([a, b, c, a, c, d], axis=1).ravel().tolist()
    msg = Marker(header=_header(time_s, frame_id), ns=ns, id=int(marker_id),
                 type=Marker.TRIANGLE_LIST, action=Marker.ADD)
    msg.pose.orientation.w = 1.0
    msg.scale = Vector3(x=1.0, y=1.0, z=1.0)
    msg.color = ColorRGBA(r=0.76, g=0.64, b=0.45, a=1.0)
    msg.points = [vertex_points[k] for k in tri]
    if color_by_height:
        lo, hi = float(sub.min()), float(sub.max())
        levels = 64
        palette = []
        for k in range(levels):
            s = k / (levels - 1)
            palette.append(ColorRGBA(r=0.45 + 0.45 * s, g=0.33 + 0.47 * s, b=0.22 + 0.43 * s,
                                     a=1.0))
        if hi > lo:
            level = np.clip(np.rint((sub.ravel() - lo) / (hi - lo) * (levels - 1)), 0,
                            levels - 1).astype(int)
        else:
            level = np.full(sub.size, levels // 2)
        vertex_colors = [palette[k] for k in level.tolist()]
        msg.colors = [vertex_colors[k] for k in tri]
    return msg


def occupancy_grid_preview(dem, *, frame_id: str = 'odom', time_s: float = 0.0) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid preview of a DEM: elevation scaled to 0..100 (lowest 0, highest 100).

    One cell per DEM sample: width nx, height ny, the DEM's resolution, origin
    at the bottom-left corner of cell (0, 0) (``x0 - res/2, y0 - res/2``; z
    the lowest height), data row-major from the bottom row (row 0 = lowest y).
    A flat DEM gives all zeros.
    """
    import array
    heights, x0, y0, res = _dem_arrays(dem)
    ny, nx = heights.shape
    lo, hi = float(heights.min()), float(heights.max())
    if hi > lo:
        scaled = np.rint((heights - lo) / (hi - lo) * 100.0)
    else:
        scaled = np.zeros_like(heights)
    data = np.clip(scaled, 0, 100).astype(np.int8)
    msg = OccupancyGrid(header=_header(time_s, frame_id))
    msg.info.map_load_time = stamp(time_s)
    msg.info.resolution = res
    msg.info.width = nx
    msg.info.height = ny
    msg.info.origin.position = Point(x=x0 - 0.5 * res, y=y0 - 0.5 * res, z=lo)
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array('b', data.tobytes())
    return msg
