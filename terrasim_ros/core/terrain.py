"""Digital elevation model (DEM) terrain: grid type, queries, generators.

Grid convention (used by every loader, writer and generator)
------------------------------------------------------------
``DEM.heights`` is a float64 array ``(ny, nx)`` of terrain heights (m, z up)
**sampled at points** (grid nodes).  Row index ``j`` is y and column index
``i`` is x; **row 0 is the lowest y** (the bottom row), y grows with the row
index::

    x_i = x0 + i * resolution,   y_j = y0 + j * resolution,
    heights[j, i] = terrain height at (x_i, y_j).

``origin = (x0, y0)`` is the position of sample (0, 0), i.e. the **centre** of
cell (0, 0) when each sample is seen as a square cell of side ``resolution``.
A nav_msgs/OccupancyGrid preview of the DEM (one grid cell per sample) uses
``DEM.cell_origin = (x0 - resolution/2, y0 - resolution/2)``, the bottom-left
corner of cell (0, 0), as its origin pose, and the same row order (row 0 at the
bottom).  Note that ESRI ASCII grids and images store the **top** row first;
the loaders flip them.

Queries and the outside-grid policy
-----------------------------------
``height``, ``gradient`` and ``normal`` interpolate bilinearly between the
four surrounding samples.  The surface is defined on
``extent = (x0, x0 + (nx-1) res, y0, y0 + (ny-1) res)``.  Outside it the
query point is **clamped to the nearest point of the extent** (the terrain
continues with the edge height, flat in the clamped direction): height is
continuous everywhere, the gradient component along a clamped axis is 0.
``contains(x, y)`` tells whether points are inside the extent, so an engine
can flag a rover leaving the map.

The DEM never holds NaN or infinity: NODATA handling happens in the loaders
(:mod:`terrasim_ros.core.dem_io`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Default upper limit on the number of cells a loaded DEM may have
#: (25 million float64 cells = 200 MB).
DEFAULT_MAX_CELLS = 25_000_000

#: Largest magnitude (m) of a DEM height.  Planetary relief spans tens of km
#: (Mars: about -8 km to +22 km); beyond this bound a height is bad data (a
#: 1e308 cell would overflow every slope and contact computation).
MAX_ABS_HEIGHT = 1.0e6
#: Largest magnitude (m) of a pose coordinate (initial poses, resets): the
#: terrain continues with its edge height outside its extent, so a pose need
#: not lie on the map, but beyond this bound float64 positions lose the
#: millimetre (at 1e6 m the spacing of doubles is 1.2e-10 m; at 1e15 m, 0.1 m).
MAX_ABS_POSITION = 1.0e6
#: Largest magnitude (rad) of a pose yaw.
MAX_ABS_YAW = 1.0e3

#: Default generator grid: the paper's 5 m x 5 m rough-terrain run drives the
#: rover from (0.5, 0.5) to (5, 5); the default map spans [-1, 7] x [-1, 7].
DEFAULT_ORIGIN = (-1.0, -1.0)
DEFAULT_SIZE = (8.0, 8.0)
DEFAULT_RESOLUTION = 0.04
DEFAULT_RMS_HEIGHT = 0.03
DEFAULT_CORRELATION_LENGTH = 0.5
DEFAULT_FLAT_CENTER = (0.5, 0.5)
DEFAULT_FLAT_RADIUS = 0.5
DEFAULT_FLAT_BLEND = 0.5


class DEMError(ValueError):
    """Bad DEM input.  The message names the file (or source) and the problem."""


class DEMNotFoundError(DEMError):
    """The DEM file (or the image a YAML sidecar names) does not exist."""


class DEMDataError(DEMError):
    """Unreadable data, non-finite heights, too few or too many cells."""


class DEMMetadataError(DEMError):
    """Bad header or sidecar field, bad resolution or origin, bad spec."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class DEM:
    """Regular-grid terrain height map (immutable).

    Parameters
    ----------
    heights : array (ny, nx)
        Heights (m) at the grid nodes; row 0 = lowest y (see module docstring).
        Copied to a read-only float64 array; must be finite, within
        +-:data:`MAX_ABS_HEIGHT` m, at least 2 x 2.
    origin : (x0, y0)
        Position (m) of sample ``heights[0, 0]`` (centre of cell (0, 0)).
    resolution : float
        Grid spacing (m), > 0, the same in x and y.
    source : str
        Where the DEM came from (a file path or generator spec), used in
        error messages and reports.
    """

    heights: np.ndarray
    origin: tuple = (0.0, 0.0)
    resolution: float = 1.0
    source: str = '<array>'
    _flat: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        src = self.source
        try:
            res = float(self.resolution)
        except (TypeError, ValueError):
            raise DEMMetadataError(f'{src}: resolution {self.resolution!r} is not a number') from None
        if not math.isfinite(res) or res <= 0.0:
            raise DEMMetadataError(f'{src}: resolution must be a finite positive number (m), got {res!r}')
        try:
            origin = tuple(float(v) for v in np.asarray(self.origin, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            raise DEMMetadataError(f'{src}: origin {self.origin!r} is not two numbers') from None
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise DEMMetadataError(f'{src}: origin must be two finite numbers (x0, y0), got {self.origin!r}')
        try:
            h = np.array(self.heights, dtype=np.float64, copy=True)
        except (TypeError, ValueError) as exc:
            raise DEMDataError(f'{src}: heights are not a numeric array ({exc})') from None
        if h.ndim != 2:
            raise DEMDataError(f'{src}: heights must be a 2-D array (ny, nx), got shape {h.shape}')
        if h.shape[0] < 2 or h.shape[1] < 2:
            raise DEMDataError(f'{src}: a DEM needs at least 2 x 2 cells, got {h.shape[0]} rows x {h.shape[1]} columns')
        bad = ~np.isfinite(h)
        if bad.any():
            j, i = np.argwhere(bad)[0]
            raise DEMDataError(
                f'{src}: {int(bad.sum())} non-finite height(s), first at row {j} (y index), column {i} '
                f'(value {h[j, i]!r})')
        with np.errstate(invalid='ignore'):
            big = np.abs(h) > MAX_ABS_HEIGHT
        if big.any():
            j, i = np.argwhere(big)[0]
            raise DEMDataError(
                f'{src}: {int(big.sum())} height(s) beyond +-{MAX_ABS_HEIGHT:g} m, first at row {j} '
                f'(y index), column {i} (value {float(h[j, i])!r})')
        object.__setattr__(self, 'heights', _readonly(h))
        object.__setattr__(self, 'origin', origin)
        object.__setattr__(self, 'resolution', res)
        object.__setattr__(self, 'source', str(src))
        object.__setattr__(self, '_flat', _readonly(h.reshape(-1)))

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple:
        """``(ny, nx)`` number of samples in y and x."""
        return self.heights.shape

    @property
    def size(self) -> tuple:
        """``(length_x, length_y)`` (m) spanned by the samples: ``((nx-1) res, (ny-1) res)``."""
        ny, nx = self.heights.shape
        return ((nx - 1) * self.resolution, (ny - 1) * self.resolution)

    @property
    def extent(self) -> tuple:
        """``(xmin, xmax, ymin, ymax)`` (m) of the interpolated surface (first/last samples)."""
        lx, ly = self.size
        x0, y0 = self.origin
        return (x0, x0 + lx, y0, y0 + ly)

    @property
    def cell_origin(self) -> tuple:
        """``(x, y)`` of the bottom-left corner of cell (0, 0): the OccupancyGrid origin."""
        h = 0.5 * self.resolution
        return (self.origin[0] - h, self.origin[1] - h)

    def coordinates(self) -> tuple:
        """``(x (nx,), y (ny,))`` sample coordinates (m)."""
        ny, nx = self.heights.shape
        return (self.origin[0] + self.resolution * np.arange(nx),
                self.origin[1] + self.resolution * np.arange(ny))

    def contains(self, x, y) -> np.ndarray:
        """Boolean array (broadcast shape of x, y): point inside the extent (edges included)."""
        xmin, xmax, ymin, ymax = self.extent
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)

    # ------------------------------------------------------------------ queries
    def _locate(self, x, y, need_inside=False):
        """Cell corner heights and fractions of points (x, y), clamped to the extent."""
        ny, nx = self.heights.shape
        inv = 1.0 / self.resolution
        fx = (np.asarray(x, dtype=float) - self.origin[0]) * inv
        fy = (np.asarray(y, dtype=float) - self.origin[1]) * inv
        if fx.shape != fy.shape:
            fx, fy = np.broadcast_arrays(fx, fy)
        if need_inside:
            inx = (fx >= 0.0) & (fx <= nx - 1)
            iny = (fy >= 0.0) & (fy <= ny - 1)
        else:
            inx = iny = None
        fx = np.minimum(np.maximum(fx, 0.0), nx - 1)
        fy = np.minimum(np.maximum(fy, 0.0), ny - 1)
        i = np.minimum(fx.astype(np.intp), nx - 2)
        j = np.minimum(fy.astype(np.intp), ny - 2)
        tx = fx - i
        ty = fy - j
        k = j * nx + i
        f = self._flat
        h00 = f[k]
        h10 = f[k + 1]
        k += nx
        h01 = f[k]
        h11 = f[k + 1]
        return tx, ty, h00, h10, h01, h11, inx, iny

    def height(self, x, y) -> np.ndarray:
        """Bilinear height (m) at points ``x``, ``y`` (m, any broadcastable shapes)."""
        tx, ty, h00, h10, h01, h11, _, _ = self._locate(x, y)
        a = h00 + tx * (h10 - h00)
        return a + ty * (h01 + tx * (h11 - h01) - a)

    def height_and_gradient(self, x, y):
        """``(height (...), gradient (..., 2))``: bilinear height (m) and (dh/dx, dh/dy)."""
        tx, ty, h00, h10, h01, h11, inx, iny = self._locate(x, y, need_inside=True)
        inv = 1.0 / self.resolution
        a = h00 + tx * (h10 - h00)
        h = a + ty * (h01 + tx * (h11 - h01) - a)
        gx = ((1.0 - ty) * (h10 - h00) + ty * (h11 - h01)) * inv * inx
        gy = ((1.0 - tx) * (h01 - h00) + tx * (h11 - h10)) * inv * iny
        return h, np.stack([gx, gy], axis=-1)

    def gradient(self, x, y) -> np.ndarray:
        """Gradient ``(..., 2)`` = (dh/dx, dh/dy) (dimensionless) of the bilinear surface.

        On a cell edge the one-sided derivative of the cell with the larger
        index is returned (the bilinear surface has a kink there); outside the
        extent the component along a clamped axis is 0.
        """
        return self.height_and_gradient(x, y)[1]

    def normal(self, x, y) -> np.ndarray:
        """Upward unit surface normal ``(..., 3)`` = (-hx, -hy, 1) / norm."""
        g = self.gradient(x, y)
        n = np.concatenate([-g, np.ones(g.shape[:-1] + (1,))], axis=-1)
        return n / np.sqrt(1.0 + g[..., 0] ** 2 + g[..., 1] ** 2)[..., None]

    def __repr__(self):
        ny, nx = self.heights.shape
        return (f'DEM({nx} x {ny} samples, resolution={self.resolution!r} m, origin={self.origin!r}, '
                f'z in [{self.heights.min():.4g}, {self.heights.max():.4g}] m, source={self.source!r})')


# ---------------------------------------------------------------------- generators
def _grid(size, resolution, origin, what, max_cells=DEFAULT_MAX_CELLS):
    try:
        res = float(resolution)
        sx, sy = (float(v) for v in np.broadcast_to(np.asarray(size, dtype=float), (2,)))
        x0, y0 = (float(v) for v in np.asarray(origin, dtype=float).reshape(2))
    except (TypeError, ValueError):
        raise DEMMetadataError(
            f'{what}: size {size!r}, resolution {resolution!r}, origin {origin!r} must be numbers') from None
    if not (math.isfinite(res) and res > 0):
        raise DEMMetadataError(f'{what}: resolution must be a finite positive number (m), got {res!r}')
    if not (math.isfinite(sx) and math.isfinite(sy) and sx > 0 and sy > 0):
        raise DEMMetadataError(f'{what}: size must be two finite positive lengths (m), got {size!r}')
    nx = int(round(sx / res)) + 1
    ny = int(round(sy / res)) + 1
    if nx * ny > max_cells:
        raise DEMDataError(f'{what}: {ny} x {nx} = {nx * ny} cells exceeds the limit max_cells={max_cells}')
    x = x0 + res * np.arange(nx)
    y = y0 + res * np.arange(ny)
    return x, y, res, (x0, y0)


def flat(*, height: float = 0.0, size=DEFAULT_SIZE, resolution: float = DEFAULT_RESOLUTION,
         origin=DEFAULT_ORIGIN, max_cells: int = DEFAULT_MAX_CELLS) -> DEM:
    """Horizontal plane at ``height`` (m).

    ``size`` (m, scalar or (lx, ly)) is the span of the samples: the grid has
    ``round(size / resolution) + 1`` samples per axis starting at ``origin``
    (m, position of sample (0, 0)).  Defaults: 8 m x 8 m from (-1, -1), 0.04 m.
    More than ``max_cells`` samples is a :class:`DEMDataError` (as for files).
    """
    x, y, res, org = _grid(size, resolution, origin, 'flat terrain', max_cells)
    return DEM(np.full((y.size, x.size), float(height)), org, res, source='flat')


def incline(slope_deg: float, direction_deg: float = 0.0, *, height: float = 0.0, through=(0.0, 0.0),
            size=DEFAULT_SIZE, resolution: float = DEFAULT_RESOLUTION, origin=DEFAULT_ORIGIN,
            max_cells: int = DEFAULT_MAX_CELLS) -> DEM:
    """Inclined plane rising at ``slope_deg`` (deg, in (-90, 90)) toward azimuth ``direction_deg``.

    ``direction_deg`` is the uphill direction, counter-clockwise from +x (0 =
    terrain rises along +x).  The plane passes through ``height`` (m) at the
    point ``through`` (m).  Grid options as :func:`flat`.
    """
    s = float(slope_deg)
    d = float(direction_deg)
    if not (math.isfinite(s) and -90.0 < s < 90.0) or not math.isfinite(d):
        raise DEMMetadataError(f'incline: slope must be in (-90, 90) deg and direction finite, '
                               f'got slope {slope_deg!r}, direction {direction_deg!r}')
    x, y, res, org = _grid(size, resolution, origin, 'incline terrain', max_cells)
    t = math.tan(math.radians(s))
    c, sn = math.cos(math.radians(d)), math.sin(math.radians(d))
    h = float(height) + t * ((x[None, :] - through[0]) * c + (y[:, None] - through[1]) * sn)
    return DEM(h, org, res, source=f'slope:{s:g}:{d:g}')


def _stable_normals(seed: int, n: int) -> np.ndarray:
    """``n`` standard normal deviates reproducible across numpy versions.

    Uses only the raw 64-bit output of ``PCG64(seed)`` (whose stream numpy
    keeps stable), turned into uniforms ``(k >> 11) * 2**-53`` exactly as
    ``Generator.random`` does, then the Box-Muller transform (no ziggurat
    tables, whose use numpy may change).
    """
    bg = np.random.PCG64(seed)
    m = (n + 1) // 2
    raw = bg.random_raw(2 * m)
    u = (raw >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)
    u1 = 1.0 - u[:m]          # in (0, 1]
    u2 = u[m:]
    r = np.sqrt(-2.0 * np.log(u1))
    z = np.concatenate([r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)])
    return z[:n]


def random_rough(seed: int, *, size=DEFAULT_SIZE, resolution: float = DEFAULT_RESOLUTION,
                 origin=DEFAULT_ORIGIN, rms_height: float = DEFAULT_RMS_HEIGHT,
                 correlation_length: float = DEFAULT_CORRELATION_LENGTH,
                 flat_center=DEFAULT_FLAT_CENTER, flat_radius: float = DEFAULT_FLAT_RADIUS,
                 flat_blend: float = DEFAULT_FLAT_BLEND, max_cells: int = DEFAULT_MAX_CELLS) -> DEM:
    """Seeded random rough terrain (Gaussian-correlated random field).

    White Gaussian noise (from :func:`_stable_normals`, reproducible from
    ``seed`` across numpy versions) is low-pass filtered in the Fourier
    domain with a Gaussian kernel of standard deviation
    ``correlation_length / 2`` (periodic over the grid), so that the height
    autocorrelation is ``exp(-r**2 / correlation_length**2)`` (falls to 1/e
    at ``correlation_length``).  The field is made zero-mean, then multiplied
    by a taper ``w`` that is 0 within ``flat_radius`` (m) of ``flat_center``
    and rises smoothly (C1 smoothstep) to 1 over ``flat_blend`` (m), so the
    rover can be set down at the start; ``flat_center=None`` disables it.
    Finally the heights are scaled so that the RMS height about z = 0 over
    the whole grid equals ``rms_height`` (m) exactly (to rounding).

    Defaults (the paper's 5 m x 5 m run from (0.5, 0.5) to (5, 5)): 8 m x 8 m
    from (-1, -1), 0.04 m resolution, RMS 0.03 m, correlation length 0.5 m,
    flat disc of radius 0.5 m around (0.5, 0.5).
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DEMMetadataError(f'random terrain: seed must be a non-negative integer, got {seed!r}')
    rms = float(rms_height)
    ell = float(correlation_length)
    if not (math.isfinite(rms) and rms >= 0):
        raise DEMMetadataError(f'random terrain: rms_height must be finite and >= 0 (m), got {rms_height!r}')
    if not (math.isfinite(ell) and ell > 0):
        raise DEMMetadataError(f'random terrain: correlation_length must be finite and > 0 (m), '
                               f'got {correlation_length!r}')
    x, y, res, org = _grid(size, resolution, origin, 'random terrain', max_cells)
    ny, nx = y.size, x.size
    noise = _stable_normals(int(seed), ny * nx).reshape(ny, nx)
    sigma = 0.5 * ell
    kx = 2.0 * np.pi * np.fft.rfftfreq(nx, d=res)
    ky = 2.0 * np.pi * np.fft.fftfreq(ny, d=res)
    filt = np.exp(-0.5 * sigma * sigma * (ky[:, None] ** 2 + kx[None, :] ** 2))
    field_ = np.fft.irfft2(np.fft.rfft2(noise) * filt, s=(ny, nx))
    field_ -= field_.mean()
    if flat_center is not None:
        fc = np.asarray(flat_center, dtype=float).reshape(2)
        blend = max(float(flat_blend), 1e-12)
        d = np.hypot(x[None, :] - fc[0], y[:, None] - fc[1])
        t = np.clip((d - float(flat_radius)) / blend, 0.0, 1.0)
        field_ *= t * t * (3.0 - 2.0 * t)
    cur = math.sqrt(float(np.mean(field_ * field_)))
    h = field_ * (rms / cur) if cur > 0 else np.zeros_like(field_)
    return DEM(h, org, res, source=f'random:{int(seed)}')


# ---------------------------------------------------------------------- specs
def terrain_from_spec(spec: str, *, max_cells: int = DEFAULT_MAX_CELLS, **grid) -> DEM:
    """Make a DEM from a short text spec.

    - ``'flat'``: :func:`flat` with the default grid;
    - ``'slope:<deg>'`` or ``'slope:<deg>:<direction_deg>'``: :func:`incline`
      rising along +x (or toward ``direction_deg``, CCW from +x);
    - ``'random:<seed>'``, optionally ``'random:<seed>:<rms_height>'`` or
      ``'random:<seed>:<rms_height>:<correlation_length>'`` (m): :func:`random_rough`;
    - otherwise a file path (``file://`` and ``package://`` URLs allowed) or the name of a shipped
      terrain in ``config/terrains`` (``'<name>'`` with suffix .yaml, .asc,
      .npz or .tif), loaded with :func:`load_dem` (``max_cells`` applies).

    ``grid`` keywords (``size``, ``resolution``, ``origin``) override the
    generators' defaults (ignored for files); ``max_cells`` caps generated
    grids too.  Raises :class:`DEMMetadataError` for a malformed
    spec and the :func:`load_dem` errors for files.
    """
    if not isinstance(spec, (str, Path)):
        raise DEMMetadataError(f'terrain spec must be a string, got {spec!r}')
    text = str(spec).strip()
    head, _, rest = text.partition(':')
    kind = head.lower()
    args = rest.split(':') if rest else []

    def nums(what, n_min, n_max):
        if not n_min <= len(args) <= n_max:
            raise DEMMetadataError(f'terrain spec {text!r}: {what}')
        try:
            vals = [float(a) for a in args]
        except ValueError:
            raise DEMMetadataError(f'terrain spec {text!r}: {what} (not a number)') from None
        if not all(math.isfinite(v) for v in vals):
            raise DEMMetadataError(f'terrain spec {text!r}: {what} (not finite)')
        return vals

    if kind == 'flat':
        if args:
            raise DEMMetadataError(f"terrain spec {text!r}: 'flat' takes no arguments")
        return flat(max_cells=max_cells, **grid)
    if kind == 'slope':
        vals = nums("expected 'slope:<deg>' or 'slope:<deg>:<direction_deg>'", 1, 2)
        return incline(*vals, max_cells=max_cells, **grid)
    if kind == 'random':
        if not 1 <= len(args) <= 3 or not args[0].strip().isdigit():
            raise DEMMetadataError(
                f"terrain spec {text!r}: expected 'random:<seed>[:<rms_height>[:<correlation_length>]]' "
                f'with a non-negative integer seed')
        seed = int(args[0])
        args = args[1:]
        vals = nums('rms_height and correlation_length must be numbers', 0, 2)
        kw = dict(grid)
        if len(vals) >= 1:
            kw['rms_height'] = vals[0]
        if len(vals) == 2:
            kw['correlation_length'] = vals[1]
        return random_rough(seed, max_cells=max_cells, **kw)
    if not text:
        # as nav2 map_server: an empty map_url is MAP_DOES_NOT_EXIST
        raise DEMNotFoundError('terrain spec is empty (no file, generator or shipped terrain named)')
    path = _resolve_terrain_path(text)
    return load_dem(path, max_cells=max_cells)


def _resolve_terrain_path(text: str) -> Path:
    if '://' in text:
        from terrasim_ros.paths import resolve_package_url
        try:
            return resolve_package_url(text)
        except FileNotFoundError as exc:
            raise DEMNotFoundError(f'terrain {text!r}: {exc}') from None
        except ValueError as exc:
            raise DEMMetadataError(f'terrain {text!r}: {exc}') from None
    path = Path(text).expanduser()
    if path.exists() or '/' in text:
        return path
    from terrasim_ros.paths import config_dir
    base = config_dir() / 'terrains'
    for suffix in ('', '.yaml', '.asc', '.npz', '.tif', '.tiff'):
        cand = base / (text + suffix)
        if cand.is_file():
            return cand
    available = sorted({p.stem for p in base.glob('*') if p.suffix in ('.yaml', '.asc', '.npz', '.tif')}) \
        if base.is_dir() else []
    raise DEMNotFoundError(
        f"terrain {text!r}: no such file, and not 'flat', 'slope:<deg>', 'random:<seed>' or a shipped "
        f"terrain in {base} (available: {', '.join(available) or 'none'})")


def load_dem(path, *, max_cells: int = DEFAULT_MAX_CELLS, **options) -> DEM:
    """Load a DEM file; see :func:`terrasim_ros.core.dem_io.load_dem`."""
    from terrasim_ros.core import dem_io
    return dem_io.load_dem(path, max_cells=max_cells, **options)


def save_dem(dem: DEM, path, **options) -> Path:
    """Write a DEM (.npz or .asc); see :func:`terrasim_ros.core.dem_io.save_dem`."""
    from terrasim_ros.core import dem_io
    return dem_io.save_dem(dem, path, **options)
