"""Streaming per-sample wheel metrics of a bag (bounded memory).

:class:`SampleAssembler` turns the message stream into samples: one sample per
odometry message, holding the newest value of every other mapped topic
(sample-and-hold; in a terrasim bag every topic shares the odometry stamp).
:class:`ChunkProcessor` turns a chunk of samples into table rows (dict of
column arrays) with :func:`~terrasim_ros.analysis.wheels.wheel_kinematics`,
and feeds :class:`Summary` (running sums, extrema, immobilised intervals) and
:class:`Decimated` (a bounded, evenly thinned copy of the series for figures).

Columns (SI; ``<w>`` = the rover file's wheel names): ``t`` s, ``x y z`` m,
``roll pitch yaw`` rad, ``vx vy wz`` (base frame) m/s, rad/s, ``speed`` m/s
(horizontal), ``tilt`` rad (base z axis to the terrain normal), ``cmd_vx``
``cmd_wz`` (NaN without cmd_vel), ``power`` W (positive wheel-motor power
from joint efforts and rates), ``energy`` J (its time integral), ``distance``
m (path length), ``stuck`` (0/1); per wheel ``slip_<w>``, ``skid_<w>`` rad,
``omega_<w>`` rad/s (absolute spin), ``sinkage_<w>`` m (recorded, else NaN),
``fn_<w> fdp_<w> fs_<w>`` N and ``mr_<w>`` N m (from the wrench, else NaN),
``slip_pub_<w>`` (the slip the bag publishes, else NaN), ``wcmd_<w>`` rad/s.
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.analysis.topicmap import parse_axis
from terrasim_ros.analysis.wheels import rpy, wheel_kinematics

__all__ = ['SampleAssembler', 'ChunkProcessor', 'Summary', 'Decimated', 'StuckDetector',
           'GRAVITY', 'STUCK_MIN_DURATION']

GRAVITY = 9.80665
#: An immobilised interval lasts at least this long (s).
STUCK_MIN_DURATION = 1.0
#: Wheel surface speed (m/s) above which a wheel counts as driven.
DRIVEN_SPEED = 0.01
#: Body speed below max(STUCK_SPEED, STUCK_RATIO * wheel surface speed) = not moving.
STUCK_SPEED = 0.005
STUCK_RATIO = 0.1


def _stamp(msg) -> float | None:
    h = getattr(msg, 'header', None)
    return None if h is None else h.stamp.sec + 1e-9 * h.stamp.nanosec


class SampleAssembler:
    """Collects samples (plain numpy rows) from ``(topic, t_ns, msg)``.

    ``model``: RoverModel; ``tmap``: TopicMap.  :meth:`feed` returns nothing;
    :meth:`take` returns and clears the completed samples as a dict of arrays.
    Raises :class:`~terrasim_ros.analysis.topicmap.TopicMapError` naming the
    joint when a mapped joint is absent from a JointState message.
    """

    def __init__(self, model, tmap):
        from terrasim_ros.analysis.topicmap import TopicMapError
        self._err = TopicMapError
        self.model = model
        self.tmap = tmap
        nw = model.nw
        self.nw = nw
        self.nq = model.nq
        self.wheel_names = list(model.wheel_names)
        self._coord = [tmap.bag_joint(j) for j in model.coordinate_names]
        self._wheel_joint = [tmap.bag_joint(w.joint) for w in model.wheels]
        self._cache = {}
        self._topic_role = {}
        for k, w in enumerate(self.wheel_names):
            wt = tmap.wheels.get(w)
            if wt is None:
                continue
            for role in ('wrench', 'sinkage', 'slip', 'skid_angle'):
                t = getattr(wt, role)
                if t:
                    self._topic_role.setdefault(t, []).append((role, k))
        self._axes = {}
        for k, w in enumerate(self.wheel_names):
            wt = tmap.wheels.get(w)
            if wt is not None:
                self._axes[k] = {q: parse_axis(v, f'{tmap.source}: wheels.{w}.axes.{q}')
                                 for q, v in wt.axes.items()}
        self.radius = np.asarray(model.wheel_radius, dtype=float)
        # held values
        self.js = None
        self.wheel = np.full((nw, 6), np.nan)      # fn fdp fs mr sinkage slip_pub
        self.skid_pub = np.full(nw, np.nan)
        self.cmd = (math.nan, math.nan)
        self.wcmd = np.full(nw, np.nan)
        self.imu = None
        self._rows = []
        self.frames_without_joints = 0

    def _joint_index(self, names):
        key = tuple(names)
        idx = self._cache.get(key)
        if idx is None:
            pos = {n: i for i, n in enumerate(names)}
            for bj, rj in zip(self._coord, self.model.coordinate_names):
                if bj is not None and bj not in pos:
                    raise self._err(f'{self.tmap.source}: joint {bj} (rover joint {rj}) is '
                                    f'missing from a {self.tmap.joint_states} message (it has '
                                    f'{sorted(pos)})')
            idx = (np.array([pos.get(b, -1) if b is not None else -1 for b in self._coord]),
                   np.array([pos[b] for b in self._wheel_joint]))
            self._cache[key] = idx
        return idx

    def feed(self, topic, t_ns, msg) -> None:
        tm = self.tmap
        if topic == tm.odom:
            p = msg.pose.pose.position
            o = msg.pose.pose.orientation
            v = msg.twist.twist.linear
            w = msg.twist.twist.angular
            self._odom = (t_ns * 1e-9, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), (v.x, v.y, v.z),
                          (w.x, w.y, w.z))
            self._emit_pending = True
            self._pending_t = t_ns
            return
        if topic == tm.joint_states:
            ci, wi = self._joint_index(msg.name)
            pos = np.asarray(msg.position, dtype=float)
            vel = np.asarray(msg.velocity, dtype=float) if len(msg.velocity) else \
                np.zeros(len(pos))
            eff = np.asarray(msg.effort, dtype=float) if len(msg.effort) else \
                np.full(len(pos), np.nan)
            q = np.where(ci >= 0, pos[np.maximum(ci, 0)], 0.0)
            qd = np.where(ci >= 0, vel[np.maximum(ci, 0)], 0.0)
            self.js = (q, qd, vel[wi], eff[wi])
            return
        if topic == tm.cmd_vel:
            tw = getattr(msg, 'twist', msg)
            self.cmd = (float(tw.linear.x), float(tw.angular.z))
            return
        if topic == tm.wheel_commands:
            data = np.asarray(msg.data, dtype=float)
            if data.shape == (self.nw,):
                self.wcmd = data
            return
        if topic == tm.imu:
            o = msg.orientation
            self.imu = (o.x, o.y, o.z, o.w)
            return
        for role, k in self._topic_role.get(topic, ()):
            if role == 'wrench':
                wr = getattr(msg, 'wrench', msg)
                comp = {'force': (wr.force.x, wr.force.y, wr.force.z),
                        'torque': (wr.torque.x, wr.torque.y, wr.torque.z)}
                ax = self._axes[k]

                def val(q):
                    s, part, i = ax[q]
                    return s * comp[part][i]
                fdp = val('drawbar_pull')
                fs = val('side')
                fn = val('normal')
                if ax['resistance_moment'] is None:      # Eq. 30: torque.y = -M_R + r F_DP
                    mr = self.radius[k] * fdp - comp['torque'][1]
                else:
                    mr = val('resistance_moment')
                self.wheel[k, 0:4] = (fn, fdp, fs, mr)
            elif role == 'sinkage':
                self.wheel[k, 4] = float(msg.data)
            elif role == 'slip':
                self.wheel[k, 5] = float(msg.data)
            elif role == 'skid_angle':
                self.skid_pub[k] = float(msg.data)

    _emit_pending = False
    _pending_t = None
    _odom = None

    def flush_frame(self, next_t_ns=None) -> None:
        """Close the current stamp: called before a message with a later stamp
        and at the end of the stream; emits the sample of the last odometry."""
        if not self._emit_pending or (next_t_ns is not None and next_t_ns == self._pending_t):
            return
        self._emit_pending = False
        if self.js is None:
            self.frames_without_joints += 1
            return
        t, p, o, v, w = self._odom
        q, qd, wrate, weff = self.js
        self._rows.append((t, p, o, v, w, q, qd, wrate, weff, self.wheel.copy(),
                           self.skid_pub.copy(), self.cmd, self.wcmd.copy(), self.imu))

    def __len__(self):
        return len(self._rows)

    def take(self) -> dict | None:
        rows = self._rows
        if not rows:
            return None
        self._rows = []
        cols = list(zip(*rows))
        out = {
            't': np.array(cols[0]), 'position': np.array(cols[1]), 'quaternion': np.array(cols[2]),
            'v_body': np.array(cols[3]), 'w_body': np.array(cols[4]), 'q': np.array(cols[5]),
            'qdot': np.array(cols[6]), 'wheel_rate': np.array(cols[7]),
            'wheel_effort': np.array(cols[8]), 'wheel': np.array(cols[9]),
            'skid_pub': np.array(cols[10]), 'cmd': np.array(cols[11], dtype=float),
            'wcmd': np.array(cols[12]),
        }
        imu = cols[13]
        out['imu'] = None if any(x is None for x in imu) else np.array(imu)
        return out


class StuckDetector:
    """Immobilised intervals: driven wheels (mean |r_s omega| > DRIVEN_SPEED) or
    a motion command, while the body's horizontal speed stays below
    ``max(STUCK_SPEED, STUCK_RATIO x wheel surface speed)`` for at least
    :data:`STUCK_MIN_DURATION` s.  ``intervals``: list of (t0, t1, mean slip)."""

    def __init__(self):
        self.intervals = []
        self._start = None
        self._last = None
        self._slips = []

    def update(self, t, flag, mean_slip):
        for ti, fi, si in zip(t, flag, mean_slip):
            if fi:
                if self._start is None:
                    self._start = ti
                    self._slips = []
                self._slips.append(si)
                if len(self._slips) > 4096:
                    self._slips = [float(np.mean(self._slips))] * 2048
            elif self._start is not None:
                self._close(self._last)
            self._last = ti

    def _close(self, t_end):
        if t_end is not None and t_end - self._start >= STUCK_MIN_DURATION - 1e-9:
            self.intervals.append((float(self._start), float(t_end),
                                   float(np.mean(self._slips))))
        self._start = None

    def finish(self):
        if self._start is not None:
            self._close(self._last)


class Decimated:
    """At most ``2 * limit`` evenly spaced rows of the series (stride doubles)."""

    def __init__(self, limit: int = 3000):
        self.limit = limit
        self.stride = 1
        self._i = 0
        self.cols: dict = {}

    def add(self, rows: dict):
        n = len(rows['t'])
        idx = np.arange(self._i, self._i + n)
        keep = (idx % self.stride) == 0
        self._i += n
        for k, v in rows.items():
            self.cols.setdefault(k, []).append(np.asarray(v)[keep])
        if len(self.cols['t']) > 64:
            for k in self.cols:
                self.cols[k] = [np.concatenate(self.cols[k])]
        if sum(len(a) for a in self.cols['t']) > 2 * self.limit:
            for k in self.cols:
                a = np.concatenate(self.cols[k])
                self.cols[k] = [a[::2]]
            self.stride *= 2

    def arrays(self) -> dict:
        return {k: np.concatenate(v) if v else np.empty(0) for k, v in self.cols.items()}


class Summary:
    """Running totals of one bag (bounded)."""

    def __init__(self, wheel_names):
        self.wheel_names = list(wheel_names)
        nw = len(wheel_names)
        self.n = 0
        self.t0 = None
        self.t1 = None
        self.sums = {}
        self.max_abs = {}
        self.counts = {}
        self.slip_moving = np.zeros(nw)
        self.n_moving = 0
        self.stuck = StuckDetector()

    def add(self, key, values, mask=None):
        v = np.asarray(values, dtype=float)
        if mask is not None:
            v = v[mask]
        ok = np.isfinite(v)
        if v.ndim == 2:
            self.sums[key] = self.sums.get(key, 0.0) + np.where(ok, v, 0.0).sum(axis=0)
            self.counts[key] = self.counts.get(key, 0) + ok.sum(axis=0)
            m = np.where(ok, np.abs(v), -np.inf).max(axis=0) if len(v) else None
        else:
            self.sums[key] = self.sums.get(key, 0.0) + float(v[ok].sum())
            self.counts[key] = self.counts.get(key, 0) + int(ok.sum())
            m = float(np.abs(v[ok]).max()) if ok.any() else None
        if m is not None:
            self.max_abs[key] = np.maximum(self.max_abs.get(key, m), m)

    def mean(self, key):
        c = self.counts.get(key)
        if c is None:
            return None
        s = self.sums[key]
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(np.asarray(c) > 0, s / np.maximum(c, 1), np.nan)

    def peak(self, key):
        m = self.max_abs.get(key)
        return None if m is None else np.where(np.isfinite(m), m, np.nan)


class ChunkProcessor:
    """Samples -> rows, summary and decimated series (one bag)."""

    def __init__(self, model, *, dem=None, normal='body', mass=None):
        self.model = model
        self.dem = dem
        self.normal = normal
        self.mass = float(mass if mass is not None else model.total_mass)
        self.wheel_names = list(model.wheel_names)
        self.rs = np.asarray(model.wheel_shearing_radius, dtype=float)
        self.summary = Summary(self.wheel_names)
        self.series = Decimated()
        self._prev = None          # (t, power, energy, position, distance)

    def process(self, s: dict) -> dict:
        """Rows (dict of column arrays) of a chunk of samples from SampleAssembler.take()."""
        m = self.model
        wk = wheel_kinematics(m, position=s['position'], quaternion=s['quaternion'],
                              v_body=s['v_body'], w_body=s['w_body'], q=s['q'],
                              qdot=s['qdot'], dem=self.dem, normal=self.normal)
        t = s['t']
        n = len(t)
        quat = s['quaternion'] if s.get('imu') is None else s['imu']
        ang = rpy(s['quaternion'])
        tilt = wk.tilt
        if s.get('imu') is not None and self.dem is None:
            from terrasim_ros.core.spatial import quat_to_matrix
            Rz = quat_to_matrix(quat / np.linalg.norm(quat, axis=1, keepdims=True))[:, 2, 2]
            tilt = np.arccos(np.clip(Rz, -1.0, 1.0))
        vb = s['v_body']
        wb = s['w_body']
        from terrasim_ros.core.spatial import quat_to_matrix
        R = quat_to_matrix(s['quaternion'] / np.linalg.norm(s['quaternion'], axis=1,
                                                             keepdims=True))
        v_in = np.einsum('nij,nj->ni', R, vb)
        speed = np.hypot(v_in[:, 0], v_in[:, 1])
        power = np.sum(np.maximum(np.nan_to_num(s['wheel_effort'] * s['wheel_rate']), 0.0), axis=1)
        # energy (trapezoid) and path length, continued across chunks
        energy = np.empty(n)
        dist = np.empty(n)
        pos = s['position']
        if self._prev is None:
            e0, d0, tp, pp, p0 = 0.0, 0.0, t[0], power[0], pos[0]
        else:
            tp, pp, e0, p0, d0 = self._prev
        dts = np.diff(np.r_[tp, t])
        pw = np.r_[pp, power]
        energy = e0 + np.cumsum(0.5 * (pw[1:] + pw[:-1]) * dts)
        steps = np.linalg.norm(np.diff(np.vstack([p0, pos]), axis=0), axis=1)
        dist = d0 + np.cumsum(steps)
        self._prev = (t[-1], power[-1], energy[-1], pos[-1], dist[-1])
        wheel = s['wheel']
        surf = np.abs(wk.spin) * self.rs
        driven = surf.mean(axis=1) > DRIVEN_SPEED
        cmd = s['cmd']
        commanded = (np.abs(np.nan_to_num(cmd[:, 0])) > 1e-3) | \
            (np.abs(np.nan_to_num(cmd[:, 1])) > 1e-3)
        stuck = (driven | commanded) & (speed < np.maximum(STUCK_SPEED,
                                                           STUCK_RATIO * surf.mean(axis=1)))
        rows = {'t': t, 'x': pos[:, 0], 'y': pos[:, 1], 'z': pos[:, 2], 'roll': ang[:, 0],
                'pitch': ang[:, 1], 'yaw': ang[:, 2], 'vx': vb[:, 0], 'vy': vb[:, 1],
                'wz': wb[:, 2], 'speed': speed, 'tilt': tilt, 'cmd_vx': cmd[:, 0],
                'cmd_wz': cmd[:, 1], 'power': power, 'energy': energy, 'distance': dist,
                'stuck': stuck.astype(np.int8)}
        for k, w in enumerate(self.wheel_names):
            rows[f'slip_{w}'] = wk.slip[:, k]
            rows[f'skid_{w}'] = wk.skid[:, k]
            rows[f'omega_{w}'] = wk.spin[:, k]
            rows[f'dir_{w}'] = wk.direction[:, k]
            rows[f'vxc_{w}'] = wk.v_contact[:, k, 0]
            rows[f'sinkage_{w}'] = wheel[:, k, 4]
            rows[f'fn_{w}'] = wheel[:, k, 0]
            rows[f'fdp_{w}'] = wheel[:, k, 1]
            rows[f'fs_{w}'] = wheel[:, k, 2]
            rows[f'mr_{w}'] = wheel[:, k, 3]
            rows[f'slip_pub_{w}'] = wheel[:, k, 5]
            rows[f'wcmd_{w}'] = s['wcmd'][:, k]
        self._summarise(rows, wk, driven, stuck, s)
        self.series.add(rows)
        return rows

    def _summarise(self, rows, wk, driven, stuck, s):
        S = self.summary
        t = rows['t']
        if S.t0 is None:
            S.t0 = float(t[0])
        S.t1 = float(t[-1])
        S.n += len(t)
        S.add('slip', wk.slip, driven)
        S.add('skid', np.abs(wk.skid), driven)
        S.add('sinkage', s['wheel'][:, :, 4])
        S.add('fn', s['wheel'][:, :, 0])
        S.add('fdp', s['wheel'][:, :, 1])
        S.add('mr', s['wheel'][:, :, 3])
        S.add('slip_err_pub', wk.slip - s['wheel'][:, :, 5])
        S.add('tilt', rows['tilt'])
        S.add('speed', rows['speed'])
        cmd = s['cmd']
        S.add('err_vx', rows['vx'] - cmd[:, 0])
        S.add('err_vx2', (rows['vx'] - cmd[:, 0]) ** 2)
        S.add('err_wz2', (rows['wz'] - cmd[:, 1]) ** 2)
        S.add('err_wheel2', (s['wheel_rate'] - s['wcmd']) ** 2)
        S.stuck.update(t, stuck, np.nanmean(wk.slip, axis=1))

    def result(self) -> dict:
        """Summary metrics of the bag (JSON-ready) once every chunk is processed."""
        S = self.summary
        S.stuck.finish()
        last = self._prev
        energy = float(last[2]) if last else 0.0
        dist = float(last[4]) if last else 0.0
        cot = energy / (self.mass * GRAVITY * dist) if dist > 1e-6 else None

        def f(x):
            if x is None:
                return None
            x = float(x)
            return x if math.isfinite(x) else None

        def rms(key):
            v = S.mean(key)
            if v is None:
                return None
            v = np.sqrt(v)
            return v if np.ndim(v) else f(v)
        wheels = {}
        for k, w in enumerate(self.wheel_names):
            def pick(key, fn):
                v = fn(key)
                return None if v is None else f(np.asarray(v)[k])
            wheels[w] = {'slip_mean': pick('slip', S.mean), 'slip_peak': pick('slip', S.peak),
                         'skid_mean_abs': pick('skid', S.mean),
                         'sinkage_mean': pick('sinkage', S.mean),
                         'sinkage_peak': pick('sinkage', S.peak),
                         'normal_mean': pick('fn', S.mean),
                         'drawbar_pull_mean': pick('fdp', S.mean),
                         'resistance_moment_mean': pick('mr', S.mean),
                         'slip_minus_published_max': pick('slip_err_pub', S.peak),
                         'wheel_speed_rms_error': None}
            we = rms('err_wheel2')
            if we is not None and np.ndim(we):
                wheels[w]['wheel_speed_rms_error'] = f(we[k])
        stuck = S.stuck.intervals
        return {
            'samples': int(S.n), 'start': S.t0, 'end': S.t1,
            'duration': None if S.t0 is None else S.t1 - S.t0,
            'distance': dist, 'mean_speed': f(S.mean('speed')), 'energy': energy,
            'mass': self.mass, 'cost_of_transport': f(cot),
            'tilt_mean': f(S.mean('tilt')), 'tilt_peak': f(S.peak('tilt')),
            'cmd_vx_mean_error': f(S.mean('err_vx')), 'cmd_vx_rms_error': rms('err_vx2'),
            'cmd_wz_rms_error': rms('err_wz2'),
            'immobilised': [{'start': a, 'end': b, 'duration': b - a, 'mean_slip': c}
                            for a, b, c in stuck],
            'immobilised_time': float(sum(b - a for a, b, _ in stuck)),
            'wheels': wheels,
        }
