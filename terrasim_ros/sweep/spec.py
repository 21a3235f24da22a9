"""Sweep files: strict parsing, validation and expansion into runs.

A sweep file (YAML, ``config/sweeps/*.yaml``) names factors; the sweep is
their full Cartesian product, times ``repetitions``.  Every factor takes one
value, a list of values, or (numbers) a range.  File format (every key)::

    name: el_dorado_slopes        # optional; default: the file's stem
    description: ...              # optional, free text
    seed: 0                       # optional int >= 0 (default 0): seeds the soil draws
    rover: el_dorado_ii           # a shipped rover name or YAML path, or a list
    soil:                         # a soil, or a list; each is a name / YAML path, or
      - toyoura_slope             #   a mapping with parameter distributions:
      - base: dry_sand_lll        # the soil file whose values are the defaults
        label: dry_sand_uncertain # optional: the name in the table (default: base)
        vary:                     # soil-file fields -> a distribution (or a number)
          friction_angle_deg: {normal: [28, 2], clip: [20, 36]}
          cohesion: {uniform: [500, 1500]}        # Pa
          k_phi: {lognormal: [1.5e6, 0.2]}        # median, sigma of ln
    terrain:                      # required
      slope_deg: [0, 10]          # deg, [0, 60); a range: {start: 0, stop: 25, step: 2.5}
      direction: [uphill, downhill, across]   # or numbers: uphill azimuth (deg, CCW)
                                  #   relative to the rover's heading; default uphill
      rough_seed: {start: 0, stop: 7}         # int >= 0, or none (smooth); default none
      rms_height: 0.01            # m, >= 0 (rough only); default 0.01
      correlation_length: 0.5     # m, > 0 (rough only); default 0.5
    command:                      # optional
      speed: 0.05                 # m/s, != 0 (forward body speed); default 0.05
      turn: 0.0                   # rad/s (yaw rate); default 0
    duration: 30                  # required: s, > 0 (time limit of a run)
    repetitions: 1                # optional int >= 1
    goal_distance: 1.0            # optional m, > 0 (default 1): success threshold
    stop_at_goal: true            # optional (default true): end a run at the goal
    dt: 0.005                     # optional s, (0, 0.05]; default the engine's
    sample_rate: 20               # optional Hz (default 20): metrics sampling
    immobilised:                  # optional: when a run counts as stuck
      window: 3.0                 # s (default 3): the final window
      fraction: 0.1               # (default 0.1) of the commanded speed

Ranges: ``{start, stop, step}`` (step > 0; ``stop`` included when it falls on
the grid, to 1e-9 of a step) or ``{start, stop, num}`` (num >= 1 values,
evenly spaced, both ends included).  Integer factors (``rough_seed``) take
integer ranges; ``step`` defaults to 1 there.

A distribution draws one value per (soil entry, repetition): the same soil
sample serves every terrain and command of that repetition (common random
numbers: differences along the other factors are not sampling noise).
Draws come from PCG64 raw output (stable across numpy versions) seeded by a
hash of ``seed``, the soil label, the repetition and the field.  ``clip:
[lo, hi]`` bounds a draw.  Every drawn soil is validated as a soil file.

Each run is a flat dict of scalars (:func:`expand`; the table's parameter
columns) from which :func:`terrasim_ros.sweep.run.run_one` rebuilds it
exactly: the rows alone determine the results.  ``run_key`` is a hash of
that dict (without ``run_index``), used by ``--resume``.

Every error is a :class:`SweepSpecError` (a ``ScenarioError``) naming the
file and the key path (``soil[1].vary.cohesion.uniform``).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from terrasim_ros.core.scenario import ScenarioError, _Ctx, _join, _kind
from terrasim_ros.core.yamlio import load_yaml, one_line
from terrasim_ros.paths import resolve_named

__all__ = ['SweepSpecError', 'SweepSpec', 'SoilFactor', 'load_sweep', 'parse_sweep',
           'expand', 'run_key', 'draw', 'soil_sample', 'DIRECTIONS', 'DISTRIBUTIONS',
           'FACTOR_COLUMNS']

#: Named slope directions: azimuth (deg, CCW) of the uphill direction relative
#: to the rover's heading.  ``across``: the slope rises to the rover's left.
DIRECTIONS = {'uphill': 0.0, 'downhill': 180.0, 'across': 90.0}
DISTRIBUTIONS = ('normal', 'uniform', 'lognormal')

_TOP_KEYS = ('name', 'description', 'seed', 'rover', 'soil', 'terrain', 'command',
             'duration', 'repetitions', 'goal_distance', 'stop_at_goal', 'dt',
             'sample_rate', 'immobilised')
_TERRAIN_KEYS = ('slope_deg', 'direction', 'rough_seed', 'rms_height', 'correlation_length')
_SOIL_KEYS = ('base', 'label', 'vary')
_SOIL_FIELDS = ('K_s', 'k_c', 'k_phi', 'n0', 'n1', 'cohesion', 'friction_angle_deg', 'k',
                'k_y', 'density', 'c_P1', 'c_P2', 'c_P3', 'c_M')


class SweepSpecError(ScenarioError):
    """A sweep file or value is invalid.  ``source`` is the file, ``key`` the key path."""


class _SweepCtx(_Ctx):
    def error(self, key: str, message: str) -> SweepSpecError:
        return SweepSpecError(self.source, key, message)


@dataclass(frozen=True)
class SoilFactor:
    """One soil of the sweep: ``path`` (shipped name or absolute path of the base file),
    ``label`` (its name in the
    table), ``vary`` (tuple of ``(field, value)`` with value a float or a
    distribution ``(kind, (a, b), clip or None)``), ``key`` (its key path)."""

    path: str
    label: str
    vary: tuple = ()
    key: str = 'soil'


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file.  Factor fields are tuples of values (the product is swept)."""

    name: str
    description: str
    seed: int
    rovers: tuple
    soils: tuple
    slopes_deg: tuple
    directions: tuple          # (label, azimuth deg)
    rough_seeds: tuple         # int, -1 = smooth
    rms_heights: tuple
    correlation_lengths: tuple
    speeds: tuple
    turns: tuple
    durations: tuple
    repetitions: int
    goal_distance: float
    stop_at_goal: bool
    dt: float | None
    sample_rate: float
    stall_window: float
    stall_fraction: float
    source: str
    text: str = ''

    @property
    def size(self) -> int:
        """Number of runs."""
        n = self.repetitions
        for f in (self.rovers, self.soils, self.slopes_deg, self.directions, self.rough_seeds,
                  self.rms_heights, self.correlation_lengths, self.speeds, self.turns,
                  self.durations):
            n *= len(f)
        return n


# ----------------------------------------------------------------------------- loading

def load_sweep(path) -> SweepSpec:
    """Read and validate a sweep file (a path, or a shipped name in config/sweeps)."""
    text_path = str(path)
    try:
        file = resolve_named('sweeps', text_path)
    except FileNotFoundError as exc:
        raise SweepSpecError(text_path, '', str(exc)) from None
    try:
        text = Path(file).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepSpecError(str(file), '', f'cannot read: {exc}') from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        raise SweepSpecError(str(file), '', f'invalid YAML: {one_line(exc)}') from None
    return parse_sweep(data, source=str(file), base_dir=Path(file).parent,
                       default_name=Path(file).stem, text=text)


def parse_sweep(data, *, source: str = '<memory>', base_dir=None, default_name='sweep',
                text: str = '') -> SweepSpec:
    """Validate already-loaded sweep data (a mapping); see the module docstring."""
    ctx = _SweepCtx(source, Path(base_dir) if base_dir is not None else Path.cwd())
    top = ctx.mapping(data, '', _TOP_KEYS, required=('rover', 'soil', 'terrain', 'duration'))
    name = ctx.string(top['name'], 'name') if 'name' in top else default_name
    if not re.fullmatch(r'[A-Za-z0-9_.-]+', name):
        raise ctx.error('name', f'must use only letters, digits, "_", "." and "-", got {name!r}')
    description = top.get('description', '')
    if not isinstance(description, str):
        raise ctx.error('description', f'must be a string, got {_kind(description)}')
    seed = int(ctx.number(top.get('seed', 0), 'seed', minimum=0, integer=True))
    rovers = tuple(_rover(ctx, v, k) for v, k in _items(ctx, top['rover'], 'rover'))
    soils = tuple(_soil(ctx, v, k) for v, k in _items(ctx, top['soil'], 'soil'))
    labels = [s.label for s in soils]
    for i, lab in enumerate(labels):
        if labels.index(lab) != i:
            raise ctx.error(soils[i].key, f'soil label {lab!r} appears twice (give a label)')
    _unique(ctx, rovers, 'rover')
    ter = ctx.mapping(top['terrain'], 'terrain', _TERRAIN_KEYS, required=('slope_deg',))
    slopes = _numbers(ctx, ter['slope_deg'], 'terrain.slope_deg', minimum=0.0, below=60.0)
    directions = tuple(_direction(ctx, v, k) for v, k in
                       _items(ctx, ter.get('direction', 'uphill'), 'terrain.direction'))
    _unique(ctx, [d for d, _ in directions], 'terrain.direction')
    seeds = _seeds(ctx, ter.get('rough_seed'), 'terrain.rough_seed')
    rough = any(s >= 0 for s in seeds)
    for k in ('rms_height', 'correlation_length'):
        if k in ter and not rough:
            raise ctx.error(f'terrain.{k}', 'applies to rough terrain only: give '
                            'terrain.rough_seed')
    rms = _numbers(ctx, ter.get('rms_height', 0.01), 'terrain.rms_height', minimum=0.0,
                   below=0.2) if rough else (0.0,)
    corr = _numbers(ctx, ter.get('correlation_length', 0.5), 'terrain.correlation_length',
                    positive=True) if rough else (0.5,)
    cmd = ctx.mapping(top.get('command', {}), 'command', ('speed', 'turn'))
    speeds = _numbers(ctx, cmd.get('speed', 0.05), 'command.speed', nonzero=True)
    turns = _numbers(ctx, cmd.get('turn', 0.0), 'command.turn')
    durations = _numbers(ctx, top['duration'], 'duration', positive=True)
    reps = int(ctx.number(top.get('repetitions', 1), 'repetitions', minimum=1, integer=True))
    goal = ctx.number(top.get('goal_distance', 1.0), 'goal_distance', positive=True)
    stop = ctx.boolean(top.get('stop_at_goal', True), 'stop_at_goal')
    dt = None
    if top.get('dt') is not None:
        dt = ctx.number(top['dt'], 'dt', positive=True, maximum=0.05)
    rate = ctx.number(top.get('sample_rate', 20.0), 'sample_rate', positive=True, maximum=1000.0)
    imm = ctx.mapping(top.get('immobilised', {}), 'immobilised', ('window', 'fraction'))
    window = ctx.number(imm.get('window', 3.0), 'immobilised.window', positive=True)
    fraction = ctx.number(imm.get('fraction', 0.1), 'immobilised.fraction', positive=True,
                          maximum=1.0)
    if dt is not None and rate * dt > 1.0 + 1e-9:
        raise ctx.error('sample_rate', f'{rate} Hz is faster than the physics rate '
                        f'{1.0 / dt:g} Hz')
    if dt is not None and dt > min(durations):
        raise ctx.error('dt', f'step {dt} s is longer than the duration {min(durations)} s')
    return SweepSpec(name=name, description=description, seed=seed, rovers=rovers,
                     soils=soils, slopes_deg=slopes, directions=directions, rough_seeds=seeds,
                     rms_heights=rms, correlation_lengths=corr, speeds=speeds, turns=turns,
                     durations=durations, repetitions=reps, goal_distance=goal,
                     stop_at_goal=stop, dt=dt, sample_rate=rate, stall_window=window,
                     stall_fraction=fraction, source=source, text=text)


def _unique(ctx, values, key):
    if len(set(values)) != len(values):
        raise ctx.error(key, f'repeats a value: {list(values)}')


def _items(ctx, value, key):
    """``[(value, key path)]`` of a factor given as one value or a non-empty list."""
    if isinstance(value, list):
        if not value:
            raise ctx.error(key, 'empty list: give at least one value')
        return [(v, f'{key}[{i}]') for i, v in enumerate(value)]
    return [(value, key)]


def _ref(ctx, value, key, kind):
    """``(reference, path)``: a shipped name stays a name (resolved again where the run
    executes, so remote workers use their own install); a file becomes an absolute path."""
    path = ctx.resource(value, key, kind)
    text = str(value).strip()
    try:
        shipped = '/' not in text and Path(resolve_named(kind, text)) == Path(path) \
            and not Path(text).is_file()
    except FileNotFoundError:
        shipped = False
    return (text if shipped else str(Path(path).resolve())), path


def _rover(ctx, value, key) -> str:
    from terrasim_ros.core.rover import load_rover
    ref, path = _ref(ctx, value, key, 'rovers')
    try:
        load_rover(path)
    except (ValueError, FileNotFoundError) as exc:
        raise ctx.error(key, str(exc)) from None
    return ref


def _direction(ctx, value, key):
    if isinstance(value, str):
        if value not in DIRECTIONS:
            raise ctx.error(key, f'unknown direction {value!r} (use {", ".join(DIRECTIONS)} '
                            'or a number of degrees)')
        return (value, DIRECTIONS[value])
    deg = ctx.number(value, key)
    return (f'{deg:g}deg', deg)


def _range(ctx, value, key, integer=False) -> tuple:
    spec = ctx.mapping(value, key, ('start', 'stop', 'step', 'num'), required=('start', 'stop'))
    if 'step' in spec and 'num' in spec:
        raise ctx.error(_join(key, 'num'), 'give step or num, not both')
    start = ctx.number(spec['start'], _join(key, 'start'), integer=integer)
    stop = ctx.number(spec['stop'], _join(key, 'stop'), integer=integer)
    if 'num' in spec:
        num = int(ctx.number(spec['num'], _join(key, 'num'), minimum=1, integer=True))
        if num > 1 and stop < start:
            raise ctx.error(key, f'empty range: stop {stop:g} < start {start:g}')
        vals = np.linspace(start, stop, num) if num > 1 else np.array([start])
        if integer and not np.all(vals == np.round(vals)):
            raise ctx.error(_join(key, 'num'), 'does not give whole numbers')
    else:
        if 'step' not in spec and not integer:
            raise ctx.error(key, 'a range needs step or num')
        step = ctx.number(spec.get('step', 1), _join(key, 'step'), positive=True,
                          integer=integer)
        if stop < start:
            raise ctx.error(key, f'empty range: stop {stop:g} < start {start:g}')
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > 100000:
            raise ctx.error(key, f'{n} values: more than 100000')
        vals = start + step * np.arange(n)
    out = tuple(int(round(v)) if integer else float(round(v, 12)) for v in vals)
    return out


def _numbers(ctx, value, key, *, minimum=None, below=None, positive=False,
             nonzero=False) -> tuple:
    if isinstance(value, dict):
        vals = [(v, key) for v in _range(ctx, value, key)]
    else:
        vals = [(ctx.number(v, k), k) for v, k in _items(ctx, value, key)]
    out = []
    for v, k in vals:
        if positive and v <= 0:
            raise ctx.error(k, f'must be > 0, got {v:g}')
        if nonzero and v == 0:
            raise ctx.error(k, 'must not be 0')
        if minimum is not None and v < minimum:
            raise ctx.error(k, f'must be >= {minimum:g}, got {v:g}')
        if below is not None and v >= below:
            raise ctx.error(k, f'must be < {below:g}, got {v:g}')
        out.append(float(v))
    if len(set(out)) != len(out):
        raise ctx.error(key, f'repeats a value: {out}')
    return tuple(out)


def _seeds(ctx, value, key) -> tuple:
    if value is None or value == 'none':
        return (-1,)
    if isinstance(value, dict):
        out = _range(ctx, value, key, integer=True)
    else:
        out = []
        for v, k in _items(ctx, value, key):
            if v is None or v == 'none':
                out.append(-1)
            else:
                out.append(int(ctx.number(v, k, minimum=0, integer=True)))
    if any(s < 0 for s in out if s != -1):
        raise ctx.error(key, 'seeds must be >= 0')
    if len(set(out)) != len(out):
        raise ctx.error(key, f'repeats a seed: {list(out)}')
    return tuple(out)


def _soil(ctx, value, key) -> SoilFactor:
    if not isinstance(value, dict):
        ref, path = _ref(ctx, value, key, 'soils')
        data = _soil_data(ctx, path, key)
        _check_soil(ctx, data, path, key)
        return SoilFactor(path=ref, label=str(data.get('name', Path(path).stem)), key=key)
    spec = ctx.mapping(value, key, _SOIL_KEYS, required=('base',))
    ref, path = _ref(ctx, spec['base'], _join(key, 'base'), 'soils')
    data = _soil_data(ctx, path, _join(key, 'base'))
    label = ctx.string(spec['label'], _join(key, 'label')) if 'label' in spec \
        else str(data.get('name', Path(path).stem))
    vary = []
    vkey = _join(key, 'vary')
    for field, dist in ctx.mapping(spec.get('vary', {}), vkey, _SOIL_FIELDS).items():
        fkey = _join(vkey, field)
        if isinstance(dist, dict):
            vary.append((field, _distribution(ctx, dist, fkey)))
        else:
            vary.append((field, ctx.number(dist, fkey)))
    vary = tuple(vary)
    # the central values (and the clip bounds) must make valid soils
    for probe in ('centre', 'low', 'high'):
        over = {f: _probe(v, probe) for f, v in vary}
        _check_soil(ctx, {**data, **over}, path, vkey if vary else key)
    return SoilFactor(path=ref, label=label, vary=vary, key=key)


def _probe(v, which):
    if not isinstance(v, tuple):
        return v
    kind, (a, b), clip = v
    centre = {'normal': a, 'uniform': 0.5 * (a + b), 'lognormal': a}[kind]
    if which == 'centre':
        return centre
    lo, hi = clip if clip is not None else ((a, b) if kind == 'uniform' else (centre, centre))
    return lo if which == 'low' else hi


def _distribution(ctx, dist, key):
    ctx.mapping(dist, key, DISTRIBUTIONS + ('clip',))
    kinds = [k for k in dist if k in DISTRIBUTIONS]
    if len(kinds) != 1:
        raise ctx.error(key, f'give exactly one distribution of {", ".join(DISTRIBUTIONS)} '
                        f'(got {", ".join(kinds) or "none"})')
    kind = kinds[0]
    k = _join(key, kind)
    a, b = ctx.vector(dist[kind], k, length=2)
    if kind == 'normal' and b <= 0:
        raise ctx.error(k, f'normal: [mean, std] needs std > 0, got {b:g}')
    if kind == 'uniform' and not a < b:
        raise ctx.error(k, f'uniform: [low, high] needs low < high, got [{a:g}, {b:g}]')
    if kind == 'lognormal' and (a <= 0 or b <= 0):
        raise ctx.error(k, f'lognormal: [median, sigma] needs both > 0, got [{a:g}, {b:g}]')
    clip = None
    if 'clip' in dist:
        lo, hi = ctx.vector(dist['clip'], _join(key, 'clip'), length=2)
        if not lo < hi:
            raise ctx.error(_join(key, 'clip'), f'needs low < high, got [{lo:g}, {hi:g}]')
        clip = (lo, hi)
    return (kind, (a, b), clip)


def _soil_data(ctx, path, key) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ctx.error(key, f'cannot read soil file {path}: {exc}') from None
    if not isinstance(data, dict):
        raise ctx.error(key, f'soil file {path}: top level must be a mapping')
    return data


def _check_soil(ctx, data, path, key):
    from terrasim_ros.core.soil import soil_from_mapping
    try:
        soil_from_mapping(data, source=path)
    except ValueError as exc:
        raise ctx.error(key, str(exc)) from None


# ----------------------------------------------------------------------------- draws

def _stable_uniforms(seed: int, n: int) -> np.ndarray:
    raw = np.random.PCG64(seed).random_raw(n)
    return (raw >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def draw(dist, seed_text: str) -> float:
    """One draw of distribution ``(kind, (a, b), clip)``, seeded by ``seed_text``."""
    kind, (a, b), clip = dist
    seed = int.from_bytes(hashlib.sha256(seed_text.encode()).digest()[:8], 'little')
    u1, u2 = _stable_uniforms(seed, 2)
    if kind == 'uniform':
        v = a + (b - a) * u1
    else:
        z = math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)
        v = a + b * z if kind == 'normal' else a * math.exp(b * z)
    if clip is not None:
        v = min(max(v, clip[0]), clip[1])
    return float(v)


def soil_sample(spec: SweepSpec, soil: SoilFactor, repetition: int) -> dict:
    """The overridden soil fields ``{field: value}`` of ``soil`` in ``repetition``."""
    return {f: (draw(v, f'{spec.seed}:{soil.label}:{repetition}:{f}')
                if isinstance(v, tuple) else float(v)) for f, v in soil.vary}


# ----------------------------------------------------------------------------- expansion

def run_key(params: dict) -> str:
    """A 16-hex-digit hash of a run's parameters (without ``run_index``)."""
    body = {k: v for k, v in params.items() if k not in ('run_index', 'run_key')}
    text = json.dumps(body, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def expand(spec: SweepSpec) -> list:
    """The runs: a list of flat parameter dicts, in a fixed order (``run_index``).

    Keys: ``run_index``, ``run_key``, ``rover`` (shipped name or absolute path),
    ``rover_name``, ``soil`` (base soil: shipped name or absolute path), ``soil_label``, ``soil_overrides`` (JSON text of the drawn
    fields), ``soil_<field>`` for every varied field, ``slope_deg``,
    ``direction``, ``direction_deg``, ``rough_seed`` (-1 = smooth),
    ``rms_height_m``, ``correlation_length_m``, ``speed_m_s``, ``turn_rad_s``,
    ``duration_s``, ``repetition``, ``goal_distance_m``, ``stop_at_goal``,
    ``dt_s`` (NaN = engine default), ``sample_rate_hz``, ``stall_window_s``,
    ``stall_fraction``.
    """
    varied = sorted({f for s in spec.soils for f, _ in s.vary})
    runs = []
    product = itertools.product(spec.rovers, spec.soils, spec.slopes_deg, spec.directions,
                                spec.rough_seeds, spec.rms_heights, spec.correlation_lengths,
                                spec.speeds, spec.turns, spec.durations,
                                range(spec.repetitions))
    for (rover, soil, slope, (dlab, ddeg), seed, rms, corr, speed, turn, dur, rep) in product:
        over = soil_sample(spec, soil, rep)
        p = {'run_index': len(runs), 'run_key': '', 'rover': rover,
             'rover_name': Path(rover).stem, 'soil': soil.path, 'soil_label': soil.label,
             'soil_overrides': json.dumps(over, sort_keys=True)}
        for f in varied:
            p[f'soil_{f}'] = float(over.get(f, math.nan))
        p.update({'slope_deg': slope, 'direction': dlab, 'direction_deg': ddeg,
                  'rough_seed': int(seed), 'rms_height_m': rms, 'correlation_length_m': corr,
                  'speed_m_s': speed, 'turn_rad_s': turn, 'duration_s': dur,
                  'repetition': rep, 'goal_distance_m': spec.goal_distance,
                  'stop_at_goal': spec.stop_at_goal,
                  'dt_s': math.nan if spec.dt is None else spec.dt,
                  'sample_rate_hz': spec.sample_rate, 'stall_window_s': spec.stall_window,
                  'stall_fraction': spec.stall_fraction})
        p['run_key'] = run_key({k: (None if isinstance(v, float) and math.isnan(v) else v)
                                for k, v in p.items()})
        runs.append(p)
    return runs


FACTOR_COLUMNS = ('rover_name', 'soil_label', 'slope_deg', 'direction', 'rough_seed',
                  'rms_height_m', 'correlation_length_m', 'speed_m_s', 'turn_rad_s',
                  'duration_s', 'repetition')
