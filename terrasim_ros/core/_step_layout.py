"""Argument layout of the compiled step: flat arrays in, the kernels' arrays out as views.

A numba call pays for every array it unboxes (~0.2 us each), and the
compiled step needs about a hundred (model, terrain, actuators, state,
last-step fields), so ``core.compiled`` packs them into a few flat arrays
and the compiled entry points (``_step_kernel.run_steps`` / ``run_batch`` /
``settle_steps``) take them apart here, as views (no copies, no
allocation).  The same functions, uncompiled (``.py_func``), give
``core.compiled`` the same views in Python: one definition of each layout.

* **Description** ``(df, di)`` and the terrain heights (as they are):
  float64 data ``df`` and int64 ``di`` =
  ``[nw, ns, nq, nv, nx, ny, explicit, n_items]``, then per item ``(offset,
  d0, d1, d2)`` (float items index ``df``, int items ``di``), then the int
  data.  :func:`unpack` returns the tuples ``(mc, tc, gc, mot, srv, lim, cm,
  kc, ix, fx)`` of ``core.compiled._pack``; :data:`SPEC` lists the items'
  kinds and ranks in order.
* **State** ``S`` (:func:`state_size`,): see :func:`state_views`.
* **Last-step buffer** ``B`` (:func:`buffer_size`,): see :func:`buffer_views`.
* **Workspace** ``(wf, wb)`` (float64, bool): :func:`workspace`, every scratch
  array of one step as views, allocated once per simulator (per thread in a
  batch) instead of ~150 arrays per step; :func:`terms_views` is the part the
  dynamics terms write (``_dynamics_terms_kernel.terms_into``).

Units SI.
"""
from __future__ import annotations


from terrasim_ros.core._numba import jit as _jit

__all__ = ['SPEC', 'HEADER', 'unpack', 'state_views', 'state_size', 'buffer_views',
           'buffer_size', 'workspace', 'terms_views', 'terms_size']

#: Kind and rank of the description items, in order ('f' float64, 'i' int64):
#: mc (14), tc (grid; the heights are an argument of their own), gc (16), mot (5),
#: srv (6), lim (4), cm (4), kc, ix (5), fx (3).
SPEC = ('i1 i1 f3 f2 f2 f1 f2 f3 f2 i1 i1 f3 i1 f1 '
        'f1 '
        'f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 f1 '
        'f1 f1 f1 f1 f1 '
        'f1 f1 f1 f1 f1 f1 '
        'f1 f1 f1 f1 '
        'f2 f2 i1 f1 '
        'f1 '
        'i1 i1 i1 i1 i1 '
        'f1 f1 f1').split()

#: Length of the fixed head of ``di``.
HEADER = 8


@_jit
def _f1(df, di, k):
    h = HEADER + 4 * k
    o = di[h]
    return df[o:o + di[h + 1]]


@_jit
def _f2(df, di, k):
    h = HEADER + 4 * k
    o = di[h]
    a = di[h + 1]
    b = di[h + 2]
    return df[o:o + a * b].reshape((a, b))


@_jit
def _f3(df, di, k):
    h = HEADER + 4 * k
    o = di[h]
    a = di[h + 1]
    b = di[h + 2]
    c = di[h + 3]
    return df[o:o + a * b * c].reshape((a, b, c))


@_jit
def _i1(di, k):
    h = HEADER + 4 * k
    o = di[h]
    return di[o:o + di[h + 1]]


@_jit
def unpack(df, di, heights):
    """The description tuples ``(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx)`` as views
    of ``(df, di)`` (layout: module docstring and :data:`SPEC`); ``heights``: the
    terrain's flat height grid (passed as it is: shared, read-only, maybe large)."""
    mc = (_i1(di, 0), _i1(di, 1), _f3(df, di, 2), _f2(df, di, 3), _f2(df, di, 4),
          _f1(df, di, 5), _f2(df, di, 6), _f3(df, di, 7), _f2(df, di, 8), _i1(di, 9),
          _i1(di, 10), _f3(df, di, 11), _i1(di, 12), _f1(df, di, 13))
    tc = (heights, di[4], di[5], _f1(df, di, 14))
    g2 = (_f1(df, di, 18), _f1(df, di, 19), _f1(df, di, 20), _f1(df, di, 21), _f1(df, di, 22))
    TM = (_f1(df, di, 26), _f1(df, di, 27), _f1(df, di, 28), _f1(df, di, 29), _f1(df, di, 30))
    gc = (_f1(df, di, 15), _f1(df, di, 16), _f1(df, di, 17), g2, _f1(df, di, 23),
          _f1(df, di, 24), _f1(df, di, 25), TM)
    mot = (_f1(df, di, 31), _f1(df, di, 32), _f1(df, di, 33), _f1(df, di, 34), _f1(df, di, 35))
    srv = (_f1(df, di, 36), _f1(df, di, 37), _f1(df, di, 38), _f1(df, di, 39), _f1(df, di, 40),
           _f1(df, di, 41))
    lim = (_f1(df, di, 42), _f1(df, di, 43), _f1(df, di, 44), _f1(df, di, 45))
    cm = (_f2(df, di, 46), _f2(df, di, 47), _i1(di, 48), _f1(df, di, 49), di[6] != 0)
    kc = _f1(df, di, 50)
    ix = (_i1(di, 51), _i1(di, 52), _i1(di, 53), _i1(di, 54), _i1(di, 55))
    fx = (_f1(df, di, 56), _f1(df, di, 57), _f1(df, di, 58))
    return mc, tc, gc, mot, srv, lim, cm, kc, ix, fx


@_jit
def state_size(nw, ns, nq, nv):
    """Length of the state vector ``S``."""
    return 28 + nq + nv + 12 * nw + 2 * ns


@_jit
def state_views(S, nw, ns, nq, nv):
    """The mutable state as views of ``S``: ``(pos (3,), quat (4,) xyzw, q (nq,), v (nv,),
    motor integrals (nw,), servo references (ns,), z_max, f_max (nw,), anchor (nw, 2),
    slip_eff, skid_eff, dir_eff, slip_t, dir_t, slip_z (nw,), sc (10,), cmd_w (nw,),
    cmd_s (ns,), lstate (8,), f_ext (3,))`` (``_step_kernel.step_once`` names them)."""
    o = 7 + nq
    pos = S[0:3]
    quat = S[3:7]
    q = S[7:o]
    v = S[o:o + nv]
    o += nv
    integral = S[o:o + nw]
    o += nw
    sref = S[o:o + ns]
    o += ns
    zmax = S[o:o + nw]
    fmax = S[o + nw:o + 2 * nw]
    anchor = S[o + 2 * nw:o + 4 * nw].reshape((nw, 2))
    o += 4 * nw
    slip_eff = S[o:o + nw]
    skid_eff = S[o + nw:o + 2 * nw]
    dir_eff = S[o + 2 * nw:o + 3 * nw]
    slip_t = S[o + 3 * nw:o + 4 * nw]
    dir_t = S[o + 4 * nw:o + 5 * nw]
    slip_z = S[o + 5 * nw:o + 6 * nw]
    o += 6 * nw
    sc = S[o:o + 10]
    o += 10
    cmd_w = S[o:o + nw]
    cmd_s = S[o + nw:o + nw + ns]
    o += nw + ns
    lstate = S[o:o + 8]
    f_ext = S[o + 8:o + 11]
    return (pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff,
            slip_t, dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext)


@_jit
def buffer_size(nw, ns, nv):
    """Length of the last-step buffer ``B``."""
    return 38 * nw + 11 * max(nw, ns) + nv * nv


@_jit
def buffer_views(B, nw, ns, nv):
    """The last step's fields as views of ``B``: ``(vec (4, nw), v3 (4, nw, 3), frame
    (nw, 3, 3), inside (nw,) 0/1, w (2, nw, 6), f (11, max(nw, ns)), C (nv, nv))``;
    ``f[0, :nw]`` is also the previous step's normal forces on input."""
    m = max(nw, ns)
    vec = B[0:4 * nw].reshape((4, nw))
    v3 = B[4 * nw:16 * nw].reshape((4, nw, 3))
    frame = B[16 * nw:25 * nw].reshape((nw, 3, 3))
    inside = B[25 * nw:26 * nw]
    w = B[26 * nw:38 * nw].reshape((2, nw, 6))
    f = B[38 * nw:38 * nw + 11 * m].reshape((11, m))
    o = 38 * nw + 11 * m
    C = B[o:o + nv * nv].reshape((nv, nv))
    return vec, v3, frame, inside, w, f, C


@_jit
def _t1(w, o, n):
    return w[o:o + n], o + n


@_jit
def _t2(w, o, a, b):
    return w[o:o + a * b].reshape((a, b)), o + a * b


@_jit
def _t3(w, o, a, b, c):
    return w[o:o + a * b * c].reshape((a, b, c)), o + a * b * c


@_jit
def terms_views(w, o, nb, nqf, nq, nw):
    """The arrays ``_dynamics_terms_kernel.terms_into`` writes, as views of ``w`` from
    offset ``o`` (the last three must be zeros and stay so); returns ``(arrays, end)``."""
    nf = 6 + nqf
    nv = 6 + nq
    qf, o = _t1(w, o, nqf)
    qdf, o = _t1(w, o, nqf)
    R, o = _t3(w, o, nb, 3, 3)
    P, o = _t2(w, o, nb, 3)
    Z, o = _t2(w, o, nb, 3)
    W, o = _t2(w, o, nb, 3)
    V, o = _t2(w, o, nb, 3)
    S, o = _t2(w, o, nb, 6)
    M, o = _t3(w, o, nb, 6, 6)
    Ic, o = _t3(w, o, nb, 6, 6)
    Hf, o = _t2(w, o, nf, nf)
    bias, o = _t1(w, o, nf)
    T, o = _t2(w, o, nf, nv)
    H, o = _t2(w, o, nv, nv)
    E, o = _t1(w, o, nv)
    COM, o = _t2(w, o, nb, 3)
    wc, o = _t2(w, o, nw, 3)
    wv, o = _t2(w, o, nw, 3)
    wo, o = _t2(w, o, nw, 3)
    wrot, o = _t3(w, o, nw, 3, 3)
    spin, o = _t1(w, o, nw)
    J, o = _t3(w, o, nw, 6, nv)
    zero6, o = _t1(w, o, 6)
    zeroq, o = _t1(w, o, nqf)
    zerof, o = _t2(w, o, nb, 6)
    return (qf, qdf, R, P, Z, W, V, S, M, Ic, Hf, bias, T, H, E, COM, wc, wv, wo, wrot, spin, J,
            zero6, zeroq, zerof), o


@_jit
def terms_size(nb, nqf, nq, nw):
    """Length of the ``w`` that :func:`terms_views` takes (from offset 0)."""
    nf = 6 + nqf
    nv = 6 + nq
    return 3 * nqf + 108 * nb + nf * nf + nf + nf * nv + nv * nv + nv + 19 * nw + 6 * nw * nv + 6


@_jit
def workspace(wf, wb, nb, nqf, nq, nw, ns):
    """Every scratch array of one ``step_once`` (grouped as it unpacks them) as views
    of the float64 ``wf`` (zeros at first) and the boolean ``wb``; returns
    ``(arrays, floats used, booleans used)`` (``core.compiled`` sizes them so)."""
    nv = 6 + nq
    n2 = 2 * nw
    o = 0
    b = 0
    cw, o = _t1(wf, o, nw)
    cs, o = _t1(wf, o, ns)
    lv, o = _t1(wf, o, 2)
    lr, o = _t1(wf, o, 2)
    hd, o = _t1(wf, o, 2)
    angs, o = _t1(wf, o, ns)
    tmp, o = _t1(wf, o, ns)
    cmd = (cw, cs, lv, lr, hd, angs, tmp)
    v0, o = _t1(wf, o, 3)
    w0, o = _t1(wf, o, 3)
    qd, o = _t1(wf, o, nq)
    tws, o = terms_views(wf, o, nb, nqf, nq, nw)
    hdg, o = _t2(wf, o, nw, 3)
    vec, o = _t2(wf, o, 4, nw)
    v3, o = _t3(wf, o, 4, nw, 3)
    frame, o = _t3(wf, o, nw, 3, 3)
    inside, b = _t1(wb, b, nw)
    z, o = _t1(wf, o, nw)
    v_c, o = _t2(wf, o, nw, 3)
    spin, o = _t1(wf, o, nw)
    axles, o = _t2(wf, o, nw, 3)
    z2, o = _t1(wf, o, n2)
    mo, o = _t2(wf, o, 4, nw)
    ev = (v0, w0, qd, tws, hdg, vec, v3, frame, inside, z, v_c, spin, axles, z2, mo)
    s2, o = _t1(wf, o, n2)
    b2, o = _t1(wf, o, n2)
    d2, o = _t1(wf, o, n2)
    ss2, o = _t1(wf, o, n2)
    f, o = _t2(wf, o, 9, n2)
    cl, b = _t1(wb, b, n2)
    ftw, o = _t2(wf, o, 9, n2)
    cl2, b = _t1(wb, b, n2)
    wbar, o = _t1(wf, o, 1)
    zz2, o = _t1(wf, o, n2)
    fp, o = _t2(wf, o, 9, n2)
    clp, b = _t1(wb, b, n2)
    fo = (s2, b2, d2, ss2, f, cl, ftw, cl2, wbar, zz2, fp, clp)
    wc, o = _t2(wf, o, nw, 6)
    ww, o = _t2(wf, o, nw, 6)
    parts, o = _t2(wf, o, 4, nw)
    aux, o = _t2(wf, o, 3, nw)
    flags, b = _t2(wb, b, 2, nw)
    stick, o = _t2(wf, o, nw, 2)
    U, o = _t3(wf, o, nw, 4, nv)
    C, o = _t2(wf, o, nv, nv)
    Kg, o = _t2(wf, o, nv, nv)
    nJ, o = _t2(wf, o, nw, nv)
    Kw, o = _t2(wf, o, nw, nv)
    dWc, o = _t3(wf, o, nw, 6, 5)
    W6, o = _t2(wf, o, 6, 6)
    dW, o = _t2(wf, o, 6, 4)
    dWr, o = _t2(wf, o, 6, 4)
    bz, o = _t1(wf, o, 6)
    gw, o = _t1(wf, o, 6)
    dwu, o = _t1(wf, o, 3)
    Ms, o = _t2(wf, o, nv, 4)
    so = (wc, ww, parts, aux, flags, stick, U, C, Kg, nJ, Kw, dWc, W6, dW, dWr, bz, gw, dwu, Ms)
    w_rel, o = _t1(wf, o, nw)
    integ, o = _t1(wf, o, nw)
    tau_w, o = _t1(wf, o, nw)
    damp_w, o = _t1(wf, o, nw)
    tau, o = _t1(wf, o, nq)
    tau_s, o = _t1(wf, o, ns)
    stiff_s, o = _t1(wf, o, ns)
    damp_s, o = _t1(wf, o, ns)
    ref, o = _t1(wf, o, ns)
    bw, o = _t1(wf, o, 6)
    D, o = _t1(wf, o, nv)
    K, o = _t1(wf, o, nv)
    ac = (w_rel, integ, tau_w, damp_w, tau, tau_s, stiff_s, damp_s, ref, bw, D, K)
    fgen, o = _t1(wf, o, nv)
    A, o = _t2(wf, o, nv, nv)
    Kt, o = _t2(wf, o, nv, nv)
    v_new, o = _t1(wf, o, nv)
    Mi, o = _t2(wf, o, nv, nv)
    rhs_i, o = _t1(wf, o, nv)
    dv_i, o = _t1(wf, o, nv)
    rising, b = _t1(wb, b, nw)
    A2, o = _t2(wf, o, nv, nv)
    K2, o = _t2(wf, o, nv, nv)
    rhs, o = _t1(wf, o, nv)
    dv, o = _t1(wf, o, nv)
    pos_n, o = _t1(wf, o, 3)
    quat_n, o = _t1(wf, o, 4)
    q_n, o = _t1(wf, o, nq)
    stats, o = _t1(wf, o, 4)
    Wr, o = _t2(wf, o, nw, 6)
    du, o = _t1(wf, o, 4)
    held, b = _t1(wb, b, nw)
    ku_a, o = _t1(wf, o, nw)
    cu_a, o = _t1(wf, o, nw)
    gov, b = _t1(wb, b, nw)
    tau_gov, o = _t1(wf, o, nw)
    d_gov, o = _t1(wf, o, nw)
    im = (fgen, A, Kt, v_new, Mi, rhs_i, dv_i, rising, A2, K2, rhs, dv, pos_n, quat_n, q_n, stats,
          Wr, du, held, ku_a, cu_a, gov, tau_gov, d_gov)
    return (cmd, ev, fo, so, ac, im), o, b
