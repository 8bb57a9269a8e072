"""8-connected A* (Hart, Nilsson, Raphael 1968) on cell centres, octile moves, Euclidean
heuristic; a diagonal move must not clip a blocked corner. No turn, leg or storage
constraint: the seed's grid baseline.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from . import _search_common as sc
from ._kernels import NEIGHBOURS, segment_clear
from .world import XY, Constraints, RasterWorld, SearchOutcome, grid_endpoints


@njit(cache=True)
def _search(free, sx, sy, gx, gy, s_cell, g_cell, parent):
    # parent (out): the search tree, -1 at the root; only scalars come back (_search_common)
    ny, nx = free.shape
    cid, flat_of = sc.compact_ids(free)
    n = flat_of.size
    if parent.size != n:
        raise ValueError("parent must hold one entry a free cell")
    parent[:] = -1
    g = np.full(n, np.inf)
    closed = np.zeros(n, np.uint8)
    heap = [(0.0, np.int64(0))]
    heap.pop()
    s = np.int64(cid[s_cell])
    g[s] = 0.0
    heapq.heappush(heap, (math.hypot(gx - sx, gy - sy), np.int64(s)))
    expansions = 0
    found = -1
    while len(heap) > 0:
        _, c = heapq.heappop(heap)
        if closed[c]:
            continue
        c_flat = flat_of[c]
        if c_flat == g_cell:
            found = c
            break
        closed[c] = 1
        expansions += 1
        cx, cy = sc.cell_pos(c_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
        ix = c_flat % nx
        iy = c_flat // nx
        for k in range(8):
            jx = ix + NEIGHBOURS[k, 0]
            jy = iy + NEIGHBOURS[k, 1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                continue
            n_flat = jy * nx + jx
            m = np.int64(cid[n_flat])
            if m < 0 or closed[m]:
                continue
            qx, qy = sc.cell_pos(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
            if not segment_clear(free, cx, cy, qx, qy):
                continue
            par = c
            gn = g[c] + math.hypot(qx - cx, qy - cy)
            if gn < g[m] - 1e-12:
                g[m] = gn
                parent[m] = par
                heapq.heappush(heap, (gn + math.hypot(gx - qx, gy - qy), m))
    return found, expansions


def search(
    world: RasterWorld, start_m: XY, goal_m: XY, constraints: Constraints | None = None
) -> SearchOutcome:
    """Shortest 8-connected grid path on free cells; ``constraints`` is ignored (the baseline)."""
    (sx, sy), (gx, gy), s_cell, g_cell = grid_endpoints(world, start_m, goal_m)
    why = sc.unreachable_reason(world, s_cell, g_cell)
    if why is not None:
        return SearchOutcome(False, np.empty((0, 2)), 0, reason=why)
    parent = sc.parent_buffer(world.free_u8)
    found, expansions = _search(world.free_u8, sx, sy, gx, gy, s_cell, g_cell, parent)
    if found < 0:
        return SearchOutcome(False, np.empty((0, 2)), expansions, reason="no path")
    pts = sc.route_points(world.free_u8, parent, found, 1, s_cell, g_cell, sx, sy, gx, gy)
    if len(pts) == 1:
        pts = np.array([[sx, sy], [gx, gy]])
    return SearchOutcome(True, sc.path_to_metres(world, pts, start_m, goal_m), expansions)
