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
def _search(free, sx, sy, gx, gy, s_cell, g_cell):
    ny, nx = free.shape
    cid, flat_of = sc.compact_ids(free)
    n = flat_of.size
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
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
    n_pts = 0
    st = found
    while st >= 0:
        n_pts += 1
        st = parent[st]
    pts = np.empty((n_pts, 2))
    st = found
    i = n_pts - 1
    while st >= 0:
        pts[i, 0], pts[i, 1] = sc.cell_pos(flat_of[st], nx, s_cell, g_cell, sx, sy, gx, gy)
        i -= 1
        st = parent[st]
    return found >= 0, pts, expansions


def search(
    world: RasterWorld, start_m: XY, goal_m: XY, constraints: Constraints | None = None
) -> SearchOutcome:
    """Shortest 8-connected grid path on free cells; ``constraints`` is ignored (the baseline)."""
    (sx, sy), (gx, gy), s_cell, g_cell = grid_endpoints(world, start_m, goal_m)
    why = sc.unreachable_reason(world, s_cell, g_cell)
    if why is not None:
        return SearchOutcome(False, np.empty((0, 2)), 0, reason=why)
    found, pts, expansions = _search(world.free_u8, sx, sy, gx, gy, s_cell, g_cell)
    if not found:
        return SearchOutcome(False, np.empty((0, 2)), expansions, reason="no path")
    if len(pts) == 1:
        pts = np.array([[sx, sy], [gx, gy]])
    return SearchOutcome(True, sc.path_to_metres(world, pts, start_m, goal_m), expansions)
