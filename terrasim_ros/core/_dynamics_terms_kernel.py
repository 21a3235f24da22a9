"""One compiled call for ``dynamics.dynamics_terms``: kinematics, H, E, wheel Jacobians.

Chains the kernels of ``_dynamics_kernels`` (forward kinematics, spatial
inertias, CRBA, RNE at zero acceleration without external force, Jacobians)
in one numba call (one dispatch instead of five, no intermediate Python),
then projects on the reduced coordinates (``Gb^T H_full Gb``, ``Gb^T E``)
and gathers the wheel quantities.  Without numba it runs as plain Python
(same numbers).  See ``dynamics.dynamics_terms`` for the contract.
"""
from __future__ import annotations

import numpy as np

from terrasim_ros.core import _dynamics_kernels as _dk
from terrasim_ros.core._numba import HAVE_NUMBA, jit
from terrasim_ros.core._numba import drop_stale_cache as _drop_stale_cache
from terrasim_ros.core import _step_layout
from terrasim_ros.core._step_layout import terms_size, terms_views

# the terms kernel inlines _dynamics_kernels and _step_layout: a change there must recompile it
_drop_stale_cache(__file__, [_dk.__file__, _step_layout.__file__])

__all__ = ['HAVE_NUMBA', 'terms_kernel', 'terms_into']

_fk = _dk.fk_kernel
_spatial = _dk.spatial_kernel
_crba = _dk.crba_kernel
_rne = _dk.rne_kernel
_jac = _dk.jacobian_kernel


@jit
def terms_kernel(parent, jtype, orot, opos, axis, mass, com, inertia, G, wl, par, mount, wjf,
                 pos, quat, q, v0, w0, qd, g):
    """Returns (R, P, Z, W, V, COM, H, E, J, wheel_rot, wheel_centres,
    wheel_vel, wheel_omega, wheel_spin); shapes as in ``dynamics.Kinematics``
    and ``dynamics.DynamicsTerms`` (fresh arrays)."""
    nb = parent.shape[0]
    nqf = G.shape[0]
    nq = G.shape[1]
    nw = wl.shape[0]
    ws = terms_views(np.zeros(terms_size(nb, nqf, nq, nw)), 0, nb, nqf, nq, nw)[0]
    return terms_into(parent, jtype, orot, opos, axis, mass, com, inertia, G, wl, par, mount,
                      wjf, pos, quat, q, v0, w0, qd, g, ws)


@jit
def terms_into(parent, jtype, orot, opos, axis, mass, com, inertia, G, wl, par, mount, wjf,
               pos, quat, q, v0, w0, qd, g, ws):
    """:func:`terms_kernel` into the arrays of ``ws`` (``_step_layout.terms_views``):
    returns views of them (overwritten by the next call with the same ``ws``)."""
    (qf, qdf, R, P, Z, W, V, S, M, Ic, Hf, bias, T, H, E, COM, wc, wv, wo, wrot, spin, J,
     zero6, zeroq, zerof) = ws
    nb = parent.shape[0]
    nqf = G.shape[0]
    nq = G.shape[1]
    nf = 6 + nqf
    nv = 6 + nq
    nw = wl.shape[0]
    for i in range(nqf):
        a = 0.0
        b = 0.0
        for j in range(nq):
            a += G[i, j] * q[j]
            b += G[i, j] * qd[j]
        qf[i] = a
        qdf[i] = b
    _fk(parent, jtype, orot, opos, axis, pos, quat, qf, v0, w0, qdf, R, P, Z, W, V)
    _spatial(jtype, mass, com, inertia, R, P, Z, S, M)
    _crba(parent, S, M, Ic, Hf)
    _rne(parent, S, M, P, V, W, qdf, zero6, zeroq, g, zerof, bias)
    # Gb = blockdiag(I6, G): H = Gb^T Hf Gb, E = Gb^T bias; T = Hf Gb
    for i in range(nf):
        for c in range(6):
            T[i, c] = Hf[i, c]
        for c in range(nq):
            a = 0.0
            for k in range(nqf):
                a += Hf[i, 6 + k] * G[k, c]
            T[i, 6 + c] = a
    for r in range(6):
        for c in range(nv):
            H[r, c] = T[r, c]
        E[r] = bias[r]
    for r in range(nq):
        for c in range(nv):
            a = 0.0
            for k in range(nqf):
                a += G[k, r] * T[6 + k, c]
            H[6 + r, c] = a
        a = 0.0
        for k in range(nqf):
            a += G[k, r] * bias[6 + k]
        E[6 + r] = a
    for i in range(nb):
        for r in range(3):
            COM[i, r] = P[i, r] + R[i, r, 0] * com[i, 0] + R[i, r, 1] * com[i, 1] + R[i, r, 2] * com[i, 2]
    for k in range(nw):
        b = wl[k]
        p = par[k]
        for r in range(3):
            wc[k, r] = P[b, r]
            wv[k, r] = V[b, r]
            wo[k, r] = W[b, r]
            for c in range(3):
                wrot[k, r, c] = (R[p, r, 0] * mount[k, 0, c] + R[p, r, 1] * mount[k, 1, c]
                                 + R[p, r, 2] * mount[k, 2, c])
        spin[k] = qdf[wjf[k]]
    _jac(parent, jtype, P, Z, G, wl, wc, J)
    return R, P, Z, W, V, COM, H, E, J, wrot, wc, wv, wo, spin
