"""The best-first kernel of the two baseline searches: A* and basic Theta* on cell centres.

Basic Theta* (Nash, Daniel, Koenig, Felner, JAIR 39, 2010) is A* (Hart, Nilsson, Raphael 1968)
whose expansion first tries the current node's parent as the neighbour's parent (the shortcut,
taken when the two see each other); without the shortcut the loop is plain 8-connected A*.
``any_angle`` picks one or the other, so both share one open list, one tie rule and one tree.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from . import _search_common as sc
from ._kernels import NEIGHBOURS, segment_clear, segment_clear_fast
from ._stoppable import run_stoppable
from .world import XY, RasterWorld, SearchOutcome, grid_endpoints


@njit(inline="always")
def best_first(
    free, clear, sx, sy, gx, gy, s_cell, g_cell, any_angle, max_expansions, parent, stop
):
    """(end, found state, expansions, closest); ``found`` is -1 unless ``end`` is END_FOUND;
    ``closest``: the least straight-line distance to the goal of an expanded cell.

    Grid units throughout; the heuristic is the Euclidean distance to the goal (admissible for
    both: no octile or any-angle path is shorter than the straight line). ``clear`` is the
    clearance raster of ``segment_clear_fast``, read only when ``any_angle``. ``parent`` (out):
    the search tree, -1 at the root; only scalars come back (see _search_common). The search
    gives up (END_CAPPED) after ``max_expansions``, and stops (END_STOPPED) once ``stop[0]``
    is set (see _stoppable).
    """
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
    end = sc.END_EXHAUSTED
    closest = math.inf
    while len(heap) > 0:
        _, c = heapq.heappop(heap)
        if closed[c]:
            continue
        c_flat = flat_of[c]
        if c_flat == g_cell:
            found = c
            end = sc.END_FOUND
            break
        halt = sc.halted(stop, expansions, max_expansions)
        if halt >= 0:
            end = halt
            break
        closed[c] = 1
        expansions += 1
        cx, cy = sc.cell_pos(c_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
        closest = min(closest, math.hypot(gx - cx, gy - cy))
        p = parent[c] if any_angle else np.int64(-1)  # no parent, no shortcut: A*
        px = py = 0.0
        if p >= 0:
            px, py = sc.cell_pos(flat_of[p], nx, s_cell, g_cell, sx, sy, gx, gy)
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
            if p >= 0 and segment_clear_fast(free, clear, px, py, qx, qy):
                par = p
                gn = g[p] + math.hypot(qx - px, qy - py)
            elif segment_clear(free, cx, cy, qx, qy):
                par = c
                gn = g[c] + math.hypot(qx - cx, qy - cy)
            else:
                continue
            if gn < g[m] - 1e-12:
                g[m] = gn
                parent[m] = par
                heapq.heappush(heap, (gn + math.hypot(gx - qx, gy - qy), m))
    return end, found, expansions, closest


# One compiled loop each, any_angle a constant in it: a flag read per expansion cost A* ~30 %.
@njit(cache=True, nogil=True)
def _astar(free, clear, sx, sy, gx, gy, s_cell, g_cell, max_expansions, parent, stop):
    return best_first(
        free, clear, sx, sy, gx, gy, s_cell, g_cell, False, max_expansions, parent, stop
    )


@njit(cache=True, nogil=True)
def _theta(free, clear, sx, sy, gx, gy, s_cell, g_cell, max_expansions, parent, stop):
    return best_first(
        free, clear, sx, sy, gx, gy, s_cell, g_cell, True, max_expansions, parent, stop
    )


def search(
    world: RasterWorld, start_m: XY, goal_m: XY, any_angle: bool, max_moves: int | None
) -> SearchOutcome:
    """Theta* when ``any_angle``, else A*; obstacles only (no turn, leg or storage limit).

    Gives up after ``max_moves`` (None: the world's ``move_budget``)."""
    if max_moves is None:
        max_moves = sc.move_budget(world)
    per = sc.MOVES_PER_GRID_EXPANSION
    (sx, sy), (gx, gy), s_cell, g_cell = grid_endpoints(world, start_m, goal_m)
    why = sc.unreachable_reason(world, s_cell, g_cell)
    if why is not None:
        return SearchOutcome(False, np.empty((0, 2)), 0, reason=why, proved=True)
    free = world.free_u8
    # A* never reads the clearance raster: hand it any uint8 array rather than build one
    clear = world.clearance if any_angle else free
    parent = sc.parent_buffer(free)
    kernel = _theta if any_angle else _astar
    end, found, expansions, closest = run_stoppable(
        kernel, free, clear, sx, sy, gx, gy, s_cell, g_cell, max_moves // per, parent
    )
    moves = expansions * per
    if end == sc.END_CAPPED:
        why = sc.gave_up_reason(max_moves, expansions, closest * world.cell_m)
        return SearchOutcome(
            False, np.empty((0, 2)), expansions, reason=why, gave_up=True, moves=moves
        )
    if found < 0:  # every free cell joined to the start's was expanded: a proof
        return SearchOutcome(
            False, np.empty((0, 2)), expansions, reason="no path", moves=moves, proved=True
        )
    pts = sc.route_points(free, parent, found, 1, s_cell, g_cell, sx, sy, gx, gy)
    if len(pts) == 1:
        pts = np.array([[sx, sy], [gx, gy]])
    return SearchOutcome(
        True, sc.path_to_metres(world, pts, start_m, goal_m), expansions, moves=moves
    )
