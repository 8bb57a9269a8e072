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

import numpy as np
from numpy.typing import NDArray

from .terrain import Terrain

FloatArray = NDArray[np.float64]
SPEED_OF_LIGHT_MPS = 299_792_458.0
CONSTANT_GROUND_STEP_M = 30.0  # how densely a constant ground is sampled (its Fresnel test)
_BLOCK_SAMPLES = 1 << 20  # points x samples per block: the temporaries stay ~10 MB


def clear_of_ground(
    terrain: Terrain,
    station_xyz: tuple[float, float, float],
    x_m: FloatArray,
    y_m: FloatArray,
    alt_m: FloatArray,
    frequency_mhz: float,
) -> NDArray[np.bool_]:
    """True where the line from ``station_xyz`` (local x, y and the antenna's altitude above
    MSL) to each aircraft position (1-D arrays of local x, y, altitude MSL) clears the ground
    (and ``terrain.fresnel_clearance`` of the first Fresnel zone). Ground the DEM has no data
    for blocks nothing."""
    x, y, alt = (np.asarray(a, dtype=float).reshape(-1) for a in (x_m, y_m, alt_m))
    out = np.ones(x.size, dtype=bool)
    if x.size == 0:
        return out
    sx, sy, sz = station_xyz
    fresnel = terrain.fresnel_clearance
    if terrain.grid is None and fresnel == 0.0:
        return out  # a level ground under two points above it never blocks a straight line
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
