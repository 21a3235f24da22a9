"""The engine's per-step dynamics quantities, from the public API of ``dynamics.py``.

``pick_dynamics(model, gravity)`` returns the one-pass path
(``dynamics.dynamics_terms``: kinematics, H, E and the wheel Jacobians from
one compiled kinematics pass) when it reproduces the separate public
functions on a seeded test state, else those functions (the reference path).
"""
from __future__ import annotations

import numpy as np

from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core.rover import RoverModel

__all__ = ['pick_dynamics']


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


def pick_dynamics(model: RoverModel, gravity: np.ndarray) -> _PublicDynamics:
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



_pick_dynamics = pick_dynamics
