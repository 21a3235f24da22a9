"""Wheel kinematics from recorded states: slip, skid, contact frames, tilt.

The slip here is the engine's *instantaneous* slip (docs/analysis.md, "What
slip means"): for each wheel, the wheel-centre velocity ``v`` and angular
velocity from the rover's forward kinematics at the recorded state (base pose,
base twist, joint positions and rates), the contact frame on the terrain
(``contact.wheel_contacts``: x_e along the heading in the terrain plane, z_e
the terrain normal), ``v_c = A_e^T v``, the absolute spin rate
``omega = w_wheel . y_wheel`` (joint rate plus the body's rotation about the
axle), then ``terramechanics.wheel_motion(v_c, omega, r_s, eps)`` with r_s the
rover file's shearing radius and ``eps = engine.SLIP_SPEED_EPSILON``.  This is
exactly what the engine computes at the start of each step (the same
functions); the slip it *publishes* is the transient value its forces used
(a first-order lag of this one, see docs/analysis.md).

Without a terrain (another robot's bag and no DEM) the contact plane is
taken as the chassis plane: z_e = the base z axis (``normal='body'``), or the
world vertical (``normal='world'``).

Shapes: n samples, nw wheels, nq reduced coordinates.  Units SI.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrasim_ros.core import contact as _contact
from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core.spatial import quat_to_matrix

__all__ = ['WheelKinematics', 'wheel_kinematics', 'speed_epsilon', 'rpy']


def speed_epsilon() -> float:
    """The engine's slip regularising speed (m/s)."""
    try:
        from terrasim_ros.core.engine import SLIP_SPEED_EPSILON
        return float(SLIP_SPEED_EPSILON)
    except ImportError:  # pragma: no cover - engine being reworked
        return _tm.DEFAULT_SPEED_EPSILON


@dataclass(frozen=True)
class WheelKinematics:
    """Per sample and wheel: ``slip`` (n, nw), ``skid`` (n, nw) rad,
    ``direction`` (n, nw) +-1, ``v_contact`` (n, nw, 3) m/s (contact frame),
    ``spin`` (n, nw) rad/s absolute, ``centres`` (n, nw, 3) m, ``normals``
    (n, nw, 3) contact-frame z_e, ``geometric_sinkage`` (n, nw) m (NaN without
    terrain), ``base_normal`` (n, 3) terrain normal under the base (NaN rows
    without terrain), ``tilt`` (n,) rad: angle between the base z axis and the
    terrain normal under the base (the vertical without terrain)."""

    slip: np.ndarray
    skid: np.ndarray
    direction: np.ndarray
    v_contact: np.ndarray
    spin: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    geometric_sinkage: np.ndarray
    tilt: np.ndarray


def rpy(quat: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch, yaw (rad, R = Rz Ry Rx) of (n, 4) xyzw quaternions."""
    R = quat_to_matrix(quat)
    pitch = np.arcsin(np.clip(-R[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


def wheel_kinematics(model, *, position, quaternion, v_body, w_body, q, qdot, dem=None,
                     normal: str = 'body', eps: float | None = None) -> WheelKinematics:
    """Slip, skid and contact kinematics of every wheel at n recorded states.

    Args:
        model: RoverModel.  position (n, 3) m, quaternion (n, 4) xyzw (base in
        the world); v_body, w_body (n, 3): base twist in the BASE frame (as
        nav_msgs/Odometry carries it); q, qdot (n, nq) reduced coordinates in
        ``model.coordinate_names`` order; dem: a DEM or None; normal: 'body' or
        'world' (contact normal without a DEM); eps: slip speed scale (default
        the engine's).
    """
    n = len(position)
    nw = model.nw
    eps = speed_epsilon() if eps is None else float(eps)
    quat = np.asarray(quaternion, dtype=float)
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    R = quat_to_matrix(quat)
    v_in = np.einsum('nij,nj->ni', R, v_body)
    w_in = np.einsum('nij,nj->ni', R, w_body)
    centres = np.empty((n, nw, 3))
    wrot = np.empty((n, nw, 3, 3))
    wvel = np.empty((n, nw, 3))
    wang = np.empty((n, nw, 3))
    for k in range(n):
        st = _dyn.RoverState(base_position=np.array(position[k], dtype=float),
                             base_quaternion=quat[k].copy(), q=np.array(q[k], dtype=float),
                             base_linear_velocity=v_in[k].copy(),
                             base_angular_velocity=w_in[k].copy(),
                             qdot=np.array(qdot[k], dtype=float))
        kin = _dyn.forward_kinematics(model, st)
        centres[k] = kin.wheel_centres
        wrot[k] = kin.wheel_rotations
        wvel[k] = kin.wheel_velocities
        wang[k] = kin.wheel_angular_velocities
    heads = wrot[:, :, :, 0].reshape(n * nw, 3)
    radius = np.tile(np.asarray(model.wheel_radius, dtype=float), n)
    if dem is not None:
        con = _contact.wheel_contacts(dem, centres=np.ascontiguousarray(centres.reshape(n * nw, 3)),
                                      headings=np.ascontiguousarray(heads), radius=radius)
        frame = con.frame.reshape(n, nw, 3, 3)
        sink = np.asarray(con.sinkage, dtype=float).reshape(n, nw)
        xy = np.asarray(position, dtype=float)[:, :2]
        nb = np.asarray(dem.normal(xy[:, 0], xy[:, 1]), dtype=float).reshape(n, 3)
    else:
        if normal == 'world':
            z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, nw, 3))
            nb = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3))
        elif normal == 'body':
            z = np.broadcast_to(R[:, None, :, 2], (n, nw, 3))
            nb = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3))
        else:
            raise ValueError(f"normal must be 'body' or 'world', got {normal!r}")
        h = wrot[:, :, :, 0]
        x = h - np.sum(h * z, axis=2, keepdims=True) * z
        x /= np.linalg.norm(x, axis=2, keepdims=True)
        y = np.cross(z, x)
        frame = np.stack([x, y, z], axis=3)
        sink = np.full((n, nw), np.nan)
    vc = np.einsum('nwia,nwi->nwa', frame, wvel)
    spin = np.einsum('nwi,nwi->nw', wang, wrot[:, :, :, 1])
    rs = np.tile(np.asarray(model.wheel_shearing_radius, dtype=float), n)
    mot = _tm.wheel_motion(v_contact=np.ascontiguousarray(vc.reshape(n * nw, 3)),
                           omega=np.ascontiguousarray(spin.reshape(n * nw)), radius=rs,
                           speed_epsilon=eps)
    cos_t = np.clip(np.sum(R[:, :, 2] * nb, axis=1), -1.0, 1.0)
    return WheelKinematics(slip=np.asarray(mot.slip).reshape(n, nw),
                           skid=np.asarray(mot.skid).reshape(n, nw),
                           direction=np.asarray(mot.direction).reshape(n, nw),
                           v_contact=vc, spin=spin, centres=centres,
                           normals=frame[:, :, :, 2], geometric_sinkage=sink,
                           tilt=np.arccos(cos_t))
