"""One telemetry sample of the remote rover and its conversion to an engine state.

A :class:`Telemetry` is what arrives over the downlink: the odometry (pose in
``odom``, twist in the base frame as nav_msgs/Odometry carries it), the joint
states (names, positions, velocities, optional efforts) and, where the rover
publishes them, per-wheel sinkage (m), slip (-) and skid angle (rad).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core.spatial import quat_to_matrix


class TelemetryError(ValueError):
    """A telemetry sample that cannot be used; the message names the field."""


def _finite(name, value, n=None) -> np.ndarray:
    a = np.asarray(value, dtype=float).ravel()
    if n is not None and a.shape[0] != n:
        raise TelemetryError(f'telemetry {name}: expected {n} values, got {a.shape[0]}')
    if not np.all(np.isfinite(a)):
        raise TelemetryError(f'telemetry {name}: non-finite values {a.tolist()}')
    return a


@dataclass(frozen=True)
class Telemetry:
    """A rover sample at rover time ``stamp`` (s).

    ``position`` (3,) m and ``quaternion`` (4,) xyzw: base_link in odom;
    ``linear_velocity``, ``angular_velocity`` (3,): twist in the BASE frame
    (m/s, rad/s); ``joint_names`` (n,) with ``joint_positions``,
    ``joint_velocities`` (n,) and optional ``joint_efforts`` (n,);
    ``sinkage``, ``slip``, ``skid`` (nw,) optional, in the model's wheel order.
    """
    stamp: float
    position: np.ndarray
    quaternion: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    joint_names: tuple = ()
    joint_positions: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_velocities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_efforts: Optional[np.ndarray] = None
    sinkage: Optional[np.ndarray] = None
    slip: Optional[np.ndarray] = None
    skid: Optional[np.ndarray] = None
    friction_anchor: Optional[np.ndarray] = None   # (nw, 2) m, engine Snapshots only

    def validated(self) -> 'Telemetry':
        """A copy with every field checked (raises :class:`TelemetryError`)."""
        if not (isinstance(self.stamp, (int, float)) and math.isfinite(float(self.stamp))):
            raise TelemetryError(f'telemetry stamp is {self.stamp!r}, not a finite time')
        q = _finite('quaternion', self.quaternion, 4)
        if not np.linalg.norm(q) > 1e-6:
            raise TelemetryError('telemetry quaternion has zero norm')
        n = len(self.joint_names)
        eff = None if self.joint_efforts is None or len(self.joint_efforts) == 0 else \
            _finite('joint_efforts', self.joint_efforts, n)
        opt = {k: None if getattr(self, k) is None else _finite(k, getattr(self, k))
               for k in ('sinkage', 'slip', 'skid')}
        return Telemetry(float(self.stamp), _finite('position', self.position, 3),
                         q / np.linalg.norm(q), _finite('linear_velocity', self.linear_velocity, 3),
                         _finite('angular_velocity', self.angular_velocity, 3),
                         tuple(str(s) for s in self.joint_names),
                         _finite('joint_positions', self.joint_positions, n),
                         _finite('joint_velocities', self.joint_velocities, n), eff, **opt,
                         friction_anchor=None if self.friction_anchor is None else
                         _finite('friction_anchor', np.ravel(self.friction_anchor)).reshape(-1, 2))

    @classmethod
    def from_snapshot(cls, snap, *, with_wheels: bool = True) -> 'Telemetry':
        """The sample the simulator node would publish for an engine ``Snapshot``."""
        R = quat_to_matrix(snap.base_quaternion)
        return cls(float(snap.time), np.array(snap.base_position), np.array(snap.base_quaternion),
                   R.T @ np.asarray(snap.base_linear_velocity), R.T @ np.asarray(snap.base_angular_velocity),
                   tuple(snap.joint_names), np.array(snap.joint_positions),
                   np.array(snap.joint_velocities), np.array(snap.joint_efforts),
                   np.array(snap.sinkage) if with_wheels else None,
                   np.array(snap.slip) if with_wheels else None,
                   np.array(snap.skid) if with_wheels else None,
                   np.array(snap.friction_anchor) if with_wheels and
                   getattr(snap, 'friction_anchor', None) is not None else None)

    @property
    def yaw(self) -> float:
        R = quat_to_matrix(self.quaternion)
        return math.atan2(R[1, 0], R[0, 0])


def state_from_telemetry(model, tel: Telemetry):
    """``(RoverState, extras)`` for ``Simulator.set_state`` from a validated sample.

    Joints are matched by name to the model's movable joints (full
    coordinates); unknown names raise :class:`TelemetryError`; missing joints
    keep 0.  Reduced coordinates come from the coupling ``q_full = G q``
    (least squares).  ``extras``: ``wheel_torques`` (from efforts),
    ``plastic_sinkage``, ``slip``, ``skid`` where present (nw,).
    """
    names = list(model.joint_names)
    unknown = [n for n in tel.joint_names if n not in names]
    if unknown:
        raise TelemetryError(f'telemetry joint_states: unknown joint(s) {unknown} '
                             f'(rover {model.name} has {names})')
    nf = len(names)
    qf, qdf, ef = np.zeros(nf), np.zeros(nf), np.zeros(nf)
    idx = [names.index(n) for n in tel.joint_names]
    qf[idx] = tel.joint_positions
    qdf[idx] = tel.joint_velocities
    G = np.asarray(model.coupling, dtype=float)
    pinv = np.linalg.pinv(G)
    R = quat_to_matrix(tel.quaternion)
    st = _dyn.RoverState(base_position=np.array(tel.position, dtype=float),
                         base_quaternion=np.array(tel.quaternion, dtype=float),
                         q=pinv @ qf, base_linear_velocity=R @ tel.linear_velocity,
                         base_angular_velocity=R @ tel.angular_velocity, qdot=pinv @ qdf)
    extras = {}
    nw = len(model.wheels)
    if tel.joint_efforts is not None:
        ef[idx] = tel.joint_efforts
        wheel_joint = np.array(model.wheel_joint_index, dtype=int)
        if all(model.joint_names[j] in tel.joint_names for j in wheel_joint):
            extras['wheel_torques'] = ef[wheel_joint]
    for key, name in (('sinkage', 'plastic_sinkage'), ('slip', 'slip'), ('skid', 'skid')):
        v = getattr(tel, key)
        if v is not None:
            if v.shape[0] != nw:
                raise TelemetryError(f'telemetry {key}: expected {nw} values (one per wheel), '
                                     f'got {v.shape[0]}')
            extras[name] = v
    if tel.friction_anchor is not None and np.shape(tel.friction_anchor) == (nw, 2):
        extras['friction_anchor'] = tel.friction_anchor
    return st, extras
