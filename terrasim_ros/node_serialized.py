"""The simulator node's per-tick state topics as serialized CDR, filled in place (no message objects).

Building ~20 ROS message objects per publish tick and letting rclpy convert
each one to C for publishing cost the node about a quarter of a core at the
default 50 Hz (issue 10).  The structure of those messages never changes
while the node runs (frame ids, joint and wheel names, sequence lengths are
fixed), only their numbers and stamps do.  So:

- :class:`CdrTemplate` serializes one reference message (built by the
  ordinary builders of :mod:`terrasim_ros.ros_messages` /
  :mod:`terrasim_ros.sensor_messages`) once, with every variable ``float64``
  and every ``builtin_interfaces/Time`` set to a distinct sentinel, and finds
  their byte offsets in the CDR; each tick it writes the new values there
  with one numpy fancy assignment and returns ``bytes`` that rclpy publishes
  as they are (``Publisher.publish(bytes)``) and the recorder writes as they
  are (a bag stores CDR).
- :class:`StateSerializer` computes, per Snapshot, the values of every state
  topic (``/clock``, ``odom``, ``joint_states``, the per-wheel topics,
  ``/tf``, ``imu``, ``wheel_odom``) vectorised, with the same numpy
  operations the reference builders use (so the numbers are bit-identical).
  The state topics share one buffer (:class:`_TemplateSet`: one assignment
  fills all ~20).  The first time, it checks that every filled template
  deserializes to exactly the reference message for that same input; if a
  check fails (a layout this module does not understand) it says so once and
  the state topics (or that sensor topic) go on through the reference
  builders.

A non-finite or malformed Snapshot takes the reference path, which raises
the same :class:`~terrasim_ros.ros_messages.SnapshotError` as before.
"""
from __future__ import annotations

import math
import struct
from typing import Optional, Sequence

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from terrasim_ros import ros_messages as rm
from terrasim_ros.core.sensors import unit_rotation
from terrasim_ros.core.spatial import matrix_to_quat_unnormalised

__all__ = ['CdrTemplate', 'TemplateError', 'StateSerializer', 'matrices_to_quats',
           'LinkTransforms']

#: Sentinel bit patterns (little-endian): distinctive, finite, never a real value.
_DOUBLE_BASE = 0x0123_4567_89A0_0000
_SEC_BASE = 0x35C6_0000
_NSEC_BASE = 0xB5C7_0000


class TemplateError(RuntimeError):
    """A message whose CDR this module cannot template (sentinel not found exactly once, ...)."""


def _get(obj, path):
    for key in path:
        obj = obj[key] if isinstance(key, int) else getattr(obj, key)
    return obj


def _set(obj, path, value):
    parent = _get(obj, path[:-1])
    key = path[-1]
    if isinstance(key, int):
        parent[key] = value
    else:
        setattr(parent, key, value)


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:
        raise TemplateError(f'{what}: sentinel found {"no" if at < 0 else "more than one"} time')
    return at


class CdrTemplate:
    """The serialized form of one message type with fixed structure and variable numbers.

    ``msg``: a message whose strings and sequence lengths are final (it is
    copied, not modified); ``doubles``: paths (tuples of attribute names
    and sequence indices, e.g. ``('pose', 'pose', 'position', 'x')``,
    ``('position', 2)``) of the float64 fields that change, in the order
    :meth:`fill` takes their values; ``stamps``: paths of the
    ``builtin_interfaces/Time`` fields that change (all get the same time).
    Raises TemplateError when a field cannot be located in the CDR.
    """

    def __init__(self, msg, doubles: Sequence[tuple] = (), stamps: Sequence[tuple] = ()):
        self.msg_type = type(msg)
        # a fresh tree: the builders share sub-messages (one Time in every header)
        work = deserialize_message(serialize_message(msg), self.msg_type)
        sentinels = np.arange(len(doubles), dtype='<u8') + np.uint64(_DOUBLE_BASE)
        for path, bits in zip(doubles, sentinels.view('<f8').tolist()):
            _set(work, path, bits)
        for k, path in enumerate(stamps):
            t = _get(work, path)
            t.sec, t.nanosec = _SEC_BASE + k, _NSEC_BASE + k
        data = serialize_message(work)
        if len(data) < 4 or data[0] != 0 or data[1] % 2 != 1:
            raise TemplateError(f'{self.msg_type.__name__}: not little-endian CDR '
                                f'(header {data[:4].hex()})')
        offsets = [_find_once(data, s.tobytes(), f'{self.msg_type.__name__} {path}')
                   for s, path in zip(sentinels, doubles)]
        sec = [_find_once(data, struct.pack('<i', _SEC_BASE + k), f'{path}.sec')
               for k, path in enumerate(stamps)]
        nsec = [_find_once(data, struct.pack('<I', _NSEC_BASE + k), f'{path}.nanosec')
                for k, path in enumerate(stamps)]
        self._double_idx = (np.asarray(offsets, dtype=np.intp).reshape(-1, 1)
                            + np.arange(8, dtype=np.intp))
        self._stamp_idx = np.concatenate(
            [np.asarray(sec, dtype=np.intp).reshape(-1, 1) + np.arange(4, dtype=np.intp),
             np.asarray(nsec, dtype=np.intp).reshape(-1, 1) + np.arange(4, dtype=np.intp)],
            axis=1)
        used = np.concatenate([self._double_idx.ravel(), self._stamp_idx.ravel()])
        if np.unique(used).size != used.size:
            raise TemplateError(f'{self.msg_type.__name__}: overlapping fields')
        self.size = len(doubles)
        self._buf = bytearray(data)
        self._u8 = np.frombuffer(self._buf, dtype=np.uint8)

    def fill(self, values: np.ndarray, sec: int = 0, nanosec: int = 0) -> bytes:
        """The serialized message with ``values`` (size,) float64 and every stamp (sec, nanosec)."""
        if self.size:
            self._u8[self._double_idx] = np.ascontiguousarray(
                values, dtype='<f8').view(np.uint8).reshape(self.size, 8)
        if self._stamp_idx.shape[0]:
            self._u8[self._stamp_idx] = np.frombuffer(struct.pack('<iI', sec, nanosec),
                                                      dtype=np.uint8)
        return bytes(self._buf)


def matrices_to_quats(m: np.ndarray) -> np.ndarray:
    """``core.spatial.matrix_to_quat`` of each rotation matrix of ``m`` (n, 3, 3) -> (n, 4).

    The same arithmetic, branch by branch, on Python floats, and the same
    norm (a (1, 4) @ (4, 1) product is numpy's dot, as ``np.linalg.norm``'s);
    bit-identical results (test_node_serialized.py checks that against the
    core function).
    """
    m = np.asarray(m, dtype=float)
    rows = []
    for k, r in enumerate(m.tolist()):
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r
        trace = m00 + m11 + m22
        if trace > 0.0:
            s = 2.0 * math.sqrt(trace + 1.0)
            rows.append(((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s))
            continue
        # the branch of the largest diagonal term (np.argmax: the first of equals)
        diag = [m00, m11, m22]
        i = diag.index(max(diag))
        j, n = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i][i] - r[j][j] - r[n][n], 0.0))
        if not s > 0.0:              # not a rotation: numpy's division semantics
            rows.append(tuple(matrix_to_quat_unnormalised(m[k]).tolist()))
            continue
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 0.25 * s
        q[j] = (r[j][i] + r[i][j]) / s
        q[n] = (r[n][i] + r[i][n]) / s
        q[3] = (r[n][j] - r[j][n]) / s
        rows.append(q)
    out = np.array(rows, dtype=float).reshape(-1, 4)
    out /= np.sqrt((out[:, None, :] @ out[:, :, None])[:, 0, 0])[:, None]
    neg = out[:, 3] < 0
    if neg.any():
        out[neg] = -out[neg]
    return out


class LinkTransforms:
    """``core.link_frames.movable_transforms(tree, q)``'s rotations, bit for bit, in fewer numpy calls.

    The Rodrigues rotations about the joint axes (``axis_rotations``: ``c I + s
    [a]x + (1 - c) a a^T``, element by element) on Python floats from numpy's
    cos and sin, then the same stacked product with the origin rotations; the
    translations of revolute joints are the origins.  A tree with prismatic
    joints goes through the core function (test_node_serialized.py compares).
    """

    def __init__(self, tree):
        self.tree = tree
        self.prismatic = bool(np.any(tree.prismatic))
        self._rev = ~np.asarray(tree.prismatic, bool)
        self._origin = np.ascontiguousarray(tree.origin_rotation[self._rev])
        self._axes = [tuple(a) for a in np.asarray(tree.axis, float)[self._rev].tolist()]
        self._xyz = np.array(tree.origin_translation, dtype=float)
        self._all_revolute = bool(self._rev.all())

    def __call__(self, q: np.ndarray) -> tuple:
        """``(rotation (nm, 3, 3), translation (nm, 3))`` for finite joint positions ``q`` (nm,)."""
        tree = self.tree
        if self.prismatic or not self._axes:
            from terrasim_ros.core.link_frames import movable_transforms
            return movable_transforms(tree, q)
        t = q[self._rev]
        mats = []
        for (a0, a1, a2), c, s in zip(self._axes, np.cos(t).tolist(), np.sin(t).tolist()):
            d = 1.0 - c
            mats.append(
                ((c * 1.0 + s * 0.0 + d * (a0 * a0), c * 0.0 + s * -a2 + d * (a0 * a1),
                  c * 0.0 + s * a1 + d * (a0 * a2)),
                 (c * 0.0 + s * a2 + d * (a1 * a0), c * 1.0 + s * 0.0 + d * (a1 * a1),
                  c * 0.0 + s * -a0 + d * (a1 * a2)),
                 (c * 0.0 + s * -a1 + d * (a2 * a0), c * 0.0 + s * a0 + d * (a2 * a1),
                  c * 1.0 + s * 0.0 + d * (a2 * a2))))
        rot = self._origin @ np.array(mats)
        if not self._all_revolute:
            full = np.array(tree.origin_rotation, dtype=float)
            full[self._rev] = rot
            rot = full
        return rot, self._xyz


_XYZ = ('x', 'y', 'z')
_XYZW = ('x', 'y', 'z', 'w')


def _vec_paths(prefix, names=_XYZ):
    return [prefix + (c,) for c in names]


def _stamp_parts(time_s: float) -> tuple:
    return divmod(rm.to_nanoseconds(time_s), 1_000_000_000)


class _TemplateSet:
    """Several templates in one buffer: one fancy assignment fills them all.

    ``templates``: list of (topic, CdrTemplate).  :meth:`fill` takes the
    concatenation of every template's values, in order, and one stamp.

    CDR aligns a float64 to 8 bytes and an int32 to 4 from the end of the
    4-byte encapsulation header, so each template is placed 4 bytes past a
    multiple of 8 in an 8-byte aligned buffer: then every value is one
    element of a float64 view and every stamp field one of a uint32 view
    (a few hundred element writes instead of eight times as many byte
    writes).  A layout where that does not hold is filled byte by byte.
    """

    def __init__(self, templates):
        self.topics = [topic for topic, _ in templates]
        self.msg_types = [tpl.msg_type for _, tpl in templates]
        starts, at = [], 4
        for _, tpl in templates:
            starts.append(at)
            at += len(tpl._buf)
            at += (4 - at) % 8               # the next one 4 bytes past a multiple of 8
        self._slices = [(a, a + len(tpl._buf)) for a, (_, tpl) in zip(starts, templates)]
        self._f64 = np.zeros((at + 7) // 8, dtype='<f8')   # 8-byte aligned storage
        self._u8 = self._f64.view(np.uint8)
        for (a, b), (_, tpl) in zip(self._slices, templates):
            self._u8[a:b] = np.frombuffer(bytes(tpl._buf), dtype=np.uint8)
        self._view = memoryview(self._u8)
        self._double_idx = np.concatenate(
            [tpl._double_idx + a for (a, _), (_, tpl) in zip(self._slices, templates)], axis=0)
        self._stamp_idx = np.concatenate(
            [tpl._stamp_idx + a for (a, _), (_, tpl) in zip(self._slices, templates)], axis=0)
        self.size = self._double_idx.shape[0]
        first = self._double_idx[:, 0]
        sec, nsec = self._stamp_idx[:, 0], self._stamp_idx[:, 4]
        self._aligned = bool((first % 8 == 0).all() and (sec % 4 == 0).all()
                             and (nsec % 4 == 0).all())
        if self._aligned:
            self._f64_idx = first // 8
            self._u32 = self._f64.view('<u4')
            self._sec_idx, self._nsec_idx = sec // 4, nsec // 4

    def fill(self, values: np.ndarray, sec: int, nanosec: int) -> list:
        """``[(topic, bytes)]`` of every template filled with ``values`` (size,) and the stamp."""
        if self._aligned:
            self._f64[self._f64_idx] = values
            if sec >= 0:                     # int32 sec as its uint32 bit pattern
                u32 = self._u32
                u32[self._sec_idx] = sec
                u32[self._nsec_idx] = nanosec
            else:
                self._fill_stamps(sec, nanosec)
        else:
            self._u8[self._double_idx] = np.ascontiguousarray(values, dtype='<f8').view(
                np.uint8).reshape(self.size, 8)
            self._fill_stamps(sec, nanosec)
        view = self._view
        return [(topic, bytes(view[a:b])) for topic, (a, b) in zip(self.topics, self._slices)]

    def _fill_stamps(self, sec, nanosec):
        if self._stamp_idx.shape[0]:
            self._u8[self._stamp_idx] = np.frombuffer(struct.pack('<iI', sec, nanosec),
                                                      dtype=np.uint8)


def _paths_for(msg):
    """(double paths, stamp paths) of a state topic's message, by its type."""
    name = type(msg).__name__
    if name == 'Clock':
        return [], [('clock',)]
    if name == 'Odometry':
        return _odom_doubles(msg), [('header', 'stamp')]
    if name == 'JointState':
        return _joint_doubles(msg), [('header', 'stamp')]
    if name == 'WrenchStamped':
        return _wrench_doubles(msg), [('header', 'stamp')]
    if name == 'Float64':
        return [('data',)], []
    if name == 'TFMessage':
        return _tf_doubles(msg), _tf_stamps(len(msg.transforms))
    raise TemplateError(f'no template for {name}')


class StateSerializer:
    """Serialized state topics of the simulator node, one call per publish tick.

    ``odom_frame``, ``base_frame``, ``link_tree`` (or None) and
    ``include_tf`` as for :func:`terrasim_ros.ros_messages.snapshot_messages`;
    ``sensors``: the node's :class:`~terrasim_ros.sensor_messages.SensorSuite`
    (or None); ``log``: callable giving a logger (for the one warning when a
    topic falls back to the reference builders).
    """

    def __init__(self, *, odom_frame: str, base_frame: str, link_tree=None,
                 include_tf: Optional[bool] = None, sensors=None, log=None):
        self.odom_frame = odom_frame
        self.base_frame = base_frame
        self.link_tree = link_tree
        self._links = (LinkTransforms(link_tree) if link_tree is not None
                       and len(link_tree.children) else None)
        self.include_tf = rm.TF_AVAILABLE if include_tf is None else bool(include_tf)
        self.sensors = sensors
        self._log = log
        self._state = None            # _TemplateSet of the state topics, once built
        self._state_broken = False
        self._layout = None           # (wheel names, joint count) the templates are for
        self._wheel_block = None      # (nw, 9) wrench, slip, skid, sinkage per wheel
        self._sensor_templates: dict = {}

    def _warn(self, text):
        if self._log is not None:
            self._log().warning(text)

    def _reference(self, snapshot):
        return rm.snapshot_messages(snapshot, odom_frame=self.odom_frame,
                                    base_frame=self.base_frame, include_tf=self.include_tf,
                                    link_tree=self.link_tree)

    # ------------------------------------------------------------------ per tick
    def messages(self, snapshot) -> list:
        """``(topic, bytes or message)`` of every state topic due at ``snapshot``, in the order of
        :func:`~terrasim_ros.ros_messages.snapshot_messages` followed by the sensors'.

        Raises :class:`~terrasim_ros.ros_messages.SnapshotError` on a malformed
        or non-finite Snapshot (from the reference builders)."""
        values = None if self._state_broken else self._state_values(snapshot)
        if values is None:
            out = self._reference(snapshot)        # or the SnapshotError naming the field
        else:
            values, t = values
            sec, nsec = _stamp_parts(t)
            if self._state is None:
                out = self._build_state(snapshot, values, sec, nsec)
            else:
                out = self._state.fill(values, sec, nsec)
        if self.sensors is not None:
            out += self._sensor_messages(snapshot)
        return out

    def _build_state(self, snapshot, values, sec, nsec) -> list:
        ref = self._reference(snapshot)
        try:
            templates = []
            for topic, msg in ref:
                doubles, stamps = _paths_for(msg)
                templates.append((topic, CdrTemplate(msg, doubles, stamps)))
            state = _TemplateSet(templates)
            if state.size != values.size:
                raise TemplateError(f'{state.size} fields, {values.size} values')
            out = state.fill(values, sec, nsec)
            # (compared as messages: CDR alignment padding is not initialised by rclpy)
            for (topic, data), (_, msg) in zip(out, ref):
                if deserialize_message(data, type(msg)) != msg:
                    raise TemplateError(f'{topic}: the filled template differs from the '
                                        f'reference message')
        except (TemplateError, ValueError, TypeError, AttributeError, IndexError) as exc:
            self._state_broken = True
            self._warn(f'state topics published through message objects (slower): {exc}')
            return ref
        self._state = state
        return out

    def _state_values(self, snapshot):
        """``(values, time)`` of every state topic in template order, or None when the
        Snapshot is not what the templates are for (shape, non-finite: the reference
        builders take it, and raise)."""
        try:
            t = float(snapshot.time)
            p = np.asarray(snapshot.base_position, dtype=float)
            q = np.asarray(snapshot.base_quaternion, dtype=float)
            v = np.asarray(snapshot.base_linear_velocity, dtype=float)
            w = np.asarray(snapshot.base_angular_velocity, dtype=float)
            jp = np.asarray(snapshot.joint_positions, dtype=float)
            jv = np.asarray(snapshot.joint_velocities, dtype=float)
            je = np.asarray(snapshot.joint_efforts, dtype=float)
            wrenches = np.asarray(snapshot.wheel_wrenches, dtype=float)
            slip = np.asarray(snapshot.slip, dtype=float)
            skid = np.asarray(snapshot.skid, dtype=float)
            sink = np.asarray(snapshot.sinkage, dtype=float)
            layout = (tuple(snapshot.wheel_names), tuple(snapshot.joint_names))
            nw, nj = len(layout[0]), len(layout[1])
            if self.include_tf:
                points = np.asarray(snapshot.contact_points, dtype=float)
                frames = np.asarray(snapshot.contact_frames, dtype=float)
        except (AttributeError, TypeError, ValueError):
            return None
        if (p.shape != (3,) or q.shape != (4,) or v.shape != (3,) or w.shape != (3,)
                or jp.shape != (nj,) or jv.shape != (nj,) or je.shape != (nj,)
                or wrenches.shape != (nw, 6) or slip.shape != (nw,) or skid.shape != (nw,)
                or sink.shape != (nw,)):
            return None
        raw = [p, q, v, w, jp, jv, je, wrenches.ravel(), slip, skid, sink]
        if self.include_tf:
            if points.shape != (nw, 3) or frames.shape != (nw, 3, 3):
                return None
            raw += [points.ravel(), frames.ravel()]
        if not (math.isfinite(t) and t >= 0.0 and np.isfinite(np.concatenate(raw)).all()):
            return None
        if self._layout is None:
            self._layout = layout
        elif layout != self._layout:
            return None
        # the same operations as ros_messages.odometry_message / base_twist_in_base_frame
        qn, rot = unit_rotation(q)
        nwb = self._wheel_block
        if nwb is None or nwb.shape[0] != nw:
            self._wheel_block = nwb = np.empty((nw, 9))
        nwb[:, :6] = wrenches
        nwb[:, 6], nwb[:, 7], nwb[:, 8] = slip, skid, sink
        parts = [p, qn, rot.T @ v, rot.T @ w, jp, jv, je, nwb.ravel()]
        if self.include_tf:
            tf = self._tf_values(p, qn, points, frames, jp)
            if tf is None:
                return None
            parts.append(tf)
        return np.concatenate(parts), t

    def _tf_values(self, p, qn, points, frames, jp):
        """(n_transforms * 7,) translation xyz + rotation xyzw of every /tf transform, in order
        (None when the joint positions do not fit the link tree)."""
        if self._links is not None:
            if jp.shape != (len(self.link_tree.joints),):
                return None
            rot, xyz = self._links(jp)          # jp is finite (checked above)
            points = np.concatenate([points, xyz], axis=0)
            frames = np.concatenate([frames, rot], axis=0)
        out = np.empty((1 + points.shape[0], 7))
        out[0, :3], out[0, 3:] = p, qn
        out[1:, :3] = points
        out[1:, 3:] = matrices_to_quats(frames)      # one call for contacts and links
        return out.ravel()

    # ------------------------------------------------------------------ sensors
    def _sensor_message(self, topic, doubles, values, time_s, reference):
        """Bytes of sensor ``topic`` (its template, built and checked on first use), or the
        reference message when the topic cannot be templated."""
        tpl = self._sensor_templates.get(topic)
        if tpl is False:
            return reference()
        sec, nsec = _stamp_parts(time_s)
        if tpl is None:
            ref = reference()
            try:
                tpl = _TemplateSet([(topic, CdrTemplate(ref, doubles(ref), [('header', 'stamp')]))])
                data = tpl.fill(values, sec, nsec)[0][1]
                if deserialize_message(data, type(ref)) != ref:
                    raise TemplateError('the filled template differs from the reference message')
            except (TemplateError, ValueError, TypeError, AttributeError, IndexError) as exc:
                self._sensor_templates[topic] = False
                self._warn(f'{topic}: published through message objects (slower): {exc}')
                return ref
            self._sensor_templates[topic] = tpl
            return data
        return tpl.fill(values, sec, nsec)[0][1]

    def _sensor_messages(self, snapshot) -> list:
        imu_sample, odom_sample = self.sensors.samples(snapshot)
        out = []
        if imu_sample is not None:
            s = imu_sample
            values = np.concatenate([
                np.asarray(s.linear_acceleration, float).ravel(),
                np.asarray(s.linear_acceleration_covariance, float).ravel(),
                np.asarray(s.angular_velocity, float).ravel(),
                np.asarray(s.angular_velocity_covariance, float).ravel()])
            out.append((self.sensors.IMU, self._sensor_message(
                self.sensors.IMU, _imu_doubles, values, s.time,
                lambda: self.sensors.imu_message(s))))
        if odom_sample is not None:
            o = odom_sample
            x, y, yaw = o.pose
            values = np.concatenate([
                [x, y, math.sin(0.5 * yaw), math.cos(0.5 * yaw)],
                np.asarray(o.pose_covariance, float).ravel(),
                [o.twist[0], o.twist[1], o.twist[2]],
                np.asarray(o.twist_covariance, float).ravel()])
            out.append((self.sensors.WHEEL_ODOM, self._sensor_message(
                self.sensors.WHEEL_ODOM, _wheel_odom_doubles, values, o.time,
                lambda: self.sensors.odometry_message(o))))
        return out


# ---------------------------------------------------------------------- template paths
def _odom_doubles(_msg):
    return (_vec_paths(('pose', 'pose', 'position')) +
            _vec_paths(('pose', 'pose', 'orientation'), _XYZW) +
            _vec_paths(('twist', 'twist', 'linear')) + _vec_paths(('twist', 'twist', 'angular')))


def _joint_doubles(msg):
    n = len(msg.name)
    return ([('position', i) for i in range(n)] + [('velocity', i) for i in range(n)]
            + [('effort', i) for i in range(n)])


def _wrench_doubles(_msg):
    return _vec_paths(('wrench', 'force')) + _vec_paths(('wrench', 'torque'))


def _tf_doubles(msg):
    paths = []
    for k in range(len(msg.transforms)):
        paths += _vec_paths(('transforms', k, 'transform', 'translation'))
        paths += _vec_paths(('transforms', k, 'transform', 'rotation'), _XYZW)
    return paths


def _tf_stamps(n):
    return [('transforms', k, 'header', 'stamp') for k in range(n)]


def _imu_doubles(_msg):
    return (_vec_paths(('linear_acceleration',)) +
            [('linear_acceleration_covariance', i) for i in range(9)] +
            _vec_paths(('angular_velocity',)) +
            [('angular_velocity_covariance', i) for i in range(9)])


def _wheel_odom_doubles(_msg):
    return ([('pose', 'pose', 'position', 'x'), ('pose', 'pose', 'position', 'y'),
             ('pose', 'pose', 'orientation', 'z'), ('pose', 'pose', 'orientation', 'w')] +
            [('pose', 'covariance', i) for i in range(36)] +
            [('twist', 'twist', 'linear', 'x'), ('twist', 'twist', 'linear', 'y'),
             ('twist', 'twist', 'angular', 'z')] +
            [('twist', 'covariance', i) for i in range(36)])
