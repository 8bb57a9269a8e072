"""Synthetic elevation models for the terrain tests, written as GeoTIFFs by rasterio: a
function of the local frame's (x_m, y_m) sampled at the posts of a raster in UTM or in
EPSG:4326, so each test knows the true ground wherever it asks."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import rasterio
from pyproj import Transformer
from rasterio.transform import from_origin

from scenarios.frame import tmerc_proj_string

Heights = Callable[[np.ndarray, np.ndarray], np.ndarray]
NODATA = -32768.0


def utm_epsg(lon_deg: float, lat_deg: float) -> int:
    zone = int((lon_deg + 180.0) // 6) + 1
    return (32600 if lat_deg >= 0 else 32700) + zone


def write_dem(
    path: Path,
    origin: tuple[float, float],
    heights: Heights,
    *,
    crs: str = "utm",
    extent_m: tuple[float, float, float, float] = (-2000.0, -2000.0, 6000.0, 2000.0),
    post_m: float = 30.0,
    nodata_box_m: tuple[float, float, float, float] | None = None,
) -> Path:
    """A GeoTIFF at ``path`` holding ``heights(x_m, y_m)`` (the local frame about ``origin``)
    over ``extent_m`` (min x, min y, max x, max y, local metres), posts ``post_m`` apart
    (``crs = "4326"``: the same spacing in degrees near the origin). Posts inside
    ``nodata_box_m`` (local) hold the nodata value."""
    local = tmerc_proj_string(origin)
    epsg = 4326 if crs == "4326" else utm_epsg(*origin)
    to_dem = Transformer.from_crs(local, f"EPSG:{epsg}", always_xy=True)
    to_local = Transformer.from_crs(f"EPSG:{epsg}", local, always_xy=True)
    x0, y0, x1, y1 = extent_m
    corners = to_dem.transform([x0, x1, x0, x1], [y0, y0, y1, y1])
    left, right = min(corners[0]), max(corners[0])
    bottom, top = min(corners[1]), max(corners[1])
    if epsg == 4326:
        step_y = post_m / 111_320.0
        step_x = step_y / np.cos(np.radians(origin[1]))
    else:
        step_x = step_y = post_m
    nx = int(np.ceil((right - left) / step_x)) + 1
    ny = int(np.ceil((top - bottom) / step_y)) + 1
    # pixel centres are the posts
    cx = left + step_x * np.arange(nx)
    cy = top - step_y * np.arange(ny)
    gx, gy = np.meshgrid(cx, cy)
    lx, ly = to_local.transform(gx, gy)
    z = np.asarray(heights(np.asarray(lx), np.asarray(ly)), dtype=np.float64)
    z = np.broadcast_to(z, gx.shape).copy()
    if nodata_box_m is not None:
        bx0, by0, bx1, by1 = nodata_box_m
        z[(lx >= bx0) & (lx <= bx1) & (ly >= by0) & (ly <= by1)] = NODATA
    transform = from_origin(left - step_x / 2, top + step_y / 2, step_x, step_y)
    with rasterio.open(
        path, "w", driver="GTiff", height=ny, width=nx, count=1, dtype="float32",
        crs=f"EPSG:{epsg}", transform=transform, nodata=NODATA,
    ) as ds:  # fmt: skip
        ds.write(z.astype(np.float32), 1)
    return path


def hill(cx_m: float, cy_m: float, peak_m: float, sigma_m: float, base_m: float = 0.0) -> Heights:
    """A Gaussian hill of ``peak_m`` over ``base_m`` centred at local (cx_m, cy_m)."""
    return lambda x, y: (
        base_m + peak_m * np.exp(-((x - cx_m) ** 2 + (y - cy_m) ** 2) / (2 * sigma_m**2))
    )


def ramp(x_from_m: float, x_to_m: float, rise_m: float, base_m: float = 0.0) -> Heights:
    """Flat at ``base_m`` west of ``x_from_m``, rising linearly by ``rise_m`` to ``x_to_m``,
    flat east of it: a slope of ``rise_m / (x_to_m - x_from_m)`` (a wall when that is short)."""
    run_m = x_to_m - x_from_m
    return lambda x, y: base_m + rise_m * np.clip((x - x_from_m) / run_m, 0, 1) + 0 * y
