"""Headless scenarios: the scenario file model, strict parsing, input schedules, a goal driver.

A scenario file (YAML, ``config/scenarios/*.yaml``) names what to simulate and
what to command; ``terrasim run`` (``terrasim_ros.headless``) runs it and writes
a bag.  This module is ROS-free and does not import the engine: it only parses
and validates, and turns (time, pose) into the inputs to apply.

File format (every key; units SI unless the key says ``_deg``)::

    name: drawbar_pull            # optional, str; default: the file's stem
    description: ...              # optional, free text
    rover: el_dorado_ii           # required: a shipped rover name or a YAML path
    soil: toyoura_flat            # required: a shipped soil name or a YAML path
    terrain: flat                 # required: 'flat' | 'slope:<deg>[:<direction_deg>]'
                                  #   | 'random:<seed>[:<rms_height>[:<correlation_length>]]'
                                  #   | a DEM file path | a shipped terrain name
                                  #   (see terrasim_ros.core.terrain.terrain_from_spec)
    initial_pose:                 # optional; default x = y = yaw = 0
      x: 0.0                      # m
      y: 0.0                      # m
      yaw: 0.0                    # rad  (or yaw_deg: degrees; not both)
    duration: 8.0                 # required, s, > 0, <= max_duration
    max_duration: 86400.0         # optional, s, guard on duration; default one day
    dt: 0.005                     # optional, s, [1e-4, 0.02]; default: the engine's DEFAULT_DT
    publish_rate: 50.0            # optional, Hz, bag recording rate; default 50
    inputs:                       # required: exactly one of schedule / driver
      schedule:                   # piecewise-constant segments, run in order from t = 0
        - duration: 2.0           # s, > 0; may be omitted on the last segment only
                                  #   (then it lasts to the end of the run)
          body_twist: {vx: 0.05, wz: 0.0}   # m/s, rad/s  (or:)
          wheel_speeds: 2.0       # rad/s: one number for every wheel or a list (nw)
          steering: [0, 0]        # rad, list (ns), only with wheel_speeds
          external_force: [-20, 0, 0]   # N, (3,), inertial frame, at the base
      driver:                     # goal-seeking driver (a heading controller)
        goal: {x: 5.0, y: 5.0}    # m
        speed: 0.05               # m/s, > 0
        tolerance: 0.1            # m, > 0; optional, default 0.1
        heading_gain: 1.0         # 1/s, > 0; optional, default 1.0
        max_turn_rate: 0.5        # rad/s, > 0; optional, default 0.5
        stop_at_goal: true        # optional, default true: end the run at the goal
        external_force: [0, 0, 0] # N; optional, default zero
    experiment:                   # optional: what ``terrasim experiment`` sweeps
      kind: drawbar_pull          # drawbar_pull | slope_climb | rough_terrain
      resistance: [0, 10, 20]     # N (drawbar_pull only): backward force values
      slopes_deg: [0, 3, 6]       # deg (slope_climb only): slope angles
      steady_from: 3.0            # s (drawbar_pull, slope_climb): start of the
                                  #   steady-state averaging window

A segment states all inputs during it: a key it omits takes its default
(wheels stopped, steering straight, no external force).  After the last
segment with a duration ends, the same defaults apply.

Every error is a :class:`ScenarioError` naming the file and the key path
(``inputs.schedule[1].wheel_speeds``).  Unknown keys, duplicate keys, wrong
types, non-finite numbers and out-of-range values are all errors.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from terrasim_ros.core.yamlio import load_yaml, one_line

from terrasim_ros.paths import resolve_named

__all__ = [
    'ScenarioError', 'Pose2D', 'Inputs', 'Segment', 'Schedule', 'GoalDriver',
    'ExperimentSpec', 'Scenario', 'load_scenario', 'parse_scenario',
    'check_against_rover', 'yaw_of_quaternion', 'wrap_angle',
    'DEFAULT_PUBLISH_RATE', 'EXPERIMENT_KINDS',
]

DEFAULT_PUBLISH_RATE = 50.0
EXPERIMENT_KINDS = ('drawbar_pull', 'slope_climb', 'rough_terrain')


class ScenarioError(ValueError):
    """A scenario file or value is invalid.  ``source`` is the file, ``key`` the key path."""

    def __init__(self, source: str, key: str, message: str):
        self.source = str(source)
        self.key = key
        self.reason = message
        where = f'{self.source}: {key}' if key else self.source
        super().__init__(f'{where}: {message}')


# ----------------------------------------------------------------------------- model

@dataclass(frozen=True)
class Pose2D:
    """Planar pose: ``x``, ``y`` (m), ``yaw`` (rad).  The height comes from the terrain."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class Inputs:
    """The inputs to apply at one instant.

    Exactly one of ``body_twist`` (``(vx m/s, wz rad/s)``) and ``wheel_speeds``
    (rad/s: a float for every wheel, or a tuple of ``nw``) is set.
    ``steering`` (rad, tuple of ``ns``) is ``None`` with a body twist (the
    rover's layout sets it) and otherwise the commanded angles (``None`` =
    straight).  ``external_force`` (N, ``(3,)``, inertial frame).
    ``goal_reached`` is True once a driver is within tolerance of its goal.
    """

    body_twist: tuple | None = None
    wheel_speeds: float | tuple | None = None
    steering: tuple | None = None
    external_force: tuple = (0.0, 0.0, 0.0)
    goal_reached: bool = False

    def wheel_speed_array(self, nw: int) -> np.ndarray:
        """Wheel speeds as an array ``(nw,)`` (rad/s); requires ``wheel_speeds`` set."""
        if self.wheel_speeds is None:
            raise ValueError('these inputs command a body twist, not wheel speeds')
        if isinstance(self.wheel_speeds, tuple):
            if len(self.wheel_speeds) != nw:
                raise ValueError(f'{len(self.wheel_speeds)} wheel speeds for {nw} wheels')
            return np.array(self.wheel_speeds, dtype=float)
        return np.full(nw, float(self.wheel_speeds))

    def steering_array(self, ns: int) -> np.ndarray:
        """Steering angles ``(ns,)`` (rad); zeros when not commanded."""
        if self.steering is None:
            return np.zeros(ns)
        if len(self.steering) != ns:
            raise ValueError(f'{len(self.steering)} steering angles for {ns} steering joints')
        return np.array(self.steering, dtype=float)


STOP = Inputs(wheel_speeds=0.0)


@dataclass(frozen=True)
class Segment:
    """One piece of a schedule: the inputs held for ``duration`` s (None = to the end)."""

    duration: float | None
    inputs: Inputs


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant inputs: segments run back to back from t = 0."""

    segments: tuple

    def start_times(self) -> tuple:
        """Start time (s) of each segment; a tuple as long as ``segments``."""
        out, t = [], 0.0
        for seg in self.segments:
            out.append(t)
            t = math.inf if seg.duration is None else t + seg.duration
        return tuple(out)

    def end_time(self) -> float:
        """Time (s) the last segment ends (inf when it has no duration)."""
        last = self.segments[-1]
        return math.inf if last.duration is None else self.start_times()[-1] + last.duration

    def boundaries(self, until: float) -> tuple:
        """Times (s) in ``(0, until)`` where the inputs change, increasing."""
        times = list(self.start_times()[1:]) + [self.end_time()]
        return tuple(t for t in times if 0.0 < t < until)

    def inputs_at(self, t: float) -> Inputs:
        """The inputs in force at time ``t`` (s): segment ``i`` covers ``[start_i, end_i)``."""
        starts = self.start_times()
        for seg, start in zip(self.segments, starts):
            end = math.inf if seg.duration is None else start + seg.duration
            if start <= t < end:
                return seg.inputs
        return STOP


@dataclass(frozen=True)
class GoalDriver:
    """Drive toward a goal with a proportional heading controller.

    ``command(x, y, yaw)`` gives a body twist: ``wz = clip(heading_gain * e,
    +-max_turn_rate)`` with ``e`` the heading error (rad, wrapped to (-pi, pi]),
    and ``vx = speed * max(0, cos e)`` (no driving away from the goal).  Within
    ``tolerance`` (m) of the goal it commands zero and reports ``goal_reached``.
    """

    goal: tuple
    speed: float
    tolerance: float = 0.1
    heading_gain: float = 1.0
    max_turn_rate: float = 0.5
    stop_at_goal: bool = True
    external_force: tuple = (0.0, 0.0, 0.0)

    def heading_error(self, x: float, y: float, yaw: float) -> float:
        """Bearing of the goal minus ``yaw`` (rad), wrapped to (-pi, pi]."""
        bearing = math.atan2(self.goal[1] - y, self.goal[0] - x)
        return wrap_angle(bearing - yaw)

    def distance(self, x: float, y: float) -> float:
        """Planar distance (m) from (x, y) to the goal."""
        return math.hypot(self.goal[0] - x, self.goal[1] - y)

    def command(self, x: float, y: float, yaw: float) -> Inputs:
        """Inputs for the rover at (x, y) m heading ``yaw`` rad."""
        if self.distance(x, y) <= self.tolerance:
            return Inputs(body_twist=(0.0, 0.0), external_force=self.external_force,
                          goal_reached=True)
        err = self.heading_error(x, y, yaw)
        wz = min(max(self.heading_gain * err, -self.max_turn_rate), self.max_turn_rate)
        vx = self.speed * max(0.0, math.cos(err))
        return Inputs(body_twist=(vx, wz), external_force=self.external_force)


@dataclass(frozen=True)
class ExperimentSpec:
    """What ``terrasim experiment`` sweeps.  ``values`` are N (drawbar_pull) or deg (slope_climb)."""

    kind: str
    values: tuple = ()
    steady_from: float | None = None


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario (see the module docstring for the file format).

    ``rover`` and ``soil`` are resolved file paths (str); ``terrain`` is a
    generator spec (``'flat'``, ``'slope:<deg>'``, ``'random:<seed>'``) or a
    resolved DEM path; ``inputs`` is a :class:`Schedule` or :class:`GoalDriver`.
    ``dt`` is None for the engine's default step.
    """

    name: str
    rover: str
    soil: str
    terrain: str
    duration: float
    inputs: Any
    initial_pose: Pose2D = field(default_factory=Pose2D)
    dt: float | None = None
    publish_rate: float = DEFAULT_PUBLISH_RATE
    description: str = ''
    experiment: ExperimentSpec | None = None
    source: str = '<memory>'

    def with_changes(self, **changes) -> 'Scenario':
        """A copy with fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)


def wrap_angle(a: float) -> float:
    """Angle ``a`` (rad) wrapped to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi


def yaw_of_quaternion(q) -> float:
    """Heading (rad) of the body x axis projected on the horizontal plane; ``q`` xyzw (4,)."""
    x, y, z, w = (float(v) for v in q)
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + z * w)
    return math.atan2(r10, r00)


# ----------------------------------------------------------------------------- parsing

class _Ctx:
    """Parsing context: the file and the base directory for relative paths."""

    def __init__(self, source: str, base_dir: Path):
        self.source = source
        self.base_dir = base_dir

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.source, key, message)

    def mapping(self, value, key: str, allowed, required=()) -> dict:
        if not isinstance(value, Mapping):
            raise self.error(key or '<top level>', f'must be a mapping, got {_kind(value)}')
        for k in value:
            if not isinstance(k, str):
                raise self.error(key or '<top level>', f'keys must be strings, got {k!r}')
            if k not in allowed:
                raise self.error(_join(key, k), f'unknown key (allowed: {", ".join(allowed)})')
        for k in required:
            if k not in value:
                raise self.error(_join(key, k), 'required key is missing')
        return dict(value)

    def number(self, value, key: str, *, minimum=None, maximum=None,
               positive=False, integer=False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f'must be a number, got {_kind(value)}')
        if integer and not isinstance(value, int):
            raise self.error(key, f'must be an integer, got {value!r}')
        v = float(value)
        if not math.isfinite(v):
            raise self.error(key, f'must be finite, got {value!r}')
        if positive and v <= 0.0:
            raise self.error(key, f'must be > 0, got {value!r}')
        if minimum is not None and v < minimum:
            raise self.error(key, f'must be >= {minimum}, got {value!r}')
        if maximum is not None and v > maximum:
            raise self.error(key, f'must be <= {maximum}, got {value!r}')
        return v

    def vector(self, value, key: str, length=None) -> tuple:
        if not isinstance(value, (list, tuple)):
            raise self.error(key, f'must be a list of numbers, got {_kind(value)}')
        if length is not None and len(value) != length:
            raise self.error(key, f'must have {length} elements, got {len(value)}')
        if not value:
            raise self.error(key, 'must not be empty')
        return tuple(self.number(v, f'{key}[{i}]') for i, v in enumerate(value))

    def string(self, value, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f'must be a non-empty string, got {_kind(value)}')
        return value.strip()

    def boolean(self, value, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(key, f'must be true or false, got {_kind(value)}')
        return value

    def resource(self, value, key: str, kind: str) -> str:
        text = self.string(value, key)
        candidate = Path(text).expanduser()
        if not candidate.is_absolute() and ('/' in text or text.endswith(('.yaml', '.yml'))):
            candidate = self.base_dir / candidate
            if candidate.is_file():
                return str(candidate)
        try:
            return str(resolve_named(kind, text))
        except FileNotFoundError as exc:
            raise self.error(key, str(exc)) from None


def _kind(value) -> str:
    if value is None:
        return 'nothing (null)'
    return f'{type(value).__name__} {value!r}' if not isinstance(value, (dict, list)) \
        else type(value).__name__


def _join(prefix: str, key: str) -> str:
    return f'{prefix}.{key}' if prefix else key


_TOP_KEYS = ('name', 'description', 'rover', 'soil', 'terrain', 'initial_pose',
             'duration', 'max_duration', 'dt', 'publish_rate', 'inputs', 'experiment')

#: The stable engine step range (s) is the engine's (found by trial, issue 13;
#: engine.MIN_DT, MAX_DT).  The node's physics_rate range is 1/dt.
from terrasim_ros.core.engine import MAX_DT, MIN_DT  # noqa: E402

#: Default guard on ``duration`` (s of simulated time): one simulated day.
#: A scenario may raise it with its own ``max_duration`` key.
DEFAULT_MAX_DURATION = 86400.0
_SEGMENT_KEYS = ('duration', 'body_twist', 'wheel_speeds', 'steering', 'external_force')
_DRIVER_KEYS = ('goal', 'speed', 'tolerance', 'heading_gain', 'max_turn_rate',
                'stop_at_goal', 'external_force')


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file; ``path`` is a file or a shipped scenario name.

    Relative rover/soil/DEM paths in the file are taken relative to the file.
    Raises :class:`ScenarioError` (a ValueError) naming the file and the key.
    """
    text_path = str(path)
    try:
        file = resolve_named('scenarios', text_path)
    except FileNotFoundError as exc:
        raise ScenarioError(text_path, '', str(exc)) from None
    try:
        text = Path(file).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(file), '', f'cannot read: {exc}') from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(str(file), '', f'invalid YAML: {one_line(exc)}') from None
    return parse_scenario(data, source=str(file), base_dir=Path(file).parent,
                          default_name=Path(file).stem)


def parse_scenario(data, *, source: str = '<memory>', base_dir=None,
                   default_name: str = 'scenario') -> Scenario:
    """Validate a scenario given as already-loaded YAML data (a mapping)."""
    ctx = _Ctx(source, Path(base_dir) if base_dir is not None else Path.cwd())
    top = ctx.mapping(data, '', _TOP_KEYS,
                      required=('rover', 'soil', 'terrain', 'duration', 'inputs'))
    name = ctx.string(top['name'], 'name') if 'name' in top else default_name
    if not re.fullmatch(r'[A-Za-z0-9_.-]+', name):
        raise ctx.error('name', f'must use only letters, digits, "_", "." and "-", got {name!r}')
    description = top.get('description', '')
    if not isinstance(description, str):
        raise ctx.error('description', f'must be a string, got {_kind(description)}')
    rover = ctx.resource(top['rover'], 'rover', 'rovers')
    soil = ctx.resource(top['soil'], 'soil', 'soils')
    terrain = _parse_terrain(ctx, top['terrain'])
    pose = _parse_pose(ctx, top.get('initial_pose', {}))
    duration = ctx.number(top['duration'], 'duration', positive=True)
    max_duration = ctx.number(top.get('max_duration', DEFAULT_MAX_DURATION), 'max_duration',
                              positive=True)
    if duration > max_duration:
        raise ctx.error('duration', f'{duration:g} s exceeds max_duration = {max_duration:g} s '
                        f'(set max_duration in the scenario to run longer)')
    dt = None
    if 'dt' in top and top['dt'] is not None:
        dt = ctx.number(top['dt'], 'dt', positive=True, minimum=MIN_DT, maximum=MAX_DT)
        if dt > duration:
            raise ctx.error('dt', f'step {dt} s is longer than the duration {duration} s')
    publish_rate = DEFAULT_PUBLISH_RATE
    if 'publish_rate' in top:
        publish_rate = ctx.number(top['publish_rate'], 'publish_rate', positive=True,
                                  maximum=10000.0)
        if dt is not None and publish_rate * dt > 1.0 + 1e-9:
            raise ctx.error('publish_rate', f'{publish_rate} Hz is faster than the physics '
                            f'rate {1.0 / dt:g} Hz (dt = {dt} s)')
    inputs = _parse_inputs(ctx, top['inputs'])
    experiment = _parse_experiment(ctx, top['experiment'], duration) \
        if 'experiment' in top else None
    return Scenario(name=name, rover=rover, soil=soil, terrain=terrain, duration=duration,
                    inputs=inputs, initial_pose=pose, dt=dt, publish_rate=publish_rate,
                    description=description, experiment=experiment, source=source)


def _parse_terrain(ctx: _Ctx, value) -> str:
    """Validate the terrain spec.  Generator specs are generated once to check them
    (cheap); a file is resolved (relative to the scenario file first) and checked to
    exist; it is read when the run starts."""
    from terrasim_ros.core import terrain as terrain_mod
    text = ctx.string(value, 'terrain')
    head = text.partition(':')[0].lower()
    if head in ('flat', 'slope', 'random'):
        try:
            terrain_mod.terrain_from_spec(text)
        except terrain_mod.DEMError as exc:
            raise ctx.error('terrain', str(exc)) from None
        if head == 'slope' and abs(float(text.split(':')[1])) >= 60.0:
            raise ctx.error('terrain', f'slope angle must be within (-60, 60) deg, got {text!r}')
        return text
    if text.startswith('package://'):      # resolved as the node and terrain_from_spec do
        try:
            path = terrain_mod._resolve_terrain_path(text)
        except terrain_mod.DEMError as exc:
            raise ctx.error('terrain', str(exc)) from None
        if not path.is_file():
            raise ctx.error('terrain', f'DEM file not found: {text!r} ({path})')
        return str(path)
    bare = text[len('file://'):] if text.startswith('file://') else text
    path = Path(bare).expanduser()
    if not path.is_absolute() and (ctx.base_dir / path).is_file():
        return str(ctx.base_dir / path)
    if path.is_file():
        return str(path)
    if '/' not in bare:
        try:
            return str(resolve_named('terrains', bare,
                                     suffixes=('.yaml', '.asc', '.npz', '.tif', '.tiff')))
        except FileNotFoundError:
            pass
    raise ctx.error('terrain', f'DEM file not found: {text!r} (looked beside the scenario '
                    'file, in the working directory and in config/terrains; or use flat, '
                    'slope:<deg>, random:<seed>)')


def _parse_pose(ctx: _Ctx, value) -> Pose2D:
    key = 'initial_pose'
    pose = ctx.mapping(value, key, ('x', 'y', 'yaw', 'yaw_deg'))
    if 'yaw' in pose and 'yaw_deg' in pose:
        raise ctx.error(_join(key, 'yaw_deg'), 'give yaw (rad) or yaw_deg, not both')
    from terrasim_ros.core.terrain import MAX_ABS_POSITION as B, MAX_ABS_YAW as Y
    x = ctx.number(pose.get('x', 0.0), _join(key, 'x'), minimum=-B, maximum=B)
    y = ctx.number(pose.get('y', 0.0), _join(key, 'y'), minimum=-B, maximum=B)
    if 'yaw_deg' in pose:
        yaw = math.radians(ctx.number(pose['yaw_deg'], _join(key, 'yaw_deg'),
                                      minimum=-math.degrees(Y), maximum=math.degrees(Y)))
    else:
        yaw = ctx.number(pose.get('yaw', 0.0), _join(key, 'yaw'), minimum=-Y, maximum=Y)
    return Pose2D(x, y, wrap_angle(yaw))


def _parse_force(ctx: _Ctx, value, key: str) -> tuple:
    return ctx.vector(value, key, length=3)


def _parse_inputs(ctx: _Ctx, value):
    spec = ctx.mapping(value, 'inputs', ('schedule', 'driver'))
    if ('schedule' in spec) == ('driver' in spec):
        raise ctx.error('inputs', 'give exactly one of schedule and driver')
    if 'schedule' in spec:
        return _parse_schedule(ctx, spec['schedule'])
    return _parse_driver(ctx, spec['driver'])


def _parse_schedule(ctx: _Ctx, value) -> Schedule:
    key = 'inputs.schedule'
    if not isinstance(value, list):
        raise ctx.error(key, f'must be a list of segments, got {_kind(value)}')
    if not value:
        raise ctx.error(key, 'must hold at least one segment')
    segments = []
    for i, item in enumerate(value):
        k = f'{key}[{i}]'
        seg = ctx.mapping(item, k, _SEGMENT_KEYS)
        if 'duration' in seg:
            duration = ctx.number(seg['duration'], _join(k, 'duration'), positive=True)
        elif i == len(value) - 1:
            duration = None
        else:
            raise ctx.error(_join(k, 'duration'),
                            'required on every segment but the last')
        if 'body_twist' in seg and 'wheel_speeds' in seg:
            raise ctx.error(_join(k, 'wheel_speeds'), 'give body_twist or wheel_speeds, not both')
        if 'body_twist' in seg and 'steering' in seg:
            raise ctx.error(_join(k, 'steering'), 'steering goes with wheel_speeds; with a '
                            'body_twist the rover layout sets the steering')
        force = _parse_force(ctx, seg['external_force'], _join(k, 'external_force')) \
            if 'external_force' in seg else (0.0, 0.0, 0.0)
        if 'body_twist' in seg:
            tk = _join(k, 'body_twist')
            tw = ctx.mapping(seg['body_twist'], tk, ('vx', 'wz'))
            twist = (ctx.number(tw.get('vx', 0.0), _join(tk, 'vx')),
                     ctx.number(tw.get('wz', 0.0), _join(tk, 'wz')))
            inputs = Inputs(body_twist=twist, external_force=force)
        else:
            speeds = 0.0
            if 'wheel_speeds' in seg:
                wk = _join(k, 'wheel_speeds')
                raw = seg['wheel_speeds']
                speeds = ctx.vector(raw, wk) if isinstance(raw, (list, tuple)) \
                    else ctx.number(raw, wk)
            steering = ctx.vector(seg['steering'], _join(k, 'steering')) \
                if 'steering' in seg else None
            inputs = Inputs(wheel_speeds=speeds, steering=steering, external_force=force)
        segments.append(Segment(duration, inputs))
    return Schedule(tuple(segments))


def _parse_driver(ctx: _Ctx, value) -> GoalDriver:
    key = 'inputs.driver'
    d = ctx.mapping(value, key, _DRIVER_KEYS, required=('goal', 'speed'))
    gk = _join(key, 'goal')
    goal = ctx.mapping(d['goal'], gk, ('x', 'y'), required=('x', 'y'))
    kw = {}
    for name in ('tolerance', 'heading_gain', 'max_turn_rate'):
        if name in d:
            kw[name] = ctx.number(d[name], _join(key, name), positive=True)
    if 'stop_at_goal' in d:
        kw['stop_at_goal'] = ctx.boolean(d['stop_at_goal'], _join(key, 'stop_at_goal'))
    if 'external_force' in d:
        kw['external_force'] = _parse_force(ctx, d['external_force'],
                                            _join(key, 'external_force'))
    return GoalDriver(goal=(ctx.number(goal['x'], _join(gk, 'x')),
                            ctx.number(goal['y'], _join(gk, 'y'))),
                      speed=ctx.number(d['speed'], _join(key, 'speed'), positive=True),
                      **kw)


def _parse_experiment(ctx: _Ctx, value, duration: float) -> ExperimentSpec:
    key = 'experiment'
    spec = ctx.mapping(value, key, ('kind', 'resistance', 'slopes_deg', 'steady_from'),
                       required=('kind',))
    kind = ctx.string(spec['kind'], _join(key, 'kind'))
    if kind not in EXPERIMENT_KINDS:
        raise ctx.error(_join(key, 'kind'), f'unknown experiment {kind!r} '
                        f'(known: {", ".join(EXPERIMENT_KINDS)})')
    own = {'drawbar_pull': 'resistance', 'slope_climb': 'slopes_deg'}.get(kind)
    for other in ('resistance', 'slopes_deg'):
        if other in spec and other != own:
            raise ctx.error(_join(key, other), f'not a parameter of the {kind} experiment')
    values = ()
    if own is not None:
        if own not in spec:
            raise ctx.error(_join(key, own), f'required for the {kind} experiment')
        values = ctx.vector(spec[own], _join(key, own))
        if own == 'resistance' and min(values) < 0.0:
            raise ctx.error(_join(key, own), 'resistance values must be >= 0 N')
        if own == 'slopes_deg' and max(abs(v) for v in values) >= 60.0:
            raise ctx.error(_join(key, own), 'slope angles must be within (-60, 60) deg')
    steady_from = None
    if 'steady_from' in spec:
        if own is None:
            raise ctx.error(_join(key, 'steady_from'), f'not a parameter of the {kind} '
                            'experiment')
        steady_from = ctx.number(spec['steady_from'], _join(key, 'steady_from'), minimum=0.0)
        if steady_from >= duration:
            raise ctx.error(_join(key, 'steady_from'), f'must be before the end of the run '
                            f'(duration {duration} s), got {steady_from}')
    elif own is not None:
        steady_from = 0.5 * duration
    return ExperimentSpec(kind=kind, values=values, steady_from=steady_from)


def check_against_rover(scenario: Scenario, *, n_wheels: int, n_steering: int) -> None:
    """Check the input vector lengths against a rover with ``n_wheels`` and ``n_steering``.

    Raises :class:`ScenarioError` naming the segment key.
    """
    if not isinstance(scenario.inputs, Schedule):
        return
    for i, seg in enumerate(scenario.inputs.segments):
        k = f'inputs.schedule[{i}]'
        ws = seg.inputs.wheel_speeds
        if isinstance(ws, tuple) and len(ws) != n_wheels:
            raise ScenarioError(scenario.source, f'{k}.wheel_speeds',
                                f'the rover has {n_wheels} wheels, got {len(ws)} speeds')
        st = seg.inputs.steering
        if st is not None and len(st) != n_steering:
            raise ScenarioError(scenario.source, f'{k}.steering',
                                f'the rover has {n_steering} steering joints, '
                                f'got {len(st)} angles')
