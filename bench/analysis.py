"""terrasim analyze on long bags: throughput and bounded memory.

Writes two synthetic terrasim bags at 50 Hz with the project's BagWriter and
ros_messages builders (El-Dorado II driving a 10 m circle at 0.1 m/s over flat
ground, every topic of a headless run but the latched ones: /clock, odom,
joint_states, 4 x wheel wrench/slip/skid/sinkage, cmd_vel; 20 messages per
sample): SHORT_MIN minutes and LONG_MIN minutes (default 10 and 60).  Each is
analysed in a fresh subprocess (tables CSV + Parquet and the HTML report, as
``terrasim analyze`` does) that reports its wall time and peak RSS
(``ru_maxrss``).  ``msgs_per_s`` is net of start-up (imports, numba
compilation): (long - short messages) / (long - short wall time).  Reference in the same run: rosbags reading and decoding the
same long bag with no analysis (``raw``), so the ratio says what the analysis
adds to reading.

Fails (exit 1, loudly) if the long bag's peak RSS exceeds the short one's by
more than 25 % + 30 MB (memory growing with bag length), or if any run did not
produce the expected sample count.

Last line:
``analysis minutes=<long> messages=<n> msgs_per_s=<x> raw_msgs_per_s=<r>
ratio_to_raw=<x/r> peak_rss_short_mb=<a> peak_rss_long_mb=<b>``
Usage: .venv/bin/python bench/analysis.py [--short-min 10] [--long-min 60] [--keep DIR]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

RATE = 50.0


def write_bag(path: Path, minutes: float) -> int:
    """The synthetic bag; returns its message count.  Messages are built once
    (ros_messages builders) and their changing fields updated in place; the
    per-wheel topics, constant here, are serialized once."""
    from rclpy.serialization import serialize_message
    from terrasim_ros import ros_messages as rm
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.rosbag import BagWriter
    rover = load_rover('el_dorado_ii')
    names = rover.joint_names
    wheel_idx = [names.index(w.joint) for w in rover.wheels]
    n = int(minutes * 60 * RATE)
    R, v = 5.0, 0.1
    wz = v / R
    r_s = float(rover.wheel_shearing_radius[0])
    count = 0
    q = np.zeros(len(names))
    qd = np.zeros(len(names))
    snap = SimpleNamespace(
        time=0.0, base_position=np.array([0.0, 0.0, 0.2]),
        base_quaternion=np.array([0.0, 0.0, 0.0, 1.0]),
        base_linear_velocity=np.array([v, 0.0, 0.0]), base_angular_velocity=np.array([0, 0, wz]),
        joint_names=names, joint_positions=q, joint_velocities=qd,
        joint_efforts=np.zeros(len(names)), wheel_names=rover.wheel_names,
        wheel_wrenches=np.tile([5.0, -0.5, 73.0, 0.1, -0.4, 0.0], (4, 1)),
        slip=np.full(4, 0.05), skid=np.full(4, 0.01), sinkage=np.full(4, 0.005))
    pairs = rm.snapshot_messages(snap, include_tf=False)
    const = [(t, serialize_message(m)) for t, m in pairs[3:]]
    odom, js = pairs[1][1], pairs[2][1]
    clock = pairs[0][1]
    cmd = serialize_message(rm.twist_message(v, wz))
    with BagWriter(path) as w:
        rm.add_topics(w, [s for s in rm.topic_table(rover.wheel_names, include_tf=False)
                          if s.name != rm.DIAGNOSTICS])
        w.write_message(rm.ROBOT_DESCRIPTION, rm.string_message(rover.urdf_xml), 0)
        count += 1
        p = odom.pose.pose
        for k in range(n):
            t = k / RATE
            yaw = wz * t
            spin = v / r_s * (1.0 + 0.05 * math.sin(0.3 * t))
            qd[wheel_idx] = spin
            q[wheel_idx] += spin / RATE
            t_ns = rm.to_nanoseconds(t)
            st = rm.stamp(t)
            clock.clock = st
            odom.header.stamp = st
            p.position.x = R * math.sin(yaw)
            p.position.y = R * (1 - math.cos(yaw))
            p.orientation.z = math.sin(yaw / 2)
            p.orientation.w = math.cos(yaw / 2)
            js.header.stamp = st
            js.position = q.tolist()
            js.velocity = qd.tolist()
            js.effort = [1.5 if x else 0.0 for x in qd.tolist()]
            w.write(rm.CMD_VEL, cmd, t_ns)
            w.write(rm.CLOCK, serialize_message(clock), t_ns)
            w.write(rm.ODOM, serialize_message(odom), t_ns)
            w.write(rm.JOINT_STATES, serialize_message(js), t_ns)
            for topic, data in const:
                w.write(topic, data, t_ns)
            count += 4 + len(const)
    return count


CHILD = r'''
import json, resource, sys, time
mode, bag, out = sys.argv[1:4]
t0 = time.perf_counter()
if mode == 'raw':
    from terrasim_ros.analysis.reader import open_bag
    n = 0
    with open_bag(bag) as b:
        for _ in b.messages():
            n += 1
    samples = None
else:
    from terrasim_ros.analysis.analyze import analyze
    res = analyze([bag], out, terrain='flat', progress=False)
    samples = res[0].metrics['samples']
    n = None
wall = time.perf_counter() - t0
print(json.dumps({'wall': wall, 'maxrss_kb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  'samples': samples, 'messages': n}))
'''


def child(mode, bag, out):
    proc = subprocess.run([sys.executable, '-c', CHILD, mode, str(bag), str(out)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
        raise SystemExit(f'FAIL: {mode} analysis of {bag} exited with {proc.returncode}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--short-min', type=float, default=10.0)
    ap.add_argument('--long-min', type=float, default=60.0)
    ap.add_argument('--keep', default=None, help='keep the bags and outputs in this directory')
    a = ap.parse_args()
    tmp = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix='terrasim_bench_'))
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        counts = {}
        for label, minutes in (('short', a.short_min), ('long', a.long_min)):
            bag = tmp / f'bag_{label}'
            if not bag.exists():
                t0 = time.perf_counter()
                counts[label] = write_bag(bag, minutes)
                print(f'{label}: wrote {counts[label]} messages ({minutes:g} min at 50 Hz) in '
                      f'{time.perf_counter() - t0:.0f} s, '
                      f'{sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.0f} MB', flush=True)
            else:
                counts[label] = 1 + 20 * int(minutes * 60 * RATE)  # 4 + 16 per sample
        runs = {}
        for label, minutes in (('short', a.short_min), ('long', a.long_min)):
            out = tmp / f'out_{label}'
            shutil.rmtree(out, ignore_errors=True)
            r = child('analyze', tmp / f'bag_{label}', out)
            expected = int(minutes * 60 * RATE)
            if r['samples'] != expected:
                raise SystemExit(f'FAIL: {label} bag gave {r["samples"]} samples, expected '
                                 f'{expected}')
            runs[label] = r
            print(f'{label}: analysed {counts[label]} messages in {r["wall"]:.1f} s '
                  f'({counts[label] / r["wall"]:.0f} msg/s), peak RSS '
                  f'{r["maxrss_kb"] / 1024:.0f} MB', flush=True)
        raw = child('raw', tmp / 'bag_long', tmp / 'unused')
        if raw['messages'] != counts['long']:
            raise SystemExit(f'FAIL: raw read gave {raw["messages"]} messages, expected '
                             f'{counts["long"]}')
        # rates net of the start-up (imports, JIT): the long run's extra messages
        # over its extra time; the raw read's whole-run rate is the reference
        rate = (counts['long'] - counts['short']) / max(runs['long']['wall'] -
                                                        runs['short']['wall'], 1e-9)
        raw_rate = counts['long'] / raw['wall']
        s_mb = runs['short']['maxrss_kb'] / 1024
        l_mb = runs['long']['maxrss_kb'] / 1024
        print(f'raw rosbags read+decode of the long bag: {raw_rate:.0f} msg/s, peak RSS '
              f'{raw["maxrss_kb"] / 1024:.0f} MB')
        if l_mb > 1.25 * s_mb + 30:
            raise SystemExit(f'FAIL: peak RSS grows with bag length: {s_mb:.0f} MB for '
                             f'{a.short_min:g} min, {l_mb:.0f} MB for {a.long_min:g} min')
        print(f'analysis minutes={a.long_min:g} messages={counts["long"]} msgs_per_s={rate:.0f} '
              f'raw_msgs_per_s={raw_rate:.0f} ratio_to_raw={rate / raw_rate:.3f} '
              f'peak_rss_short_mb={s_mb:.0f} peak_rss_long_mb={l_mb:.0f}')
    finally:
        if not a.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    os.environ.setdefault('MPLBACKEND', 'Agg')
    main()
