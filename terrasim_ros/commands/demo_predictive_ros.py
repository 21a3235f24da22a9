"""The node half of ``terrasim demo predictive``: processes, scripted operator, recorder.

See :mod:`terrasim_ros.commands.demo_predictive`.  Needs rclpy and local-only
DDS in the environment (``make demo-predictive`` sets it).
"""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from terrasim_ros.commands.demo_predictive import figure, print_table, write_world
from terrasim_ros.predictive import course
from terrasim_ros.predictive.baselines import dead_reckoning
from terrasim_ros.predictive.commands import make_event


def _t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def run_nodes(args, out: Path) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry, Path as PathMsg
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready

    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    files = write_world(out)
    half = 0.5 * float(args.rtt)
    from terrasim_ros.core.rover import load_rover
    wheels = load_rover(course.ROVER).wheel_names
    down = ['/rover/odom /operator/odom nav_msgs/msg/Odometry',
            '/rover/joint_states /operator/joint_states sensor_msgs/msg/JointState']
    down += [f'/rover/wheels/{w}/{leaf} /operator/wheels/{w}/{leaf} std_msgs/msg/Float64'
             for w in wheels for leaf in ('sinkage', 'slip', 'skid_angle')]
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    relay = [sys.executable, '-m', 'terrasim_ros.delay_relay']
    procs = {
        'simulator': NodeProcess({'rover': course.ROVER, 'soil': course.TRUE_SOIL,
                                  'terrain': str(files['true_dem']), 'real_time_factor': 1.0,
                                  'publish_rate': 50.0, 'cmd_timeout': 0.5},
                                 env=env, log=logs / 'simulator.log', namespace='/rover'),
        'uplink': NodeProcess({'topics': ['/operator/cmd_vel /rover/cmd_vel geometry_msgs/msg/Twist'],
                               'latency': half, 'use_sim_time': True}, command=relay, env=env,
                              log=logs / 'uplink.log', namespace='/uplink'),
        'downlink': NodeProcess({'topics': down, 'latency': half, 'use_sim_time': True}, command=relay,
                                env=env, log=logs / 'downlink.log', namespace='/downlink'),
        'predictor': NodeProcess({'rover': course.ROVER, 'soil': str(files['operator_soil']),
                                  'terrain': str(files['operator_dem']), 'ensemble': int(args.ensemble),
                                  'horizon': float(args.horizon), 'rate': 1.0, 'use_sim_time': True,
                                  'soil_spread': [course.SOIL_SPREAD[k] for k in
                                                  ('K_s', 'n0', 'n1', 'c', 'phi', 'k')],
                                  'dem_noise': course.DEM_NOISE, 'uplink_latency': half,
                                  'downlink_latency': 'auto'},
                                 command=[sys.executable, '-m', 'terrasim_ros.predictor_node'], env=env,
                                 log=logs / 'predictor.log', namespace='/operator'),
    }
    for name, p in procs.items():
        print(f'terrasim demo predictive: starting {name}', flush=True)
        p.start()
    probe = Probe('predictive_demo_operator', target='/rover/terrasim')
    sent = []
    try:
        be = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.subscribe('/clock', Clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        for topic, typ in (('/rover/odom', Odometry), ('/operator/odom', Odometry),
                           ('/operator/predicted/odom', Odometry), ('/operator/predicted/path', PathMsg),
                           ('/operator/predicted/committed_path', PathMsg),
                           ('/operator/diagnostics', DiagnosticArray)):
            probe.subscribe(topic, typ, be)
        wait_ready(probe, procs['simulator'], timeout=120.0)
        # wait for the predictor to come up (it loads its ensemble first)
        deadline = time.monotonic() + 180.0
        while not probe.messages('/operator/diagnostics'):
            if time.monotonic() > deadline or not procs['predictor'].alive():
                print('terrasim demo predictive: the predictor did not start:\n'
                      + procs['predictor'].output()[-2000:], file=sys.stderr)
                return 1
            time.sleep(0.2)
        cmd = probe.publisher('/operator/cmd_vel', Twist)
        t0 = _t(probe.last('/clock').clock)
        print(f'terrasim demo predictive: driving the course ({args.seconds:g} s, round trip '
              f'{args.rtt:g} s) from sim time {t0:.2f} s', flush=True)
        wall_deadline = time.monotonic() + 4.0 * args.seconds + 60.0
        while True:
            now = _t(probe.last('/clock').clock)
            t = now - t0
            if t >= args.seconds or time.monotonic() > wall_deadline:
                break
            vx, wz = course.operator_command(t)
            tw = Twist()
            tw.linear.x, tw.angular.z = vx, wz
            cmd.publish(tw)
            sent.append(make_event(now, 'twist', (vx, wz)))
            if not all(p.alive() for p in procs.values()):
                dead = [n for n, p in procs.items() if not p.alive()]
                print(f'terrasim demo predictive: {dead} exited early', file=sys.stderr)
                return 1
            time.sleep(0.1)
        time.sleep(0.5)
        return _report(args, out, probe, sent, half)
    finally:
        probe.close()
        for name, p in reversed(list(procs.items())):
            p.stop()


def _report(args, out, probe, sent, half) -> int:
    rover = probe.messages('/rover/odom')
    if len(rover) < 10:
        print('terrasim demo predictive: no rover odometry recorded', file=sys.stderr)
        return 1
    rt = np.array([_t(m.header.stamp) for m in rover])
    rxy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in rover])
    order = np.argsort(rt)
    rt, rxy = rt[order], rxy[order]
    ryaw = np.array([_yaw(rover[i].pose.pose.orientation) for i in order])

    def true_at(t):
        return np.array([np.interp(t, rt, rxy[:, 0]), np.interp(t, rt, rxy[:, 1])])
    preds = probe.messages('/operator/predicted/odom')
    diags = [st for arr in probe.messages('/operator/diagnostics') for st in arr.status
             if st.name.endswith('prediction') and any(kv.key == 'predict_ms' for kv in st.values)]
    ms = [float({kv.key: kv.value for kv in st.values}['predict_ms']) for st in diags]
    rows = []
    rtt = float(args.rtt)
    for p in preds:
        t_eff = _t(p.header.stamp)
        if t_eff > rt[-1] or t_eff - rtt < rt[0]:
            continue
        truth = true_at(t_eff)
        t_tel = t_eff - rtt
        i = max(0, int(np.searchsorted(rt, t_tel)) - 1)
        dr = dead_reckoning(rxy[i, 0], rxy[i, 1], ryaw[i], rt[i], t_eff, sent, half, timeout=0.5,
                            timeout_until=t_eff)
        r = 2.0 * math.sqrt(max(p.pose.covariance[0], 0.0))
        e = math.hypot(p.pose.pose.position.x - truth[0], p.pose.pose.position.y - truth[1])
        rows.append((e, math.hypot(dr[0] - truth[0], dr[1] - truth[1]),
                     float(np.hypot(*(rxy[i] - truth))), e <= r))
    if not rows:
        print('terrasim demo predictive: the predictor published no usable prediction', file=sys.stderr)
        return 1
    a = np.array(rows, dtype=float)
    s = dict(rtt_s=rtt, err_model_m=float(np.median(a[:, 0])), err_deadreckoning_m=float(np.median(a[:, 1])),
             err_delayed_m=float(np.median(a[:, 2])), envelope_coverage=float(np.mean(a[:, 3])),
             predict_ms=float(np.mean(ms)) if ms else float('nan'))
    delayed = [[m.pose.pose.position.x, m.pose.pose.position.y] for m in probe.messages('/operator/odom')]
    paths = probe.messages('/operator/predicted/path')
    comm = probe.messages('/operator/predicted/committed_path')
    snaps = []
    pick = np.linspace(0, min(len(paths), len(comm)) - 1, min(4, len(paths), len(comm))).astype(int)
    for k in pick:
        pth = np.array([[q.pose.position.x, q.pose.position.y] for q in paths[k].poses])
        com = np.array([[q.pose.position.x, q.pose.position.y] for q in comm[k].poses])
        match = [p for p in preds if _t(p.header.stamp) == _t(paths[k].poses[0].header.stamp)]
        r = 2.0 * math.sqrt(max(match[0].pose.covariance[0], 0.0)) if match else 0.05
        snaps.append((com, pth, [], (pth[0, 0], pth[0, 1], r)))
    f = figure(out / 'predictive.png', true_xy=rxy, delayed_xy=delayed, snapshots=snaps,
               title=f'predictive display, round trip {rtt:g} s ({len(rows)} ticks)')
    print(f'terrasim demo predictive: figure: {f}')
    print_table(s)
    return 0
