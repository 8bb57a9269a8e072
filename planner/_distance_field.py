"""The search's heuristic: path length to the goal between vertices, ignoring the turn,
leg and storage constraints.

A Dijkstra over cell centres with 16 moves (the 8 neighbours and the 8 knight's moves), each
checked for line of sight, weighted by its Euclidean length. In open space such a path is at
most ``SIXTEEN_CONNECTED_EXCESS`` = 1 / cos(atan(1/2) / 2) ~ 2.7 % longer than the straight
line (Nash & Koenig, "Any-angle path planning", AI Magazine 34(4), 2013, on 2^k-neighbour
grids), so as a heuristic it over-estimates the any-angle distance by about that much at
most; cells with no path get inf (no route through them reaches the goal).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ._kernels import segment_usable
from .world import XY, RasterWorld

SIXTEEN_CONNECTED_EXCESS = 1.0 / math.cos(math.atan(0.5) / 2.0)
MOVES = np.array(
    [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1],
     [2, 1], [1, 2], [-1, 2], [-2, 1], [-2, -1], [-1, -2], [1, -2], [2, -1]],
    dtype=np.int64,
)  # fmt: skip


def geometry(world: RasterWorld) -> tuple:
    """The arrays of the exact segment test (``_kernels.segment_usable``), vertex raster first."""
    return (
        world.vertex_u8,
        world.passable_u8,
        world.passable_clearance,
        world.far_u8,
        world.far_clearance,
        world.zone_edges,
        float(world.clearance_cells),
    )


@njit(cache=True)
def _field(geo, moves, px, py, p_cell, out):
    """out[flat]: 16-connected path length (grid units) from (px, py) in cell ``p_cell``."""
    vertex, passable, passable_clear, far, far_clear, edges, clearance = geo
    ny, nx = vertex.shape
    out[:] = np.inf
    heap = [(0.0, np.int64(0))]
    heap.pop()
    # the source cell's centre and its neighbours are reached from the exact point
    out[p_cell] = 0.0
    heapq.heappush(heap, (0.0, np.int64(p_cell)))
    while len(heap) > 0:
        d, c = heapq.heappop(heap)
        if d > out[c]:
            continue
        ix = c % nx
        iy = c // nx
        ax, ay = (px, py) if c == p_cell else (ix + 0.5, iy + 0.5)
        for k in range(moves.shape[0]):
            jx = ix + moves[k, 0]
            jy = iy + moves[k, 1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny or vertex[jy, jx] == 0:
                continue
            n = jy * nx + jx
            bx = jx + 0.5
            by = jy + 0.5
            dn = d + math.hypot(bx - ax, by - ay)
            if dn >= out[n]:
                continue
            if not segment_usable(passable, passable_clear, far, far_clear, edges, clearance,
                                  ax, ay, bx, by):  # fmt: skip
                continue
            out[n] = dn
            heapq.heappush(heap, (dn, n))


def distance_to(world: RasterWorld, point_m: XY) -> NDArray[np.float64]:
    """d[iy, ix]: the 16-connected path length from ``point_m`` to each free cell's centre
    (grid units); inf where no path reaches."""
    px, py = world.to_grid(*point_m)
    ix, iy = math.floor(px), math.floor(py)
    out = np.empty(world.free.size)
    _field(geometry(world), MOVES, px, py, iy * world.shape[1] + ix, out)
    return out.reshape(world.free.shape)
