"""The simulation engine: a rover driving on deformable rough terrain.

``Simulator(rover, soil, terrain, *, dt=DEFAULT_DT)`` owns the immutable
description (``RoverModel``, ``Soil``, ``DEM``) and a mutable state, and
advances it by a fixed step.  See docs/engine.md for the scheme, the
regularisation near rest, the plastic soil model and the step-size study.

The engine's rooms (docs/architecture.md):

* this module -- the public :class:`Simulator` (commands, reset, terrain
  and soil change, stepping);
* :mod:`~terrasim_ros.core.substeps` -- one step with its substep retries
  (save, restore, the overshoot check);
* :mod:`~terrasim_ros.core.snapshot` -- the frozen :class:`Snapshot`;
* :mod:`~terrasim_ros.core.inject` -- installing a state (``set_state``);
* :mod:`~terrasim_ros.core.step` -- one implicit step as named stages
  (contact, soil forces, dynamics terms, implicit solve, integration, guards,
  commit);
* :mod:`~terrasim_ros.core.soilcontact` -- the soil-contact laws (plastic
  rut memory, static friction, rest blend);
* :mod:`~terrasim_ros.core.setdown` -- placing the rover at rest on the terrain;
* :mod:`~terrasim_ros.core.commands` -- body twist -> wheel speeds through
  ``r_s``, and the command limits (acceleration, jerk);
* :mod:`~terrasim_ros.core.actuators` -- wheel PI motors with a speed
  governor, steering servos; :mod:`~terrasim_ros.core.mobility` -- what the
  rover is doing (ok, immobilised, sliding, tipped).

A step whose guard fires (non-finite state, sinkage reaching the wheel
radius, speeds far past limits, base flipped) is retried from the same state
in 2, 4, ... substeps; only if the finest retry fails does it raise
:class:`SimulationError`, leaving the previous state in place.

Units: SI (m, s, rad, N, N m, kg); inertial frame = odom, z up; quaternions
``(x, y, z, w)``.
"""
from __future__ import annotations

import copy
import math

import numpy as np

from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import inject as _inject
from terrasim_ros.core import setdown as _setdown
from terrasim_ros.core import snapshot as _snapshot
from terrasim_ros.core import substeps as _substeps
from terrasim_ros.core import step as _step
from terrasim_ros.core import compiled as _compiled
from terrasim_ros.core._engine_dynamics import _PublicDynamics, _TermsDynamics, _pick_dynamics  # noqa: F401
from terrasim_ros.core.actuators import SteeringServos, WheelMotors
from terrasim_ros.core.commands import AxisLimits, TwistLimiter, twist_to_wheels
from terrasim_ros.core.mobility import MobilityMonitor
from terrasim_ros.core.rover import RoverModel, load_rover
from terrasim_ros.core.soil import Soil, load_soil
from terrasim_ros.core.snapshot import Snapshot  # noqa: F401  (re-exported)
from terrasim_ros.core.soilcontact import PlasticSoilContact
from terrasim_ros.core.step import (  # noqa: F401  (re-exported)
    MAX_SUBSTEP_LEVEL, PRESLIP_UNWIND, SINKAGE_SLIP_LENGTH, SLIP_REST_TIME, SLIP_SPEED_EPSILON,
    SimulationError,
    _DV, _DZ, _WHEEL_SPEED_FACTOR)
from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.core.terrain import DEM, terrain_from_spec

__all__ = ['Simulator', 'Snapshot', 'SimulationError', 'CommandError', 'DEFAULT_DT', 'MIN_DT',
           'MAX_DT', 'GRAVITY']

#: Default physics step (s), chosen by the accuracy study in docs/engine.md.
DEFAULT_DT = 0.005
#: Range of steps (s) the engine accepts: random:0 at (0.1 m/s, 0.1 rad/s) fails
#: at dt >= 0.03 s and drifts at 0.02 s (0.142 vs 0.107 m/s converged); below
#: 1e-4 s a set-down alone takes minutes (found by trial, issue 13).
MIN_DT = 1.0e-4
MAX_DT = 0.02
#: Gravity (m/s^2), inertial frame: the default the Simulator applies
#: (that of ``dynamics.GRAVITY``).
GRAVITY = np.array(_dyn.GRAVITY, dtype=float)
GRAVITY.setflags(write=False)

class CommandError(ValueError):
    """A command has the wrong shape or a non-finite element (names it)."""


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
                 gravity=None, settle_time: float = 2.0, compiled: bool = True):
        self.model = _resolve_rover(rover)
        self.soil = _resolve_soil(soil)
        self.terrain = _resolve_terrain(terrain)
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError(f'Simulator: dt must be a number of seconds, got {dt!r}') from None
        if not (math.isfinite(dt) and MIN_DT <= dt <= MAX_DT):
            raise ValueError(f'Simulator: dt must be in [{MIN_DT:g}, {MAX_DT:g}] s (the stable '
                             f'range, docs/engine.md), got {dt!r}')
        self.dt = dt
        self.gravity = np.array(GRAVITY if gravity is None else gravity, dtype=float)
        if self.gravity.shape != (3,) or not np.all(np.isfinite(self.gravity)):
            raise ValueError(f'Simulator: gravity must be 3 finite numbers (m/s^2), got {gravity!r}')
        self.settle_time = float(settle_time)
        #: step through the compiled kernel (core.compiled) where available; False:
        #: the Python stages of core.step only (the reference path)
        self._compiled = bool(compiled)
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
        self._r2 = self._geom2['radius']
        self._width = self._geom['width']
        self._wheel_link = np.array(m.wheel_link_index, dtype=int)
        self._wheel_full = np.array(m.wheel_joint_index, dtype=int)
        self._wheel_red = np.array([_reduced_index(m, int(j), 'wheel') for j in self._wheel_full], dtype=int)
        self._steer_full = np.array([s.joint_index for s in m.steering], dtype=int)
        self._steer_red = np.array([_reduced_index(m, int(j), 'steering') for j in self._steer_full],
                                   dtype=int)
        # joint-limit stops of the passive and steering coordinates (step.joint_stops)
        si, slo, shi = _setdown.passive_coordinates(self, steering=True)
        keep = np.isfinite(slo) | np.isfinite(shi)
        self._stops = (si[keep], slo[keep], shi[keep])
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
        self._g = g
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
                              SLIP_REST_TIME, SLIP_SPEED_EPSILON, PRESLIP_UNWIND], dtype=float)
        # command mapping geometry (base frame, nominal pose)
        self._wheel_xy = np.array(m.wheel_position_nominal, dtype=float)[:, :2]
        self._steer_xy = (np.array(m.steering_position_nominal, dtype=float)[:, :2] if ns
                          else np.zeros((0, 2)))
        self._wheel_steer = np.array(m.wheel_steering_index, dtype=int)
        kin0 = _dyn.forward_kinematics(m, _dyn.state_at_rest(m))
        self._steer_sign = np.array([1.0 if kin0.joint_axes[j + 1][2] >= 0 else -1.0
                                     for j in self._steer_full]) if ns else np.zeros(0)
        # commands: body-twist limiter (rover file's command_limits), raw/twist mode
        lim = m.command_limits or {}
        self._limiter = TwistLimiter(lim.get('linear', AxisLimits()), lim.get('angular', AxisLimits()), dt)
        self._twist_mode = None
        self._raw_steering = False
        self._heading = np.zeros(2)
        self._retries = 0
        self._retry_cause = ''
        self._mobility = MobilityMonitor(dt)
        self._cmd_w = np.zeros(nw)
        self._cmd_s = np.zeros(ns)
        self._f_ext = np.zeros(3)
        self._fn_prev = np.full(nw, self._weight / nw)
        self._w_bar = float(self._fn_prev.sum()) / nw
        self._empty = np.zeros(0)
        self._slip_eff = np.zeros(nw)
        self._slip_z = np.zeros(nw)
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
        self._twist_mode = None

    def set_steering(self, angles) -> None:
        """Command steering angles (ns,) rad (clipped to the joint limits by the servos)."""
        self._cmd_s = _vector('set_steering', angles, self.ns)
        self._raw_steering = True

    def set_external_force(self, force) -> None:
        """External force (3,) N on the body (inertial frame, applied at the base centre of mass)."""
        self._f_ext = _vector('set_external_force', force, 3)

    def set_body_twist(self, vx: float, wz: float) -> None:
        """Command a body twist: forward speed ``vx`` (m/s), yaw rate ``wz`` (rad/s).

        The twist passes the rover's command limits (velocity, acceleration,
        jerk; :meth:`set_command_limits`, default: the rover file's
        ``command_limits``) once per step and is mapped to wheel speeds and
        steering angles through the zero-slip rolling radius ``r_s``
        (:func:`commands.twist_to_wheels`): at zero slip the rover drives at
        the commanded speed.  :meth:`set_wheel_speeds` / :meth:`set_steering`
        bypass the limits.
        """
        v = _vector('set_body_twist', [vx, wz], 2)
        if self._twist_mode is None:
            # from raw wheel commands (or rest): ramp from the twist the wheels turn at
            self._limiter.reset(self._wheel_twist())
        self._limiter.set_target(float(v[0]), float(v[1]))
        self._twist_mode = True
        self._apply_twist(self._limiter.value)

    def wheel_commands_for_twist(self, vx: float, wz: float):
        """``(wheel speeds (nw,) rad/s, steering angles (ns,) rad)`` that drive the body
        twist ``(vx m/s, wz rad/s)`` at zero slip, unlimited (what
        :meth:`set_body_twist` commands once its ramp has arrived): for raw
        :meth:`set_wheel_speeds` / :meth:`set_steering` commands."""
        v = _vector('wheel_commands_for_twist', [vx, wz], 2)
        return twist_to_wheels(float(v[0]), float(v[1]), wheel_xy=self._wheel_xy,
                               rolling_radius=self._rs, drive=self.model.drive,
                               steer_xy=self._steer_xy, wheel_steer=self._wheel_steer,
                               steer_sign=self._steer_sign)

    def set_command_limits(self, linear: AxisLimits = None, angular: AxisLimits = None) -> None:
        """Replace the body-twist limits (``commands.AxisLimits`` per axis; ``None`` keeps
        that axis's limits).  The ramp carries on from its current value."""
        lin = self._limiter.linear if linear is None else linear
        ang = self._limiter.angular if angular is None else angular
        if not (isinstance(lin, AxisLimits) and isinstance(ang, AxisLimits)):
            raise CommandError('set_command_limits: linear and angular must be AxisLimits')
        old = self._limiter
        self._limiter = TwistLimiter(lin, ang, self.dt)
        self._limiter.value, self._limiter.rate = old.value, old.rate
        self._limiter.set_target(*old.target)

    @property
    def command_limits(self) -> dict:
        """``{'linear': AxisLimits, 'angular': AxisLimits}`` in force."""
        return {'linear': self._limiter.linear, 'angular': self._limiter.angular}

    @property
    def commanded_twist(self) -> np.ndarray:
        """The limited body twist ``(vx m/s, wz rad/s)`` driving the wheels now
        (zeros under raw wheel commands)."""
        return self._limiter.value.copy() if self._twist_mode else np.zeros(2)

    def _wheel_twist(self) -> np.ndarray:
        """The body twist ``(vx m/s, wz rad/s)`` whose zero-slip wheel speeds best fit
        the wheels' joint rates (least squares of ``r_s w_i = vx - wz y_i``): where a
        ramp starts when body-twist commands take over, so the wheel commands do
        not jump."""
        w = self._state.qdot[self._wheel_red] * self._rs
        if self.model.drive == 'explicit_steering' or np.ptp(self._wheel_xy[:, 1]) < 1e-9:
            return np.array([float(np.mean(w)), 0.0])
        A = np.stack([np.ones(self.nw), -self._wheel_xy[:, 1]], axis=1)
        return np.linalg.lstsq(A, w, rcond=None)[0]

    def _apply_twist(self, tw) -> None:
        # steered wheels point for the ramp's target (held through a stop), and
        # roll at the ramped twist's hub speed along that heading
        tgt = self._limiter.target
        if np.any(tgt != 0.0):
            self._heading = tgt.copy()
        elif np.any(tw != 0.0):
            self._heading = np.array(tw, dtype=float)
        self._cmd_w, cmd_s = twist_to_wheels(
            float(tw[0]), float(tw[1]), wheel_xy=self._wheel_xy, rolling_radius=self._rs,
            drive=self.model.drive, steer_xy=self._steer_xy, wheel_steer=self._wheel_steer,
            steer_sign=self._steer_sign, heading_twist=self._heading)
        if not self._raw_steering:
            self._cmd_s = cmd_s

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
        self._limiter.reset()
        self._twist_mode = None
        self._raw_steering = False
        self._heading = np.zeros(2)
        self._mobility.reset()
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

    def set_soil(self, soil) -> None:
        """Replace the soil (``Soil`` or a name/path for ``load_soil``) at a step boundary.

        The rover, its state, time, commands and the soil memory under the
        wheels (rut depth and load, static-friction anchors, slip states)
        carry on; the soil-contact parameters that derive from the soil
        (friction, cohesion, shear moduli) and the paper's forces from the next
        step on are the new soil's.  Bad input raises and changes nothing.
        """
        new = _resolve_soil(soil)
        old = self._soilc
        sc = PlasticSoilContact(radius=old.radius, wheel_mass=old.wheel_mass,
                                friction=math.tan(new.friction_angle), cohesion=float(new.cohesion),
                                width=old.width, shear_modulus=(float(new.k), float(new.k_y)),
                                kappa=old.kappa, zeta=old.zeta, v_eps=old.v_eps,
                                zeta_stick=old.zeta_stick)
        sc.z_max, sc.f_max, sc.anchor = old.z_max.copy(), old.f_max.copy(), old.anchor.copy()
        prm = self._prm.copy()
        prm[4:8] = (sc.cohesion, sc.friction, sc._inv_k[0], sc._inv_k[1])
        saved = (self.soil, self._soilc, self._prm, self._last)
        self.soil, self._soilc, self._prm = new, sc, prm
        try:
            self._last = self._evaluate(self._state, update=False)[0]
        except BaseException:
            self.soil, self._soilc, self._prm, self._last = saved
            raise

    # ------------------------------------------------------------ stages
    def _set_down(self, x: float, y: float, yaw: float) -> None:
        _setdown.set_down(self, x, y, yaw)

    def _evaluate(self, st, *, update: bool):
        return _step.evaluate(self, st, update=update)

    def _advance(self, *, settling: bool = False, count: bool = True) -> None:
        _step.advance(self, settling=settling, count=count)

    # ------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` (>= 0) steps of ``dt``.

        A step whose guard fires is retried from the same state in 2, 4, ...
        substeps (down to ``dt / 2**MAX_SUBSTEP_LEVEL``; counted in
        :attr:`substep_retries`).  Only if the finest retry fails too does it
        raise :class:`SimulationError` (naming the step and the cause; the
        state stays at the last good step)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise CommandError(f'step: n must be a non-negative integer, got {n!r}')
        n = int(n)
        while n > 0:
            if _compiled.available(self):
                # one compiled call for the run; a step it does not commit (guard,
                # overshoot) is taken below by the reference path (retries, errors)
                done, code = _compiled.run(self, n)
                n -= done
                if not code:
                    continue
            self._step_once()
            n -= 1

    @property
    def substep_retries(self) -> int:
        """Steps since construction that needed substeps (guard fired at dt)."""
        return self._retries

    @property
    def last_retry(self) -> str:
        """Cause of the last guard that a substep retry recovered from ('' if none)."""
        return self._retry_cause

    def _step_once(self) -> None:
        _substeps.step_once(self)

    # ------------------------------------------------------------ output
    def snapshot(self) -> Snapshot:
        """A frozen :class:`Snapshot` of the current state and the last step's forces."""
        return _snapshot.take(self)

    # ------------------------------------------------------------ state injection
    def set_state(self, state: _dyn.RoverState, *, plastic_sinkage=None, wheel_torques=None,
                  slip=None, skid=None, friction_anchor=None) -> None:
        """Install a rover state (e.g. from telemetry) at a step boundary (issue 9).

        ``state``: a :class:`RoverState` (base pose, inertial twist, reduced
        ``q``/``qdot``), finite; the quaternion is normalised.  Time, step
        count, energy and commands carry on; set the commands that act from
        now on *before* calling this.  The hidden states are made consistent:

        * steering servo references at the current steering angles;
        * wheel-motor integrators such that, at the current command and wheel
          speed, each motor gives ``wheel_torques`` (nw,) N m (e.g. the
          JointState effort; default 0 = the integrators zeroed);
        * soil memory ``z_max`` = ``plastic_sinkage`` (nw,) m (default: the
          geometric sinkage of this state, i.e. on the loading curve), ``F_max``
          the loading-curve normal force there; static-friction anchors
          ``friction_anchor`` (nw, 2) m (``Snapshot.friction_anchor``; default: released);
        * transient slip/skid = ``slip``/``skid`` (nw,) (default: the
          instantaneous values of this state), travel direction from the motion;
        * the mean normal force from this state's contact forces.

        Bad input raises :class:`CommandError` and changes nothing.
        """
        _inject.set_state(self, state, plastic_sinkage=plastic_sinkage,
                          wheel_torques=wheel_torques, slip=slip, skid=skid,
                          friction_anchor=friction_anchor)
