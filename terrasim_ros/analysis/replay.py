"""``terrasim replay``: re-simulate a bag's command stream and compare (sim-to-real check).

:func:`replay_bag` reads the bag once: the recorded samples (as
``terrasim analyze`` computes them: pose, instantaneous slip per wheel) and
the command stream (``cmd_vel`` Twist/TwistStamped -> ``set_body_twist``;
``wheel_velocity_controller/commands`` -> ``set_wheel_speeds``;
``steering_position_controller/commands`` -> ``set_steering``; a terrasim
bag's ``external_force`` -> ``set_external_force``).  It sets a
:class:`~terrasim_ros.core.engine.Simulator` down at rest at the first
recorded pose (x, y, yaw), applies every command at its log time and steps
to every recorded sample time (the engine's public API only), then compares:

* position error (m): horizontal distance between simulated and recorded base
  positions, over time and over the recorded distance travelled;
* heading error (rad): wrapped yaw difference;
* slip error per wheel: simulated minus recorded instantaneous slip (both
  from :func:`~terrasim_ros.analysis.wheels.wheel_kinematics`).

Writes ``replay.png``, ``replay.json`` (metrics), ``replay.csv`` (per sample)
and the simulated run as a terrasim bag ``sim_bag/`` in ``out_dir``.  A
:class:`~terrasim_ros.core.engine.SimulationError` ends the replay early;
the metrics then cover the replayed part and name the error.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from terrasim_ros.analysis.analyze import resolve_rover
from terrasim_ros.analysis.metrics import ChunkProcessor, SampleAssembler
from terrasim_ros.analysis.reader import open_bag
from terrasim_ros.analysis.topicmap import check_map, default_map, load_map
from terrasim_ros.analysis.wheels import rpy, wheel_kinematics

__all__ = ['ReplayResult', 'replay_bag', 'wrap']


def wrap(a):
    """Angles wrapped to (-pi, pi]."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


@dataclass
class ReplayResult:
    """``t`` (n,) s; ``recorded``/``simulated`` (n, 3) x, y, yaw; ``position_error``
    (n,) m; ``heading_error`` (n,) rad; ``distance`` (n,) m recorded path length;
    ``slip_recorded``/``slip_simulated`` (n, nw); ``metrics`` dict; ``error``
    (str or None); ``files`` dict."""

    t: np.ndarray
    recorded: np.ndarray
    simulated: np.ndarray
    position_error: np.ndarray
    heading_error: np.ndarray
    distance: np.ndarray
    slip_recorded: np.ndarray
    slip_simulated: np.ndarray
    wheel_names: list
    metrics: dict
    error: str | None
    files: dict


def _read(bag, tmap, model, extra_topics):
    asm = SampleAssembler(model, tmap)
    proc = ChunkProcessor(model, dem=None)
    rows = []
    commands = []
    topics = tmap.topics() + [t for t in extra_topics if t in bag.topics]
    for topic, t_ns, msg in bag.messages(topics):
        asm.flush_frame(t_ns)
        if topic in extra_topics:
            commands.append((t_ns, topic, msg))
            if topic != tmap.cmd_vel:
                continue
        if topic == tmap.cmd_vel:
            commands.append((t_ns, 'cmd_vel', msg))
        asm.feed(topic, t_ns, msg)
    if not bag.stream_error:
        asm.flush_frame(None)
    s = asm.take()
    if s is None:
        raise ValueError(f'bag {bag.path}: no recorded sample to replay against')
    return s, proc, commands


def replay_bag(bag_path, *, terrain, soil, rover=None, topic_map=None, out_dir=None,
               dt=None, write_bag: bool = True) -> ReplayResult:
    """Replay ``bag_path`` on ``terrain`` (DEM spec or DEM) with ``soil`` (name/path/Soil)."""
    from terrasim_ros.core.engine import SimulationError, Simulator
    from terrasim_ros.core.soil import Soil, load_soil
    from terrasim_ros.core.terrain import terrain_from_spec
    dem = terrain_from_spec(str(terrain)) if isinstance(terrain, (str, Path)) else terrain
    soil_obj = soil if isinstance(soil, Soil) else load_soil(soil)
    bag = open_bag(bag_path)
    try:
        tmap = (default_map(bag.topics) if topic_map is None else
                load_map(topic_map) if isinstance(topic_map, (str, Path)) else topic_map)
        model = resolve_rover(bag, tmap, rover)
        if topic_map is None:
            tmap = default_map(bag.topics, model.wheel_names)
        check_map(tmap, bag.topics, model)
        ns = tmap.odom[:-len('odom')] if tmap.odom.endswith('/odom') else '/'
        wheel_t = tmap.wheel_commands or ns + 'wheel_velocity_controller/commands'
        steer_t = ns + 'steering_position_controller/commands'
        force_t = ns + 'external_force'
        extra = [t for t in (wheel_t, steer_t, force_t) if t in bag.topics]
        s, _, commands = _read(bag, tmap, model, extra)
    finally:
        bag.close()
    t_rec = s['t']
    n = len(t_rec)
    ang = rpy(s['quaternion'])
    rec_kin = wheel_kinematics(model, position=s['position'], quaternion=s['quaternion'],
                               v_body=s['v_body'], w_body=s['w_body'], q=s['q'],
                               qdot=s['qdot'], dem=dem)
    kwargs = {} if dt is None else {'dt': float(dt)}
    sim = Simulator(model, soil_obj, dem, **kwargs)
    t0 = float(t_rec[0])
    # set down so that the settled pose matches the first recorded one (the
    # set-down moves the base a little): one corrected reset
    x0, y0, yaw0 = float(s['position'][0, 0]), float(s['position'][0, 1]), float(ang[0, 2])
    sim.reset(x0, y0, yaw0)
    first = sim.snapshot()
    dx, dy = x0 - first.base_position[0], y0 - first.base_position[1]
    dyaw = float(wrap(yaw0 - rpy(first.base_quaternion[None])[0, 2]))
    if max(abs(dx), abs(dy), abs(dyaw)) > 1e-12:
        sim.reset(x0 + dx, y0 + dy, yaw0 + dyaw)
    dt_sim = float(sim.dt)
    commands.sort(key=lambda c: c[0])
    ci = 0
    snaps = []
    error = None
    nw, ns_ = model.nw, len(model.steering)

    def apply(topic, msg):
        try:
            if topic == 'cmd_vel':
                tw = getattr(msg, 'twist', msg)
                sim.set_body_twist(float(tw.linear.x), float(tw.angular.z))
            elif topic == wheel_t:
                if len(msg.data) == nw:
                    sim.set_wheel_speeds(np.asarray(msg.data, dtype=float))
            elif topic == steer_t:
                if ns_ and len(msg.data) == ns_:
                    sim.set_steering(np.asarray(msg.data, dtype=float))
            elif topic == force_t:
                f = msg.wrench.force
                sim.set_external_force(np.array([f.x, f.y, f.z], dtype=float))
        except ValueError:
            pass            # a malformed command is skipped, as the node would
    for k in range(n):
        target = t_rec[k] - t0
        try:
            while True:
                # commands stamped up to this sample's time act from it on
                while ci < len(commands) and (commands[ci][0] * 1e-9 - t0) <= sim.time + 1e-9:
                    apply(commands[ci][1], commands[ci][2])
                    ci += 1
                nxt = target
                if ci < len(commands):
                    nxt = min(nxt, commands[ci][0] * 1e-9 - t0)
                steps = int(round((nxt - sim.time) / dt_sim))
                if steps <= 0:
                    if target - sim.time < 0.5 * dt_sim:
                        break
                    steps = 1
                sim.step(steps)
        except SimulationError as exc:
            error = str(exc)
            break
        snaps.append(sim.snapshot())
    m = len(snaps)
    from terrasim_ros.ros_messages import base_twist_in_base_frame
    pos = np.array([sn.base_position for sn in snaps]).reshape(m, 3)
    quat = np.array([sn.base_quaternion for sn in snaps]).reshape(m, 4)
    if m:
        vw = [base_twist_in_base_frame(sn) for sn in snaps]
        coord = [list(model.joint_names).index(c) for c in model.coordinate_names]
        sim_kin = wheel_kinematics(model, position=pos, quaternion=quat,
                                   v_body=np.array([v for v, _ in vw]),
                                   w_body=np.array([w for _, w in vw]),
                                   q=np.array([sn.joint_positions[coord] for sn in snaps]),
                                   qdot=np.array([sn.joint_velocities[coord] for sn in snaps]),
                                   dem=dem)
        slip_sim = sim_kin.slip
        yaw_sim = rpy(quat)[:, 2]
    else:
        slip_sim = np.zeros((0, nw))
        yaw_sim = np.zeros(0)
    rec = np.column_stack([s['position'][:m, :2], ang[:m, 2]])
    simx = np.column_stack([pos[:, :2], yaw_sim])
    perr = np.hypot(*(simx[:, :2] - rec[:, :2]).T) if m else np.zeros(0)
    herr = wrap(simx[:, 2] - rec[:, 2]) if m else np.zeros(0)
    steps_d = np.linalg.norm(np.diff(s['position'][:, :2], axis=0), axis=1)
    dist = np.r_[0.0, np.cumsum(steps_d)][:m]
    slip_rec = rec_kin.slip[:m]
    serr = slip_sim - slip_rec
    metrics = {
        'bag': str(bag_path), 'rover': model.name, 'soil': soil_obj.name,
        'terrain': str(terrain) if isinstance(terrain, (str, Path)) else 'DEM',
        'samples': int(m), 'samples_recorded': int(n),
        'duration': float(t_rec[m - 1] - t0) if m else 0.0,
        'distance_recorded': float(dist[-1]) if m else 0.0,
        'final_position_error': float(perr[-1]) if m else None,
        'max_position_error': float(perr.max()) if m else None,
        'rms_position_error': float(np.sqrt(np.mean(perr ** 2))) if m else None,
        'final_heading_error': float(herr[-1]) if m else None,
        'max_abs_heading_error': float(np.abs(herr).max()) if m else None,
        'position_error_per_distance': (float(perr[-1] / dist[-1]) if m and dist[-1] > 1e-6
                                        else None),
        'slip_rms_error': {w: float(np.sqrt(np.mean(serr[:, i] ** 2))) if m else None
                           for i, w in enumerate(model.wheel_names)},
        'error': error,
    }
    res = ReplayResult(t=t_rec[:m] - t0, recorded=rec, simulated=simx, position_error=perr,
                       heading_error=herr, distance=dist, slip_recorded=slip_rec,
                       slip_simulated=slip_sim, wheel_names=list(model.wheel_names),
                       metrics=metrics, error=error, files={})
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        res.files['json'] = out / 'replay.json'
        res.files['json'].write_text(json.dumps(metrics, indent=2) + '\n', encoding='utf-8')
        _csv(res, out / 'replay.csv')
        res.files['csv'] = out / 'replay.csv'
        res.files['png'] = _figure(res, out / 'replay.png')
        if write_bag and snaps:
            res.files['bag'] = _write_bag(out / 'sim_bag', model, dem, snaps, t0)
    return res


def _csv(res, path):
    cols = ['t', 'x_rec', 'y_rec', 'yaw_rec', 'x_sim', 'y_sim', 'yaw_sim', 'position_error',
            'heading_error', 'distance'] + [f'slip_rec_{w}' for w in res.wheel_names] + \
        [f'slip_sim_{w}' for w in res.wheel_names]
    data = np.column_stack([res.t, res.recorded, res.simulated, res.position_error,
                            res.heading_error, res.distance, res.slip_recorded,
                            res.slip_simulated])
    np.savetxt(path, data, delimiter=',', header=','.join(cols), comments='', fmt='%.9g')


def _figure(res, path):
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 2, figsize=(11, 8))
    a = axs[0, 0]
    a.plot(res.recorded[:, 0], res.recorded[:, 1], label='recorded')
    a.plot(res.simulated[:, 0], res.simulated[:, 1], '--', label='simulated')
    a.set_aspect('equal', adjustable='datalim')
    a.set_xlabel('x (m)')
    a.set_ylabel('y (m)')
    a.legend()
    a.set_title('Path')
    a = axs[0, 1]
    a.plot(res.distance, res.position_error)
    a.set_xlabel('recorded distance (m)')
    a.set_ylabel('position error (m)')
    a.set_title('Position error over distance')
    a = axs[1, 0]
    a.plot(res.t, np.degrees(res.heading_error))
    a.set_xlabel('t (s)')
    a.set_ylabel('heading error (deg)')
    a.set_title('Heading error over time')
    a = axs[1, 1]
    for i, w in enumerate(res.wheel_names):
        a.plot(res.t, res.slip_simulated[:, i] - res.slip_recorded[:, i], lw=1, label=w)
    a.set_xlabel('t (s)')
    a.set_ylabel('slip error (sim - recorded)')
    a.legend(fontsize=7)
    a.set_title('Slip error per wheel')
    if res.error:
        fig.suptitle(f'replay stopped: {res.error}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)


def _write_bag(directory, model, dem, snaps, t0):
    from terrasim_ros import ros_messages as rm
    from terrasim_ros.rosbag import BagWriter
    with BagWriter(directory) as w:
        rm.add_topics(w, [s for s in rm.topic_table(model.wheel_names, include_tf=False)
                          if s.name != rm.DIAGNOSTICS])
        w.write_message(rm.ROBOT_DESCRIPTION, rm.string_message(model.urdf_xml), 0)
        w.write_message(rm.TERRAIN, rm.terrain_marker(dem), 0)
        for sn in snaps:
            for topic, msg in rm.snapshot_messages(sn, include_tf=False):
                w.write_message(topic, msg, rm.to_nanoseconds(sn.time))
    return Path(directory)
