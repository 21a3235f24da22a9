"""Engine step benchmark: El-Dorado II on the rough-terrain scenario at the default step.

Runs the scenario of bench/accuracy.py (terrain random:7, start (0.5, 0.5) m,
yaw 45 deg, heading controller toward (5, 5) m at 0.1 m/s) for SIM_TIME
simulated seconds at the engine's default dt, and in the same process times
Pinocchio's ``aba`` (forward dynamics) on the same model (built from the
rover's URDF with a free-flyer root) at the rover's states.  Prints the
breakdown and, as its last line,

    el_dorado_ii rough_terrain rtf=<simulated s per wall s> step_us=<x> ratio_to_aba=<x/aba>

preceded by the same line for rocker_bogie_6w.

With ``--batch K`` it instead measures batched rollouts
(``core.batch.BatchSimulator``): K El-Dorado II rollouts on the same terrain
and soils, each with its own command schedule, for SIM_TIME s, against one
``Simulator.step(n)`` run of the same scenario measured in the same process;
and the predictive display's ensemble (16 rollouts of 13 s at its
``ensemble_dt`` = 0.01 s, states installed from one telemetry state).  Last
line exactly

    batch K=<K> rollout_steps_per_s=<x> speedup_vs_single=<y> ensemble16_13s_ms=<z>

It exits 1 (no figure) if the compiled path did not run (no numba, or
rollouts that fell back to the reference step for more than 1 % of their steps).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from terrasim_ros.core.engine import DEFAULT_DT, Simulator
from terrasim_ros.core.spatial import quat_to_matrix

SIM_TIME = 20.0
GOAL = np.array([5.0, 5.0])


def single(rover: str):
    """(step_us, rtf, aba_us, dt) of ``rover`` on the scenario."""
    import pinocchio

    sim = Simulator(rover, 'toyoura_flat', 'random:7')
    sim.reset(0.5, 0.5, math.radians(45.0))
    per = int(round(0.05 / sim.dt))
    n_ctrl = int(round(SIM_TIME / 0.05))
    states = []
    wall = 0.0
    for _ in range(n_ctrl):
        s = sim.snapshot()
        R = quat_to_matrix(s.base_quaternion)
        psi = math.atan2(R[1, 0], R[0, 0])
        d = GOAL - s.base_position[:2]
        err = math.atan2(d[1], d[0]) - psi
        err = math.atan2(math.sin(err), math.cos(err))
        sim.set_body_twist(0.1, float(np.clip(0.5 * err, -0.3, 0.3)))
        t0 = time.perf_counter()
        sim.step(per)
        wall += time.perf_counter() - t0
        states.append(sim.state)
    steps = n_ctrl * per
    step_us = wall / steps * 1e6
    rtf = steps * sim.dt / wall

    # Pinocchio aba on the same model and states (free-flyer root)
    model = pinocchio.buildModelFromXML(sim.model.urdf_xml, pinocchio.JointModelFreeFlyer())
    data = model.createData()
    rng = np.random.default_rng(0)
    qs, vs, taus = [], [], []
    for st in states[:200]:
        q = pinocchio.neutral(model)
        q[:3] = st.base_position
        q[3:7] = st.base_quaternion
        qf = sim.model.coupling @ st.q
        for k, name in enumerate(sim.model.joint_names):
            jid = model.getJointId(name)
            idx = model.joints[jid].idx_q
            if model.joints[jid].nq == 2:       # continuous joint: (cos, sin)
                q[idx], q[idx + 1] = math.cos(qf[k]), math.sin(qf[k])
            else:
                q[idx] = qf[k]
        qs.append(q)
        vs.append(rng.standard_normal(model.nv) * 0.1)
        taus.append(rng.standard_normal(model.nv) * 0.1)
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        for q, v, tau in zip(qs, vs, taus):
            pinocchio.aba(model, data, q, v, tau)
    aba_us = (time.perf_counter() - t0) / (reps * len(qs)) * 1e6
    print(f'{rover}: default dt {sim.dt * 1000:.3g} ms (DEFAULT_DT = {DEFAULT_DT}); '
          f'simulated {steps * sim.dt:.2f} s in {wall:.2f} s wall ({steps} steps); '
          f'engine step {step_us:.1f} us; pinocchio aba {aba_us:.2f} us', flush=True)
    return step_us, rtf, aba_us


SOILS = ('toyoura_flat', 'dry_sand_lll', 'lunar_regolith', 'toyoura_slope')


def _schedules(K, T, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(K):
        t, sch = 0.0, []
        while t < T:
            sch.append((t, float(rng.uniform(-0.2, 0.25)), float(rng.uniform(-0.4, 0.4))))
            t += float(rng.uniform(1.0, 4.0))
        out.append(sch)
    return out


def batch(K: int) -> int:
    from terrasim_ros.core._numba import HAVE_NUMBA
    from terrasim_ros.core.batch import BatchSimulator
    if not HAVE_NUMBA:
        print('batch: numba is not installed: the compiled path cannot run', file=sys.stderr)
        return 1
    # how the cost grows with K (5 s each, same scenario family)
    for k in sorted({1, 4, 16} - {K}):
        bk = BatchSimulator('el_dorado_ii', [SOILS[i % len(SOILS)] for i in range(k)], 'random:7', k)
        bk.run(0.05)                            # kernels loaded, threads started
        bk.set_command_schedules(_schedules(k, 5.0, seed=2))
        t0 = time.perf_counter()
        rk = bk.run(5.0, sample_dt=0.1)
        w = time.perf_counter() - t0
        print(f'batch: K={k:3d}: {k * 1000 / w:8.0f} rollout steps/s '
              f'({w / (k * 1000) * 1e6:.1f} us per rollout step; fallback {int(rk.fallback_steps.sum())})',
              flush=True)
    soils = [SOILS[k % len(SOILS)] for k in range(K)]
    sched = _schedules(K, SIM_TIME)
    b = BatchSimulator('el_dorado_ii', soils, 'random:7', K)
    b.set_command_schedules(sched)
    b.run(0.05)                                  # compile / warm up
    b.set_command_schedules(sched)
    t0 = time.perf_counter()
    res = b.run(SIM_TIME, sample_dt=0.1)
    wall = time.perf_counter() - t0
    n = int(round(SIM_TIME / b.dt))
    fb = int(res.fallback_steps.sum())
    bad = [e for e in res.error if e]
    if fb > 0.01 * K * n or bad:
        print(f'batch: the compiled path did not run: {fb} of {K * n} steps fell back, '
              f'{len(bad)} rollouts failed ({bad[:1]})', file=sys.stderr)
        return 1
    rate = K * n / wall
    # the single-rover reference: the same scenario through one Simulator, one call per
    # command change (as a planner or the predictor would drive it)
    sim = Simulator('el_dorado_ii', soils[0], 'random:7')
    sim.step(1)
    t0 = time.perf_counter()
    m, steps = 0, 0
    s0 = sched[0]
    while steps < n:
        while m < len(s0) and s0[m][0] <= steps * sim.dt + 1e-9:
            sim.set_body_twist(s0[m][1], s0[m][2])
            m += 1
        nxt = s0[m][0] if m < len(s0) else SIM_TIME
        k = max(1, min(n - steps, int(round(nxt / sim.dt)) - steps))
        sim.step(k)
        steps += k
    single_rate = n / (time.perf_counter() - t0)
    # the predictive display's ensemble: 16 rollouts of 13 s at ensemble_dt 0.01 s
    e = BatchSimulator('el_dorado_ii', [SOILS[k % 3] for k in range(16)], 'random:7', 16, dt=0.01)
    state = e.sims[0].state
    es = _schedules(16, 13.0, seed=1)
    e.set_states(state)
    e.set_command_schedules(es)
    e.run(0.05)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        e.set_states(state)
        e.set_command_schedules(es)
        e.run(13.0, sample_dt=0.1)
        walls.append(time.perf_counter() - t0)
    ens_ms = 1e3 * min(walls)
    print(f'batch: {K} rollouts x {n} steps in {wall:.2f} s wall on {b.threads} threads; single '
          f'{single_rate:.0f} steps/s; ensemble 16 x 13 s at 0.01 s: {[round(1e3 * w) for w in walls]} ms')
    print(f'batch K={K} rollout_steps_per_s={rate:.0f} speedup_vs_single={rate / single_rate:.2f} '
          f'ensemble16_13s_ms={ens_ms:.0f}')
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--batch', type=int, default=0, metavar='K',
                        help='measure K batched rollouts instead (e.g. 64)')
    args = parser.parse_args(argv)
    if args.batch:
        return batch(args.batch)
    res = {rover: single(rover) for rover in ('rocker_bogie_6w', 'el_dorado_ii')}
    for rover, (step_us, rtf, aba_us) in res.items():
        print(f'{rover} rough_terrain rtf={rtf:.2f} step_us={step_us:.1f} '
              f'ratio_to_aba={step_us / aba_us:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
