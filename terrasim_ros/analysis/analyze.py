"""The ``terrasim analyze`` pipeline: bags -> tables, metrics, HTML report.

:func:`analyze_bag` streams one bag: messages (rosbags) -> samples
(:class:`~.metrics.SampleAssembler`) -> chunks of ``chunk`` samples ->
rows (:class:`~.metrics.ChunkProcessor`) appended to ``samples.csv`` and
``samples.parquet`` (pyarrow ``ParquetWriter``, one row group per chunk), so
memory is bounded by the chunk size and the decimated figure series, not by
the bag's length.  :func:`analyze` runs it on several bags and writes the
overlaid report (:mod:`.report`), ``summary.csv``/``summary.parquet`` (one
row per bag and wheel), ``immobilised.csv`` and ``metrics.json``.

Which rover (radii, r_s, kinematics): ``rover=`` > the map's ``rover`` >
``summary.json`` beside the bag (``terrasim run``) > the URDF robot name in
the bag's ``robot_description`` matched to a shipped rover.  Which terrain
(contact frames, terrain-relative tilt): ``terrain=`` > the map's ``terrain``
> ``summary.json`` > the bag's ``terrain`` marker (its vertices are DEM
samples) > none (chassis plane).
"""
from __future__ import annotations

import csv
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from terrasim_ros.analysis.metrics import ChunkProcessor, SampleAssembler
from terrasim_ros.analysis.reader import open_bag
from terrasim_ros.analysis.topicmap import check_map, default_map, load_map

__all__ = ['BagAnalysis', 'analyze_bag', 'analyze', 'resolve_rover', 'resolve_terrain',
           'dem_from_marker', 'bag_name']

CHUNK = 2000


@dataclass
class BagAnalysis:
    """One analysed bag: ``name``, ``path``, ``rover`` (name), ``metrics`` (dict,
    :meth:`ChunkProcessor.result` plus bag info), ``series`` (decimated column
    arrays for figures), ``files`` (tables written), ``damaged`` (reason or '')."""

    name: str
    path: Path
    rover: str
    metrics: dict
    series: dict
    wheel_names: list
    files: dict = field(default_factory=dict)
    damaged: str = ''


def bag_name(path) -> str:
    p = Path(path)
    return p.stem if p.is_file() else p.name


def _summary_json(bag: Path) -> dict:
    d = bag if bag.is_dir() else bag.parent
    try:
        return json.loads((d / 'summary.json').read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}


def _first(bag, topic):
    for _t, _ts, msg in bag.messages([topic]):
        return msg
    return None


def resolve_rover(bag, tmap, rover=None):
    """The RoverModel for ``bag`` (see the module docstring); ValueError if none."""
    from terrasim_ros.core.rover import load_rover
    spec = rover or tmap.rover or _summary_json(bag.path).get('rover')
    if spec:
        return load_rover(spec)
    ns = tmap.odom[:-len('odom')] if tmap.odom.endswith('/odom') else '/'
    desc = ns + 'robot_description'
    if desc in bag.topics:
        msg = _first(bag, desc)
        m = re.search(r'<robot\s+name\s*=\s*"([^"]+)"', getattr(msg, 'data', '') or '')
        if m:
            try:
                return load_rover(m.group(1))
            except (FileNotFoundError, ValueError):
                pass
    raise ValueError(f'bag {bag.path}: cannot tell which rover recorded it; give --rover '
                     f'NAME|PATH (or "rover:" in the topic map)')


def dem_from_marker(marker):
    """A DEM from a terrasim ``terrain`` Marker (TRIANGLE_LIST on DEM samples).

    The vertices are DEM samples, decimated by a stride (last row/column kept):
    the grid of unique x and y is rebuilt; a non-uniform last spacing is
    resampled bilinearly onto the finest uniform grid.  None if not a grid.
    """
    from terrasim_ros.core.terrain import DEM
    pts = np.array([(p.x, p.y, p.z) for p in marker.points], dtype=float)
    if len(pts) < 3:
        return None
    xs = np.unique(np.round(pts[:, 0], 9))
    ys = np.unique(np.round(pts[:, 1], 9))
    if len(xs) < 2 or len(ys) < 2 or len(xs) * len(ys) > 4_000_000:
        return None
    grid = np.full((len(ys), len(xs)), np.nan)
    ix = np.searchsorted(xs, np.round(pts[:, 0], 9))
    iy = np.searchsorted(ys, np.round(pts[:, 1], 9))
    grid[iy, ix] = pts[:, 2]
    if not np.all(np.isfinite(grid)):
        return None
    dx = np.diff(xs)
    res = float(dx.min())
    if np.allclose(dx, res, atol=1e-9) and np.allclose(np.diff(ys), res, atol=1e-9):
        return DEM(heights=grid, origin=(float(xs[0]), float(ys[0])), resolution=res)
    from scipy.interpolate import RegularGridInterpolator
    nx = int(round((xs[-1] - xs[0]) / res)) + 1
    ny = int(round((ys[-1] - ys[0]) / res)) + 1
    gx = xs[0] + res * np.arange(nx)
    gy = ys[0] + res * np.arange(ny)
    f = RegularGridInterpolator((ys, xs), grid, bounds_error=False, fill_value=None)
    YY, XX = np.meshgrid(gy, gx, indexing='ij')
    h = f(np.stack([YY.ravel(), XX.ravel()], axis=1)).reshape(ny, nx)
    return DEM(heights=h, origin=(float(xs[0]), float(ys[0])), resolution=res)


def resolve_terrain(bag, tmap, terrain=None):
    """(DEM or None, description) for ``bag`` (see the module docstring)."""
    from terrasim_ros.core.terrain import terrain_from_spec
    spec = terrain or tmap.terrain or _summary_json(bag.path).get('terrain')
    if spec:
        return terrain_from_spec(str(spec)), str(spec)
    ns = tmap.odom[:-len('odom')] if tmap.odom.endswith('/odom') else '/'
    topic = ns + 'terrain'
    if bag.topics.get(topic) == 'visualization_msgs/msg/Marker':
        msg = _first(bag, topic)
        if msg is not None:
            dem = dem_from_marker(msg)
            if dem is not None:
                return dem, f'{topic} marker'
    return None, 'none (contact plane = chassis plane)'


def _progress(total, desc, progress):
    enabled = progress is True or (progress == 'auto' and sys.stderr.isatty())
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit='msg', unit_scale=True, file=sys.stderr,
                leave=False, mininterval=0.5)


class _Tables:
    """Appends row chunks to CSV and Parquet files."""

    def __init__(self, directory: Path, formats=('csv', 'parquet')):
        self.dir = directory
        self.formats = formats
        self._csv = None
        self._writer = None
        self._pq = None
        self.columns = None
        self.files = {}

    def write(self, rows: dict):
        if self.columns is None:
            self.columns = list(rows)
            self.dir.mkdir(parents=True, exist_ok=True)
            if 'csv' in self.formats:
                path = self.dir / 'samples.csv'
                self._csv = open(path, 'w', newline='', encoding='utf-8')
                self._writer = csv.writer(self._csv)
                self._writer.writerow(self.columns)
                self.files['csv'] = path
        if self._writer is not None:
            arr = np.column_stack([np.asarray(rows[c], dtype=float) for c in self.columns])
            self._writer.writerows([[repr(float(v)) if v == v else '' for v in r]
                                    for r in arr.tolist()])
        if 'parquet' in self.formats:
            import pyarrow as pa
            import pyarrow.parquet as pq
            table = pa.table({c: np.asarray(rows[c], dtype=float) for c in self.columns})
            if self._pq is None:
                path = self.dir / 'samples.parquet'
                self._pq = pq.ParquetWriter(path, table.schema)
                self.files['parquet'] = path
            self._pq.write_table(table)

    def close(self):
        if self._csv is not None:
            self._csv.close()
        if self._pq is not None:
            self._pq.close()


def analyze_bag(path, *, out_dir=None, topic_map=None, rover=None, terrain=None,
                progress='auto', chunk: int = CHUNK, normal: str = 'body',
                tables=('csv', 'parquet')) -> BagAnalysis:
    """Analyse one bag (see the module docstring).  ``topic_map``: a TopicMap,
    a map file path, or None (terrasim bag).  ``out_dir``: where the tables
    go (None: no tables).  Errors: BagReadError, TopicMapError, ValueError."""
    bag = open_bag(path)
    try:
        if topic_map is None:
            tmap = default_map(bag.topics)
        elif isinstance(topic_map, (str, Path)):
            tmap = load_map(topic_map)
        else:
            tmap = topic_map
        model = resolve_rover(bag, tmap, rover)
        if topic_map is None:
            tmap = default_map(bag.topics, model.wheel_names)
        check_map(tmap, bag.topics, model)          # topics and types first
        first_js = _first(bag, tmap.joint_states)
        if first_js is not None:
            check_map(tmap, bag.topics, model, list(first_js.name))
        dem, terrain_desc = resolve_terrain(bag, tmap, terrain)
        proc = ChunkProcessor(model, dem=dem, normal=normal, mass=tmap.mass)
        asm = SampleAssembler(model, tmap)
        tab = _Tables(Path(out_dir), tables) if out_dir is not None and tables else None
        topics = tmap.topics()
        bar = _progress(bag.count(topics), bag_name(path), progress)
        try:
            for i, (topic, t_ns, msg) in enumerate(bag.messages(topics)):
                asm.flush_frame(t_ns)
                asm.feed(topic, t_ns, msg)
                if bar is not None and i % 1000 == 999:
                    bar.update(1000)
                if len(asm) >= chunk:
                    rows = proc.process(asm.take())
                    if tab:
                        tab.write(rows)
            if not bag.stream_error:
                asm.flush_frame(None)   # a torn stream's last stamp may be partial: dropped
            samples = asm.take()
            if samples is not None:
                rows = proc.process(samples)
                if tab:
                    tab.write(rows)
        finally:
            if bar is not None:
                bar.close()
            if tab:
                tab.close()
        if proc.summary.n == 0:
            raise ValueError(f'bag {bag.path}: no sample (no {tmap.odom} message with a '
                             f'{tmap.joint_states} message before it)')
        metrics = proc.result()
        metrics.update({'bag': str(bag.path), 'rover': model.name, 'map': tmap.source,
                        'terrain': terrain_desc, 'damaged': bag.damaged or None,
                        'published_slip': any(w.slip for w in tmap.wheels.values())})
        return BagAnalysis(name=bag_name(path), path=bag.path, rover=model.name,
                           metrics=metrics, series=proc.series.arrays(),
                           wheel_names=list(model.wheel_names),
                           files=dict(tab.files) if tab else {}, damaged=bag.damaged)
    finally:
        bag.close()


def _unique_names(paths):
    names, seen = [], {}
    for p in paths:
        n = bag_name(p)
        seen[n] = seen.get(n, 0) + 1
        names.append(n if seen[n] == 1 else f'{n}_{seen[n]}')
    return names


def analyze(bags, out_dir, *, topic_map=None, rover=None, terrain=None, progress='auto',
            report: bool = True, chunk: int = CHUNK) -> list:
    """Analyse ``bags`` into ``out_dir`` (created): per bag ``<name>/samples.{csv,parquet}``,
    and ``summary.{csv,parquet}``, ``immobilised.csv``, ``metrics.json``, ``report.html``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for path, name in zip(bags, _unique_names(bags)):
        res = analyze_bag(path, out_dir=out / name, topic_map=topic_map, rover=rover,
                          terrain=terrain, progress=progress, chunk=chunk)
        res.name = name
        results.append(res)
    rows = []
    for r in results:
        m = r.metrics
        for w, wm in m['wheels'].items():
            rows.append({'bag': r.name, 'wheel': w, 'duration': m['duration'],
                         'distance': m['distance'], 'energy': m['energy'],
                         'cost_of_transport': m['cost_of_transport'],
                         'immobilised_time': m['immobilised_time'],
                         'tilt_peak': m['tilt_peak'], 'cmd_vx_rms_error': m['cmd_vx_rms_error'],
                         'cmd_wz_rms_error': m['cmd_wz_rms_error'], **wm})
    _write_rows(out / 'summary.csv', rows)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
        cols = list(rows[0]) if rows else []
        pq.write_table(pa.table({c: [r[c] for r in rows] for c in cols}),
                       out / 'summary.parquet')
    except ImportError:  # pragma: no cover - pyarrow is a runtime dependency
        pass
    _write_rows(out / 'immobilised.csv',
                [{'bag': r.name, **iv} for r in results for iv in r.metrics['immobilised']],
                header=['bag', 'start', 'end', 'duration', 'mean_slip'])
    (out / 'metrics.json').write_text(json.dumps({r.name: r.metrics for r in results},
                                                 indent=2, default=_json_default) + '\n',
                                      encoding='utf-8')
    if report:
        from terrasim_ros.analysis.report import write_report
        write_report(results, out / 'report.html')
    return results


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        v = o.item()
        return v if not (isinstance(v, float) and not math.isfinite(v)) else None
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _write_rows(path: Path, rows: list, header=None):
    cols = header or (list(rows[0]) if rows else ['bag'])
    with open(path, 'w', newline='', encoding='utf-8') as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: ('' if v is None else v) for k, v in r.items()})
