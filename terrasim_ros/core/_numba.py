"""numba decorator of the contact and terramechanics kernels (plain Python without numba).

``jit(fn)`` is ``numba.njit(cache=True)`` (the GIL is kept: the kernels are
microseconds long, and releasing and re-taking it around each call only
made the node's physics thread queue behind the executor threads) (compiled lazily, on
the first call, for the argument types seen).  The compiled code is cached
next to the module (``__pycache__``); where that is not writable numba uses
the user-wide cache (``NUMBA_CACHE_DIR``, else ``~/.cache/numba``).  If no
cache location is usable at all (read-only install and home), the kernels
are compiled without caching (every process then compiles them once,
a few seconds) instead of failing at import.
"""
from __future__ import annotations

try:  # pragma: no cover - depends on the environment
    import numba
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    HAVE_NUMBA = False


def jit(fn):
    """Compile ``fn`` with numba (cached when possible); return it unchanged without numba."""
    if not HAVE_NUMBA:
        return fn
    try:
        return numba.njit(cache=True, fastmath=False, nogil=False)(fn)
    except RuntimeError:   # "cannot cache function ...: no locator available"
        return numba.njit(cache=False, fastmath=False, nogil=False)(fn)


def drop_stale_cache(module_file: str, dependencies) -> None:
    """Delete numba's cached code of ``module_file`` when the source of a module
    it calls into (``dependencies``: file paths) changed since it was cached.

    numba keys a cached function on its own source file only (its mtime and
    size), so a compiled step that inlines kernels from other modules would
    otherwise keep running their old code after they are edited.  The hash of
    the dependencies is kept beside the cache (``__pycache__/<module>.deps``);
    where that is not writable (a read-only install, whose files only change
    together) nothing is done.
    """
    import glob
    import hashlib
    import os
    if not HAVE_NUMBA:
        return
    folder = os.path.join(os.path.dirname(os.path.abspath(module_file)), '__pycache__')
    stem = os.path.splitext(os.path.basename(module_file))[0]
    h = hashlib.sha256()
    try:
        for path in sorted(dependencies):
            with open(path, 'rb') as f:
                h.update(f.read())
    except OSError:
        return
    digest = h.hexdigest()
    stamp = os.path.join(folder, stem + '.deps')
    try:
        with open(stamp) as f:
            if f.read() == digest:
                return
    except OSError:
        pass
    try:
        for path in glob.glob(os.path.join(folder, stem + '.*.nb[ic]')):
            os.remove(path)
        os.makedirs(folder, exist_ok=True)
        with open(stamp, 'w') as f:
            f.write(digest)
    except OSError:
        pass
