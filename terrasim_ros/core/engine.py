"""The simulation engine: a rover driving on deformable rough terrain.

``Simulator(rover, soil, terrain, *, dt=DEFAULT_DT)`` owns the immutable
description (``RoverModel``, ``Soil``, ``DEM``) and a mutable state, and
advances it by a fixed step.  See docs/engine.md for the scheme, the
regularisation near rest, the plastic soil model and the step-size study.

One step of ``dt`` seconds (all quantities at the start of the step):

1. forward kinematics: wheel centres, wheel frames (x heading, y spin axis),
   wheel-centre velocities, absolute wheel spin rates;
2. wheel contacts on the DEM (contact plane, sinkage, contact frame);
3. slip ratio, skid angle and travel sense from the wheel-centre velocity in
   the contact frame and the absolute spin rate (``terramechanics.wheel_motion``);
   the forces use *transient* values relaxed toward them over the
   contact-patch length;
4. wheel-soil forces (Eq. 16-20) at the *plastic* sinkage (see
   :mod:`terrasim_ros.core.soilcontact`), with ``W_bar`` the mean of the
   normal forces of the previous step; tangential forces blended into a
   static friction near rest (pre-slip hand-over); six row sets (nominal
   and five perturbed) for finite-difference Jacobians, in one compiled loop
   (``_engine_kernels``; the paper's forces once per sinkage);
5. Eq. 30 wrench in the contact frame, Eq. 31 to the wheel centre;
6. actuator torques (wheel PI motors, steering PD servos), the external force;
7. mass matrix and generalized forces (Eq. 9-11);
8. linearly implicit Euler: ``(H + dt C + dt^2 K) dv = dt (f - dt K v)`` with
   the soil's velocity Jacobian ``C`` and sinkage stiffness ``K`` (and the
   controllers' gains), then positions with the new velocities; the
   orientation by the exact exponential map of the new angular velocity,
   renormalised.

The new state is checked (finite, sinkage below the wheel radius, speeds
within far bounds, base not flipped) before it is committed: a bad step
raises :class:`SimulationError` and leaves the previous state in place.

Units: SI (m, s, rad, N, N m, kg); inertial frame = odom, z up; quaternions
``(x, y, z, w)``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core import _engine_kernels as _ek
from terrasim_ros.core.actuators import SteeringServos, WheelMotors
from terrasim_ros.core.contact import wheel_contacts
from terrasim_ros.core.rover import RoverModel, load_rover
from terrasim_ros.core.soil import Soil, load_soil
from terrasim_ros.core.soilcontact import PlasticSoilContact
from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.core.terrain import DEM, terrain_from_spec

__all__ = ['Simulator', 'Snapshot', 'SimulationError', 'CommandError', 'DEFAULT_DT', 'GRAVITY']

#: Default physics step (s), chosen by the accuracy study in docs/engine.md.
DEFAULT_DT = 0.005
#: Gravity (m/s^2), inertial frame: the default the Simulator applies
#: (that of ``dynamics.GRAVITY``).
GRAVITY = np.array(_dyn.GRAVITY, dtype=float)
GRAVITY.setflags(write=False)

#: Speed (m/s) below which the slip ratio is regularised (terramechanics.wheel_motion):
#: slip-sinkage needs the wheel to travel; the skid angle the transient skid relaxes
#: to is regularised by the same speed (atan2(d v_y, max(d v_x, eps))); see docs/engine.md.
SLIP_SPEED_EPSILON = 0.02
#: Time (s) in which the transient slip of a wheel at rest decays (1/e).
SLIP_REST_TIME = 0.2

# Finite-difference Jacobians of the soil wrench: six row sets per step
# (nominal; v_x, v_y, v_z perturbed by _DV m/s; spin by _DV / r rad/s; sinkage
# by _DZ m), see _engine_kernels.soil_terms_kernel.
_NSETS = 6
_DV = 1e-4
_DZ = 1e-6

# Set-down: viscous brake (N m s/rad) on the wheel joints while settling, so
# the wheels do not roll while the motors' integrators could not yet hold them.
_SETTLE_BRAKE = 1.0e4

# Guard bounds ("far past limits"): a state beyond them is not physical.
_MAX_BASE_SPEED = 20.0          # m/s
_MAX_BASE_RATE = 50.0           # rad/s
_WHEEL_SPEED_FACTOR = 10.0      # x max_speed (+ 10 rad/s)


class SimulationError(RuntimeError):
    """A step produced a non-finite or absurd state; names the step and cause.

    Attributes: ``step`` (int, 1-based number of the step that failed),
    ``time`` (s, simulated time before that step), ``cause`` (str).
    """

    def __init__(self, step: int, time: float, cause: str):
        self.step = int(step)
        self.time = float(time)
        self.cause = str(cause)
        super().__init__(f'simulation step {self.step} (t = {self.time:.6f} s): {self.cause}')


class CommandError(ValueError):
    """A command has the wrong shape or a non-finite element (names it)."""


def _frozen(a) -> np.ndarray:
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
    power sum(max(tau w, 0)) dt since reset.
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


def _quat_step(q: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """``exp(w dt / 2) * q`` renormalised (xyzw); scalar code, same as
    ``spatial.quat_integrate_world``."""
    wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
    th = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
    if th < 1e-12:
        a = 0.5 * dt
        dx, dy, dz, dw = a * wx, a * wy, a * wz, 1.0
    else:
        k = math.sin(0.5 * th) * dt / th
        dx, dy, dz, dw = k * wx, k * wy, k * wz, math.cos(0.5 * th)
    x, y, z, c = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    ox = dw * x + dx * c + dy * z - dz * y
    oy = dw * y - dx * z + dy * c + dz * x
    oz = dw * z + dx * y - dy * x + dz * c
    ow = dw * c - dx * x - dy * y - dz * z
    n = math.sqrt(ox * ox + oy * oy + oz * oz + ow * ow)
    return np.array([ox / n, oy / n, oz / n, ow / n])


def _resolve(value, kind, load, what):
    """``value`` if it is a ``kind``, else ``load(value)`` for a name/path (str or
    os.PathLike); a TypeError saying ``what`` was expected otherwise."""
    if isinstance(value, kind):
        return value
    if isinstance(value, str) or hasattr(value, '__fspath__'):
        return load(value)
    raise TypeError(f'Simulator: {what}, got {type(value).__name__}')


def _resolve_rover(rover) -> RoverModel:
    return _resolve(rover, RoverModel, load_rover, 'rover must be a RoverModel or a name/path')


def _resolve_soil(soil) -> Soil:
    return _resolve(soil, Soil, load_soil, 'soil must be a Soil or a name/path')


def _resolve_terrain(terrain) -> DEM:
    return _resolve(terrain, DEM, lambda t: terrain_from_spec(str(t)),
                    'terrain must be a DEM or a spec string')


def _vector(name: str, value, n: int) -> np.ndarray:
    """Validate a command: finite float array of shape (n,); CommandError otherwise."""
    try:
        a = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.array([float(value)])
    except (TypeError, ValueError):
        raise CommandError(f'{name}: expected {n} numbers, got {value!r}') from None
    if a.shape != (n,):
        raise CommandError(f'{name}: expected shape ({n},), got {np.shape(value)}')
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise CommandError(f'{name}: element {int(bad[0])} is not finite ({a[bad[0]]!r})')
    return a


@dataclass(frozen=True)
class _Forces:
    """The wheel-soil force fields the engine uses (normal and tangential parts
    may come from two evaluations, see ``Simulator._soil``)."""
    normal: np.ndarray
    drawbar_pull: np.ndarray
    side: np.ndarray
    resistance_moment: np.ndarray
    overturning_moment: np.ndarray
    steering_moment: np.ndarray
    clamped: np.ndarray
    theta1: np.ndarray


class _KinView:
    """The few kinematic quantities the step needs (inertial frame)."""
    __slots__ = ('wheel_centres', 'wheel_headings', 'wheel_velocities',
                 'wheel_angular_velocities', 'wheel_axles', 'base_com', 'wheel_rotations')


class _PublicDynamics:
    """Per-step dynamics through the public API of ``dynamics.py`` (reference path)."""

    def __init__(self, model: RoverModel, gravity: np.ndarray):
        self.model = model
        self.gravity = gravity

    def kinematics(self, st) -> _KinView:
        self._st = st
        kin = _dyn.forward_kinematics(self.model, st)
        out = _KinView()
        out.wheel_centres = kin.wheel_centres
        out.wheel_headings = kin.wheel_rotations[:, :, 0]
        # contiguous float64 copies for the engine's kernels
        out.wheel_velocities = np.ascontiguousarray(kin.wheel_velocities, dtype=float)
        out.wheel_angular_velocities = np.ascontiguousarray(kin.wheel_angular_velocities, dtype=float)
        out.wheel_axles = kin.wheel_rotations[:, :, 1]
        out.base_com = kin.com_positions[0]
        out.wheel_rotations = np.ascontiguousarray(kin.wheel_rotations, dtype=float)
        return out

    def wheel_jacobians(self) -> np.ndarray:
        return _dyn.wheel_jacobians(self.model, self._st)

    def mass_and_forces(self, tau, base_wrench, wheel_wrenches):
        """``(H (nv, nv), f (nv,))`` with ``H phidd = f`` (f = N + J^T N_ae - E)."""
        m, st = self.model, self._st
        phidd = _dyn.forward_dynamics(m, st, tau=tau, base_wrench=base_wrench,
                                      wheel_wrenches=wheel_wrenches, gravity=self.gravity)
        H = _dyn.mass_matrix(m, st)
        return H, H @ phidd


class _TermsDynamics(_PublicDynamics):
    """The per-step quantities from the public one-pass ``dynamics.dynamics_terms``
    (kinematics, H, E and the wheel Jacobians from one compiled kinematics pass)."""

    def kinematics(self, st) -> _KinView:
        t = _dyn.dynamics_terms(self.model, st, gravity=self.gravity)
        self._terms = t
        kin = t.kinematics
        out = _KinView()
        out.wheel_centres = kin.wheel_centres
        out.wheel_headings = kin.wheel_rotations[:, :, 0]
        out.wheel_velocities = kin.wheel_velocities
        out.wheel_angular_velocities = kin.wheel_angular_velocities
        out.wheel_axles = kin.wheel_rotations[:, :, 1]
        out.base_com = kin.com_positions[0]
        out.wheel_rotations = kin.wheel_rotations
        return out

    def wheel_jacobians(self) -> np.ndarray:
        return self._terms.wheel_jacobians

    def mass_and_forces(self, tau, base_wrench, wheel_wrenches):
        t = self._terms
        return t.mass_matrix, t.generalized_forces(tau=tau, base_wrench=base_wrench,
                                                   wheel_wrenches=wheel_wrenches)


def _pick_dynamics(model: RoverModel, gravity: np.ndarray) -> _PublicDynamics:
    """The one-pass public path (``dynamics.dynamics_terms``) if it reproduces the
    separate public functions on a seeded test state, else those functions."""
    ref = _PublicDynamics(model, gravity)
    cand = _agree(ref, _TermsDynamics, model, gravity)
    return ref if cand is None else cand


def _agree(ref, cls, model, gravity):
    """An instance of ``cls`` if it reproduces ``ref`` on a seeded test state, else None."""
    try:
        fast = cls(model, gravity)
        rng = np.random.default_rng(12345)
        st = _dyn.state_at_rest(model, position=(0.1, -0.2, 0.3), yaw=0.4,
                                q=0.1 * rng.standard_normal(model.nq))
        st.base_linear_velocity = rng.standard_normal(3)
        st.base_angular_velocity = rng.standard_normal(3)
        st.qdot = rng.standard_normal(model.nq)
        tau = rng.standard_normal(model.nq)
        bw = rng.standard_normal(6)
        ww = rng.standard_normal((model.nw, 6))
        a, b = ref.kinematics(st), fast.kinematics(st)
        for name in _KinView.__slots__:
            if not np.allclose(getattr(a, name), getattr(b, name), rtol=1e-10, atol=1e-12):
                return None
        if not np.allclose(ref.wheel_jacobians(), fast.wheel_jacobians(), rtol=1e-10, atol=1e-12):
            return None
        Ha, fa = ref.mass_and_forces(tau, bw, ww)
        Hb, fb = fast.mass_and_forces(tau, bw, ww)
        if np.allclose(Ha, Hb, rtol=1e-10, atol=1e-10) and np.allclose(fa, fb, rtol=1e-9, atol=1e-9):
            return fast
    except Exception:   # kernels changed or missing: the caller falls back
        pass
    return None


def _reduced_index(model: RoverModel, full_index: int, what: str) -> int:
    """Reduced coordinate that moves full coordinate ``full_index`` alone (G row = unit)."""
    row = np.asarray(model.coupling[full_index])
    k = int(np.argmax(np.abs(row)))
    if row[k] != 1.0 or np.count_nonzero(row) != 1 or np.count_nonzero(model.coupling[:, k]) != 1:
        raise ValueError(f'{model.source}: {what} joint {model.joint_names[full_index]!r} must be an '
                         f'independent (uncoupled) coordinate for the engine')
    return k


class Simulator:
    """A rover on deformable terrain, advanced by fixed steps of ``dt`` seconds.

    ``Simulator(rover, soil, terrain, *, dt=DEFAULT_DT)``:

    * ``rover``: :class:`RoverModel` or a name/path for ``load_rover``;
    * ``soil``: :class:`Soil` or a name/path for ``load_soil``;
    * ``terrain``: :class:`DEM` or a spec for ``terrain_from_spec``
      (``'flat'``, ``'slope:<deg>'``, ``'random:<seed>'``, a file);
    * ``dt``: step (s), default :data:`DEFAULT_DT` (see docs/engine.md).

    The rover starts set down at rest at (0, 0), yaw 0; call :meth:`reset`
    for another pose.  Commands persist until changed.  See the module
    docstring for one step; docs/engine.md for the physics choices.
    """

    def __init__(self, rover, soil, terrain, *, dt: float = DEFAULT_DT,
                 gravity=None, settle_time: float = 2.0):
        self.model = _resolve_rover(rover)
        self.soil = _resolve_soil(soil)
        self.terrain = _resolve_terrain(terrain)
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError(f'Simulator: dt must be a number of seconds, got {dt!r}') from None
        if not (math.isfinite(dt) and 0.0 < dt <= 0.05):
            raise ValueError(f'Simulator: dt must be in (0, 0.05] s, got {dt!r}')
        self.dt = dt
        self.gravity = np.array(GRAVITY if gravity is None else gravity, dtype=float)
        if self.gravity.shape != (3,) or not np.all(np.isfinite(self.gravity)):
            raise ValueError(f'Simulator: gravity must be 3 finite numbers (m/s^2), got {gravity!r}')
        self.settle_time = float(settle_time)
        m = self.model
        self._dynamics = _pick_dynamics(m, self.gravity)
        self._fast_terms = isinstance(self._dynamics, _TermsDynamics)
        self._diag = np.diag_indices(m.nv)
        nw, ns = m.nw, len(m.steering)
        self.nw, self.ns = nw, ns
        self._r = np.array(m.wheel_radius, dtype=float)
        self._rs = np.array(m.wheel_shearing_radius, dtype=float)
        self._geom = dict(radius=self._r, width=np.array(m.wheel_width, dtype=float),
                          lug_height=np.array(m.wheel_lug_height, dtype=float),
                          shearing_radius=self._rs,
                          deformation_radius=np.array(m.wheel_deformation_radius, dtype=float))
        self._geom2 = {k: np.tile(v, 2) for k, v in self._geom.items()}
        self._width = self._geom['width']
        self._wheel_link = np.array(m.wheel_link_index, dtype=int)
        self._wheel_full = np.array(m.wheel_joint_index, dtype=int)
        self._wheel_red = np.array([_reduced_index(m, int(j), 'wheel') for j in self._wheel_full], dtype=int)
        self._steer_full = np.array([s.joint_index for s in m.steering], dtype=int)
        self._steer_red = np.array([_reduced_index(m, int(j), 'steering') for j in self._steer_full],
                                   dtype=int)
        ws = m.wheels
        self._motors = WheelMotors(kp=[w.kp for w in ws], ki=[w.ki for w in ws],
                                   max_torque=[w.max_torque for w in ws],
                                   max_speed=[w.max_speed for w in ws], dt=dt)
        st = m.steering
        self._servos = SteeringServos(lower=[s.lower for s in st], upper=[s.upper for s in st],
                                      max_rate=[s.max_rate for s in st], kp=[s.kp for s in st],
                                      kd=[s.kd for s in st], max_torque=[s.max_torque for s in st],
                                      dt=dt)
        self._max_speed = np.array([w.max_speed for w in ws], dtype=float)
        self._wheel_speed_limit = _WHEEL_SPEED_FACTOR * self._max_speed + 10.0
        g = float(np.linalg.norm(self.gravity))
        self._weight = m.total_mass * g
        self._soilc = PlasticSoilContact(radius=self._r, wheel_mass=np.full(nw, m.total_mass / nw),
                                         friction=math.tan(self.soil.friction_angle),
                                         cohesion=float(self.soil.cohesion),
                                         width=self._geom['width'],
                                         shear_modulus=(float(self.soil.k), float(self.soil.k_y)))
        self._idx2 = np.tile(np.arange(nw), 2)
        self._wheel_dof = 6 + self._wheel_red
        self._steer_dof = 6 + self._steer_red
        sc = self._soilc
        self._prm = np.array([dt, sc.kappa, sc.zeta, sc.v_eps, sc.cohesion, sc.friction,
                              sc._inv_k[0], sc._inv_k[1], sc.zeta_stick, _DV, _DZ,
                              SLIP_REST_TIME, SLIP_SPEED_EPSILON], dtype=float)
        # command mapping geometry (base frame, nominal pose)
        self._wheel_xy = np.array(m.wheel_position_nominal, dtype=float)[:, :2]
        self._steer_xy = (np.array(m.steering_position_nominal, dtype=float)[:, :2] if ns
                          else np.zeros((0, 2)))
        self._wheel_steer = np.array(m.wheel_steering_index, dtype=int)
        kin0 = _dyn.forward_kinematics(m, _dyn.state_at_rest(m))
        self._steer_sign = np.array([1.0 if kin0.joint_axes[j + 1][2] >= 0 else -1.0
                                     for j in self._steer_full]) if ns else np.zeros(0)
        # commands
        self._cmd_w = np.zeros(nw)
        self._cmd_s = np.zeros(ns)
        self._f_ext = np.zeros(3)
        self._fn_prev = np.full(nw, self._weight / nw)
        self._w_bar = float(self._fn_prev.sum()) / nw
        self._empty = np.zeros(0)
        self._slip_eff = np.zeros(nw)
        self._slip_t = np.zeros(nw)
        self._dir_t = np.zeros(nw)
        self._skid_eff = np.zeros(nw)
        self._dir_eff = np.zeros(nw)
        self._time = 0.0
        self._steps = 0
        self._energy = 0.0
        self._last = None
        self._settling = False
        self._split = False
        self._hold = np.zeros(nw)
        self._state = _dyn.state_at_rest(m)
        self.reset(0.0, 0.0, 0.0)

    # ------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulated time since the last :meth:`reset` (s)."""
        return self._time

    @property
    def steps(self) -> int:
        """Steps taken since the last :meth:`reset`."""
        return self._steps

    @property
    def state(self) -> _dyn.RoverState:
        """A copy of the rover state (``RoverState``)."""
        return self._state.copy()

    @property
    def wheel_names(self) -> tuple:
        return self.model.wheel_names

    @property
    def steering_names(self) -> tuple:
        return self.model.steering_names

    # ------------------------------------------------------------ commands
    def set_wheel_speeds(self, speeds) -> None:
        """Command wheel spin rates (nw,) rad/s (joint rates; clipped to max_speed by the motors)."""
        self._cmd_w = _vector('set_wheel_speeds', speeds, self.nw)

    def set_steering(self, angles) -> None:
        """Command steering angles (ns,) rad (clipped to the joint limits by the servos)."""
        self._cmd_s = _vector('set_steering', angles, self.ns)

    def set_external_force(self, force) -> None:
        """External force (3,) N on the body (inertial frame, applied at the base centre of mass)."""
        self._f_ext = _vector('set_external_force', force, 3)

    def set_body_twist(self, vx: float, wz: float) -> None:
        """Command a body twist: forward speed ``vx`` (m/s), yaw rate ``wz`` (rad/s).

        Skid steer: wheel ``i`` at lateral offset ``y_i`` spins at
        ``(vx - wz y_i) / r_i``.  Explicit steering: each steered wheel points
        along its hub velocity ``(vx - wz y, wz x)`` (``x, y`` of its steering
        axis; turned by 180 deg with reversed spin when that is closer) and
        spins at ``|v| / r``; unsteered wheels as skid steer.
        """
        v = _vector('set_body_twist', [vx, wz], 2)
        vx, wz = float(v[0]), float(v[1])
        x, y = self._wheel_xy[:, 0], self._wheel_xy[:, 1]
        speeds = (vx - wz * y) / self._r
        angles = np.zeros(self.ns)
        if self.model.drive == 'explicit_steering' and self.ns:
            sx, sy = self._steer_xy[:, 0], self._steer_xy[:, 1]
            hx, hy = vx - wz * sy, wz * sx
            ang = np.arctan2(hy, hx)
            sign = np.ones(self.ns)
            flip = np.abs(ang) > 0.5 * math.pi
            ang = np.where(flip, ang - np.copysign(math.pi, ang), ang)
            sign = np.where(flip, -1.0, 1.0)
            angles = ang * self._steer_sign
            for k in range(self.nw):
                j = self._wheel_steer[k]
                if j >= 0:
                    wx, wy = vx - wz * y[k], wz * x[k]
                    speeds[k] = sign[j] * math.hypot(wx, wy) / self._r[k]
        self._cmd_w = speeds
        self._cmd_s = angles

    # ------------------------------------------------------------ set-down
    def reset(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0, *,
              drop_height: float = 0.0) -> None:
        """Set the rover down at rest at ``(x, y)`` m with heading ``yaw`` rad.

        The body is oriented to the least-squares plane of the terrain under the
        wheels, lowered until the lowest wheel touches, placed kinematically so
        that every wheel touches (base height, roll, pitch, passive suspension
        joints; :meth:`_conform`), and left to settle into the soil under
        gravity with its wheels held, heavy velocity damping and no
        slip-sinkage (at most ``settle_time`` s, deterministic); then velocities, time,
        energy, controller states and commands are zeroed.  With
        ``drop_height`` (m, >= 0) the settled rover is lifted by that height
        above fresh (unpressed) soil instead, to be dropped by the next steps.
        """
        v = _vector('reset', [x, y, yaw, drop_height], 4)
        if v[3] < 0:
            raise CommandError(f'reset: drop_height must be >= 0 m, got {v[3]!r}')
        self._cmd_w = np.zeros(self.nw)
        self._cmd_s = np.zeros(self.ns)
        self._f_ext = np.zeros(3)
        self._soilc.reset()
        self._set_down(float(v[0]), float(v[1]), float(v[2]))
        if v[3] > 0:
            self._state.base_position[2] += v[3]
            self._soilc.reset()
        self._time = 0.0
        self._steps = 0
        self._energy = 0.0
        self._last = None
        self._last = self._evaluate(self._state, update=False)[0]

    def set_terrain(self, terrain) -> None:
        """Replace the terrain (``DEM`` or spec) and set the rover down at its current x, y, yaw.

        Takes effect at a step boundary; time, commands and energy carry on;
        the soil under the wheels is fresh.  Transactional: the new terrain
        and the set-down on it are checked (finite state, finite contact
        forces) before they are adopted; on any exception the simulator is
        left exactly as it was (terrain, state, soil memory, controllers,
        time, steps, energy) and the exception is raised again.
        """
        dem = _resolve_terrain(terrain)
        # Everything mutable is deep-copied; the immutable descriptions are shared.
        memo = {id(self): self}
        for shared in (self.model, self.soil, self.terrain, dem, self._dynamics):
            memo[id(shared)] = shared
        saved = copy.deepcopy(self.__dict__, memo)
        try:
            st = self._state
            R = quat_to_matrix(st.base_quaternion)
            yaw = math.atan2(R[1, 0], R[0, 0])
            self.terrain = dem
            self._soilc.reset()
            with np.errstate(all='ignore'):     # overflow is caught below, not warned
                self._set_down(float(st.base_position[0]), float(st.base_position[1]), yaw)
                last = self._evaluate(self._state, update=False)[0]
            st = self._state
            for name, v in (('position', st.base_position), ('orientation', st.base_quaternion),
                            ('joint positions', st.q), ('contact forces', last['wc']),
                            ('normal forces', last['fn'])):
                if not np.all(np.isfinite(v)):
                    raise SimulationError(self._steps, self._time,
                                          f'set_terrain: non-finite {name} after the set-down '
                                          f'on {dem.source}')
            # the plane under the wheels must be one a rover can stand on (as scenario
            # slopes, < 60 deg): a spike under one wheel tips the set-down plane over
            tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(
                quat_to_matrix(st.base_quaternion)[2, 2])))))
            if tilt >= 60.0:
                raise SimulationError(self._steps, self._time,
                                      f'set_terrain: the rover would stand tilted by {tilt:.1f} '
                                      f'deg (>= 60) on {dem.source}')
            self._last = last
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise

    def _set_down(self, x: float, y: float, yaw: float) -> None:
        m = self.model
        c, s = math.cos(yaw), math.sin(yaw)
        p = self._wheel_xy
        wx = x + c * p[:, 0] - s * p[:, 1]
        wy = y + s * p[:, 0] + c * p[:, 1]
        h = self.terrain.height(wx, wy)
        # least-squares plane z = a + b (x - x0) + c (y - y0) under the wheels
        A = np.stack([np.ones_like(wx), wx - x, wy - y], axis=1)
        coef = np.linalg.lstsq(A, h, rcond=None)[0] if self.nw >= 3 else np.array([h.mean(), 0.0, 0.0])
        n = np.array([-coef[1], -coef[2], 1.0])
        n /= np.linalg.norm(n)
        head = np.array([c, s, 0.0])
        xb = head - head.dot(n) * n
        xb /= np.linalg.norm(xb)
        yb = np.cross(n, xb)
        from terrasim_ros.core.spatial import matrix_to_quat
        quat = matrix_to_quat(np.stack([xb, yb, n], axis=1))
        z0 = float(self.terrain.height(x, y)) + 1.0
        st = _dyn.state_at_rest(m, position=(x, y, z0), quaternion=quat)
        kin = _dyn.forward_kinematics(m, st)
        con = wheel_contacts(self.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                             radius=self._r)
        nz = np.maximum(con.normal[:, 2], 1e-3)
        st.base_position[2] -= float(np.min(-con.sinkage / nz))
        st = self._conform(st)
        kin = _dyn.forward_kinematics(m, st)
        con = wheel_contacts(self.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                             radius=self._r)
        nz = np.maximum(con.normal[:, 2], 1e-3)
        st.base_position[2] -= float(np.min(-con.sinkage / nz))
        self._state = st
        self._fn_prev = np.full(self.nw, self._weight / self.nw)
        self._w_bar = float(self._fn_prev.sum()) / self.nw
        self._slip_eff = np.zeros(self.nw)
        self._slip_t = np.zeros(self.nw)
        self._dir_t = np.zeros(self.nw)
        self._split = False
        self._skid_eff = np.zeros(self.nw)
        self._dir_eff = np.zeros(self.nw)
        self._motors.reset()
        self._servos.reset(m.coupling[self._steer_full] @ st.q if self.ns else np.zeros(0))
        cmd_w, cmd_s, f_ext = self._cmd_w, self._cmd_s, self._f_ext
        clock = (self._time, self._steps, self._energy)
        self._cmd_w = np.zeros(self.nw)
        self._f_ext = np.zeros(3)
        self._hold = np.zeros(self.nw)
        self._settling = True
        try:
            n_max = max(1, int(round(self.settle_time / self.dt)))
            n_min = max(1, int(round(0.05 / self.dt)))
            keep = 0.9 ** (self.dt / 0.002)
            for i in range(n_max):
                self._advance(settling=True)
                # the rover is nominally at rest: no slip-sinkage while it settles
                # (a braked wheel pushed along by the suspension would otherwise
                # skid, lose normal force and dig itself in)
                self._slip_eff[:] = 0.0
                self._skid_eff[:] = 0.0
                st = self._state
                st.base_linear_velocity *= keep
                st.base_angular_velocity *= keep
                st.qdot *= keep
                if i >= n_min and max(np.abs(st.base_linear_velocity).max(),
                                      np.abs(st.base_angular_velocity).max(),
                                      np.abs(st.qdot).max() if st.qdot.size else 0.0) < 1e-4:
                    break
        finally:
            self._settling = False
            self._cmd_w, self._cmd_s, self._f_ext = cmd_w, cmd_s, f_ext
            self._time, self._steps, self._energy = clock
        st = self._state
        st.base_linear_velocity[:] = 0.0
        st.base_angular_velocity[:] = 0.0
        st.qdot[:] = 0.0
        # the wheel motors take over the brake's holding torque (integrator preset)
        self._motors.hold(self._hold)
        self._servos.reset(m.coupling[self._steer_full] @ st.q if self.ns else np.zeros(0))

    def _passive_coordinates(self):
        """Reduced indices (k,) of the passive joints (neither wheel nor steering) and
        their bounds (k,), (k,) from the joint limits of every full joint they move."""
        m = self.model
        busy = set(int(i) for i in self._wheel_red) | set(int(i) for i in self._steer_red)
        idx, lo, hi = [], [], []
        G = np.asarray(m.coupling)
        for k in range(m.nq):
            if k in busy:
                continue
            a, b = -np.inf, np.inf
            for j in np.flatnonzero(G[:, k]):
                g = float(G[j, k])
                l, u = float(m.joint_lower[j]) / g, float(m.joint_upper[j]) / g
                l, u = min(l, u), max(l, u)
                a, b = max(a, l), min(b, u)
            idx.append(k)
            lo.append(a)
            hi.append(b)
        return np.array(idx, dtype=int), np.array(lo), np.array(hi)

    def _conform(self, st0: _dyn.RoverState) -> _dyn.RoverState:
        """Kinematic placement: base height, roll, pitch (yaw kept) and the passive
        joints such that every wheel just touches the terrain (sinkage 0).

        Least squares (``scipy.optimize.least_squares``, bounded by the joint
        limits) on the signed sinkages (nw,) m of ``wheel_contacts`` at the
        forward kinematics, plus weak regularisation rows (1e-3 m/rad) towards
        the start pose, which keep the problem well posed when the wheels do
        not determine every unknown.  Starts from ``st0`` (body on the
        least-squares terrain plane, joints at zero); returns a new state, or
        ``st0`` itself when the solution is not finite.
        """
        from scipy.optimize import least_squares
        from terrasim_ros.core.spatial import quat_from_rpy, rpy_from_matrix
        m = self.model
        pidx, plo, phi = self._passive_coordinates()
        roll0, pitch0, yaw0 = (float(a) for a in rpy_from_matrix(quat_to_matrix(st0.base_quaternion)))
        x0 = np.concatenate([[st0.base_position[2], roll0, pitch0], st0.q[pidx]])
        lo = np.concatenate([[-np.inf, roll0 - 1.0, pitch0 - 1.0], plo])
        hi = np.concatenate([[np.inf, roll0 + 1.0, pitch0 + 1.0], phi])
        x0 = np.clip(x0, lo, hi)
        reg = 1e-3

        def state(x):
            st = st0.copy()
            st.base_position[2] = x[0]
            st.base_quaternion = quat_from_rpy(x[1], x[2], yaw0)
            st.q[pidx] = x[3:]
            return st

        def residual(x):
            kin = _dyn.forward_kinematics(m, state(x))
            con = wheel_contacts(self.terrain, centres=kin.wheel_centres,
                                 headings=kin.wheel_headings, radius=self._r)
            return np.concatenate([con.sinkage, reg * (x[1:] - x0[1:])])

        if not np.all(np.isfinite(residual(x0))):
            return st0
        sol = least_squares(residual, x0, bounds=(lo, hi), method='trf', x_scale=1.0,
                            diff_step=1e-7, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=200)
        if not np.all(np.isfinite(sol.x)):
            return st0
        return state(sol.x)

    # ------------------------------------------------------------ one step
    def _soil(self, z_eff, v_c, spin, w_bar):
        """Travel-frame motion (nw rows) and the paper's forces at the sinkages
        ``z_eff`` (2 nw rows: nominal and perturbed sinkage).

        The forces use the *transient* slip and skid (relaxed toward the
        instantaneous ones over the contact-patch length, see
        ``_engine_kernels.commit_kernel``).
        Returns ``(motion, forces, tangential_forces)``: while the pre-slip state
        differs from the transient one (static-friction hand-over) the
        tangential outputs come from a second evaluation at the pre-slip state,
        the normal force (slip-sinkage) always from the transient slip.
        """
        geom = self._geom2
        mot = _tm.wheel_motion(v_contact=v_c, omega=spin, radius=self._rs,
                               speed_epsilon=SLIP_SPEED_EPSILON)
        idx = self._idx2
        b_eff = self._skid_eff[idx]
        f = _tm.wheel_soil_forces(sinkage=z_eff, slip=self._slip_eff[idx], skid=b_eff,
                                  soil=self.soil, mean_normal_force=w_bar,
                                  direction=self._dir_eff[idx], **geom)
        ft = f
        if self._split:
            ft = _tm.wheel_soil_forces(sinkage=z_eff, slip=self._slip_t[idx], skid=b_eff,
                                       soil=self.soil, mean_normal_force=w_bar,
                                       direction=self._dir_t[idx], **geom)
        return mot, f, ft

    def _preslip(self, info) -> None:
        """Blend the transient slip/direction of the wheels held by static friction
        (blend weight ``w < 1``) toward the pre-slip ``s*`` with
        ``sign(T) lam F_DP(s*, +1) = T``, ``T`` the held tangential force (N):
        one clipped Newton step per engine step (finite-difference slope)."""
        w = info['wgt']
        held = (w < 1.0) & (info['z_eff'] > 0.0) & (info['fn'] > 0.0)
        if not held.any():
            return
        nw = self.nw
        target = info['stick_raw'][:, 0]
        sgn = np.where(target >= 0.0, 1.0, -1.0)
        lam = info['lam']
        s0 = np.clip(self._slip_t, -0.9, 0.9)
        ds = 1e-3
        z2 = np.concatenate([info['z_eff'], info['z_eff']])
        sl2 = np.concatenate([s0, s0 + ds])
        sk2 = np.concatenate([self._skid_eff, self._skid_eff])
        g2 = self._geom2
        f = _tm.wheel_soil_forces(sinkage=z2, slip=sl2, skid=sk2, soil=self.soil,
                                  mean_normal_force=self._w_bar,
                                  direction=np.ones(2 * nw), **g2)
        dp0 = lam * f.drawbar_pull[:nw]
        slope = (lam * f.drawbar_pull[nw:] - dp0) / ds
        # Newton toward lam F_DP(s*) = |T| on the rising branch; past the peak of
        # F_DP(s) at this sinkage (slope <= 0) step back toward the peak
        step = np.where(slope > 1e-6, (np.abs(target) - dp0) / np.where(slope > 1e-6, slope, 1.0),
                        -0.05)
        s_star = np.clip(s0 + np.clip(step, -0.1, 0.1), -0.9, 0.9)
        h = np.where(held, 1.0 - w, 0.0)
        self._slip_t = h * s_star + (1.0 - h) * self._slip_t
        self._dir_t = h * sgn + (1.0 - h) * self._dir_t
        self._split = True

    def _evaluate(self, st, *, update: bool):
        """Everything acting on the rover in state ``st``: a dict of the step's
        quantities, the generalized forces and the implicit-integration terms."""
        m = self.model
        nw = self.nw
        kin = self._dynamics.kinematics(st)
        con = wheel_contacts(self.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                             radius=self._r)
        frame = con.frame
        z = con.sinkage
        sc = self._soilc
        z_max = sc.z_max
        # contact-frame wheel velocities, spin rates, and the sinkages of the
        # force evaluation: the paper's forces depend on the sinkage and the
        # engine's slip states only, so one evaluation at z_eff and one at the
        # perturbed sinkage serve the nominal and the five perturbed row sets of
        # the finite-difference Jacobians (velocity perturbations act through
        # the plastic damping and the static friction, in the kernel)
        v_c = np.empty((nw, 3))
        spin = np.empty(nw)
        axles = np.empty((nw, 3))
        z2 = np.empty(2 * nw)
        _ek.contact_motion_kernel(kin.wheel_velocities, kin.wheel_angular_velocities,
                                  kin.wheel_rotations, frame, z, z_max, _DZ, v_c, spin, axles, z2)
        z_eff = z2[:nw]
        mot, f, ft = self._soil(z2, v_c, spin, self._w_bar)
        J = self._dynamics.wheel_jacobians()                  # (nw, 6, nv)
        if not J.flags.c_contiguous:
            J = np.ascontiguousarray(J)
        nv = m.nv
        wc = np.empty((nw, 6))
        ww = np.empty((nw, 6))
        parts = np.empty((4, nw))
        aux = np.empty((3, nw))
        flags = np.empty((2, nw), dtype=np.bool_)
        stick = np.empty((nw, 2))
        U = np.empty((nw, 4, nv))
        self._C = np.empty((nv, nv))
        self._Kg = np.empty((nv, nv))
        nJ = np.empty((nw, nv))
        Kw = np.empty((nw, nv))
        _ek.soil_terms_kernel(v_c, spin, z, frame, J, axles, f.normal, ft.drawbar_pull, ft.side,
                              ft.resistance_moment, ft.overturning_moment, ft.steering_moment,
                              f.theta1, z_max, sc.f_max,
                              sc.anchor, self._fn_prev, self._r, self._width, sc.wheel_mass,
                              self._prm, wc, ww, parts, aux, flags, stick, U, self._C,
                              self._Kg, nJ, Kw)
        fdp, fs, fn, mr = parts
        lam, wgt, speed = aux
        # actuators (wheel and steering joints are independent coordinates, so
        # their full joint rates are qdot entries; passive joints get no torque)
        w_rel = st.qdot[self._wheel_red]
        tau_w, damp_w = self._motors.torque(self._cmd_w, w_rel, update=update)
        tau = np.zeros(m.nq)
        tau[self._wheel_red] = tau_w
        if self.ns:
            tau_s, stiff_s, damp_s = self._servos.torque(self._cmd_s, st.q[self._steer_red],
                                                         st.qdot[self._steer_red], update=update)
            tau[self._steer_red] = tau_s
        else:
            tau_s = stiff_s = damp_s = self._empty
        # external force at the base centre of mass
        bw = np.zeros(6)
        if self._f_ext.any():
            lever = kin.base_com - st.base_position
            bw[:3] = self._f_ext
            bw[3:] = np.cross(lever, self._f_ext)
        info = dict(kin=kin, con=con, wc=wc, ww=ww, slip=self._slip_eff.copy(),
                    skid=self._skid_eff.copy(), slip_inst=mot.slip, skid_inst=mot.skid,
                    dir_inst=mot.direction, speed=speed, fn_load=f.normal[:nw],
                    fn=fn, fdp=fdp, fs=fs, mr=mr, z=z, z_eff=z_eff, v_c=v_c, tau_w=tau_w,
                    tau_s=tau_s, w_rel=w_rel, clamped=f.clamped[:nw],
                    loading=flags[0], released=flags[1], wgt=wgt, lam=lam, stick_raw=stick,
                    U=U, nJ=nJ, Jn=nJ, Kw=Kw, J=J)
        D = np.zeros(nv)
        K = np.zeros(nv)
        D[self._wheel_dof] = damp_w + _SETTLE_BRAKE if self._settling else damp_w
        if self.ns:
            D[self._steer_dof] = damp_s
            K[self._steer_dof] = stiff_s
        return info, tau, bw, D, K

    def _fail(self, cause: str):
        raise SimulationError(self._steps + 1, self._time, cause)

    def _advance(self, *, settling: bool = False) -> None:
        m = self.model
        st = self._state
        dt = self.dt
        motors_i = self._motors.integral.copy()
        servo_ref = self._servos.reference.copy()
        try:
            info, tau, bw, D, K = self._evaluate(st, update=True)
            z = info['z']
            if (z >= self._r).any():
                k = int(np.flatnonzero(z >= self._r)[0])
                self._fail(f'sinkage {z[k]:.4g} m of {m.wheels[k].name} reaches the wheel radius '
                           f'{self._r[k]:.4g} m')
            ww = info['ww']
            if not math.isfinite(float(ww.sum()) + float(tau.sum())):
                self._fail('non-finite wheel-soil wrench or actuator torque')
            nv = m.nv
            fgen = np.empty(nv)
            terms = getattr(self._dynamics, '_terms', None) if self._fast_terms else None
            if terms is not None:
                # one-pass dynamics: f = N + J^T N_ae - E assembled in the kernel
                H, E, J = terms.mass_matrix, terms.bias_forces, info['J']
                has_f = True
            else:
                try:
                    H, f0 = self._dynamics.mass_and_forces(tau, bw, ww)
                except (_dyn.DynamicsError, ValueError) as exc:
                    self._fail(f'dynamics failed: {exc}')
                fgen[:] = f0
                E, J = fgen, info['J']
                has_f = False
            # linearly implicit (semi-implicit) Euler with the soil's C and K and
            # the actuator/soil derivatives on the diagonal of the joint block
            v = st.phidot
            A = np.empty((nv, nv))
            Kt = np.empty((nv, nv))
            v_new = np.empty(nv)
            if _ek.implicit_kernel(H, self._C, self._Kg, E, tau, bw, ww, J, K, D, v, dt, has_f,
                                   fgen, A, Kt, v_new):
                # singular or non-finite system: numpy's solver decides (as before)
                v_new = v + np.linalg.solve(A, dt * (fgen - dt * (Kt @ v)))
            # plastic soil, loading -> unloading within the step: a wheel evaluated
            # on the loading branch whose contact point now rises would keep the
            # (large, dynamic) loading force for the whole step and be ejected.
            # Redo the solve with those wheels on the unloading line (stiffness
            # kappa F / z, its damping) instead of the loading-curve tangent.
            loading = info['loading']
            if loading.any():
                rising = loading & ((info['nJ'] @ v_new) > 0.0)
                if rising.any():
                    sc = self._soilc
                    A2, K2 = A.copy(), Kt.copy()
                    for k in np.flatnonzero(rising):
                        ku = sc.kappa * info['fn'][k] / info['z_eff'][k]
                        cu = 2.0 * sc.zeta * math.sqrt(ku * float(sc.wheel_mass[k]))
                        outer = np.outer(info['Jn'][k], info['nJ'][k])
                        dK = ku * outer - np.outer(info['Kw'][k], info['nJ'][k])
                        K2 += dK
                        A2 += dt * dt * dK + dt * cu * outer
                    dv = np.linalg.solve(A2, dt * (fgen - dt * (K2 @ v)))
                    v_new = v + dv
            if settling:
                # torque the wheel motors must hold at rest: the one that zeroes the
                # wheels' generalized force (static balance of each wheel joint)
                self._hold = info['tau_w'] - fgen[self._wheel_dof]
            pos = np.empty(3)
            quat = np.empty(4)
            q = np.empty(m.nq)
            stats = np.empty(4)
            code = _ek.integrate_kernel(st.base_position, st.base_quaternion, st.q, v_new, dt,
                                        self._wheel_dof, self._wheel_speed_limit, pos, quat, q,
                                        stats)
            if code == 1:
                self._fail('non-finite velocities')
            if code == 2:
                self._fail('non-finite positions')
            sp, rate, kw, Rz = (float(x) for x in stats)
            if sp > _MAX_BASE_SPEED:
                self._fail(f'base speed {sp:.4g} m/s exceeds {_MAX_BASE_SPEED} m/s')
            if rate > _MAX_BASE_RATE:
                self._fail(f'base angular rate {rate:.4g} rad/s exceeds {_MAX_BASE_RATE} rad/s')
            if kw >= 0:
                k = int(kw)
                self._fail(f'{m.wheels[k].name} spins at {abs(v_new[self._wheel_dof[k]]):.4g} rad/s, '
                           f'far past its limit {self._max_speed[k]:.4g} rad/s')
            if Rz < 0.0:
                self._fail('base flipped (its z axis points below the horizon)')
        except SimulationError:
            self._motors.integral = motors_i
            self._servos.reference = servo_ref
            raise
        # commit
        con = info['con']
        sc = self._soilc
        self._split = bool(_ek.commit_kernel(
            info['z'], info['z_eff'], info['fn_load'], info['v_c'], info['U'], v_new,
            info['released'], info['speed'], info['slip_inst'], info['skid_inst'],
            info['dir_inst'], self._r, self._prm, sc.z_max, sc.f_max, sc.anchor,
            self._slip_eff, self._skid_eff, self._dir_eff, self._slip_t, self._dir_t,
            int(self._split)))
        # pre-slip: while static friction holds a wheel, its transient slip state
        # tracks the slip at which the paper's drawbar pull carries the held force
        # (the soil under a held wheel is pre-sheared), so the hand-over to the
        # paper's forces is continuous (docs/engine.md)
        self._preslip(info)
        self._fn_prev = np.array(info['fn'])
        self._w_bar = float(self._fn_prev.sum()) / self.nw
        st.base_position = pos
        st.base_quaternion = quat
        st.q = q
        st.base_linear_velocity = v_new[:3]
        st.base_angular_velocity = v_new[3:6]
        st.qdot = v_new[6:]
        self._energy += float(np.sum(np.maximum(info['tau_w'] * info['w_rel'], 0.0))) * dt
        self._steps += 1
        self._time = self._steps * dt
        self._last = info

    def step(self, n: int = 1) -> None:
        """Advance ``n`` (>= 0) steps of ``dt``.  Raises :class:`SimulationError`
        (the state stays at the last good step)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise CommandError(f'step: n must be a non-negative integer, got {n!r}')
        for _ in range(int(n)):
            self._advance()

    # ------------------------------------------------------------ output
    def snapshot(self) -> Snapshot:
        """A frozen :class:`Snapshot` of the current state and the last step's forces."""
        m = self.model
        st = self._state
        info = self._last
        qf = m.coupling @ st.q
        qdf = m.coupling @ st.qdot
        con = info['con']
        tau_full = np.zeros(m.nq_full)
        tau_full[self._wheel_full] = info['tau_w']
        if self.ns:
            tau_full[self._steer_full] = info['tau_s']
        return Snapshot(
            time=float(self._time), step=int(self._steps),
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
            theta_cr=_frozen(con.theta_cr), plastic_sinkage=_frozen(self._soilc.z_max),
            wheel_speeds=_frozen(qdf[self._wheel_full]), motor_torques=_frozen(info['tau_w']),
            commanded_wheel_speeds=_frozen(self._cmd_w), commanded_steering=_frozen(self._cmd_s),
            steering_names=tuple(m.steering_names), steering_torques=_frozen(info['tau_s']),
            external_force=_frozen(self._f_ext), energy_used=float(self._energy))
