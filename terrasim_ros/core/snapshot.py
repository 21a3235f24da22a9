"""What a simulator shows after a step: the frozen :class:`Snapshot`.

:func:`take` builds one from a :class:`~terrasim_ros.core.engine.Simulator`'s
state and its last step's forces (``Simulator.snapshot``); every array is a
read-only copy, so a snapshot never changes once taken.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ['Snapshot', 'take']


def _frozen(a) -> np.ndarray:
    if (type(a) is np.ndarray and a.dtype == np.float64 and not a.flags.writeable
            and (a.base is None or not a.base.flags.writeable)):
        return a        # already frozen: a read-only array nobody can write through
    out = np.array(a, dtype=float, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Snapshot:
    """Immutable picture of the simulator after a step (all arrays read-only).

    Pose and velocities are those at ``time``; the contact and force fields
    (``contact_*``, ``wheel_wrenches``, ``slip``, ... ``motor_torques``) are
    the ones that acted during the step that ended at ``time`` (evaluated at
    its start).  Inertial frame = odom.

    time (s); step (int, steps since reset)
    base_position (3,) m; base_quaternion (4,) xyzw;
    base_linear_velocity (3,) m/s, base_angular_velocity (3,) rad/s, inertial
    joint_names (nq_full,) every movable joint, full coordinates;
    joint_positions (rad|m), joint_velocities, joint_efforts (N m|N) (nq_full,):
      efforts are the actuator torques applied (passive joints: 0)
    wheel_names (nw,)
    contact_points (nw, 3) m: origin of the contact frame (deepest rim point)
    contact_frames (nw, 3, 3): columns x_e, y_e, z_e in the inertial frame
    wheel_wrenches (nw, 6): Eq. 30 in the contact frame, force (F_DP, F_S, F_N) N
      and moment (M_O - r F_S, -M_R + r F_DP, M_S) N m about the contact point
    slip (nw,) -, skid (nw,) rad, sinkage (nw,) m (geometric, <= 0: no contact),
    normal_forces (nw,) N, drawbar_pull (nw,) N, resistance_moment (nw,) N m,
    side_force (nw,) N, in_contact (nw,) bool, theta_cl (nw,), theta_cr (nw,) rad,
    plastic_sinkage (nw,) m: deepest sinkage remembered by the soil,
    wheel_speeds (nw,) rad/s (joint rates), motor_torques (nw,) N m,
    commanded_wheel_speeds (nw,) rad/s, commanded_steering (ns,) rad,
    steering_names (ns,), steering_torques (ns,) N m,
    external_force (3,) N, energy_used (J): integral of the positive motor
    power sum(max(tau w, 0)) dt since reset;
    mobility: 'ok' | 'immobilised' | 'sliding' | 'tipped' (core/mobility.py);
    friction_anchor (nw, 2) m: static-friction displacement of each wheel's
    contact point (contact frame; 0 = released), for :meth:`Simulator.set_state`.
    """
    time: float
    step: int
    base_position: np.ndarray
    base_quaternion: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    joint_names: tuple
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    joint_efforts: np.ndarray
    wheel_names: tuple
    contact_points: np.ndarray
    contact_frames: np.ndarray
    wheel_wrenches: np.ndarray
    slip: np.ndarray
    skid: np.ndarray
    sinkage: np.ndarray
    normal_forces: np.ndarray
    drawbar_pull: np.ndarray
    resistance_moment: np.ndarray
    side_force: np.ndarray
    in_contact: np.ndarray
    theta_cl: np.ndarray
    theta_cr: np.ndarray
    plastic_sinkage: np.ndarray
    wheel_speeds: np.ndarray
    motor_torques: np.ndarray
    commanded_wheel_speeds: np.ndarray
    commanded_steering: np.ndarray
    steering_names: tuple
    steering_torques: np.ndarray
    external_force: np.ndarray
    energy_used: float
    mobility: str = 'ok'
    friction_anchor: np.ndarray = None


def take(sim) -> Snapshot:
    """A frozen :class:`Snapshot` of the current state and the last step's forces."""
    m = sim.model
    st = sim._state
    info = sim._last
    qf = m.coupling @ st.q
    qdf = m.coupling @ st.qdot
    con = info['con']
    tau_full = np.zeros(m.nq_full)
    tau_full[sim._wheel_full] = info['tau_w']
    if sim.ns:
        tau_full[sim._steer_full] = info['tau_s']
    return Snapshot(
        time=float(sim._time), step=int(sim._steps),
        base_position=_frozen(st.base_position), base_quaternion=_frozen(st.base_quaternion),
        base_linear_velocity=_frozen(st.base_linear_velocity),
        base_angular_velocity=_frozen(st.base_angular_velocity),
        joint_names=tuple(m.joint_names), joint_positions=_frozen(qf),
        joint_velocities=_frozen(qdf), joint_efforts=_frozen(tau_full),
        wheel_names=tuple(m.wheel_names), contact_points=_frozen(con.point),
        contact_frames=_frozen(con.frame), wheel_wrenches=_frozen(info['wc']),
        slip=_frozen(info['slip']), skid=_frozen(info['skid']), sinkage=_frozen(info['z']),
        normal_forces=_frozen(info['fn']), drawbar_pull=_frozen(info['fdp']),
        resistance_moment=_frozen(info['mr']), side_force=_frozen(info['fs']),
        in_contact=np.array(info['fn'] > 0.0).copy(), theta_cl=_frozen(con.theta_cl),
        theta_cr=_frozen(con.theta_cr), plastic_sinkage=_frozen(sim._soilc.z_max),
        wheel_speeds=_frozen(qdf[sim._wheel_full]), motor_torques=_frozen(info['tau_w']),
        commanded_wheel_speeds=_frozen(sim._cmd_w), commanded_steering=_frozen(sim._cmd_s),
        steering_names=tuple(m.steering_names), steering_torques=_frozen(info['tau_s']),
        external_force=_frozen(sim._f_ext), energy_used=float(sim._energy),
        mobility=sim._mobility.state, friction_anchor=_frozen(sim._soilc.anchor))
