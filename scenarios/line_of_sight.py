"""Whether the ground lets a base station see the aircraft: the straight line of sight from the
station's antenna to the aircraft, sampled along its horizontal path at the terrain's post
spacing, must pass above the ground (SPEC.md "Link budget": a station whose line of sight
passes below the terrain gives no link), optionally with a share of the first Fresnel zone
clear as well (``[terrain] fresnel_clearance``).

The first Fresnel zone's radius at distances d1 and d2 from the two ends is
``r1 = sqrt(lambda d1 d2 / (d1 + d2))`` (ITU-R P.530-18 §2.2.2 and P.526 §4), with
``lambda = c / f``; the usual planning rule keeps 0.6 r1 clear. Distances are the 3D ones
along the line, which over a link's slope differ from the horizontal by under 1 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .terrain import Terrain, TerrainGrid

FloatArray = NDArray[np.float64]
SPEED_OF_LIGHT_MPS = 299_792_458.0
CONSTANT_GROUND_STEP_M = 30.0  # how densely a constant ground is sampled (its Fresnel test)
_BLOCK_SAMPLES = 1 << 20  # points x samples per block: the temporaries stay ~10 MB
MAX_AZIMUTHS = 8192  # rays of a station's horizon: 2 posts apart at 80 km with 30 m posts
SECTOR_RAYS = 16  # a horizon's rays are sampled in sectors of this many, as points need them


def clear_of_ground(
    terrain: Terrain,
    station_xyz: tuple[float, float, float],
    x_m: FloatArray,
    y_m: FloatArray,
    alt_m: FloatArray,
    frequency_mhz: float,
    reach_m: float | None = None,
) -> NDArray[np.bool_]:
    """True where the line from ``station_xyz`` (local x, y and the antenna's altitude above
    MSL) to each aircraft position (1-D arrays of local x, y, altitude MSL) clears the ground
    (and ``terrain.fresnel_clearance`` of the first Fresnel zone). Ground the DEM has no data
    for blocks nothing. ``reach_m``: the station links no farther (its ``max_range_m``), so
    its horizon need not reach farther either."""
    x, y, alt = (np.asarray(a, dtype=float).reshape(-1) for a in (x_m, y_m, alt_m))
    out = np.ones(x.size, dtype=bool)
    if x.size == 0:
        return out
    sx, sy, sz = station_xyz
    fresnel = terrain.fresnel_clearance
    if terrain.grid is None and fresnel == 0.0:
        return out  # a level ground under two points above it never blocks a straight line
    if fresnel == 0.0:  # the line alone: the station's horizon answers it in one lookup
        return station_horizon(terrain.grid, sx, sy, sz, reach_m).clear(x, y, alt)
    step_m = terrain.post_m or CONSTANT_GROUND_STEP_M
    horizontal = np.hypot(x - sx, y - sy)
    wavelength_m = SPEED_OF_LIGHT_MPS / (frequency_mhz * 1e6)
    # interior samples at fractions (k + 0.5) / n along each path, n at most step_m apart
    n_max = max(1, math.ceil(float(np.nanmax(horizontal, initial=0.0)) / step_m))
    per_block = max(1, _BLOCK_SAMPLES // n_max)
    for lo in range(0, x.size, per_block):
        hi = min(lo + per_block, x.size)
        out[lo:hi] = _clear_block(
            terrain, (sx, sy, sz), x[lo:hi], y[lo:hi], alt[lo:hi], horizontal[lo:hi], n_max,
            fresnel, wavelength_m,
        )  # fmt: skip
    return out


def _clear_block(
    terrain: Terrain,
    station_xyz: tuple[float, float, float],
    x: FloatArray,
    y: FloatArray,
    alt: FloatArray,
    horizontal: FloatArray,
    n_samples: int,
    fresnel: float,
    wavelength_m: float,
) -> NDArray[np.bool_]:
    sx, sy, sz = station_xyz
    t = (np.arange(n_samples) + 0.5) / n_samples  # (k,)
    px = sx + np.multiply.outer(x - sx, t)  # (n, k)
    py = sy + np.multiply.outer(y - sy, t)
    line_z = sz + np.multiply.outer(alt - sz, t)
    ground = terrain.height_m(px, py)
    if fresnel > 0.0:
        d = np.sqrt(horizontal * horizontal + (alt - sz) ** 2)  # (n,)
        d1 = np.multiply.outer(d, t)
        r1 = np.sqrt(wavelength_m * d1 * (1.0 - t))  # d1 d2 / d = d t (1 - t)
        ground = ground + fresnel * r1
    with np.errstate(invalid="ignore"):
        blocked = ground > line_z  # NaN (no data) compares False: it blocks nothing
    return ~blocked.any(axis=1)


@dataclass(frozen=True, eq=False)
class Horizon:
    """What the ground hides from one antenna at (x0_m, y0_m, z0_m) over ``grid``: along
    ``n_az`` rays (compass bearings ``k * 360 / n_az``) sampled every ``step_m`` from it (half a
    post) out to ``n_d`` steps, ``tan_max[k, i]`` is the steepest ``(ground - z0) / distance``
    of the ground up to ``i * step_m`` out (a running maximum; NaN before any ground with data).

    A point along a ray is seen iff the line to it climbs more steeply than every piece of
    ground before it: ``(alt - z0) / d > max over d' < d of (ground(d') - z0) / d'``, which is
    the straight line clearing the ground. Between rays the horizon is interpolated linearly
    in bearing, and the ground within the last step before the point is not counted (the
    aircraft's own ground, which its height above it clears). Each point is answered in one
    lookup against the sampled line's ``n_d``; the rays are sampled (``n_d`` lookups each) in
    sectors of :data:`SECTOR_RAYS` as points first need them: a station beside a corridor
    never pays for the bearings away from it."""

    grid: TerrainGrid
    x0_m: float
    y0_m: float
    z0_m: float
    step_m: float
    n_az: int
    n_d: int
    # (n_az + 1, n_d + 1), the first ray repeated last; rows filled sector by sector
    _tan_max: NDArray[np.float64] = field(repr=False)
    _ready: NDArray[np.bool_] = field(repr=False)  # per sector: its rows are filled

    @property
    def tan_max(self) -> NDArray[np.float64]:
        """Every ray's running maximum (all sectors sampled)."""
        self._sample(np.arange(self._ready.size))
        return self._tan_max

    def clear(self, x_m: FloatArray, y_m: FloatArray, alt_m: FloatArray) -> NDArray[np.bool_]:
        """True where the straight line from the antenna to (x_m, y_m, alt_m) clears the
        ground; beyond the horizon's reach, nothing hides a point."""
        dx, dy = x_m - self.x0_m, y_m - self.y0_m
        d = np.hypot(dx, dy)
        n_az, n_d = self.n_az, self.n_d
        fa = (np.arctan2(dx, dy) % (2.0 * math.pi)) * (n_az / (2.0 * math.pi))
        k = np.minimum(fa.astype(np.intp), n_az - 1)
        w = fa - k
        # the sectors of rays k and k + 1 (ray n_az is ray 0), sampled where not yet
        sectors = np.concatenate([k, (k + 1) % n_az]) // SECTOR_RAYS
        if not self._ready[sectors].all():
            self._sample(np.unique(sectors))
        tan_max = self._tan_max
        with np.errstate(invalid="ignore", divide="ignore"):
            i = np.clip(np.floor(d / self.step_m), 0, n_d).astype(np.intp)
            h = tan_max[k, i] * (1.0 - w) + tan_max[k + 1, i] * w
            line = (alt_m - self.z0_m) / d
            hidden = line <= h  # NaN (no ground with data, or at the antenna) hides nothing
        return ~hidden

    def _sample(self, sectors: NDArray[np.intp]) -> None:
        """Fill the rows of ``sectors`` not yet filled, in one vectorised lookup."""
        todo = sectors[~self._ready[sectors]]
        if todo.size == 0:
            return
        rays = (todo[:, None] * SECTOR_RAYS + np.arange(SECTOR_RAYS)).reshape(-1)
        rays = rays[rays < self.n_az]
        bearing = rays * (2.0 * math.pi / self.n_az)
        dist = np.arange(self.n_d + 1) * self.step_m
        px = self.x0_m + np.multiply.outer(np.sin(bearing), dist)
        py = self.y0_m + np.multiply.outer(np.cos(bearing), dist)
        with np.errstate(invalid="ignore", divide="ignore"):
            tan = (self.grid.bilinear_m(px, py) - self.z0_m) / dist
        tan[:, 0] = np.nan  # the antenna's own ground
        self._tan_max[rays] = np.fmax.accumulate(tan, axis=1)
        if rays[0] == 0:
            self._tan_max[self.n_az] = self._tan_max[0]
        self._ready[todo] = True


@lru_cache(maxsize=64)
def station_horizon(
    grid: TerrainGrid, x0_m: float, y0_m: float, z0_m: float, reach_m: float | None = None
) -> Horizon:
    """The :class:`Horizon` of an antenna over ``grid``, out to ``reach_m`` or the grid's
    farthest corner, sampled half a post apart along its rays (a ridge one post wide is not
    stepped over) and its rays at most two posts apart at that reach (at most
    :data:`MAX_AZIMUTHS`); its rays are sampled as points need them."""
    ny, nx = grid.shape
    xs = (grid.x0_m, grid.x0_m + (nx - 1) * grid.post_m)
    ys = (grid.y0_m, grid.y0_m + (ny - 1) * grid.post_m)
    corner_m = max(math.hypot(cx - x0_m, cy - y0_m) for cx in xs for cy in ys)
    reach_m = corner_m if reach_m is None else min(corner_m, reach_m)
    step = grid.post_m / 2.0
    n_d = max(1, math.ceil(reach_m / step))
    n_az = min(MAX_AZIMUTHS, max(64, math.ceil(2.0 * math.pi * reach_m / (2.0 * grid.post_m))))
    tan_max = np.full((n_az + 1, n_d + 1), np.nan)
    ready = np.zeros(math.ceil(n_az / SECTOR_RAYS), dtype=bool)
    return Horizon(grid, x0_m, y0_m, z0_m, step, n_az, n_d, tan_max, ready)
