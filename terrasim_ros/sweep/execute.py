"""Run a sweep on dask.distributed: local by default, any cluster by address.

``run_sweep(spec, out_dir)`` is what ``terrasim sweep SPEC.yaml --out DIR``
does:

1. expand the spec into runs (:func:`terrasim_ros.sweep.spec.expand`), write
   ``DIR/sweep.json``; with ``resume`` check that DIR holds the same sweep
   and skip the runs already in its part files;
2. connect: ``scheduler`` (``tcp://host:8786``) -> a ``Client`` of that
   cluster; else a ``LocalCluster`` of ``workers`` processes (default: the
   CPUs this process may use) with one thread each, bound to 127.0.0.1;
   print the dashboard address;
3. submit the runs in chunks (one Dask task runs a chunk in series:
   :func:`terrasim_ros.sweep.run.run_chunk`); each task may be retried by
   Dask (``retries``) - a worker lost mid-task has its task run elsewhere;
4. as each task completes, write its rows as one part file (the client
   writes: workers need no shared file system) and advance the progress bar;
   a chunk whose task failed for good is split into single-run tasks, and a
   single run failing for good becomes an ``error`` row: the sweep goes on;
5. when every run has a row: ``DIR/sweep.parquet`` (rows ordered by
   ``run_index``, metadata: spec and versions) and the figures.

Ctrl-C (KeyboardInterrupt) cancels the outstanding tasks, closes the
cluster and raises :class:`SweepInterrupted`; the completed parts stay, and
``--resume`` completes the table.  Each row appears once: the client writes
a task's rows only when it receives its result, and drops rows whose
``run_key`` it has already written.
"""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable

from terrasim_ros.sweep import table as tbl
from terrasim_ros.sweep.spec import SweepSpec, expand

__all__ = ['run_sweep', 'SweepResult', 'SweepInterrupted', 'SweepDirError', 'versions',
           'fingerprint', 'chunk_size_for', 'local_cluster']

#: Dask-level retries of a task (on top of the one in-task retry of each run).
TASK_RETRIES = 2


class SweepInterrupted(KeyboardInterrupt):
    """The sweep was interrupted; ``done`` of ``total`` runs are in DIR."""

    def __init__(self, done: int, total: int, out_dir):
        self.done, self.total, self.out_dir = done, total, Path(out_dir)
        super().__init__(f'interrupted: {done} of {total} runs in {out_dir}')


class SweepDirError(ValueError):
    """DIR holds another sweep, or results when ``resume`` was not asked for."""


@dataclass
class SweepResult:
    """``rows`` (ordered by run_index), the table path, figure paths, counts."""

    out_dir: Path
    table: Path
    rows: list
    figures: list = field(default_factory=list)
    skipped: int = 0
    ran: int = 0
    wall_s: float = 0.0
    dashboard: str | None = None


def versions() -> dict:
    """Python and the versions of the packages a run depends on (this process)."""
    import importlib.metadata as md
    out = {'python': platform.python_version(), 'platform': platform.platform()}
    for pkg in ('terrasim_ros', 'numpy', 'scipy', 'numba', 'dask', 'distributed', 'pyarrow'):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def fingerprint(runs) -> str:
    """A hash of the ordered run keys: equal for the same sweep."""
    return hashlib.sha256(','.join(r['run_key'] for r in runs).encode()).hexdigest()[:16]


def chunk_size_for(n_runs: int, n_workers: int) -> int:
    """Runs per task: about 4 tasks per worker (load balance), at most 8 runs a task."""
    return max(1, min(8, math.ceil(n_runs / max(1, 4 * n_workers))))


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def local_cluster(workers: int | None = None, dashboard: str | None = '127.0.0.1:8787'):
    """A ``LocalCluster`` of ``workers`` processes (default: usable CPUs), one thread each,
    bound to 127.0.0.1; ``dashboard`` None disables the dashboard."""
    from dask.distributed import LocalCluster
    n = workers or _cpus()
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host='127.0.0.1',
                        dashboard_address=dashboard if dashboard else None,
                        scheduler_kwargs=({'dashboard': False} if not dashboard else {}),
                        silence_logs=logging.CRITICAL)


def _check_dir(out: Path, spec: SweepSpec, runs, resume: bool) -> None:
    rec = out / tbl.SPEC_RECORD
    fp = fingerprint(runs)
    has_parts = bool(list((out / tbl.PARTS).glob('part-*.parquet'))) \
        if (out / tbl.PARTS).is_dir() else False
    if rec.is_file():
        try:
            old = json.loads(rec.read_text(encoding='utf-8'))
        except (OSError, ValueError) as exc:
            raise SweepDirError(f'{rec}: unreadable sweep record: {exc}') from None
        if old.get('fingerprint') != fp:
            raise SweepDirError(f'{out} holds another sweep ({old.get("spec_source")}, '
                                f'{old.get("runs")} runs): its runs differ from those of '
                                f'{spec.source}; use another --out')
    if (has_parts or (out / tbl.TABLE).is_file()) and not resume:
        raise SweepDirError(f'{out} already holds results of this sweep: pass --resume to '
                            'complete it, or use another --out')
    out.mkdir(parents=True, exist_ok=True)
    record = {'spec': spec.text, 'spec_source': spec.source, 'runs': len(runs),
              'fingerprint': fp}
    tmp = rec.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(record, indent=2) + '\n', encoding='utf-8')
    tmp.replace(rec)


def _bar(total: int, progress):
    from tqdm import tqdm
    enabled = progress is True or (progress == 'auto' and sys.stderr.isatty())
    return tqdm(total=total, unit='run', file=sys.stderr, disable=not enabled,
                desc='sweep', smoothing=0.1)


def _worker_versions(client) -> dict:
    try:
        return client.run(versions)
    except Exception as exc:  # noqa: BLE001 - informational only
        return {'error': str(exc)}


def run_sweep(spec: SweepSpec, out_dir, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False,
              chunk_size: int | None = None, progress='auto',
              dashboard: str | None = '127.0.0.1:8787', figures: bool = True,
              echo: Callable[[str], None] | None = print) -> SweepResult:
    """Run ``spec`` into ``out_dir``; see the module docstring.

    ``scheduler``: address of an existing Dask scheduler (then ``workers`` and
    ``dashboard`` are not used); ``workers``: size of the local cluster;
    ``chunk_size``: runs per task (default :func:`chunk_size_for`);
    ``progress``: ``'auto'`` (a bar on a TTY stderr), True or False.
    Raises :class:`SweepDirError` for a DIR holding other results and
    :class:`SweepInterrupted` on Ctrl-C.
    """
    from dask.distributed import Client, as_completed
    say = echo or (lambda _s: None)
    out = Path(out_dir).expanduser().resolve()
    runs = expand(spec)
    _check_dir(out, spec, runs, resume)
    done = tbl.done_keys(out) if resume else set()
    pending = [r for r in runs if r['run_key'] not in done]
    skipped = len(runs) - len(pending)
    say(f'sweep {spec.name}: {len(runs)} runs'
        + (f', {skipped} already in {out}, {len(pending)} to run' if resume else ''))
    t0 = time.monotonic()
    cluster = client = None
    dash = None
    written = set(done)
    bar = None
    try:
        if pending:
            if scheduler:
                client = Client(scheduler, timeout='30s')
            else:
                cluster = local_cluster(workers, dashboard)
                client = Client(cluster)
            try:
                dash = client.dashboard_link if (scheduler or dashboard) else None
            except Exception:  # noqa: BLE001 - no dashboard on that scheduler
                dash = None
            n_workers = max(1, sum(client.nthreads().values()))
            say(f'dask: scheduler {client.scheduler.address}, {n_workers} worker threads; '
                f'dashboard: {dash or "disabled"}')
            size = chunk_size or chunk_size_for(len(pending), n_workers)
            token = fingerprint(runs)[:8]

            def submit(chunk):
                return client.submit(run_chunk, chunk, retries=TASK_RETRIES, pure=False,
                                     key=f'terrasim-sweep-{token}-{chunk[0]["run_index"]}-'
                                         f'{len(chunk)}-{os.urandom(3).hex()}')
            from terrasim_ros.sweep.run import error_row, run_chunk
            chunks = [pending[i:i + size] for i in range(0, len(pending), size)]
            futures = {}
            for c in chunks:
                futures[submit(c)] = c
            bar = _bar(len(pending), progress)
            queue = as_completed(list(futures))
            lost = {}      # chunk start -> times its future came back lost, without an error
            for fut in queue:
                chunk = futures.pop(fut)
                if fut.status == 'finished':
                    rows = [r for r in fut.result() if r['run_key'] not in written]
                elif (fut.status != 'error' and _no_exception(fut)
                      and lost.get(chunk[0]['run_index'], 0) <= TASK_RETRIES):
                    # lost with a killed worker (status 'lost'/'cancelled', no
                    # exception): not a failure of the runs; submit them again
                    k = chunk[0]['run_index']
                    lost[k] = lost.get(k, 0) + 1
                    fut.release()
                    f = submit(chunk)
                    futures[f] = chunk
                    queue.add(f)
                    say(f'a task of {len(chunk)} runs was lost with its worker '
                        f'({fut.status}); submitting it again')
                    continue
                else:
                    try:
                        exc = fut.exception()
                    except Exception as lost:  # noqa: BLE001 - cancelled / lost future
                        exc = lost
                    msg = f'{type(exc).__name__}: {exc}'
                    if len(chunk) > 1:
                        for p in chunk:
                            f = submit([p])
                            futures[f] = [p]
                            queue.add(f)
                        say(f'a task of {len(chunk)} runs failed ({msg}); '
                            'retrying them one by one')
                        continue
                    rows = [{**chunk[0], **error_row(chunk[0], f'task failed: {msg}',
                                                     attempts=TASK_RETRIES + 1)}]
                fut.release()
                if rows:
                    tbl.write_part(out, rows)
                    written.update(r['run_key'] for r in rows)
                bar.update(len(rows))
            bar.close()
            meta_versions = {'client': versions(), 'workers': _worker_versions(client)}
        else:
            meta_versions = {'client': versions()}
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        _close(client, cluster)
        client = cluster = None
        raise SweepInterrupted(len(written), len(runs), out) from None
    finally:
        _close(client, cluster)
    rows = tbl.read_parts(out)
    keys = {r['run_key'] for r in rows}
    missing = [r for r in runs if r['run_key'] not in keys]
    if missing:
        raise RuntimeError(f'{len(missing)} runs have no row after the sweep '
                           f'(first: run_index {missing[0]["run_index"]})')
    wanted = {r['run_key'] for r in runs}
    rows = [r for r in rows if r['run_key'] in wanted]
    meta = {'spec': spec.text, 'spec_source': spec.source, 'fingerprint': fingerprint(runs),
            'runs': len(runs), 'versions': meta_versions, 'scheduler': scheduler or 'local',
            'created': datetime.now(timezone.utc).isoformat(timespec='seconds')}
    path = tbl.write_table(out, rows, meta)
    result = SweepResult(out_dir=out, table=path, rows=sorted(rows, key=lambda r: r['run_index']),
                         skipped=skipped, ran=len(pending), wall_s=time.monotonic() - t0,
                         dashboard=dash)
    if figures:
        from terrasim_ros.sweep.figures import draw_figures
        result.figures = draw_figures(result.rows, out, title=spec.name)
    n_ok = sum(1 for r in rows if r['status'] == 'success')
    n_fail = sum(1 for r in rows if r['status'] == 'failed')
    n_err = sum(1 for r in rows if r['status'] == 'error')
    say(f'{len(rows)} rows: {n_ok} success, {n_fail} failed, {n_err} error '
        f'({result.wall_s:.1f} s wall)\ntable: {path}'
        + ''.join(f'\nfigure: {p}' for p in result.figures))
    return result


def _no_exception(fut) -> bool:
    """True when a future that did not finish carries no exception (it was lost
    or cancelled with its worker rather than failing)."""
    try:
        return fut.exception(timeout=0) is None
    except Exception:  # noqa: BLE001 - cancelled / lost future, or not done yet
        return True


def _close(client, cluster):
    for obj in (client, cluster):
        if obj is not None:
            try:
                obj.close()
            except Exception:  # noqa: BLE001 - closing on the way out
                pass
