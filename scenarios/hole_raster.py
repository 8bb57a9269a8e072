"""Coverage holes over terrain as polygons: the hole mask (:func:`scenarios.coverage.hole_mask`,
the link budget with the ground's lines of sight) evaluated on a raster over the corridor and
traced into polygons by rasterio. Over flat ground the holes are the stations' discs inverted
exactly (:mod:`scenarios.coverage`); where the ground hides stations there is no such form."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import shapely
from shapely.geometry import Polygon, shape

from .model import Scenario

MIN_CELL_M = 10.0
MAX_CELLS = 2_000_000  # of the corridor's bounding box; coarser cells beyond


def hole_cells(
    scenario: Scenario, hole_mask: Callable[[Scenario, np.ndarray, np.ndarray], np.ndarray]
) -> shapely.Geometry:
    """The union of the raster cells over the corridor whose centre ``hole_mask`` puts in a
    hole (local frame); cells are the terrain's posts (or ``planner.cell_m`` if coarser), at least
    :data:`MIN_CELL_M`."""
    from rasterio.features import rasterize, shapes
    from rasterio.transform import Affine

    corridor = scenario.infrastructure.corridor
    x0, y0, x1, y1 = corridor.bounds
    terrain = scenario.terrain
    post_m = (terrain.post_m if terrain else 0.0) or 0.0
    cell = max(MIN_CELL_M, scenario.planner.cell_m, 2.0 * post_m)
    cell = max(cell, math.sqrt((x1 - x0) * (y1 - y0) / MAX_CELLS))
    nx, ny = math.ceil((x1 - x0) / cell), math.ceil((y1 - y0) / cell)
    xs = x0 + cell * (np.arange(nx) + 0.5)
    ys = y1 - cell * (np.arange(ny) + 0.5)  # row 0 the northern edge, as rasters run
    gx, gy = np.meshgrid(xs, ys)
    transform = Affine(cell, 0.0, x0, 0.0, -cell, y1)
    # the cells the corridor touches (the traced polygons are cut to it after)
    inside = rasterize([corridor], (ny, nx), transform=transform, all_touched=True).astype(bool)
    holes = np.zeros(gx.shape, dtype=np.uint8)
    holes[inside] = hole_mask(scenario, gx[inside], gy[inside])
    if not holes.any():
        return Polygon()
    parts = [shape(g) for g, v in shapes(holes, mask=holes == 1, transform=transform) if v == 1]
    return shapely.union_all(parts)
