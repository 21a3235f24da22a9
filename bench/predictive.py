"""Benchmark of the predictive display on the course of ``terrasim demo predictive`` (headless).

Plays the course of :mod:`terrasim_ros.predictive.course` without ROS: the
remote rover on the fine DEM and soil A, driven through a ``--rtt`` s round
trip (half up, half down); the predictor on the operator's coarse (0.25 m)
DEM and mis-estimated soil, with ``--ensemble`` members, a ``--horizon`` s
horizon, a tick every ``--tick-every`` s.  At every tick it compares, at the
moment a command sent now takes effect (``t_eff``), the true pose with

- (a) this predictor (nominal member);
- (b) kinematic dead reckoning (unicycle integration of cmd_vel from the same
  telemetry);
- (c) no prediction (the delayed telemetry as displayed);

and records whether the true pose lies in the envelope at ``t_eff``.  The
predictor calibrates the soil online from the delayed telemetry
(:mod:`terrasim_ros.predictive.calibration`; fed at 2 Hz as the node sees it);
``--no-calibrate`` measures it without.

Reference measured in the same run: the engine's own step rate on this
machine (one member stepping ``--probe-seconds`` simulated seconds), so that
predict_ms is explained as (engine steps per tick) x (time per step): the
serial rollouts are what limit it (a batched backend, issue 10, slots into
``Predictor(backend=...)``).  With ``--diagnose`` it first runs ensemble-1
variants (exact model; true soil; true map) to show which knowledge gap the
error comes from (each with calibration, and the operator's knowledge also
without).

Last line exactly:
``predictive rtt_s=<L> err_model_m=<a> err_deadreckoning_m=<b> err_delayed_m=<c> envelope_coverage=<f> predict_ms=<t>``
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from terrasim_ros.core.engine import Simulator
from terrasim_ros.predictive import course


def engine_rate(seconds: float, dt: float) -> float:
    """Engine steps per wall second on the operator's map (one member, driving at
    0.12 m/s after 1 s of spin-up, as the members do)."""
    sim = Simulator(course.ROVER, course.operator_soil(), course.coarse_dem(course.true_dem()), dt=dt)
    sim.set_body_twist(0.12, 0.0)
    sim.step(int(round(1.0 / dt)))
    n = int(round(seconds / dt))
    t0 = time.perf_counter()
    sim.step(n)
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--rtt', type=float, default=2.56, help='round-trip delay (s), default 2.56')
    ap.add_argument('--ensemble', type=int, default=16, help='ensemble members (default 16)')
    ap.add_argument('--horizon', type=float, default=10.0, help='horizon beyond t_eff (s), default 10')
    ap.add_argument('--tick-every', type=float, default=4.0, help='seconds between ticks (default 4)')
    ap.add_argument('--ensemble-dt', type=float, default=0.01, help='engine step of members 1.. (s)')
    ap.add_argument('--seconds', type=float, default=course.COURSE_SECONDS, help='course length (s)')
    ap.add_argument('--probe-seconds', type=float, default=2.0, help='engine-rate reference (sim s)')
    ap.add_argument('--diagnose', action='store_true', help='also run ensemble-1 variants first')
    ap.add_argument('--no-calibrate', action='store_true', help='no online soil calibration')
    a = ap.parse_args(argv)
    cal = not a.no_calibrate
    if a.diagnose:
        for name, kw in (('exact model', dict(exact=True)), ('true soil, coarse map', dict(true_soil=True)),
                         ('true map, operator soil', dict(true_map=True)),
                         ('operator (no calibration)', dict(calibrate=False)),
                         ('operator (calibrated)', dict())):
            kw.setdefault('calibrate', cal)
            _, ticks, _ = course.run_headless(rtt=a.rtt, ensemble=1, horizon=0.2, tick_every=a.tick_every,
                                              t_end=a.seconds, log=lambda *x: None, **kw)
            s = course.summary(ticks, a.rtt)
            print(f'diagnose {name:26s} err_model_m={s["err_model_m"]:.4f} '
                  f'err_deadreckoning_m={s["err_deadreckoning_m"]:.4f} '
                  f'max_err_model_m={max(t.err_model for t in ticks):.4f}', flush=True)
    truth, ticks, pred = course.run_headless(rtt=a.rtt, ensemble=a.ensemble, horizon=a.horizon,
                                             tick_every=a.tick_every, t_end=a.seconds,
                                             ensemble_dt=a.ensemble_dt, calibrate=cal)
    if not ticks:
        print('predictive: no tick ran (course too short for the round trip?)', file=sys.stderr)
        return 1
    s = course.summary(ticks, a.rtt)
    n = len(ticks)
    steps = sum(t.prediction.member_steps for t in ticks) / n
    cal_steps = sum(t.prediction.calibration.steps for t in ticks if t.prediction.calibration) / n
    cal_ms = 1e3 * sum(t.prediction.calibration_s for t in ticks) / n
    rate = engine_rate(a.probe_seconds, pred.config.ensemble_dt or pred.config.dt)
    print(f'ticks                 {n} ({len(pred.members)} members, horizon {a.horizon:g} s, '
          f'committed window {a.rtt:g} s, member dt {pred.config.dt:g} s / '
          f'{pred.config.ensemble_dt or pred.config.dt:g} s'
          f'{", + spread reference" if pred.members.reference is not None else ""})')
    r_eff = [t.prediction.envelope_radius[t.prediction.i_eff] for t in ticks]
    print(f'envelope radius       median {np.median(r_eff):.3f} m at t_eff; '
          f'failed members per tick {[int(t.prediction.failed.sum()) for t in ticks]}')
    if pred.calibrator is not None:
        print(f'calibration           soil x {course.fmt_factors(pred.calibrator.factors())} '
              f'(log sd {np.round(pred.calibrator.sd, 3).tolist()}); true/operator: '
              f'{course.fmt_factors(course.true_factors(pred.calibrator.keys))}; '
              f'{len(pred.calibrator.updates)} updates')
        print(f'calibration cost      {cal_steps:.0f} replay steps and {cal_ms:.0f} ms per tick '
              f'(incl. rebuilding the members on the estimate)')
    print(f'engine steps per tick {steps:.0f} (rollouts) + {cal_steps:.0f} (calibration)')
    print(f'engine step rate      {rate:.0f} steps/s (reference, same machine, same run)')
    roll_ms = s['predict_ms'] - cal_ms
    print(f'rollout step cost     {roll_ms / max(steps, 1):.2f} ms per step in the ticks '
          f'({roll_ms:.0f} ms of rollouts per tick); reference {1e3 / rate:.2f} ms')
    expect = 1e3 * (steps + cal_steps) / rate
    print(f'expected tick time    {expect:.0f} ms from the step rate; measured '
          f'{s["predict_ms"]:.0f} ms (ratio {s["predict_ms"] / expect:.2f})')
    print(f'target 100 ms needs   {(steps + cal_steps) / 0.1:.0f} steps/s = '
          f'{(steps + cal_steps) / 0.1 / rate:.0f}x this engine rate (batched rollouts, issue 10)')
    print(f'model/dead-reckoning  {s["err_model_m"] / max(s["err_deadreckoning_m"], 1e-12):.2f} '
          f'(target <= 0.3)')
    print(course.result_line(s))
    return 0


if __name__ == '__main__':
    sys.exit(main())
