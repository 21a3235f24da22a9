"""Benchmark of the simulator node: CPU use at real-time factor 1, achieved real-time factor at 0.

Runs ``python -m terrasim_ros.node`` on El-Dorado II at its defaults (default
terrain, physics_rate = 1 / engine DEFAULT_DT, publish_rate 50 Hz), driven
forward by a cmd_vel publisher at 10 Hz:

1. real_time_factor 1 for ``--seconds`` (20) s of wall time: CPU use of the
   node process (user + system time from /proc/<pid>/stat) in percent of one
   core, and the achieved real-time factor;
2. real_time_factor set to 0 (as fast as possible) through the parameter
   service, for ``--seconds / 2`` s: the achieved real-time factor (simulated
   seconds per wall second, from /clock).

Reference measured in the same run: the bare engine (Simulator.step in this
process, same rover/soil/terrain/dt, one step(n) per publish period as the
node calls it) stepping for a few seconds, before and after step 1; the
node's max_rtf is quoted as a ratio to it, and the node's overhead at real-time
factor 1 (ROS publishing, pacing, commands, executor) is printed as the node's
CPU minus the bare engine's CPU time for the same simulated time, so the node's
part can be judged apart from the engine's speed.

The node writes a VOLATILE state topic only while a subscription is matched
(DDS would drop the sample anyway); by default only ``/clock`` is subscribed
(the probe).  ``--subscribe-all`` subscribes (raw, in the probe) to every
state topic, the node's cost when everything is listened to.

Needs local-only DDS in the environment (``make bench`` sets it).  The last
line is exactly ``node cpu_percent_at_rtf1=<x> max_rtf=<y>``.  If the
simulation stopped, or the achieved real-time factor at real_time_factor 1 is
below 0.9, it prints no figure and exits 1.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

#: Smallest achieved real-time factor at real_time_factor 1 for the CPU figure to count.
MIN_RTF = 0.9


def _engine(seconds: float) -> tuple:
    """The bare engine here: (real-time factor, CPU seconds per simulated second).

    Stepped as the node steps it at its defaults: one ``step(n)`` per publish
    period (n = 4 at 200 Hz physics, 50 Hz publishing), no snapshot, no ROS.
    The CPU figure is this thread's CPU time (``time.thread_time``), so another
    process using the core meanwhile does not count; the real-time factor is
    wall time and does."""
    from terrasim_ros.core.engine import DEFAULT_DT, Simulator
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.core.soil import load_soil
    from terrasim_ros.core.terrain import terrain_from_spec
    sim = Simulator(load_rover('el_dorado_ii'), load_soil('toyoura_flat'),
                    terrain_from_spec('random:0'), dt=DEFAULT_DT)
    n = max(1, int(round(1.0 / DEFAULT_DT / 50.0)))
    sim.set_body_twist(0.2, 0.0)
    sim.step(50)
    t0, c0, s0 = time.perf_counter(), time.thread_time(), sim.time
    while time.perf_counter() - t0 < seconds:
        sim.step(n)
    dsim = sim.time - s0
    if not dsim > 0:
        raise RuntimeError('bench/node.py: the bare engine did not advance')
    return dsim / (time.perf_counter() - t0), (time.thread_time() - c0) / dsim


def _subscribe_all(probe) -> None:
    """Raw subscriptions (no deserialization) in the probe to every per-tick state topic."""
    from terrasim_ros import ros_messages as rm
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.sensor_messages import SensorSuite
    model = load_rover('el_dorado_ii')
    n = 0
    for spec in rm.topic_table([w.name for w in model.wheels],
                               extra=SensorSuite(model).topics()):
        if spec.direction == 'out' and spec.qos['durability'] == 'volatile' \
                and spec.name not in (rm.CLOCK, rm.DIAGNOSTICS):
            probe.node.create_subscription(spec.msg_class, spec.name, lambda _: None,
                                           spec.rclpy_qos(), raw=True)
            n += 1
    print(f'subscribed (raw) to {n} state topics besides /clock', flush=True)
    time.sleep(2.0)                             # discovery and matching


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='wall seconds at real-time factor 1 (default 20)')
    parser.add_argument('--subscribe-all', action='store_true',
                        help='subscribe to every state topic, not only /clock')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from geometry_msgs.msg import Twist

    from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready

    engine_seconds = min(5.0, args.seconds / 4)
    engine_rtf, engine_cpu = _engine(engine_seconds)
    print(f'engine alone (reference): real-time factor {engine_rtf:.3f}, '
          f'{100.0 * engine_cpu:.1f} % of one core per unit real-time factor', flush=True)

    proc = NodeProcess({'rover': 'el_dorado_ii'}, log=Path(os.environ.get('TMPDIR', '/tmp')) / 'terrasim_bench_node.log').start()
    probe = Probe('terrasim_bench_probe')
    try:
        wait_ready(probe, proc, timeout=120)
        if args.subscribe_all:
            _subscribe_all(probe)
        pub = probe.publisher('/cmd_vel', Twist)
        cmd = Twist()
        cmd.linear.x = 0.2

        def clock():
            c = probe.last('/clock').clock
            return c.sec + 1e-9 * c.nanosec

        def measure(seconds):
            pub.publish(cmd)
            time.sleep(1.0)                     # settle into the new regime
            w0, c0, s0 = time.monotonic(), proc.cpu_seconds(), clock()
            while time.monotonic() - w0 < seconds:
                pub.publish(cmd)
                time.sleep(0.1)
            dw = time.monotonic() - w0
            return 100.0 * (proc.cpu_seconds() - c0) / dw, (clock() - s0) / dw

        cpu1, rtf1 = measure(args.seconds)
        print(f'node at real_time_factor 1: cpu {cpu1:.1f} % of one core, achieved '
              f'real-time factor {rtf1:.3f}', flush=True)
        # the node's own part, independent of the engine's speed: its CPU minus what the
        # bare engine takes for the same simulated time (engine measured before and after)
        engine_cpu_after = _engine(engine_seconds)[1]
        engine_pct = 100.0 * rtf1 * 0.5 * (engine_cpu + engine_cpu_after)
        print(f'node overhead at real_time_factor 1: {cpu1 - engine_pct:.1f} % of one core '
              f'(node {cpu1:.1f} % - bare engine {engine_pct:.1f} % for the same simulated '
              f'time; engine before/after {100.0 * rtf1 * engine_cpu:.1f}/'
              f'{100.0 * rtf1 * engine_cpu_after:.1f} %)', flush=True)
        if rtf1 < MIN_RTF:
            # a stopped simulation (SimulationError) or a node that cannot keep up:
            # its CPU figure would describe something else than a running simulation
            print(f'bench/node.py: achieved real-time factor {rtf1:.3f} < {MIN_RTF} at '
                  f'real_time_factor 1 (simulation stopped or too slow); no figure printed',
                  file=sys.stderr)
            return 1
        res = probe.set_parameters({'real_time_factor': 0.0})[0]
        if not res.successful:
            raise RuntimeError(f'cannot set real_time_factor 0: {res.reason}')
        cpu0, rtf0 = measure(args.seconds / 2)
        if not rtf0 > MIN_RTF:
            print(f'bench/node.py: achieved real-time factor {rtf0:.3f} at real_time_factor 0 '
                  f'(simulation stopped); no figure printed', file=sys.stderr)
            return 1
        print(f'node at real_time_factor 0: cpu {cpu0:.1f} % of one core, achieved '
              f'real-time factor {rtf0:.3f} = {rtf0 / engine_rtf:.2f} x the engine alone',
              flush=True)
    finally:
        probe.close()
        proc.stop()
    print(f'node cpu_percent_at_rtf1={cpu1:.1f} max_rtf={rtf0:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
