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

and records whether the true pose lies in the envelope at ``t_eff``.

Reference measured in the same run: the engine's own step rate on this
machine (one member stepping ``--probe-seconds`` simulated seconds), so that
predict_ms is explained as (engine steps per tick) x (time per step): the
serial rollouts are what limit it (a batched backend, issue 10, slots into
``Predictor(backend=...)``).  With ``--diagnose`` it first runs ensemble-1
variants (exact model; true soil; true map) to show which knowledge gap the
error comes from.

Last line exactly:
``predictive rtt_s=<L> err_model_m=<a> err_deadreckoning_m=<b> err_delayed_m=<c> envelope_coverage=<f> predict_ms=<t>``
"""
from __future__ import annotations

import argparse
import sys
import time

from terrasim_ros.core.engine import Simulator
from terrasim_ros.predictive import course


def engine_rate(seconds: float, dt: float) -> float:
    """Engine steps per wall second on the operator's map (one member, driving)."""
    sim = Simulator(course.ROVER, course.operator_soil(), course.coarse_dem(course.true_dem()), dt=dt)
    sim.set_body_twist(0.12, 0.0)
    sim.step(20)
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
    a = ap.parse_args(argv)
    if a.diagnose:
        for name, kw in (('exact model', dict(exact=True)), ('true soil, coarse map', dict(true_soil=True)),
                         ('true map, operator soil', dict(true_map=True))):
            _, ticks, _ = course.run_headless(rtt=a.rtt, ensemble=1, horizon=0.2, tick_every=a.tick_every,
                                              t_end=a.seconds, log=lambda *x: None, **kw)
            s = course.summary(ticks, a.rtt)
            print(f'diagnose {name:26s} err_model_m={s["err_model_m"]:.4f} '
                  f'err_deadreckoning_m={s["err_deadreckoning_m"]:.4f} '
                  f'max_err_model_m={max(t.err_model for t in ticks):.4f}', flush=True)
    truth, ticks, pred = course.run_headless(rtt=a.rtt, ensemble=a.ensemble, horizon=a.horizon,
                                             tick_every=a.tick_every, t_end=a.seconds,
                                             ensemble_dt=a.ensemble_dt)
    if not ticks:
        print('predictive: no tick ran (course too short for the round trip?)', file=sys.stderr)
        return 1
    s = course.summary(ticks, a.rtt)
    steps = sum(t.prediction.member_steps for t in ticks) / len(ticks)
    rate = engine_rate(a.probe_seconds, pred.config.ensemble_dt or pred.config.dt)
    print(f'ticks                 {len(ticks)} ({len(pred.members)} members, horizon {a.horizon:g} s, '
          f'committed window {a.rtt:g} s)')
    print(f'engine steps per tick {steps:.0f}')
    print(f'engine step rate      {rate:.0f} steps/s (reference, same machine, same run)')
    print(f'expected tick time    {1e3 * steps / rate:.0f} ms from the step rate; measured '
          f'{s["predict_ms"]:.0f} ms (ratio {s["predict_ms"] / (1e3 * steps / rate):.2f})')
    print(f'target 100 ms needs   {steps / 0.1:.0f} steps/s = {steps / 0.1 / rate:.0f}x this engine rate '
          f'(batched rollouts, issue 10)')
    print(f'model/dead-reckoning  {s["err_model_m"] / max(s["err_deadreckoning_m"], 1e-12):.2f} '
          f'(target <= 0.3)')
    print(course.result_line(s))
    return 0


if __name__ == '__main__':
    sys.exit(main())
