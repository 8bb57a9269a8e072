"""The ground: heights above mean sea level in the local frame, from a DEM or a constant.

A scenario's ``[terrain]`` is either ``file`` (a GeoTIFF elevation model in metres above MSL,
any CRS rasterio reads) or ``elevation_m`` (one height everywhere). A file is read through a
window holding only what the flight needs (the corridor, the base stations), reprojected once
onto a regular grid of the local frame (:mod:`scenarios.frame`) at the DEM's own post spacing,
and then looked up bilinearly (:meth:`Terrain.height_m`), vectorised. Loads are cached per
process on the file's identity and the window, so the flight, its log's writer and the checker
share one read.

A log's ``/scenario`` carries the loaded grid itself (:func:`grid_to_dict`, the heights' bytes
in base64): the checker reads the ground the flight flew over, never the file. A DEM's heights
are reprojected to float32 (a DEM's own precision, to a millimetre at 9 km) and held as
float64, so the log stores them in half the bytes and reads them back bit for bit.

Without ``[terrain]`` the ground is flat at 0 m MSL (:data:`FLAT_GROUND_M`), as before.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ScenarioError

FloatArray = NDArray[np.float64]

FLAT_GROUND_M = 0.0  # the ground without [terrain]: mean sea level
MAX_TERRAIN_POSTS = 16_000_000  # the local grid's posts (float64: 128 MB); coarser beyond
MIN_POST_M = 1.0
WINDOW_SNAP_M = 100.0  # the window's edges on this lattice: equal scenarios, equal grids
METRES_PER_DEGREE = 111_320.0  # along a meridian (and along the equator), WGS84, to 0.3 %
# how a log may store the heights: float32 where every height is one (a loaded DEM's are),
# else float64; a log without ``dtype`` (written before it was stated) holds float64
GRID_DTYPES = ("<f4", "<f8")
LEGACY_GRID_DTYPE = "<f8"


class TerrainError(ScenarioError):
    """A DEM that cannot serve the scenario: unreadable, or no data where the flight needs it.

    ``field`` is the key inside ``[terrain]`` (or ``base_station[i].position``) to blame."""

    def __init__(self, field_path: str, message: str) -> None:
        super().__init__(f"{field_path}: {message}")
        self.field = field_path
        self.reason = message


@dataclass(frozen=True, eq=False)
class TerrainGrid:
    """Heights (m MSL) at posts ``(x0_m + j * post_m, y0_m + i * post_m)`` of the local frame,
    ``heights_m[i, j]``; NaN where the DEM has no data. Compared by identity (the loader's
    cache hands equal scenarios the same grid)."""

    x0_m: float
    y0_m: float
    post_m: float
    heights_m: FloatArray

    def __post_init__(self) -> None:
        if self.heights_m.ndim != 2 or min(self.heights_m.shape) < 2:
            raise ValueError(f"TerrainGrid: need a 2-D grid of >= 2 x 2 posts, got {self.shape}")
        if not self.post_m > 0:
            raise ValueError(f"TerrainGrid: post_m must be > 0, got {self.post_m}")
        top = float(np.fmax.reduce(self.heights_m, axis=None))  # NaN only where all are NaN
        object.__setattr__(self, "top_m", -math.inf if math.isnan(top) else top)

    top_m: float = field(init=False)  # the highest post (no ground is higher)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.heights_m.shape

    def height_at_m(self, x_m: float, y_m: float) -> float:
        """:meth:`bilinear_m` of one point in Python floats (the flight loop's per-update
        lookup, where numpy's per-call cost is most of the work)."""
        h = self.heights_m
        ny, nx = h.shape
        fx = (x_m - self.x0_m) / self.post_m
        fy = (y_m - self.y0_m) / self.post_m
        if not (0.0 <= fx <= nx - 1 and 0.0 <= fy <= ny - 1):
            return math.nan
        j = min(int(fx), nx - 2)
        i = min(int(fy), ny - 2)
        u, v = fx - j, fy - i
        z00, z01, z10, z11 = h.item(i, j), h.item(i, j + 1), h.item(i + 1, j), h.item(i + 1, j + 1)
        south = z00 + u * (z01 - z00)
        return south + v * (z10 + u * (z11 - z10) - south)

    def bilinear_m(self, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray:
        """Bilinear height at local points (broadcast shapes); NaN outside the grid, and where a
        post of the cell has no data."""
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        h = self.heights_m
        ny, nx = h.shape
        fx = (x - self.x0_m) / self.post_m
        fy = (y - self.y0_m) / self.post_m
        with np.errstate(invalid="ignore"):
            inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
        everywhere = bool(inside.all())
        if not everywhere:  # (NaN too) looked up at post 0, then blanked
            fx = np.where(inside, fx, 0.0)
            fy = np.where(inside, fy, 0.0)
        # the cell's lower-left post (truncation: fx >= 0), the grid's far edge in its last cell
        j = np.minimum(fx.astype(np.intp), nx - 2)
        i = np.minimum(fy.astype(np.intp), ny - 2)
        u = fx - j
        v = fy - i
        flat = h.reshape(-1)
        k = i * nx + j
        z00, z01 = flat.take(k), flat.take(k + 1)
        z10, z11 = flat.take(k + nx), flat.take(k + nx + 1)
        south = z00 + u * (z01 - z00)
        z = np.asarray(south + v * (z10 + u * (z11 - z10) - south))
        return z if everywhere else np.where(inside, z, np.nan)


@dataclass(frozen=True)
class Terrain:
    """The ground of a scenario: ``file`` (its resolved path; the grid loaded from it in
    ``grid``) or ``elevation_m`` (a constant, metres above MSL), not both.

    ``sha256``: the DEM file's digest when it was read (for information: a log's checker uses
    the grid the log carries, never the file).

    ``fresnel_clearance``: the share of the first Fresnel zone's radius that must clear the
    ground for a station's line of sight to count (0: the straight line itself; 0.6 is the
    usual planning rule).
    """

    file: str | None = None
    elevation_m: float | None = None
    fresnel_clearance: float = 0.0
    sha256: str | None = field(default=None, compare=False)
    grid: TerrainGrid | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if (self.file is None) == (self.elevation_m is None):
            raise TerrainError("file", 'give one of file = "dem.tif" or elevation_m = HEIGHT')
        if self.elevation_m is not None and not (
            math.isfinite(self.elevation_m) and -500.0 <= self.elevation_m <= 9000.0
        ):
            raise TerrainError(
                "elevation_m", f"must be a ground height in [-500, 9000] m, got {self.elevation_m}"
            )
        if not (0.0 <= self.fresnel_clearance <= 1.0):
            raise TerrainError(
                "fresnel_clearance", f"must be in [0, 1], got {self.fresnel_clearance}"
            )
        if self.file is not None and self.grid is None:
            raise ValueError("Terrain: a file's grid must be loaded (scenarios.terrain.load)")

    @property
    def top_m(self) -> float:
        """No ground is higher than this, metres above MSL."""
        return float(self.elevation_m) if self.grid is None else self.grid.top_m  # type: ignore[arg-type]

    @property
    def post_m(self) -> float | None:
        """The grid's post spacing, metres (None for a constant ground)."""
        return None if self.grid is None else self.grid.post_m

    def summary(self) -> str:
        """One line for ``fitl validate``: what the ground is."""
        fresnel = (
            f"; {self.fresnel_clearance:.0%} of the first Fresnel zone kept clear"
            if self.fresnel_clearance
            else ""
        )
        if self.grid is None:
            return f"level at {self.elevation_m:g} m MSL{fresnel}"
        ny, nx = self.grid.shape
        lo, hi = np.nanmin(self.grid.heights_m), np.nanmax(self.grid.heights_m)
        return (
            f"{Path(self.file or '').name}: {nx} x {ny} posts {self.grid.post_m:.0f} m apart"
            f" around the corridor, ground {lo:.0f}-{hi:.0f} m MSL{fresnel}"
        )

    def height_at_m(self, x_m: float, y_m: float) -> float:
        """:meth:`height_m` of one point, a Python float."""
        if self.grid is None:
            return float(self.elevation_m)  # type: ignore[arg-type]
        return self.grid.height_at_m(x_m, y_m)

    def height_m(self, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray:
        """Ground height above MSL at local points, metres (bilinear between posts); NaN where
        the DEM has no data (outside the loaded window, or its nodata)."""
        if self.grid is None:
            shape = np.broadcast_shapes(np.shape(x_m), np.shape(y_m))
            return np.full(shape, float(self.elevation_m))  # type: ignore[arg-type]
        return self.grid.bilinear_m(x_m, y_m)


def ground_m(terrain: Terrain | None, x_m: ArrayLike, y_m: ArrayLike) -> FloatArray:
    """The ground's height above MSL at local points: ``terrain``'s, or flat at 0 m."""
    if terrain is None:
        return np.full(np.broadcast_shapes(np.shape(x_m), np.shape(y_m)), FLAT_GROUND_M)
    return terrain.height_m(x_m, y_m)


# -- the grid as a log carries it ----------------------------------------------------------------


def grid_to_dict(grid: TerrainGrid) -> dict[str, Any]:
    """The grid as plain data: its placement, ``shape`` [ny, nx], the ``dtype`` of its heights
    (little-endian float32 where each height is a float32, as a loaded DEM's are; else float64)
    and their bytes (row 0 the southern edge) in base64; :func:`grid_from_parts` reads it back
    bit for bit, NaN (no data) included."""
    dtype = grid_dtype(grid.heights_m)
    raw = np.ascontiguousarray(grid.heights_m, dtype=dtype).tobytes()
    return {
        "x0_m": float(grid.x0_m),
        "y0_m": float(grid.y0_m),
        "post_m": float(grid.post_m),
        "shape": [int(n) for n in grid.shape],
        "dtype": dtype,
        "heights_m_base64": base64.b64encode(raw).decode("ascii"),
    }


def grid_dtype(heights_m: FloatArray) -> str:
    """The narrowest of :data:`GRID_DTYPES` that holds every one of ``heights_m`` exactly."""
    narrow = heights_m.astype("<f4")
    exact = np.array_equal(narrow.astype(np.float64), heights_m, equal_nan=True)
    return GRID_DTYPES[0] if exact else GRID_DTYPES[1]


def grid_from_parts(
    x0_m: float,
    y0_m: float,
    post_m: float,
    shape: tuple[int, int],
    heights_m_base64: str,
    dtype: str = LEGACY_GRID_DTYPE,
) -> TerrainGrid:
    """:func:`grid_to_dict`'s values back to a grid (heights as float64); TerrainError (field
    ``grid.*``) where they do not make one."""
    if dtype not in GRID_DTYPES:
        raise TerrainError("grid.dtype", f"must be one of {', '.join(GRID_DTYPES)}, got {dtype!r}")
    ny, nx = shape
    if not (ny >= 2 and nx >= 2 and ny * nx <= MAX_TERRAIN_POSTS):
        raise TerrainError(
            "grid.shape", f"must be [ny, nx] of 2 to {MAX_TERRAIN_POSTS} posts, got {[ny, nx]}"
        )
    for name, value in (("x0_m", x0_m), ("y0_m", y0_m), ("post_m", post_m)):
        if not math.isfinite(value):
            raise TerrainError(f"grid.{name}", f"must be finite, got {value}")
    if not post_m >= MIN_POST_M / 2:
        raise TerrainError("grid.post_m", f"must be a post spacing in metres, got {post_m}")
    try:
        raw = base64.b64decode(heights_m_base64, validate=True)
    except (binascii.Error, ValueError) as e:
        raise TerrainError("grid.heights_m_base64", f"is not base64 ({e})") from None
    want = ny * nx * np.dtype(dtype).itemsize
    if len(raw) != want:
        raise TerrainError(
            "grid.heights_m_base64",
            f"holds {len(raw)} bytes, the shape {[ny, nx]} needs {want} ({dtype})",
        )
    heights = np.frombuffer(raw, dtype=dtype).astype(np.float64)
    heights = heights.reshape(ny, nx)
    heights.setflags(write=False)
    return TerrainGrid(x0_m, y0_m, post_m, heights)


def file_sha256(path: Path) -> str:
    """The hex SHA-256 of the file at ``path`` (cached on its identity, as :func:`load` is)."""
    st = os.stat(path)
    return _sha256_cached(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


@lru_cache(maxsize=8)
def _sha256_cached(path: str, size: int, mtime_ns: int) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


# -- loading a DEM -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """A box of the local frame (metres), edges on the :data:`WINDOW_SNAP_M` lattice."""

    min_x_m: float
    min_y_m: float
    max_x_m: float
    max_y_m: float

    @classmethod
    def around(cls, bounds: tuple[float, float, float, float], pad_m: float) -> Window:
        s = WINDOW_SNAP_M
        x0, y0, x1, y1 = bounds
        return cls(
            math.floor((x0 - pad_m) / s) * s,
            math.floor((y0 - pad_m) / s) * s,
            math.ceil((x1 + pad_m) / s) * s,
            math.ceil((y1 + pad_m) / s) * s,
        )


def load(path: Path, shown_name: str, origin: tuple[float, float], window: Window) -> TerrainGrid:
    """The DEM at ``path`` over ``window`` of the local frame about ``origin`` (cached on the
    file's identity: path, size, modification time). ``shown_name`` is how messages quote it."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise TerrainError("file", f"{shown_name}: cannot read ({e.strerror})") from None
    if not os.path.isfile(path):
        raise TerrainError("file", f"{shown_name} is not a regular file")
    try:
        return _load_cached(str(Path(path).resolve()), st.st_size, st.st_mtime_ns, origin, window)
    except TerrainError as e:  # (the cache is keyed on the file, not on how it was named)
        raise TerrainError(e.field, f"{shown_name}{e.reason}") from None


@lru_cache(maxsize=8)
def _load_cached(
    path: str,
    size: int,
    mtime_ns: int,
    origin: tuple[float, float],
    window: Window,
) -> TerrainGrid:
    import rasterio  # here: a scenario without a DEM does not pay for GDAL
    from rasterio.crs import CRS
    from rasterio.enums import Resampling
    from rasterio.errors import RasterioError
    from rasterio.transform import Affine
    from rasterio.warp import reproject, transform_bounds
    from rasterio.windows import Window as RasterWindow
    from rasterio.windows import from_bounds

    from .frame import tmerc_proj_string

    local_crs = CRS.from_proj4(tmerc_proj_string(origin))
    try:
        with rasterio.open(path) as ds:
            if ds.count < 1 or ds.crs is None:
                raise TerrainError("file", ": no band, or no CRS to place it by")
            post_m = _post_m(ds, origin[1])
            left, bottom, right, top = transform_bounds(
                local_crs, ds.crs, window.min_x_m, window.min_y_m, window.max_x_m,
                window.max_y_m, densify_pts=21,
            )  # fmt: skip
            want = from_bounds(left, bottom, right, top, transform=ds.transform)
            # a post's worth around for the resampling kernel, then cut to the raster
            c0 = max(0, math.floor(want.col_off) - 2)
            r0 = max(0, math.floor(want.row_off) - 2)
            c1 = min(ds.width, math.ceil(want.col_off + want.width) + 2)
            r1 = min(ds.height, math.ceil(want.row_off + want.height) + 2)
            if c1 <= c0 or r1 <= r0:
                raise TerrainError("file", " does not cover the corridor (no post within it)")
            win = RasterWindow(c0, r0, c1 - c0, r1 - r0)
            src = ds.read(1, window=win)  # its own dtype: nodata compared as the file holds it
            src_transform = ds.window_transform(win)
            src_crs = ds.crs
            nodata = ds.nodata
    except TerrainError:
        raise
    except (RasterioError, OSError, ValueError) as e:
        why = f" is not a readable elevation model ({e})"
        raise TerrainError("file", why) from None
    gaps = None if nodata is None or math.isnan(nodata) else src == nodata
    src = src.astype(np.float32)  # the grid's precision (a float64 DEM's rounded here)
    if gaps is not None:
        src[gaps] = np.nan
    width_m = window.max_x_m - window.min_x_m
    height_m = window.max_y_m - window.min_y_m
    posts = (width_m / post_m + 1) * (height_m / post_m + 1)
    if posts > MAX_TERRAIN_POSTS:  # coarser posts rather than gigabytes for a 1 m lidar DEM
        post_m *= math.sqrt(posts / MAX_TERRAIN_POSTS)
    nx = math.ceil(width_m / post_m) + 1
    ny = math.ceil(height_m / post_m) + 1
    x0, y_top = window.min_x_m, window.min_y_m + (ny - 1) * post_m
    # a north-up raster whose pixel centres are the posts
    dst_transform = Affine(post_m, 0.0, x0 - post_m / 2, 0.0, -post_m, y_top + post_m / 2)
    # float32: a DEM's precision (and the log's bytes halved, :func:`grid_to_dict`)
    dst = np.full((ny, nx), np.nan, dtype=np.float32)
    reproject(
        src, dst, src_transform=src_transform, src_crs=src_crs, src_nodata=np.nan,
        dst_transform=dst_transform, dst_crs=local_crs, dst_nodata=np.nan,
        resampling=Resampling.bilinear,
    )  # fmt: skip
    heights = np.ascontiguousarray(dst[::-1], dtype=np.float64)  # row 0 the southern edge
    heights.setflags(write=False)
    return TerrainGrid(x0, window.min_y_m, post_m, heights)


def _post_m(ds: object, lat_deg: float) -> float:
    """The DEM's post spacing in metres (the finer of its two axes) near latitude ``lat_deg``."""
    res_x, res_y = (abs(v) for v in ds.res)  # type: ignore[attr-defined]
    crs = ds.crs  # type: ignore[attr-defined]
    if crs.is_geographic:
        along_x = res_x * METRES_PER_DEGREE * math.cos(math.radians(lat_deg))
        along_y = res_y * METRES_PER_DEGREE
    else:
        try:
            factor = float(crs.linear_units_factor[1])
        except Exception:  # no linear unit stated: metres, as nearly every projected DEM is
            factor = 1.0
        along_x, along_y = res_x * factor, res_y * factor
    return max(MIN_POST_M, min(along_x, along_y))


def first_gap(grid: TerrainGrid, inside_xy: NDArray[np.bool_]) -> tuple[float, float, int] | None:
    """(x_m, y_m, count) of the first post without data among those ``inside_xy`` marks
    (a mask of ``grid``'s shape), or None where every such post has data."""
    gaps = np.isnan(grid.heights_m) & inside_xy
    count = int(gaps.sum())
    if count == 0:
        return None
    i, j = (int(v[0]) for v in np.nonzero(gaps))
    return grid.x0_m + j * grid.post_m, grid.y0_m + i * grid.post_m, count


def post_xy(grid: TerrainGrid) -> tuple[FloatArray, FloatArray]:
    """The local x and y of every post, each of the grid's shape."""
    ny, nx = grid.shape
    xs = grid.x0_m + grid.post_m * np.arange(nx)
    ys = grid.y0_m + grid.post_m * np.arange(ny)
    return np.meshgrid(xs, ys)


def place_text(x_m: float, y_m: float, origin: tuple[float, float]) -> str:
    """``lon 77.61234, lat 12.98765`` of a local point (how a refusal names the place)."""
    from .frame import local_to_lonlat  # (pyproj: not for every import of the model)

    lon, lat = (float(v) for v in local_to_lonlat(x_m, y_m, origin))
    return f"lon {lon:.5f}, lat {lat:.5f}"
