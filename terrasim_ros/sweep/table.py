"""The sweep's results on disk: part files written as runs complete, one Parquet table.

Layout of an output directory ``DIR``:

- ``DIR/sweep.json``: the sweep file's text, its source, the run count and a
  fingerprint of the runs (written first; ``--resume`` checks it);
- ``DIR/parts/part-<first run_index>-<n>-<token>.parquet``: the rows of one
  completed Dask task, each written to a temporary name then renamed, so a
  part is complete or absent (a crash or Ctrl-C never leaves half a part);
- ``DIR/sweep.parquet``: every row once, ordered by ``run_index``, written
  when the sweep is complete.  Its schema metadata key ``terrasim_sweep``
  holds JSON: ``spec`` (the file's text), ``spec_source``, ``fingerprint``,
  ``runs``, ``versions`` (Python and packages of the client, and of each
  worker), ``scheduler``, ``created`` (UTC ISO time).

Columns: the run parameters (:func:`terrasim_ros.sweep.spec.expand`), then
the metrics (:mod:`terrasim_ros.sweep.run`).  Columns a row lacks (per-wheel
metrics of an error row, another rover's wheels) are null.
"""
from __future__ import annotations

import json
import math
import os
import uuid
from pathlib import Path

__all__ = ['PARTS', 'TABLE', 'SPEC_RECORD', 'write_part', 'read_parts', 'done_keys',
           'to_table', 'write_table', 'read_table', 'read_metadata', 'METADATA_KEY',
           'comparable_rows']

PARTS = 'parts'
TABLE = 'sweep.parquet'
SPEC_RECORD = 'sweep.json'
METADATA_KEY = b'terrasim_sweep'


def _schema(rows):
    import pyarrow as pa
    cols = {}
    for r in rows:
        for k, v in r.items():
            if v is None:
                cols.setdefault(k, None)
                continue
            t = (pa.bool_() if isinstance(v, bool) else pa.int64() if isinstance(v, int)
                 else pa.float64() if isinstance(v, float) else pa.string())
            old = cols.get(k)
            if old is None or (old == pa.int64() and t == pa.float64()):
                cols[k] = t
    return pa.schema([(k, t if t is not None else pa.float64()) for k, t in cols.items()])


def to_table(rows, metadata: dict | None = None):
    """A ``pyarrow.Table`` of row dicts (union of their columns, first-seen order)."""
    import pyarrow as pa
    schema = _schema(rows)
    if metadata is not None:
        schema = schema.with_metadata({METADATA_KEY: json.dumps(metadata, sort_keys=True)})
    full = [{k: r.get(k) for k in schema.names} for r in rows]
    return pa.Table.from_pylist(full, schema=schema)


def _atomic_parquet(table, path: Path) -> None:
    import pyarrow.parquet as pq
    tmp = path.with_name(f'.{path.name}.{uuid.uuid4().hex[:8]}.tmp')
    pq.write_table(table, tmp)
    with open(tmp, 'rb') as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_part(out_dir, rows) -> Path:
    """Write the rows of one completed task as a part file; return its path."""
    parts = Path(out_dir) / PARTS
    parts.mkdir(parents=True, exist_ok=True)
    first = min(int(r['run_index']) for r in rows)
    path = parts / f'part-{first:06d}-{len(rows)}-{uuid.uuid4().hex[:8]}.parquet'
    _atomic_parquet(to_table(rows), path)
    return path


def read_parts(out_dir) -> list:
    """Every row in ``DIR/parts`` (list of dicts), first copy of each ``run_key`` only."""
    import pyarrow.parquet as pq
    parts = Path(out_dir) / PARTS
    seen, rows = set(), []
    for path in sorted(parts.glob('part-*.parquet')) if parts.is_dir() else []:
        for r in pq.read_table(path).to_pylist():
            if r['run_key'] not in seen:
                seen.add(r['run_key'])
                rows.append(r)
    return rows


def done_keys(out_dir) -> set:
    """``run_key`` of every run already in ``DIR/parts``."""
    import pyarrow.parquet as pq
    parts = Path(out_dir) / PARTS
    keys = set()
    for path in sorted(parts.glob('part-*.parquet')) if parts.is_dir() else []:
        keys.update(pq.read_table(path, columns=['run_key']).column('run_key').to_pylist())
    return keys


def write_table(out_dir, rows, metadata: dict) -> Path:
    """Write ``DIR/sweep.parquet``: ``rows`` ordered by ``run_index``, with ``metadata``."""
    rows = sorted(rows, key=lambda r: int(r['run_index']))
    path = Path(out_dir) / TABLE
    _atomic_parquet(to_table(rows, metadata), path)
    return path


def read_table(path):
    """``(rows, metadata)`` of a sweep table (a ``sweep.parquet`` or a directory holding it)."""
    import pyarrow.parquet as pq
    path = Path(path)
    if path.is_dir():
        path = path / TABLE
    table = pq.read_table(path)
    return table.to_pylist(), read_metadata(path)


def read_metadata(path) -> dict:
    """The ``terrasim_sweep`` metadata of a sweep table."""
    import pyarrow.parquet as pq
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta.get(METADATA_KEY, b'{}'))


def comparable_rows(rows) -> list:
    """Rows without the ``exec_*`` columns, NaN replaced by None (so == compares them)."""
    def clean(v):
        return None if isinstance(v, float) and math.isnan(v) else v
    return [{k: clean(v) for k, v in r.items() if not k.startswith('exec_')} for r in rows]
