"""Headless runs: a scenario through the engine into a rosbag2 bag, a summary and plots.

``run_scenario(scenario, out_dir)`` is what ``terrasim run SCENARIO.yaml --out
DIR`` does:

1. load the rover, soil and terrain the scenario names, make a
   :class:`~terrasim_ros.core.engine.Simulator` and set the rover down at the
   initial pose;
2. open a :class:`~terrasim_ros.rosbag.BagWriter` on ``DIR`` (``DIR`` becomes
   the bag: ``DIR/metadata.yaml``, ``DIR/<name of DIR>_0.mcap``);
3. step the physics at ``dt``; every publish period (``1/publish_rate``, a
   whole number of steps) record what the node publishes - ``/clock``, the
   topics of :func:`terrasim_ros.ros_messages.topic_table` filled by
   :func:`~terrasim_ros.ros_messages.snapshot_messages`, and ``/tf`` (with
   the link transforms) when tf2_msgs is importable - plus
   ``robot_description``, ``terrain`` and ``/tf_static`` once at the start; and the inputs applied, on the node's command topics
   (``cmd_vel`` geometry_msgs/Twist, ``wheel_velocity_controller/commands`` and
   ``steering_position_controller/commands`` std_msgs/Float64MultiArray in the
   rover's wheel/steering order) and the external force on
   :data:`EXTERNAL_FORCE_TOPIC` (geometry_msgs/WrenchStamped, frame ``odom``,
   force in N, torque zero).  Inputs are recorded at every publish tick and
   whenever a schedule segment starts (so a replay through the node never hits
   its command timeout).  Log time = publish time = simulation time;
4. close the bag and write ``DIR/summary.json`` and the PNG plots drawn from
   the bag (``DIR/plots/``, :mod:`terrasim_ros.plots`).

Schedule segments change at the step nearest to their start time; the goal
driver is evaluated every publish period on the newest state.  The last state
is always recorded, so the bag's last odometry is the run's final pose.

Interrupts (:mod:`terrasim_ros.run_control`): SIGINT (Ctrl-C) or SIGTERM at
any instant of the run - set-up, a step, a bag write, the summary, the plots -
ends it at the next step boundary (set-up first completes); the bag is closed
normally (complete, with metadata.yaml), summary.json is written for exactly
what the bag holds with ``"interrupted": true`` and ``"signal"``, the plots
are skipped, :attr:`RunResult.interrupted` is True and
:attr:`RunResult.exit_code` 130 (SIGINT) or 143 (SIGTERM).  A second signal
interrupts the physics at once (never a write).  A
:class:`~terrasim_ros.core.engine.SimulationError` also closes the bag and
writes the summary (with ``"error"``) before it is raised again.

Memory: samples stream to the bag; the summary is computed incrementally
(:class:`~terrasim_ros.run_control.RunningSummary`), so with
``keep_series=False`` (what ``terrasim run`` uses) memory does not grow with
the duration.  summary.json is written before the plots are drawn (``"plots":
[]``) and rewritten with their paths afterwards.

This module imports ROS message packages but never initialises rclpy.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrasim_ros.core.scenario import (GoalDriver, Inputs, Scenario, ScenarioError,
                                        check_against_rover, load_scenario)

__all__ = ['RunResult', 'RunSeries', 'run_scenario', 'run_file', 'summarize',
           'EXTERNAL_FORCE_TOPIC', 'CMD_VEL', 'WHEEL_COMMANDS', 'STEERING_COMMANDS',
           'CLOCK_TOPIC', 'PROGRESS_MIN_WALL', 'load_model']

CMD_VEL = 'cmd_vel'
WHEEL_COMMANDS = 'wheel_velocity_controller/commands'
STEERING_COMMANDS = 'steering_position_controller/commands'
#: The external force applied to the base (geometry_msgs/WrenchStamped, frame odom).
EXTERNAL_FORCE_TOPIC = 'external_force'
CLOCK_TOPIC = '/clock'
ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'
#: The progress bar appears only once a run has taken this long (wall s).
PROGRESS_MIN_WALL = 2.0


# ----------------------------------------------------------------------------- results

@dataclass
class RunSeries:
    """The recorded samples of a run as numpy arrays (one row per publish tick).

    time (n,) s; base_position (n, 3) m; base_quaternion (n, 4) xyzw;
    base_linear_velocity (n, 3) m/s inertial; rpy (n, 3) rad (R = Rz Ry Rx);
    joint_positions / joint_velocities / joint_efforts (n, nj) in
    ``joint_names`` order; per wheel (n, nw) in ``wheel_names`` order: slip,
    skid (rad), sinkage (m), normal_forces (N), drawbar_pull (N), theta_cl,
    theta_cr (rad, slope under the wheel), wheel_wrenches (n, nw, 6);
    energy_used (n,) J; commanded body twist ``twist`` (n, 2) (NaN when wheel
    speeds were commanded) and ``external_force`` (n, 3) N.
    """

    wheel_names: tuple
    joint_names: tuple
    time: np.ndarray
    base_position: np.ndarray
    base_quaternion: np.ndarray
    base_linear_velocity: np.ndarray
    rpy: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    joint_efforts: np.ndarray
    slip: np.ndarray
    skid: np.ndarray
    sinkage: np.ndarray
    normal_forces: np.ndarray
    drawbar_pull: np.ndarray
    theta_cl: np.ndarray
    theta_cr: np.ndarray
    wheel_wrenches: np.ndarray
    energy_used: np.ndarray
    twist: np.ndarray
    external_force: np.ndarray

    def joint(self, name: str) -> np.ndarray:
        """Position series (n,) of joint ``name``."""
        return self.joint_positions[:, self.joint_names.index(name)]

    def window(self, t0: float, t1: float = math.inf) -> np.ndarray:
        """Boolean mask (n,) of the samples with ``t0 <= time <= t1``."""
        return (self.time >= t0 - 1e-9) & (self.time <= t1 + 1e-9)


class _SeriesBuilder:
    """Collects the recorded snapshots and, per row, the inputs applied from then on."""

    def __init__(self):
        self.rows: list = []     # [snapshot, rpy, inputs or None]

    def add(self, snap):
        from terrasim_ros.core.spatial import quat_to_matrix, rpy_from_matrix
        self.rows.append([snap, rpy_from_matrix(quat_to_matrix(snap.base_quaternion)), None])

    def set_inputs(self, inputs: Inputs | None):
        """Attach ``inputs`` to the newest row unless it already has inputs."""
        if self.rows and self.rows[-1][2] is None:
            self.rows[-1][2] = inputs

    def last_snapshot(self):
        return self.rows[-1][0] if self.rows else None

    def last_time(self) -> float:
        return float(self.rows[-1][0].time) if self.rows else -1.0

    def build(self) -> RunSeries:
        last = None
        for row in self.rows:       # rows without inputs keep the previous ones
            row[2] = last = row[2] if row[2] is not None else last
        snaps = [r[0] for r in self.rows]
        first = snaps[0]

        def stack(attr):
            return np.array([np.asarray(getattr(s, attr), dtype=float) for s in snaps])
        return RunSeries(
            wheel_names=tuple(first.wheel_names), joint_names=tuple(first.joint_names),
            time=np.array([float(s.time) for s in snaps]),
            base_position=stack('base_position'), base_quaternion=stack('base_quaternion'),
            base_linear_velocity=stack('base_linear_velocity'),
            rpy=np.array([r[1] for r in self.rows]),
            joint_positions=stack('joint_positions'), joint_velocities=stack('joint_velocities'),
            joint_efforts=stack('joint_efforts'), slip=stack('slip'), skid=stack('skid'),
            sinkage=stack('sinkage'), normal_forces=stack('normal_forces'),
            drawbar_pull=stack('drawbar_pull'), theta_cl=stack('theta_cl'),
            theta_cr=stack('theta_cr'), wheel_wrenches=stack('wheel_wrenches'),
            energy_used=np.array([float(s.energy_used) for s in snaps]),
            twist=np.array([_twist(r[2]) for r in self.rows]),
            external_force=np.array([_force(r[2]) for r in self.rows]))


def _twist(inputs: Inputs | None) -> np.ndarray:
    if inputs is None or inputs.body_twist is None:
        return np.full(2, np.nan)
    return np.array(inputs.body_twist, dtype=float)


def _force(inputs: Inputs | None) -> np.ndarray:
    return np.array(inputs.external_force if inputs is not None else (0.0, 0.0, 0.0), dtype=float)


@dataclass
class RunResult:
    """What :func:`run_scenario` produced.

    ``out_dir`` is the bag directory; ``summary`` the dict written to
    ``summary.json``; ``series`` the recorded samples; ``final`` the last
    Snapshot; ``plots`` the PNG paths; ``interrupted`` True after Ctrl-C.
    """

    scenario: Scenario
    out_dir: Path
    summary: dict
    series: RunSeries
    final: Any
    plots: list = field(default_factory=list)
    interrupted: bool = False
    #: 0, or 130/143 when SIGINT/SIGTERM ended the run.
    exit_code: int = 0

    @property
    def summary_path(self) -> Path:
        return self.out_dir / 'summary.json'


# ----------------------------------------------------------------------------- summary

def summarize(series: RunSeries, final, *, scenario: Scenario, dt: float,
              steps: int, wall_time: float, interrupted: bool, error: str | None,
              goal_reached: bool | None, message_count: int) -> dict:
    """The summary of a run (what ``summary.json`` holds); see docs/validation.md.

    ``distance``: length (m) of the base path through the recorded samples
    (3-D); ``displacement``: planar distance (m) from the start to the end;
    per-wheel statistics over the recorded samples: ``slip_mean``,
    ``slip_peak`` (largest ``|slip|``), ``sinkage_mean`` and ``sinkage_peak``
    (m, sinkage counted as 0 out of contact); ``energy_used`` (J) is the
    engine's integral of the positive motor power over every step.
    """
    pos = series.base_position
    distance = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))) if len(pos) > 1 else 0.0
    sink = np.maximum(series.sinkage, 0.0)
    wheels = {}
    for i, name in enumerate(series.wheel_names):
        wheels[name] = {
            'slip_mean': float(np.mean(series.slip[:, i])),
            'slip_peak': float(np.max(np.abs(series.slip[:, i]))),
            'sinkage_mean': float(np.mean(sink[:, i])),
            'sinkage_peak': float(np.max(sink[:, i])),
        }
    return _summary_dict(final, scenario=scenario, dt=dt, steps=steps, wall_time=wall_time,
                         interrupted=interrupted, error=error, goal_reached=goal_reached,
                         message_count=message_count, samples=len(series.time),
                         distance=distance,
                         displacement=float(np.hypot(*(pos[-1, :2] - pos[0, :2]))),
                         wheels=wheels)


def _summary_dict(final, *, scenario, dt, steps, wall_time, interrupted, error, goal_reached,
                  message_count, samples, distance, displacement, wheels) -> dict:
    from terrasim_ros.core.spatial import quat_to_matrix, rpy_from_matrix
    q = np.asarray(final.base_quaternion, dtype=float)
    sim_time = float(final.time)
    return {
        'scenario': scenario.name,
        'source': scenario.source,
        'rover': scenario.rover,
        'soil': scenario.soil,
        'terrain': scenario.terrain,
        'initial_pose': {'x': scenario.initial_pose.x, 'y': scenario.initial_pose.y,
                         'yaw': scenario.initial_pose.yaw},
        'duration_requested': scenario.duration,
        'duration': sim_time,
        'dt': dt,
        'steps': int(steps),
        'publish_rate': scenario.publish_rate,
        'samples': int(samples),
        'messages': int(message_count),
        'interrupted': bool(interrupted),
        'error': error,
        'goal_reached': goal_reached,
        'distance': float(distance),
        'displacement': float(displacement),
        'final_pose': {
            'position': [float(v) for v in final.base_position],
            'orientation': [float(v) for v in q],
            'rpy': [float(v) for v in rpy_from_matrix(quat_to_matrix(q))],
        },
        'wheels': wheels,
        'energy_used': float(final.energy_used),
        'wall_time': float(wall_time),
        'real_time_factor': sim_time / wall_time if wall_time > 0 else None,
    }


# ----------------------------------------------------------------------------- recording

class _Recorder:
    """Adds the topics and turns snapshots and inputs into bag messages.

    Topics: every row of :func:`terrasim_ros.ros_messages.topic_table` except
    ``diagnostics`` (the node's real-time diagnostics have no meaning
    headless), plus :data:`EXTERNAL_FORCE_TOPIC`.
    """

    def __init__(self, writer, model, dem):
        from terrasim_ros import ros_messages as rm
        self.rm = rm
        self.writer = writer
        self.model = model
        self.dem = dem
        from terrasim_ros.core.link_frames import link_tree
        self.link_tree = link_tree(model) if rm.TF_AVAILABLE else None
        from terrasim_ros.core.engine import GRAVITY
        from terrasim_ros.sensor_messages import SensorSuite
        self.sensors = SensorSuite(model, gravity=GRAVITY, odom_frame=ODOM_FRAME,
                                   base_frame=BASE_FRAME)
        self.table = [spec for spec in rm.topic_table([w.name for w in model.wheels],
                                                      extra=self.sensors.topics())
                      if spec.name != rm.DIAGNOSTICS]
        rm.add_topics(writer, self.table)
        self.names = {spec.name for spec in self.table}
        writer.add_topic(EXTERNAL_FORCE_TOPIC, 'geometry_msgs/msg/WrenchStamped', 'default')
        self.has_steering = len(model.steering) > 0
        self.count = 0

    def _write(self, topic, msg, t):
        self.writer.write_message(topic, msg, _ns(t))
        self.count += 1

    def latched(self, t: float):
        rm = self.rm
        self._write(rm.ROBOT_DESCRIPTION, rm.string_message(self.model.urdf_xml), t)
        self._write(rm.TERRAIN, rm.terrain_marker(self.dem, frame_id=ODOM_FRAME, time_s=t), t)
        if self.link_tree is not None:
            from terrasim_ros.tf_frames import static_tf_message
            self._write(rm.TF_STATIC, static_tf_message(self.link_tree, time_s=t,
                                                        base_frame=BASE_FRAME), t)

    def state(self, snap):
        t = float(snap.time)
        for topic, msg in self.rm.snapshot_messages(snap, odom_frame=ODOM_FRAME,
                                                    base_frame=BASE_FRAME,
                                                    link_tree=self.link_tree):
            self._write(topic, msg, t)
        for topic, msg in self.sensors.messages(snap):
            self._write(topic, msg, t)

    def inputs(self, t: float, inputs: Inputs, nw: int, ns: int):
        rm = self.rm
        if inputs.body_twist is not None:
            self._write(rm.CMD_VEL, rm.twist_message(*inputs.body_twist), t)
        else:
            self._write(rm.WHEEL_COMMANDS,
                        rm.float64_array_message(inputs.wheel_speed_array(nw).tolist()), t)
            if self.has_steering:
                self._write(rm.STEERING_COMMANDS,
                            rm.float64_array_message(inputs.steering_array(ns).tolist()), t)
        from geometry_msgs.msg import WrenchStamped
        w = WrenchStamped()
        w.header.stamp = rm.stamp(t)
        w.header.frame_id = ODOM_FRAME
        fx, fy, fz = (float(v) for v in inputs.external_force)
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = fx, fy, fz
        self._write(EXTERNAL_FORCE_TOPIC, w, t)


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


# ----------------------------------------------------------------------------- the run

def load_model(scenario: Scenario):
    """Load (rover, soil, dem) named by the scenario; errors name the scenario key."""
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.core.soil import load_soil
    from terrasim_ros.core.terrain import terrain_from_spec
    out = []
    for key, loader in (('rover', load_rover), ('soil', load_soil),
                        ('terrain', terrain_from_spec)):
        try:
            out.append(loader(getattr(scenario, key)))
        except (ValueError, FileNotFoundError) as exc:
            raise ScenarioError(scenario.source, key, str(exc)) from None
    return tuple(out)


def _progress_bar(progress, total: float):
    enabled = progress is True or (progress == 'auto' and _isatty(sys.stderr))
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=round(total, 3), unit='s', unit_scale=False, file=sys.stderr,
                delay=PROGRESS_MIN_WALL, desc='simulating', leave=False,
                bar_format='{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s sim '
                           '[{elapsed}<{remaining}]')


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def run_scenario(scenario: Scenario, out_dir, *, progress: Any = 'auto', plots: bool = True,
                 publish_rate: float | None = None, duration: float | None = None,
                 bag_options: dict | None = None, keep_series: bool = True,
                 interrupts=None) -> RunResult:
    """Run ``scenario`` headless into the bag directory ``out_dir``; see the module docstring.

    ``progress``: ``'auto'`` (a tqdm bar on stderr when it is a TTY, shown once
    the run has taken :data:`PROGRESS_MIN_WALL` s), True (always) or False.
    ``plots``: draw the PNG plots from the bag.  ``publish_rate`` (Hz) and
    ``duration`` (s) override the scenario's.  ``bag_options``: keyword
    arguments for :class:`~terrasim_ros.rosbag.BagWriter`.  ``keep_series``:
    keep every sample in :attr:`RunResult.series` (memory grows with the
    duration); False streams the samples to the bag only (``series`` is None;
    the summary is computed incrementally either way).  ``interrupts``: an
    entered :class:`~terrasim_ros.run_control.Interrupts` of the caller (the
    CLI installs it before it reads the scenario); default: one for this run.
    """
    from terrasim_ros.run_control import Interrupts
    if interrupts is not None:
        return _run(scenario, out_dir, interrupts, progress=progress, plots=plots,
                    publish_rate=publish_rate, duration=duration, bag_options=bag_options,
                    keep_series=keep_series)
    with Interrupts() as stop:
        return _run(scenario, out_dir, stop, progress=progress, plots=plots,
                    publish_rate=publish_rate, duration=duration, bag_options=bag_options,
                    keep_series=keep_series)


def _run(scenario, out_dir, stop, *, progress, plots, publish_rate, duration, bag_options,
         keep_series) -> RunResult:
    from terrasim_ros.core.engine import Simulator, SimulationError
    from terrasim_ros.rosbag import BagWriter
    from terrasim_ros.run_control import RunningSummary
    if publish_rate is not None or duration is not None:
        scenario = scenario.with_changes(
            publish_rate=float(publish_rate or scenario.publish_rate),
            duration=float(duration or scenario.duration))
    rover, soil, dem = load_model(scenario)
    nw, ns = len(rover.wheels), len(rover.steering)
    check_against_rover(scenario, n_wheels=nw, n_steering=ns)
    kwargs = {} if scenario.dt is None else {'dt': scenario.dt}
    sim = Simulator(rover, soil, dem, **kwargs)
    dt = float(getattr(sim, 'dt', scenario.dt or 0.0))
    pose = scenario.initial_pose
    sim.reset(pose.x, pose.y, pose.yaw)
    total = max(1, int(round(scenario.duration / dt)))
    spp = max(1, int(round(1.0 / (scenario.publish_rate * dt))))
    driver = scenario.inputs if isinstance(scenario.inputs, GoalDriver) else None
    changes = sorted(set() if driver is not None else {
        int(round(b / dt)) for b in scenario.inputs.boundaries(scenario.duration)})

    out_dir = Path(out_dir)
    options = dict(bag_options or {})
    options.setdefault('custom_data', {'recorded_by': 'terrasim_ros headless run',
                                       'rover': str(scenario.rover), 'soil': str(scenario.soil),
                                       'terrain': str(scenario.terrain)})
    writer = BagWriter(out_dir, **options)
    out_dir = writer.directory
    series = _SeriesBuilder() if keep_series else None
    stats = RunningSummary()
    error = None
    interrupted = False
    goal_reached = False if driver is not None else None
    wall0 = time.monotonic()
    bar = None
    snap = sim.snapshot()
    k = 0
    failure = None
    message_count = 0
    inputs = None
    try:
        bar = _progress_bar(progress, total * dt)
        recorder = _Recorder(writer, rover, dem)
        recorder.latched(float(snap.time))

        def record(state):
            recorder.state(state)
            stats.add(state)
            if series is not None:
                series.add(state)

        record(snap)
        change_set = set(changes)
        next_change = iter(changes)
        change = next(next_change, total)
        while k < total:
            if stop.flag.is_set():
                interrupted = True
                break
            tick = k % spp == 0
            while change <= k:
                change = next(next_change, total)
            if driver is not None:
                if tick or inputs is None:
                    inputs = _driver_inputs(driver, snap)
            else:
                inputs = scenario.inputs.inputs_at((k + 0.5) * dt)
            if tick or k in change_set:
                _apply(sim, inputs, nw, ns)
                recorder.inputs(float(snap.time), inputs, nw, ns)
                if series is not None:
                    series.set_inputs(inputs)
            if driver is not None and inputs.goal_reached:
                goal_reached = True
                if driver.stop_at_goal:
                    break
            nxt = min((k // spp + 1) * spp, total, change)
            try:
                with stop.steps():
                    sim.step(nxt - k)
            except SimulationError as exc:
                failure = exc
                error = str(exc)
                k = int(sim.steps)
                snap = sim.snapshot()
                break
            except KeyboardInterrupt:          # a second signal during the steps
                interrupted = True
                k = int(sim.steps)
                snap = sim.snapshot()
                break
            k = nxt
            snap = sim.snapshot()
            if k % spp == 0 or k == total:
                record(snap)
            if bar is not None:
                bar.update(round(float(snap.time), 3) - bar.n)
        if stop.flag.is_set():
            interrupted = True
        if stats.last_snapshot is not snap and float(snap.time) != stats.last_time:
            record(snap)
        if series is not None:
            series.set_inputs(inputs)
        message_count = recorder.count
    finally:
        if bar is not None:
            bar.close()
        writer.close()
    wall = time.monotonic() - wall0
    summary = _summary_dict(snap, scenario=scenario, dt=dt, steps=k, wall_time=wall,
                            interrupted=interrupted, error=error, goal_reached=goal_reached,
                            message_count=message_count, samples=stats.samples,
                            distance=stats.distance, displacement=stats.displacement,
                            wheels=stats.wheels())
    if stop.signal_name is not None:
        summary['signal'] = stop.signal_name
    result = RunResult(scenario=scenario, out_dir=out_dir, summary=summary,
                       series=series.build() if series is not None else None, final=snap,
                       interrupted=interrupted)
    result.exit_code = stop.exit_code if interrupted else 0
    summary['plots'] = []
    _write_json(out_dir / 'summary.json', summary)     # complete before the plots start
    if plots and failure is None and not stop.flag.is_set():
        result.plots = _draw_plots(out_dir, dem, scenario.name)
        summary['plots'] = [str(p.relative_to(out_dir)) for p in result.plots]
        _write_json(out_dir / 'summary.json', summary)
    if failure is not None:
        raise failure
    return result


def _driver_inputs(driver: GoalDriver, snap) -> Inputs:
    from terrasim_ros.core.scenario import yaw_of_quaternion
    x, y = float(snap.base_position[0]), float(snap.base_position[1])
    return driver.command(x, y, yaw_of_quaternion(snap.base_quaternion))


def _apply(sim, inputs: Inputs, nw: int, ns: int) -> None:
    if inputs.body_twist is not None:
        sim.set_body_twist(float(inputs.body_twist[0]), float(inputs.body_twist[1]))
    else:
        sim.set_wheel_speeds(inputs.wheel_speed_array(nw))
        if ns:
            sim.set_steering(inputs.steering_array(ns))
    sim.set_external_force(np.array(inputs.external_force, dtype=float))


def _draw_plots(out_dir: Path, dem, title: str) -> list:
    """The bag's PNG plots (terrasim_ros.plots.plot_bag) into ``out_dir/plots``."""
    from terrasim_ros import plots as plots_mod
    made = plots_mod.plot_bag(out_dir, out_dir / 'plots', dem=dem, title=title)
    return [Path(p) for p in made.values()]


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + '\n', encoding='utf-8')
    tmp.replace(path)


def run_file(path, out_dir, **options) -> RunResult:
    """:func:`load_scenario` then :func:`run_scenario`."""
    return run_scenario(load_scenario(path), out_dir, **options)
