"""Simulated sensors from engine snapshots: an IMU and wheel-encoder odometry.  No ROS imports.

Both are fed the Snapshots the node publishes (or a headless run records),
in time order, and return a sample per call (``None`` while they cannot yet
say anything, e.g. the IMU's first call).

IMU (:class:`Imu`): what a strapdown MEMS IMU at the base_link origin reads,
in the base_link frame (REP 103 axes):

- specific force ``f = R^T (a - g)`` (m/s^2), ``a`` the base origin's
  inertial acceleration, ``g`` the engine's gravity: at rest ``f = R^T (0, 0,
  9.81)``, the accelerometer pointing "up".  The Snapshot has velocities but
  no accelerations, so ``a`` is the difference of consecutive snapshots'
  inertial velocities over their time step: the mean acceleration over the
  sample period, which is what an IMU's delta-velocity output (and its
  anti-alias filter) gives;
- angular rate ``R^T w`` (rad/s);
- plus a constant turn-on bias per axis drawn once (``*_bias`` = its 1-sigma)
  and white noise of the datasheet's density: sigma = density * sqrt(1/(2 dt))
  (dt = the actual sample interval, 1/(2 dt) its bandwidth).

Wheel odometry (:class:`WheelOdometry`): dead reckoning from wheel encoders as
a rover's own software does it, so it drifts with slip and skid:

- each wheel's angle is quantised to the encoder's counts per revolution;
  its spin rate is the count difference over the sample period;
- the body twist ``(v_x, v_y, w_z)`` is the least-squares fit of the wheels'
  rolling speeds ``r * spin`` along their headings (steering angles from the
  snapshot's joints; skid-steer wheels all point forward, so ``v_y`` is 0
  and ``w_z`` comes from the left/right difference over the wheel track),
  with ``r`` the wheel radius of the rover file;
- the planar pose integrates the twist (midpoint yaw), starting from the
  true pose at the first sample; z, roll and pitch are not estimated.
- Covariances: the twist's 1-sigma is ``slip_std * |v|`` (+ the encoder
  quantisation) for the speeds and ``skid_std * |w_z|`` (+ a term from the
  speed over the track) for the yaw rate; slip and skid are systematic, so
  the pose's along-track and heading sigmas are their sums over the drive and
  the lateral sigma is the heading sigma times the distance: the covariance
  grows with travel as dead reckoning's error does; unobserved z, roll, pitch
  get :data:`UNOBSERVED` (m^2 / rad^2).

Parameters come from the ``sensors:`` section of the rover YAML
(:func:`load_sensor_specs`); defaults are from the named parts in
:data:`IMU_DEFAULTS` / :data:`ENCODER_DEFAULTS`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from terrasim_ros.core.spatial import quat_to_matrix

__all__ = ['ImuSpec', 'EncoderSpec', 'ImuSample', 'OdometrySample', 'Imu', 'WheelOdometry',
           'load_sensor_specs', 'specific_force', 'unit_rotation', 'SensorFileError',
           'UNOBSERVED',
           'IMU_DEFAULTS', 'ENCODER_DEFAULTS']

#: Variance given to what planar odometry does not observe (z, roll, pitch).
UNOBSERVED = 1e6

_DEG = math.pi / 180.0
_MG = 9.80665e-3            # 1 milli-g in m/s^2 (datasheets' g is standard gravity)


class SensorFileError(ValueError):
    """The ``sensors:`` section of a rover YAML is invalid; names the file and key."""


@dataclass(frozen=True)
class ImuSpec:
    """IMU noise model and rate.  Defaults: Bosch Sensortec BMI088 data sheet, typical values.

    ``rate`` (Hz): output rate (at most the publish rate; it is a decimation
    of the published snapshots); ``accel_noise_density`` ((m/s^2)/sqrt(Hz)):
    175 ug/sqrt(Hz); ``accel_bias`` (m/s^2, 1-sigma turn-on offset): 20 mg;
    ``gyro_noise_density`` ((rad/s)/sqrt(Hz)): 0.014 deg/s/sqrt(Hz);
    ``gyro_bias`` (rad/s): 1 deg/s; ``seed``: of the noise generator.
    """

    part: str = 'Bosch Sensortec BMI088 (data sheet BST-BMI088-DS001, typical values)'
    rate: float = 50.0
    accel_noise_density: float = 175e-6 * 9.80665
    accel_bias: float = 20.0 * _MG
    gyro_noise_density: float = 0.014 * _DEG
    gyro_bias: float = 1.0 * _DEG
    seed: int = 0


@dataclass(frozen=True)
class EncoderSpec:
    """Wheel encoders and the odometry's error model.

    ``counts_per_revolution``: of the wheel (default 4096: a 1024-line
    quadrature encoder on the axle, e.g. US Digital E5-1024); ``rate`` (Hz);
    ``slip_std``: 1-sigma of the speed error as a fraction of speed (the
    slip the dead reckoning ignores; 0.1 is typical of wheels on loose
    sand); ``skid_std``: the same for the yaw rate (skid-steer turns skid
    much more: 0.3).
    """

    part: str = 'US Digital E5 optical encoder, 1024 CPR (4096 quadrature counts per turn)'
    counts_per_revolution: int = 4096
    rate: float = 50.0
    slip_std: float = 0.1
    skid_std: float = 0.3


IMU_DEFAULTS = ImuSpec()
ENCODER_DEFAULTS = EncoderSpec()


def _spec_from(mapping, cls, default, source, key):
    if mapping is None:
        return default
    if not isinstance(mapping, dict):
        raise SensorFileError(f'{source}: sensors.{key} must be a mapping')
    names = {f.name: f.type for f in fields(cls)}
    unknown = sorted(set(mapping) - set(names))
    if unknown:
        raise SensorFileError(f'{source}: sensors.{key}: unknown key(s) {unknown} '
                              f'(known: {sorted(names)})')
    values = {}
    for name, value in mapping.items():
        if name == 'part':
            values[name] = str(value)
            continue
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise SensorFileError(f'{source}: sensors.{key}.{name} must be a number, '
                                  f'got {value!r}') from None
        if not math.isfinite(number) or number < 0 or (name in ('rate', 'counts_per_revolution')
                                                       and number <= 0):
            raise SensorFileError(f'{source}: sensors.{key}.{name} must be finite and '
                                  f'{"> 0" if name in ("rate", "counts_per_revolution") else ">= 0"}, '
                                  f'got {value!r}')
        values[name] = int(number) if name in ('seed', 'counts_per_revolution') else number
    return replace(default, **values)


def load_sensor_specs(rover_yaml) -> tuple[ImuSpec, EncoderSpec]:
    """The ``sensors: {imu: {...}, wheel_encoders: {...}}`` section of a rover YAML (defaults if absent)."""
    source = Path(rover_yaml)
    try:
        doc = yaml.safe_load(source.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise SensorFileError(f'{source}: {exc}') from None
    section = doc.get('sensors') if isinstance(doc, dict) else None
    if section is None:
        return IMU_DEFAULTS, ENCODER_DEFAULTS
    if not isinstance(section, dict) or set(section) - {'imu', 'wheel_encoders'}:
        raise SensorFileError(f'{source}: sensors must be a mapping with keys imu, '
                              'wheel_encoders')
    return (_spec_from(section.get('imu'), ImuSpec, IMU_DEFAULTS, source, 'imu'),
            _spec_from(section.get('wheel_encoders'), EncoderSpec, ENCODER_DEFAULTS, source,
                       'wheel_encoders'))


def specific_force(quaternion, acceleration, gravity) -> np.ndarray:
    """``R^T (a - g)`` (3,): what an ideal accelerometer reads, in the body frame (m/s^2)."""
    q = np.asarray(quaternion, float)
    rot = quat_to_matrix(q / np.linalg.norm(q))
    return rot.T @ (np.asarray(acceleration, float) - np.asarray(gravity, float))


@dataclass(frozen=True)
class ImuSample:
    """One IMU output: ``time`` (s), ``linear_acceleration`` (3,) m/s^2 (specific force),
    ``angular_velocity`` (3,) rad/s, both in the body frame, and their (3, 3)
    covariances; ``true_*`` the same without noise or bias."""

    time: float
    linear_acceleration: np.ndarray
    angular_velocity: np.ndarray
    linear_acceleration_covariance: np.ndarray
    angular_velocity_covariance: np.ndarray
    true_linear_acceleration: np.ndarray
    true_angular_velocity: np.ndarray


class _Decimator:
    def __init__(self, rate: float):
        self.period = 1.0 / float(rate)
        self.next = None

    def due(self, t: float) -> bool:
        if self.next is None or t >= self.next - 1e-9:
            self.next = (t if self.next is None else self.next) + self.period
            if self.next <= t:
                self.next = t + self.period
            return True
        return False

    def reset(self):
        self.next = None


class Imu:
    """The IMU model (see the module docstring).  ``gravity`` (3,) m/s^2 (the engine's)."""

    def __init__(self, spec: ImuSpec = IMU_DEFAULTS, *, gravity=(0.0, 0.0, -9.81)):
        self.spec = spec
        self.gravity = np.asarray(gravity, float)
        self._rng = np.random.default_rng(spec.seed)
        self.accel_bias = self._rng.normal(0.0, spec.accel_bias, 3)
        self.gyro_bias = self._rng.normal(0.0, spec.gyro_bias, 3)
        self._set_sigmas(0.5 * spec.rate)
        self._last = None               # (time, inertial velocity (3,))
        self._due = _Decimator(spec.rate)

    def _set_sigmas(self, bandwidth: float) -> None:
        """1-sigma white noise (m/s^2, rad/s) per sample over ``bandwidth`` (Hz)."""
        self.accel_sigma = self.spec.accel_noise_density * math.sqrt(bandwidth)
        self.gyro_sigma = self.spec.gyro_noise_density * math.sqrt(bandwidth)

    def reset(self) -> None:
        """Forget the previous snapshot (after the simulation was reset or jumped)."""
        self._last = None
        self._due.reset()

    def update(self, snapshot) -> Optional[ImuSample]:
        """Feed the next snapshot; returns a sample when one is due (and a previous one exists)."""
        t = float(snapshot.time)
        v = np.asarray(snapshot.base_linear_velocity, float)
        last = self._last
        if last is None or t <= last[0]:
            self._last = (t, v)
            self._due.reset()
            self._due.due(t)
            return None
        if not self._due.due(t):
            return None
        self._last = (t, v)
        # mean acceleration since the previous sample (a delta-velocity IMU), minus
        # gravity: (v - v_last) / dt - g element by element, on Python floats
        dt = t - last[0]
        accel = np.array([(a - b) / dt - g for a, b, g in
                          zip(v.tolist(), last[1].tolist(), self.gravity.tolist())])
        rot = unit_rotation(np.asarray(snapshot.base_quaternion, float))[1]
        # white noise over the bandwidth of this sample interval (1 / (2 dt))
        self._set_sigmas(0.5 / dt)
        f_true = rot.T @ accel
        w_true = rot.T @ np.asarray(snapshot.base_angular_velocity, float)
        f = f_true + self.accel_bias + self._rng.normal(0.0, self.accel_sigma, 3)
        w = w_true + self.gyro_bias + self._rng.normal(0.0, self.gyro_sigma, 3)
        # Covariance: white noise plus the (unknown to the user) bias spread.
        ca = _diagonal3(self.accel_sigma ** 2 + self.spec.accel_bias ** 2)
        cg = _diagonal3(self.gyro_sigma ** 2 + self.spec.gyro_bias ** 2)
        return ImuSample(t, f, w, ca, cg, f_true, w_true)


def unit_rotation(q: np.ndarray) -> tuple:
    """``(qn, quat_to_matrix(qn))`` with ``qn = q / np.linalg.norm(q)``: the unit quaternion (4,)
    and its rotation matrix (3, 3) of one quaternion (4,) xyzw, bit for bit, the matrix's
    arithmetic on Python floats (without numpy's per-element overhead)."""
    qn = q / math.sqrt(q.dot(q))         # np.linalg.norm of a vector: sqrt(x.dot(x))
    x, y, z, w = qn.tolist()
    return qn, np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


_DIAGONALS: dict = {}


def _diagonal3(value: float) -> np.ndarray:
    """``np.eye(3) * value``, read-only, shared between the samples with the same value."""
    out = _DIAGONALS.get(value)
    if out is None:
        if len(_DIAGONALS) > 64:
            _DIAGONALS.clear()
        out = np.eye(3) * value
        out.flags.writeable = False
        _DIAGONALS[value] = out
    return out


@dataclass(frozen=True)
class OdometrySample:
    """Dead-reckoned odometry: ``time`` (s); ``pose`` (x m, y m, yaw rad) in the odom frame;
    ``twist`` (v_x m/s, v_y m/s, w_z rad/s) in the body frame; ``pose_covariance``
    and ``twist_covariance`` (6, 6) in ROS order (x, y, z, roll, pitch, yaw)."""

    time: float
    pose: tuple
    twist: tuple
    pose_covariance: np.ndarray
    twist_covariance: np.ndarray


class WheelOdometry:
    """Encoder dead reckoning for a RoverModel (see the module docstring)."""

    def __init__(self, model, spec: EncoderSpec = ENCODER_DEFAULTS):
        self.spec = spec
        self.model = model
        names = list(model.joint_names)
        self._wheel_joint = [names.index(w.joint) for w in model.wheels]
        self._steer_joint = [names.index(s.joint) for s in model.steering]
        self._steer_of = np.asarray(model.wheel_steering_index, int)
        self._xy = np.asarray(model.wheel_position_nominal, float)[:, :2]
        self._radius = np.asarray(model.wheel_radius, float)
        ys = self._xy[:, 1]
        self._track = float(ys.max() - ys.min()) if len(ys) > 1 else 1.0
        self._count = 2.0 * math.pi / int(spec.counts_per_revolution)
        self._mean_radius = float(np.mean(self._radius))
        self._steered = self._steer_of >= 0
        self._steer_rows = np.asarray(self._steer_joint, int)[self._steer_of[self._steered]]
        self._fit = (None, None)           # (steering angles key, pseudo-inverse (3, nw))
        self._due = _Decimator(spec.rate)
        self.reset()

    def reset(self) -> None:
        """Start again from the true pose at the next sample."""
        self._last = None                 # (time, quantised wheel angles (nw,))
        self.pose = None
        self.cov = np.zeros((3, 3))
        self._sigmas = (0.0, 0.0, 0.0)      # along-track m, lateral m, heading rad
        self._due.reset()

    def _angles(self, snapshot) -> np.ndarray:
        q = np.asarray(snapshot.joint_positions, float)[self._wheel_joint]
        return np.floor(q / self._count) * self._count

    def _twist(self, rates, snapshot):
        """Least-squares (v_x, v_y, w_z) from the wheels' rolling speeds (nw,) along their headings.

        The minimum-norm least-squares solution, as ``np.linalg.lstsq(a, u,
        rcond=1e-9)`` gives it (singular values below 1e-9 of the largest
        dropped), through the pseudo-inverse of ``a``, which depends only on
        the steering angles: computed again only when they change (never for
        a skid-steer rover).  Equal to lstsq's to rounding (test_sensors.py)."""
        if not self._steer_rows.size and self._fit[0] is not None:
            return self._fit[1] @ (rates * self._radius)      # skid steer: a fixed fit
        delta = np.zeros(len(rates))
        if self._steer_rows.size:
            delta[self._steered] = np.asarray(snapshot.joint_positions, float)[self._steer_rows]
        key = delta.tobytes()
        if self._fit[0] != key:
            c, s = np.cos(delta), np.sin(delta)
            x, y = self._xy[:, 0], self._xy[:, 1]
            # u_i = (v_x - w y_i) c_i + (v_y + w x_i) s_i
            a = np.stack([c, s, x * s - y * c], axis=1)
            self._fit = (key, np.linalg.pinv(a, rcond=1e-9))
        return self._fit[1] @ (rates * self._radius)

    def update(self, snapshot) -> Optional[OdometrySample]:
        """Feed the next snapshot; returns a sample when one is due."""
        t = float(snapshot.time)
        angles = self._angles(snapshot)
        if self._last is None or t <= self._last[0]:
            self._last = (t, angles)
            p = np.asarray(snapshot.base_position, float)
            qb = np.asarray(snapshot.base_quaternion, float)
            yaw = math.atan2(2.0 * (qb[3] * qb[2] + qb[0] * qb[1]),
                             1.0 - 2.0 * (qb[1] ** 2 + qb[2] ** 2))
            self.pose = np.array([p[0], p[1], yaw])
            self.cov = np.zeros((3, 3))
            self._sigmas = (0.0, 0.0, 0.0)
            self._due.reset()
            self._due.due(t)
            return None
        if not self._due.due(t):
            return None
        t0, a0 = self._last
        dt = t - t0
        self._last = (t, angles)
        rates = (angles - a0) / dt
        vx, vy, wz = self._twist(rates, snapshot).tolist()
        x, y, yaw = self.pose.tolist()
        mid = yaw + 0.5 * wz * dt
        cm, sm = math.cos(mid), math.sin(mid)
        self.pose = np.array([x + (vx * cm - vy * sm) * dt, y + (vx * sm + vy * cm) * dt,
                              math.atan2(math.sin(yaw + wz * dt), math.cos(yaw + wz * dt))])
        # 1-sigma of the twist: slip/skid fractions plus one encoder count per sample.
        quant = self._count * self._mean_radius / dt / math.sqrt(12.0)
        speed = math.hypot(vx, vy)
        s_v = self.spec.slip_std * speed + quant
        s_w = self.spec.skid_std * abs(wz) + 2.0 * s_v / self._track
        # Pose uncertainty: slip and skid are systematic over a drive (the same soil,
        # the same turn), so their errors add up linearly, not as a random walk:
        # along-track sigma = sum s_v dt, heading sigma = sum s_w dt, and the
        # heading error moves the rover sideways by (heading sigma) x distance.
        along, lateral, heading = self._sigmas
        heading += s_w * dt
        along += s_v * dt
        lateral += heading * speed * dt
        self._sigmas = (along, lateral, heading)
        rot = np.array([[cm, -sm], [sm, cm]])
        (c00, c01), (c10, c11) = (rot @ np.diag([along ** 2, lateral ** 2]) @ rot.T).tolist()
        h2 = heading ** 2
        self.cov = np.array([[c00, c01, 0.0], [c10, c11, 0.0], [0.0, 0.0, h2]])
        u = UNOBSERVED
        # ROS order (x, y, z, roll, pitch, yaw); the planar (x, y, yaw) block is self.cov
        pose_cov = np.array([[c00, c01, 0.0, 0.0, 0.0, 0.0], [c10, c11, 0.0, 0.0, 0.0, 0.0],
                             [0.0, 0.0, u, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, u, 0.0, 0.0],
                             [0.0, 0.0, 0.0, 0.0, u, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, h2]])
        twist_cov = np.diag([s_v ** 2, s_v ** 2, u, u, u, s_w ** 2])
        return OdometrySample(t, tuple(self.pose.tolist()), (vx, vy, wz), pose_cov, twist_cov)
