"""DEM file readers and writers.

Every reader returns a :class:`~terrasim_ros.core.terrain.DEM` in its grid
convention (row 0 = lowest y, ``origin`` = position of sample (0, 0), the
centre of cell (0, 0)).  Formats, chosen by the file suffix:

``.npz``   arrays ``heights`` (ny, nx) [m, row 0 = lowest y], ``resolution``
           (scalar, m), ``origin`` (2,) [m, sample (0, 0)]; optional
           ``nodata`` (scalar).  Written by :func:`save_dem`.
``.npy``   heights only (row 0 = lowest y); resolution and origin come from
           the keywords ``resolution=``/``origin=`` (origin = sample (0, 0)) or
           from a YAML sidecar ``<stem>.yaml`` (below).
``.asc``   ESRI ASCII grid: header ``ncols``, ``nrows``, ``xllcorner`` or
           ``xllcenter``, ``yllcorner`` or ``yllcenter``, ``cellsize``,
           optional ``NODATA_value`` (default -9999); then ``nrows`` rows of
           ``ncols`` values, **first row = top (highest y)**.  Keys are
           case-insensitive.  ``*llcorner`` is the outer corner of the
           lower-left cell, so ``x0 = xllcorner + cellsize / 2``.  Written by
           :func:`save_dem` (``xllcorner``/``yllcorner``, 17 significant digits).
``.png``/``.pgm``  8- or 16-bit greyscale heightmap (black = lowest, row 0 of
           the image = top) with a YAML sidecar ``<stem>.yaml``.
``.tif``/``.tiff``  GeoTIFF read with tifffile: ``ModelPixelScale`` and
           ``ModelTiepoint`` (or a ``ModelTransformation`` without rotation),
           ``GTRasterTypeGeoKey`` PixelIsArea (default) or PixelIsPoint,
           ``GDAL_NODATA``; the raster values are heights in metres; square
           pixels in a projected (metric) CRS only.  Without GeoTIFF tags a
           YAML sidecar gives resolution and origin.
``.yaml``/``.yml``  sidecar, in the spirit of nav2 map_server's map YAML;
           loading it loads its image.

YAML sidecar keys
-----------------
``image``        (required) path of the data file, relative to the YAML file
                 (.png, .pgm, .npy, .tif).
``resolution``   (required) m per cell, > 0.
``origin``       (required) ``[x, y]`` or ``[x, y, yaw]`` (m, rad) of the
                 **bottom-left corner of the bottom-left cell**, as in
                 map_server; yaw must be 0.
``min_height``, ``max_height``  (required for PNG/PGM, not allowed otherwise)
                 heights (m) of pixel value 0 and of the full-scale value
                 (255 for 8-bit, 65535 for 16-bit, ``maxval`` for PGM);
                 linear in between.  ``max_height >= min_height``.
``negate``       (optional, default 0) 1: white = lowest.
``nodata``       (optional) raw pixel/array value that marks missing cells.
``fill_nodata``  (optional) ``nearest`` or a number, see below.
map_server's ``occupied_thresh``, ``free_thresh`` and ``mode`` are accepted
and ignored; any other key is an error.

NODATA policy
-------------
Cells equal to the format's NODATA value (ESRI ``NODATA_value``, GeoTIFF
``GDAL_NODATA``, the sidecar's or npz's ``nodata``) and non-finite cells are
missing.  By default a missing cell is an error (:class:`DEMDataError`, with
the count and the first cell).  ``fill_nodata='nearest'`` (keyword of
:func:`load_dem`, or sidecar key) fills each one with the value of the
nearest valid cell; a number fills with that height.  A grid with no valid
cell is always an error.

Errors (all :class:`DEMError`, a ValueError, naming the file):
:class:`DEMNotFoundError` missing file (also the image a YAML names);
:class:`DEMDataError` unreadable or unsupported file, data not matching the
header, missing/non-finite cells, fewer than 2 x 2 or more than ``max_cells``
cells; :class:`DEMMetadataError` bad header or sidecar field, resolution
<= 0, bad origin.
"""
from __future__ import annotations

import contextvars
import math
import os
import struct
import zlib
import re
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from terrasim_ros.core.terrain import (DEFAULT_MAX_CELLS, DEM, DEMDataError, DEMMetadataError,
                                       DEMNotFoundError)

_MAPSERVER_IGNORED = {'occupied_thresh', 'free_thresh', 'mode'}
_SIDECAR_KEYS = {'image', 'resolution', 'origin', 'min_height', 'max_height', 'negate', 'nodata',
                 'fill_nodata'} | _MAPSERVER_IGNORED


# ---------------------------------------------------------------- helpers
def _check_max_cells(max_cells):
    if isinstance(max_cells, bool) or not isinstance(max_cells, (int, np.integer)) or max_cells < 4:
        raise ValueError(f'max_cells must be an integer >= 4, got {max_cells!r}')


#: Default memory budget (bytes) of loading one DEM, checked from the header
#: before any data is decoded, alongside ``max_cells``.
DEFAULT_MAX_BYTES = 1 << 30
#: Estimated peak bytes per cell of loading a DEM and using it in the node:
#: the float64 heights, their conversion temporary and the DEM's copy (24),
#: plus the decoded samples (up to 8) and the int8 OccupancyGrid preview (1).
BYTES_PER_CELL = 33
_max_bytes = contextvars.ContextVar('terrasim_dem_max_bytes', default=DEFAULT_MAX_BYTES)


def _check_cells(path, ny, nx, max_cells):
    if ny < 2 or nx < 2:
        raise DEMDataError(f'{path}: a DEM needs at least 2 x 2 cells, got {ny} rows x {nx} columns')
    if ny * nx > max_cells:
        raise DEMDataError(f'{path}: {ny} x {nx} = {ny * nx} cells exceeds the limit max_cells={max_cells}')
    budget = _max_bytes.get()
    need = ny * nx * BYTES_PER_CELL
    if need > budget:
        raise DEMDataError(f'{path}: {ny} x {nx} cells need about {need} bytes to load '
                           f'({BYTES_PER_CELL} B/cell, {need / 2**20:.1f} MiB), over the memory '
                           f'budget max_bytes={budget}')


def _number(path, field, value, *, positive=False):
    if isinstance(value, bool):
        raise DEMMetadataError(f'{path}: {field} must be a number, got {value!r}')
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DEMMetadataError(f'{path}: {field} must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise DEMMetadataError(f'{path}: {field} must be finite, got {value!r}')
    if positive and v <= 0:
        raise DEMMetadataError(f'{path}: {field} must be > 0, got {value!r}')
    return v


def _fill_option(path, fill):
    if fill is None or (isinstance(fill, str) and fill.lower() == 'nearest'):
        return None if fill is None else 'nearest'
    return _number(path, 'fill_nodata', fill)


def _apply_nodata(path, h, nodata, fill):
    """Return float64 heights with missing cells filled per policy (or raise)."""
    h = np.asarray(h, dtype=np.float64)
    bad = ~np.isfinite(h)
    if nodata is not None:
        bad |= h == float(nodata)
    if not bad.any():
        return h
    nbad = int(bad.sum())
    if bad.all():
        raise DEMDataError(f'{path}: every cell is NODATA/non-finite')
    if fill is None:
        j, i = np.argwhere(bad)[0]
        raise DEMDataError(
            f'{path}: {nbad} NODATA or non-finite cell(s) (first at row {j}, column {i} counted from the '
            f'bottom-left); pass fill_nodata="nearest" or a height (keyword or sidecar key) to fill them')
    h = h.copy()
    if fill == 'nearest':
        from scipy.ndimage import distance_transform_edt
        _, (jj, ii) = distance_transform_edt(bad, return_indices=True)
        h[bad] = h[jj[bad], ii[bad]]
    else:
        h[bad] = float(fill)
    return h


def _existing_file(path):
    path = Path(path).expanduser()
    if not path.exists():
        raise DEMNotFoundError(f'{path}: DEM file does not exist')
    if not path.is_file():
        raise DEMNotFoundError(f'{path}: not a regular file')
    return path


def _make(path, heights, origin, resolution):
    return DEM(heights, origin, resolution, source=str(path))


# ---------------------------------------------------------------- public
def load_dem(path, *, max_cells: int = DEFAULT_MAX_CELLS, resolution=None, origin=None,
             fill_nodata=None, max_bytes: int = DEFAULT_MAX_BYTES) -> DEM:
    """Load a DEM from ``path`` (format by suffix; see the module docstring).

    ``max_cells`` caps ny * nx (checked from the header before the data is
    read).  ``resolution`` (m) and ``origin`` (m, sample (0, 0)) are used for
    a bare ``.npy`` (instead of a sidecar).  ``fill_nodata`` is the NODATA
    policy (None = error, ``'nearest'``, or a height in m); it overrides a
    sidecar's ``fill_nodata``.  ``max_bytes`` is the memory budget (bytes,
    estimated as :data:`BYTES_PER_CELL` per cell), also checked before
    decoding.  A decoded image must hold as many samples as its header says.
    """
    _check_max_cells(max_cells)
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) \
            or max_bytes < 4 * BYTES_PER_CELL:
        raise ValueError(f'max_bytes must be an integer >= {4 * BYTES_PER_CELL}, got {max_bytes!r}')
    token = _max_bytes.set(int(max_bytes))
    try:
        return _load_dem(path, max_cells=max_cells, resolution=resolution, origin=origin,
                         fill_nodata=fill_nodata)
    finally:
        _max_bytes.reset(token)


def _load_dem(path, *, max_cells, resolution, origin, fill_nodata) -> DEM:
    if isinstance(path, str) and path.startswith('file://'):
        path = path[len('file://'):]
    path = _existing_file(path)
    suffix = path.suffix.lower()
    try:
        if suffix in ('.yaml', '.yml'):
            return _load_yaml(path, max_cells=max_cells, fill_nodata=fill_nodata)
        if suffix == '.npz':
            return _load_npz(path, max_cells=max_cells, fill_nodata=fill_nodata)
        if suffix == '.asc':
            return _load_asc(path, max_cells=max_cells, fill_nodata=fill_nodata)
        if suffix == '.npy':
            if resolution is not None or origin is not None:
                if resolution is None or origin is None:
                    raise DEMMetadataError(f'{path}: a .npy DEM needs both resolution= and origin= '
                                           f'(or a YAML sidecar)')
                h = _read_npy(path, max_cells)
                res = _number(path, 'resolution', resolution, positive=True)
                return _make(path, _apply_nodata(path, h, None, _fill_option(path, fill_nodata)),
                             origin, res)
            return _load_yaml(_sidecar_of(path), max_cells=max_cells, fill_nodata=fill_nodata,
                              expect_image=path)
        if suffix in ('.png', '.pgm'):
            return _load_yaml(_sidecar_of(path), max_cells=max_cells, fill_nodata=fill_nodata,
                              expect_image=path)
        if suffix in ('.tif', '.tiff'):
            return _load_tiff(path, max_cells=max_cells, fill_nodata=fill_nodata)
    except PermissionError as exc:
        raise DEMDataError(f'{path}: cannot read ({exc.strerror})') from None
    raise DEMDataError(f'{path}: unsupported DEM format {suffix!r} (use .npz, .npy, .asc, .png, .pgm, '
                       f'.tif or a .yaml sidecar)')


def save_dem(dem: DEM, path, *, nodata_value: float = -9999.0) -> Path:
    """Write ``dem`` to ``path`` as ``.npz`` or ESRI ``.asc`` (by suffix); returns the Path.

    The file is written to a temporary name and renamed, so a reader never
    sees a half-written file.  ``.npz`` round-trips exactly; ``.asc`` writes
    17 significant digits (exact for float64) with ``xllcorner``/``yllcorner``
    and ``NODATA_value = nodata_value`` (no cell equals it, since DEM heights
    are finite and the value is moved if a cell happens to equal it).
    """
    path = Path(path).expanduser()
    suffix = path.suffix.lower()
    if suffix not in ('.npz', '.asc'):
        raise ValueError(f'{path}: save_dem writes .npz or .asc, not {suffix!r}')
    fd, tmp = tempfile.mkstemp(prefix=path.name + '.', suffix='.tmp', dir=str(path.parent))
    try:
        with os.fdopen(fd, 'wb') as fh:
            if suffix == '.npz':
                np.savez(fh, heights=dem.heights, resolution=np.float64(dem.resolution),
                         origin=np.asarray(dem.origin, dtype=np.float64))
            else:
                nd = float(nodata_value)
                while np.any(dem.heights == nd):
                    nd -= 1.0
                ny, nx = dem.shape
                cx, cy = dem.cell_origin
                lines = [f'ncols {nx}', f'nrows {ny}', f'xllcorner {cx!r}', f'yllcorner {cy!r}',
                         f'cellsize {dem.resolution!r}', f'NODATA_value {nd!r}']
                for row in dem.heights[::-1]:
                    lines.append(' '.join(f'{v:.17g}' for v in row))
                fh.write(('\n'.join(lines) + '\n').encode('ascii'))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


# ---------------------------------------------------------------- npz / npy
def _npz_member_shape(path, zf, name):
    with zf.open(name) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _, _ = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _, _ = np.lib.format.read_array_header_2_0(fh)
    return shape


def _load_npz(path, *, max_cells, fill_nodata):
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            for key in ('heights', 'resolution', 'origin'):
                if key + '.npy' not in names:
                    raise DEMMetadataError(f'{path}: missing array {key!r} (an .npz DEM holds heights, '
                                           f'resolution, origin)')
            shape = _npz_member_shape(path, zf, 'heights.npy')
        if len(shape) != 2:
            raise DEMDataError(f'{path}: heights must be 2-D (ny, nx), got shape {shape}')
        _check_cells(path, shape[0], shape[1], max_cells)
        with np.load(path, allow_pickle=False) as z:
            h = z['heights']
            res = z['resolution']
            org = z['origin']
            nodata = z['nodata'] if 'nodata' in z.files else None
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise DEMDataError(f'{path}: not a readable .npz file ({exc})') from None
    except ValueError as exc:
        if isinstance(exc, (DEMDataError, DEMMetadataError)):
            raise
        raise DEMDataError(f'{path}: unreadable array ({exc})') from None
    if not np.issubdtype(h.dtype, np.number) or np.issubdtype(h.dtype, np.complexfloating):
        raise DEMDataError(f'{path}: heights must be real numbers, got dtype {h.dtype}')
    if res.size != 1:
        raise DEMMetadataError(f'{path}: resolution must be a scalar, got shape {res.shape}')
    resolution = _number(path, 'resolution', res.reshape(()).item(), positive=True)
    if org.shape != (2,) or not np.issubdtype(org.dtype, np.number):
        raise DEMMetadataError(f'{path}: origin must be 2 numbers (x0, y0), got {org!r}')
    nd = None if nodata is None else _number(path, 'nodata', nodata.reshape(()).item())
    h = _apply_nodata(path, h, nd, _fill_option(path, fill_nodata))
    return _make(path, h, tuple(_number(path, 'origin', v) for v in org), resolution)


def _read_npy(path, max_cells):
    try:
        arr = np.load(path, mmap_mode='r', allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise DEMDataError(f'{path}: not a readable .npy file ({exc})') from None
    if arr.ndim != 2:
        raise DEMDataError(f'{path}: heights must be 2-D (ny, nx), got shape {arr.shape}')
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise DEMDataError(f'{path}: heights must be real numbers, got dtype {arr.dtype}')
    _check_cells(path, arr.shape[0], arr.shape[1], max_cells)
    return np.array(arr, dtype=np.float64)


# ---------------------------------------------------------------- ESRI ASCII
_ASC_KEYS = {'ncols', 'nrows', 'xllcorner', 'xllcenter', 'yllcorner', 'yllcenter', 'cellsize',
             'nodata_value', 'dx', 'dy'}
_NUMERIC = re.compile(r'^[+-]?(\d|\.\d|nan|inf)', re.IGNORECASE)


def _load_asc(path, *, max_cells, fill_nodata):
    try:
        with open(path, 'rb') as fh:
            raw = fh.read()
        text = raw.decode('ascii')
    except UnicodeDecodeError:
        raise DEMDataError(f'{path}: not an ESRI ASCII grid (non-ASCII bytes)') from None
    except OSError as exc:
        if isinstance(exc, PermissionError):
            raise
        raise DEMDataError(f'{path}: cannot read ({exc})') from None
    lines = text.splitlines()
    header = {}
    k = 0
    while k < len(lines):
        parts = lines[k].split()
        if not parts:
            k += 1
            continue
        if _NUMERIC.match(parts[0]):
            break
        key = parts[0].lower()
        if key not in _ASC_KEYS:
            raise DEMMetadataError(f'{path}: line {k + 1}: unknown ESRI ASCII header key {parts[0]!r}')
        if len(parts) != 2:
            raise DEMMetadataError(f'{path}: line {k + 1}: header line must be "<key> <value>", got '
                                   f'{lines[k].strip()!r}')
        if key in header:
            raise DEMMetadataError(f'{path}: line {k + 1}: duplicate header key {parts[0]!r}')
        header[key] = parts[1]
        k += 1
    for key in ('ncols', 'nrows'):
        if key not in header:
            raise DEMMetadataError(f'{path}: header is missing {key!r}')
        try:
            v = int(header[key])
        except ValueError:
            raise DEMMetadataError(f'{path}: header {key} must be an integer, got {header[key]!r}') from None
        if v <= 0:
            raise DEMMetadataError(f'{path}: header {key} must be positive, got {v}')
        header[key] = v
    if 'cellsize' in header:
        cell = _number(path, 'header cellsize', header['cellsize'], positive=True)
        if 'dx' in header or 'dy' in header:
            raise DEMMetadataError(f'{path}: header has both cellsize and dx/dy')
    elif 'dx' in header and 'dy' in header:
        dx = _number(path, 'header dx', header['dx'], positive=True)
        dy = _number(path, 'header dy', header['dy'], positive=True)
        if abs(dx - dy) > 1e-9 * max(dx, dy):
            raise DEMMetadataError(f'{path}: non-square cells (dx={dx}, dy={dy}) are not supported')
        cell = dx
    else:
        raise DEMMetadataError(f'{path}: header is missing {"cellsize"!r}')
    ll = []
    for axis in ('x', 'y'):
        corner, centre = axis + 'llcorner', axis + 'llcenter'
        if (corner in header) == (centre in header):
            raise DEMMetadataError(f'{path}: header needs exactly one of {corner!r} or {centre!r}')
        if corner in header:
            ll.append(_number(path, f'header {corner}', header[corner]) + 0.5 * cell)
        else:
            ll.append(_number(path, f'header {centre}', header[centre]))
    nodata = _number(path, 'header NODATA_value', header['nodata_value']) if 'nodata_value' in header \
        else -9999.0
    ny, nx = header['nrows'], header['ncols']
    _check_cells(path, ny, nx, max_cells)
    body = ' '.join(lines[k:]).split()
    if len(body) != ny * nx:
        raise DEMDataError(f'{path}: header says {ny} rows x {nx} columns = {ny * nx} values, '
                           f'found {len(body)}')
    try:
        values = np.array(body, dtype=np.float64)
    except ValueError:
        bad = next(t for t in body if not _is_float(t))
        raise DEMDataError(f'{path}: non-numeric value {bad!r} in the grid') from None
    h = values.reshape(ny, nx)[::-1]
    h = _apply_nodata(path, h, nodata, _fill_option(path, fill_nodata))
    return _make(path, h, tuple(ll), cell)


def _is_float(t):
    try:
        float(t)
        return True
    except ValueError:
        return False


# ---------------------------------------------------------------- YAML sidecar + images
def _sidecar_of(path):
    for cand in (path.with_suffix('.yaml'), path.with_suffix('.yml'),
                 path.with_name(path.name + '.yaml')):
        if cand.is_file():
            return cand
    if path.suffix.lower() == '.npy':
        raise DEMMetadataError(f'{path}: a .npy DEM needs a YAML sidecar {path.with_suffix(".yaml").name} '
                               f'(image, resolution, origin) or the resolution= and origin= keywords')
    raise DEMMetadataError(f'{path}: needs a YAML sidecar {path.with_suffix(".yaml").name} (image, '
                           f'resolution, origin, min_height, max_height)')


def _load_yaml(path, *, max_cells, fill_nodata, expect_image=None):
    import yaml
    from terrasim_ros.core.yamlio import load_yaml, one_line
    try:
        with open(path, 'r', encoding='utf-8') as fh:
            meta = load_yaml(fh)
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise DEMMetadataError(f'{path}: invalid YAML ({one_line(exc)})') from None
    if not isinstance(meta, dict):
        raise DEMMetadataError(f'{path}: a DEM sidecar must be a YAML mapping, got {type(meta).__name__}')
    unknown = sorted(str(k) for k in meta if k not in _SIDECAR_KEYS)
    if unknown:
        raise DEMMetadataError(f'{path}: unknown key(s) {", ".join(unknown)} (allowed: '
                               f'{", ".join(sorted(_SIDECAR_KEYS - _MAPSERVER_IGNORED))})')
    for key in ('image', 'resolution', 'origin'):
        if key not in meta:
            raise DEMMetadataError(f'{path}: missing key {key!r}')
    if not isinstance(meta['image'], str) or not meta['image'].strip():
        raise DEMMetadataError(f'{path}: image must be a file name, got {meta["image"]!r}')
    image = Path(meta['image']).expanduser()
    if not image.is_absolute():
        image = path.parent / image
    if expect_image is not None and image.resolve() != Path(expect_image).resolve():
        raise DEMMetadataError(f'{path}: sidecar of {expect_image} names another image {meta["image"]!r}')
    res = _number(path, 'resolution', meta['resolution'], positive=True)
    org = meta['origin']
    if not isinstance(org, (list, tuple)) or len(org) not in (2, 3):
        raise DEMMetadataError(f'{path}: origin must be [x, y] or [x, y, yaw], got {org!r}')
    ox, oy = (_number(path, 'origin', v) for v in org[:2])
    if len(org) == 3 and _number(path, 'origin yaw', org[2]) != 0.0:
        raise DEMMetadataError(f'{path}: origin yaw must be 0 (rotated DEMs are not supported), got {org[2]!r}')
    negate = meta.get('negate', 0)
    if negate not in (0, 1, True, False):
        raise DEMMetadataError(f'{path}: negate must be 0 or 1, got {negate!r}')
    nodata = None if meta.get('nodata') is None else _number(path, 'nodata', meta['nodata'])
    fill = _fill_option(path, fill_nodata if fill_nodata is not None else meta.get('fill_nodata'))
    if not image.exists():
        raise DEMNotFoundError(f'{path}: image {meta["image"]!r} not found ({image})')
    if not image.is_file():
        raise DEMNotFoundError(f'{path}: image {image} is not a regular file')
    suffix = image.suffix.lower()
    is_image = suffix in ('.png', '.pgm')
    has_range = 'min_height' in meta or 'max_height' in meta
    if is_image:
        for key in ('min_height', 'max_height'):
            if key not in meta:
                raise DEMMetadataError(f'{path}: missing key {key!r} (height of black / of white, m)')
        zmin = _number(path, 'min_height', meta['min_height'])
        zmax = _number(path, 'max_height', meta['max_height'])
        if zmax < zmin:
            raise DEMMetadataError(f'{path}: max_height {zmax} < min_height {zmin}')
        raw, maxval = (_read_pgm if suffix == '.pgm' else _read_png)(image, max_cells)
        raw = raw[::-1].astype(np.float64)          # image row 0 is the top
        if nodata is not None:
            missing = raw == nodata
        v = (maxval - raw) if negate else raw
        h = zmin + (zmax - zmin) * (v / maxval)
        if nodata is not None:
            h[missing] = np.nan
        h = _apply_nodata(image, h, None, fill)
    else:
        if has_range or negate:
            raise DEMMetadataError(f'{path}: min_height/max_height/negate apply to PNG/PGM images only, '
                                   f'not {image.name}')
        if suffix == '.npy':
            h = _read_npy(image, max_cells)
        elif suffix in ('.tif', '.tiff'):
            h, tmeta = _read_tiff_array(image, max_cells)
            h = h[::-1]
            if nodata is None:
                nodata = tmeta.get('nodata')
        else:
            raise DEMDataError(f'{path}: unsupported image format {suffix!r} (use .png, .pgm, .npy, .tif)')
        h = _apply_nodata(image, h, nodata, fill)
    half = 0.5 * res
    return _make(image, h, (ox + half, oy + half), res)


def _read_png(path, max_cells):
    from PIL import Image
    try:
        with Image.open(path) as im:
            w, hgt = im.size
            _check_cells(path, hgt, w, max_cells)
            mode = im.mode
            if mode == 'L':
                maxval = 255
            elif mode in ('I;16', 'I;16B', 'I;16L', 'I'):
                maxval = 65535
            else:
                raise DEMDataError(f'{path}: heightmap must be 8- or 16-bit greyscale, got image mode {mode!r}')
            _check_png_data(path, im)
            arr = np.asarray(im)
    except DEMDataError:
        raise
    except Image.DecompressionBombError as exc:
        raise DEMDataError(f'{path}: too many cells ({exc})') from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise DEMDataError(f'{path}: unreadable image ({exc})') from None
    if arr.ndim != 2:
        raise DEMDataError(f'{path}: heightmap must be a single-channel image, got shape {arr.shape}')
    if mode == 'I' and (arr.min() < 0 or arr.max() > 65535):
        raise DEMDataError(f'{path}: 32-bit integer image values outside 0..65535')
    return arr, maxval


_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
          (0, 1, 1, 2))
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def _png_expected_bytes(w, h, depth, color, interlace):
    bits = depth * _PNG_CHANNELS.get(color, 1)
    passes = _ADAM7 if interlace else ((0, 0, 1, 1),)
    total = 0
    for x0, y0, dx, dy in passes:
        pw = (w - x0 + dx - 1) // dx if w > x0 else 0
        ph = (h - y0 + dy - 1) // dy if h > y0 else 0
        if pw and ph:
            total += ph * (1 + (pw * bits + 7) // 8)
    return total


def _check_png_data(path, im):
    """The PNG's zlib stream must inflate to exactly what its header declares.

    Pillow fills the rows a short (but valid) stream lacks with zeros; this
    streams the IDAT chunks through zlib, holding at most 64 KiB at a time.
    """
    if getattr(im, 'format', None) != 'PNG':
        return
    with open(path, 'rb') as fh:
        if fh.read(8) != b'\x89PNG\r\n\x1a\n':
            raise DEMDataError(f'{path}: not a PNG file')
        expected = None
        inflate = zlib.decompressobj()
        got = 0
        while True:
            head = fh.read(8)
            if len(head) < 8:
                break
            length, kind = struct.unpack('>I4s', head)
            if kind == b'IHDR':
                w, h, depth, color, _, _, interlace = struct.unpack('>IIBBBBB', fh.read(13))
                expected = _png_expected_bytes(w, h, depth, color, interlace)
                fh.seek(length - 13 + 4, os.SEEK_CUR)
                continue
            if kind == b'IDAT':
                left = length
                while left > 0:
                    block = fh.read(min(left, 1 << 16))
                    if not block:
                        break
                    left -= len(block)
                    data = inflate.decompress(block, 1 << 16)
                    while True:
                        got += len(data)
                        if expected is not None and got > expected:
                            raise DEMDataError(f'{path}: image data is longer than its header '
                                               f'declares ({im.size[1]} rows x {im.size[0]} columns)')
                        if not inflate.unconsumed_tail:
                            break
                        data = inflate.decompress(inflate.unconsumed_tail, 1 << 16)
                fh.seek(4, os.SEEK_CUR)
                continue
            if kind == b'IEND':
                break
            fh.seek(length + 4, os.SEEK_CUR)
    if expected is not None and got != expected:
        rows = got / max(1.0, expected / max(1, im.size[1]))
        raise DEMDataError(f'{path}: truncated image: its data holds {got} of the {expected} bytes '
                           f'(about {rows:.0f} of {im.size[1]} rows) that its header '
                           f'({im.size[1]} rows x {im.size[0]} columns) declares')


def _read_pgm(path, max_cells):
    """Minimal PGM reader (P2 ascii / P5 binary, maxval 1..65535, big-endian 16-bit)."""
    with open(path, 'rb') as fh:
        data = fh.read()
    tokens = []
    pos = 0
    n = len(data)
    while len(tokens) < 4:
        while pos < n and data[pos:pos + 1].isspace():
            pos += 1
        if pos < n and data[pos:pos + 1] == b'#':
            while pos < n and data[pos:pos + 1] not in (b'\n', b'\r'):
                pos += 1
            continue
        start = pos
        while pos < n and not data[pos:pos + 1].isspace() and data[pos:pos + 1] != b'#':
            pos += 1
        if start == pos:
            raise DEMDataError(f'{path}: truncated PGM header')
        tokens.append(data[start:pos])
    magic = tokens[0]
    if magic not in (b'P2', b'P5'):
        raise DEMDataError(f'{path}: not a greyscale PGM (magic {magic[:8]!r}, expected P5 or P2)')
    try:
        w, hgt, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise DEMDataError(f'{path}: bad PGM header {b" ".join(tokens)!r}') from None
    if not 0 < maxval < 65536 or w <= 0 or hgt <= 0:
        raise DEMDataError(f'{path}: bad PGM header (width {w}, height {hgt}, maxval {maxval})')
    _check_cells(path, hgt, w, max_cells)
    if magic == b'P5':
        pos += 1  # the single whitespace after maxval
        dtype = np.dtype('>u2') if maxval > 255 else np.dtype('u1')
        count = w * hgt
        if n - pos < count * dtype.itemsize:
            raise DEMDataError(f'{path}: PGM data truncated ({n - pos} bytes for {w} x {hgt} pixels)')
        arr = np.frombuffer(data, dtype=dtype, count=count, offset=pos).reshape(hgt, w)
    else:
        try:
            vals = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError:
            raise DEMDataError(f'{path}: non-integer value in P2 PGM data') from None
        if vals.size != w * hgt:
            raise DEMDataError(f'{path}: P2 PGM has {vals.size} values, expected {w * hgt}')
        arr = vals.reshape(hgt, w)
    if arr.max() > maxval:
        raise DEMDataError(f'{path}: PGM value {int(arr.max())} exceeds maxval {maxval}')
    return arr, maxval


# ---------------------------------------------------------------- GeoTIFF
def _read_tiff_array(path, max_cells):
    import tifffile
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first if hasattr(tif.pages, 'first') else tif.pages[0]
            shape = tuple(page.shape)
            if len(shape) == 3 and shape[-1] == 1:
                shape = shape[:2]
            if len(shape) != 2:
                raise DEMDataError(f'{path}: GeoTIFF DEM must have a single band, got page shape {page.shape}')
            _check_cells(path, shape[0], shape[1], max_cells)
            geo = page.geotiff_tags if page.is_geotiff else None
            if not geo:
                # GeoTIFF tags without a (valid) GeoKeyDirectory: read them directly
                geo = {name: page.tags.valueof(code) for name, code in
                       (('ModelPixelScale', 33550), ('ModelTiepoint', 33922), ('ModelTransformation', 34264))
                       if page.tags.valueof(code) is not None} or None
            nodata = page.tags.valueof(42113)
            arr = page.asarray().reshape(shape)
    except DEMDataError:
        raise
    except (tifffile.TiffFileError, OSError, ValueError, KeyError, IndexError) as exc:
        raise DEMDataError(f'{path}: unreadable TIFF ({exc})') from None
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise DEMDataError(f'{path}: raster must hold real numbers, got dtype {arr.dtype}')
    meta = {'geo': geo}
    if nodata is not None:
        try:
            meta['nodata'] = float(str(nodata).strip().strip('\x00'))
        except ValueError:
            raise DEMMetadataError(f'{path}: GDAL_NODATA tag {nodata!r} is not a number') from None
    return arr.astype(np.float64), meta


def _load_tiff(path, *, max_cells, fill_nodata):
    arr, meta = _read_tiff_array(path, max_cells)
    geo = meta['geo']
    if not geo or ('ModelPixelScale' not in geo and 'ModelTransformation' not in geo):
        try:
            side = _sidecar_of(path)
        except DEMMetadataError:
            raise DEMMetadataError(f'{path}: no GeoTIFF tags (ModelPixelScale, ModelTiepoint) and no YAML '
                                   f'sidecar with resolution and origin') from None
        return _load_yaml(side, max_cells=max_cells, fill_nodata=fill_nodata, expect_image=path)
    model = geo.get('GTModelTypeGeoKey')
    if model is not None and int(model) == 2:
        raise DEMMetadataError(f'{path}: geographic (latitude/longitude) GeoTIFF; reproject it to a '
                               f'projected CRS in metres')
    raster = geo.get('GTRasterTypeGeoKey')
    offset = 0.0 if raster is not None and int(raster) == 2 else 0.5   # PixelIsPoint : PixelIsArea
    if 'ModelPixelScale' in geo:
        scale = np.asarray(geo['ModelPixelScale'], dtype=float).reshape(-1)
        tie = geo.get('ModelTiepoint')
        if tie is None:
            raise DEMMetadataError(f'{path}: GeoTIFF has ModelPixelScale but no ModelTiepoint')
        tie = np.asarray(tie, dtype=float).reshape(-1)
        if scale.size < 2 or tie.size < 6:
            raise DEMMetadataError(f'{path}: malformed ModelPixelScale {scale.tolist()} or ModelTiepoint '
                                   f'{tie.tolist()}')
        sx, sy = scale[0], scale[1]
        ti, tj, X, Y = tie[0], tie[1], tie[3], tie[4]
    else:
        m = np.asarray(geo['ModelTransformation'], dtype=float).reshape(4, 4)
        if m[0, 1] != 0 or m[1, 0] != 0:
            raise DEMMetadataError(f'{path}: rotated ModelTransformation is not supported')
        sx, sy = m[0, 0], -m[1, 1]
        ti = tj = 0.0
        X, Y = m[0, 3], m[1, 3]
    if not (math.isfinite(sx) and math.isfinite(sy)) or sx <= 0 or sy == 0:
        raise DEMMetadataError(f'{path}: bad pixel scale ({sx}, {sy})')
    if abs(abs(sy) - sx) > 1e-9 * sx:
        raise DEMMetadataError(f'{path}: non-square pixels ({sx} x {abs(sy)}) are not supported')
    ny = arr.shape[0]
    x0 = X + (offset - ti) * sx
    if sy > 0:    # usual: row 0 at the top (north)
        h = arr[::-1]
        y0 = Y - (ny - 1 + offset - tj) * sy
    else:
        h = arr
        y0 = Y - (offset - tj) * sy
    h = _apply_nodata(path, h, meta.get('nodata'), _fill_option(path, fill_nodata))
    return _make(path, h, (x0, y0), sx)
