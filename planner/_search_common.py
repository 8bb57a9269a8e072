"""Pieces shared by the grid searches: compact cell ids, positions, reachability, path export.

Cells are numbered flat (iy * nx + ix). The searches keep their per-cell arrays over the free
cells only (a 40 km corridor is ~3 % of its bounding box), through ``compact_ids``.

A kernel called from Python returns scalars or one array, never a tuple holding an array.
Numba (0.68) boxes a returned tuple item by item without checking each item, and boxing an
array runs Python code (it unpickles the array's Python type), which is where a signal that
arrived during the kernel gets handled. A Ctrl-C during a search thus turned an item of the
result into NULL: a SystemError, or, on a kernel's first call in a process (where the
unpickler's memo miss swallows the KeyboardInterrupt), a tuple with a hole that segfaulted
when unpacked. One array alone is safe (its failed boxing is the call's error), so a search
writes its tree into ``parent``, an array the caller passes in (``parent_buffer``), returns
scalars, and ``route_points`` reads the route back in a second call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ._kernels import NEIGHBOURS, segment_clear
from .world import XY, RasterWorld, simplify_collinear

# Rejection counters the searches keep, by the constraint that refused a move.
REJ_BLOCKED = 0  # the move touches a blocked cell (corridor edge, no-fly zone, obstacle)
REJ_TURN = 1
REJ_LEG = 2
REJ_STORAGE = 3
N_REJ = 4

# Search end states.
END_FOUND = 0
END_EXHAUSTED = 1  # open list empty
END_CAPPED = 2  # expansion budget spent: the search gave up (nothing proved)
END_STOPPED = 3  # stop[0] was set (a signal, see _stoppable): the result is discarded

# The plan's budget, in moves (a move: one successor a search examines; an A* or Theta*
# expansion examines 8, a constrained-theta expansion one a cell of its annulus, 125 to 700,
# each costing about the same): this many per free cell of the plan's first world, and at
# least MIN_BUDGET_MOVES. Every search a plan runs (the fallback world's, the searches that
# name the binding constraint, each brute-force Theta* run) draws from one budget. Calibrated
# on bench/planner.py's machine: a 4 km corridor whose lattice has no route gives up in ~20 s,
# and no bundled scenario comes within a tenth of it (rail's brute force, the costliest plan,
# spends 40 M moves of its 1 G).
BUDGET_MOVES_PER_CELL = 5000
MIN_BUDGET_MOVES = 20_000_000
MOVES_PER_GRID_EXPANSION = 8  # A* and Theta*: the 8 neighbours
# The off-lattice fallback of constrained-theta may spend this many of the plan's moves per
# free cell (and at least MIN_OFF_LATTICE_MOVES): on bench/planner.py's random512 windows
# (42,000 free cells) that is ~870,000 expansions, and the routes found there took at most
# three quarters of it.
OFF_LATTICE_MOVES_PER_CELL = 500
MIN_OFF_LATTICE_MOVES = 5_000_000


@njit(cache=True, nogil=True)
def halted(stop: np.ndarray, expansions: int, max_expansions: int) -> int:
    """END_STOPPED or END_CAPPED when a search must end before its next expansion, else -1."""
    if stop[0] != 0:
        return END_STOPPED
    if expansions >= max_expansions:
        return END_CAPPED
    return -1


@njit(cache=True, nogil=True)
def grown(lab_i, lab_f, lab_state):
    """A search's label store (int fields, float fields, state), twice as large, its labels
    kept."""
    n = lab_state.size
    big_i = np.empty((2 * n, lab_i.shape[1]), lab_i.dtype)
    big_f = np.empty((2 * n, lab_f.shape[1]), lab_f.dtype)
    big_state = np.empty(2 * n, lab_state.dtype)
    big_i[:n] = lab_i
    big_f[:n] = lab_f
    big_state[:n] = lab_state
    return big_i, big_f, big_state


@njit(cache=True)
def compact_ids(free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cid, flat_of): flat cell -> compact id (-1 if blocked), compact id -> flat cell."""
    flat = free.ravel()
    n = 0
    for k in range(flat.size):
        if flat[k] != 0:
            n += 1
    cid = np.full(flat.size, -1, np.int32)  # 4 bytes a cell of the bounding box
    flat_of = np.empty(n, np.int64)
    n = 0
    for k in range(flat.size):
        if flat[k] != 0:
            cid[k] = n
            flat_of[n] = k
            n += 1
    return cid, flat_of


def parent_buffer(free: np.ndarray, n_bins: int = 1) -> NDArray[np.int64]:
    """Room for a search's tree: one entry a (free cell, heading sector) state.

    States are ``compact_id * n_bins + sector``; the search initialises every entry.
    """
    return np.empty(int(np.count_nonzero(free)) * n_bins, np.int64)


@njit(cache=True)
def route_points(
    free: np.ndarray,
    parent: np.ndarray,
    found: int,
    n_bins: int,
    s_cell: int,
    g_cell: int,
    sx: float,
    sy: float,
    gx: float,
    gy: float,
) -> np.ndarray:
    """The vertices (grid units, root first) of the tree path that ends in state ``found``.

    ``parent`` is the tree a search wrote (-1 at the root); empty when ``found`` < 0.
    """
    nx = free.shape[1]
    _, flat_of = compact_ids(free)
    n_pts = 0
    st = found
    while st >= 0:
        n_pts += 1
        st = parent[st]
    pts = np.empty((n_pts, 2))
    st = found
    i = n_pts - 1
    while st >= 0:
        pts[i, 0], pts[i, 1] = cell_pos(flat_of[st // n_bins], nx, s_cell, g_cell, sx, sy, gx, gy)
        i -= 1
        st = parent[st]
    return pts


@njit(cache=True)
def cell_pos(
    flat: int, nx: int, s_cell: int, g_cell: int, sx: float, sy: float, gx: float, gy: float
) -> tuple[float, float]:
    """Where a cell's vertex is: the exact start/goal point in their cells, else the centre."""
    if flat == s_cell:
        return sx, sy
    if flat == g_cell:
        return gx, gy
    return flat % nx + 0.5, flat // nx + 0.5


@njit(cache=True)
def grid_reachable(free: np.ndarray, s_cell: int, g_cell: int) -> bool:
    """Is the goal cell 8-connected to the start cell through free cells (corner rule)?"""
    ny, nx = free.shape
    seen = np.zeros(nx * ny, np.uint8)
    n_free = 0
    for j in range(ny):
        for i in range(nx):
            if free[j, i] != 0:
                n_free += 1
    stack = np.empty(n_free + 1, np.int64)  # each cell is pushed at most once
    top = 0
    stack[top] = s_cell
    top += 1
    seen[s_cell] = 1
    while top > 0:
        top -= 1
        c = stack[top]
        if c == g_cell:
            return True
        ix = c % nx
        iy = c // nx
        for k in range(8):
            jx = ix + NEIGHBOURS[k, 0]
            jy = iy + NEIGHBOURS[k, 1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                continue
            n = jy * nx + jx
            if seen[n] or free[jy, jx] == 0:
                continue
            if not segment_clear(free, ix + 0.5, iy + 0.5, jx + 0.5, jy + 0.5):
                continue
            seen[n] = 1
            stack[top] = n
            top += 1
    return False


def path_to_metres(
    world: RasterWorld, pts_grid: NDArray[np.float64], start_m: XY, goal_m: XY
) -> NDArray[np.float64]:
    """Grid-unit vertices -> a route in metres: the exact start and goal points at the ends,
    collinear vertices merged.

    A search's route is final here (the one place it is simplified): a straight leg split at a
    collinear vertex would read as two short legs to the min-leg check that saw it whole.
    """
    pts = world.to_metres(pts_grid[:, 0], pts_grid[:, 1])
    pts[0] = start_m
    pts[-1] = goal_m
    return simplify_collinear(pts)


def move_budget(world: RasterWorld) -> int:
    """The moves one plan on ``world`` may spend before it gives up."""
    n_free = int(np.count_nonzero(world.free))
    return max(MIN_BUDGET_MOVES, BUDGET_MOVES_PER_CELL * n_free)


def off_lattice_budget(world: RasterWorld) -> int:
    """The moves the off-lattice fallback may spend on ``world`` (within the plan's)."""
    n_free = int(np.count_nonzero(world.free))
    return max(MIN_OFF_LATTICE_MOVES, OFF_LATTICE_MOVES_PER_CELL * n_free)


def gave_up_reason(budget_moves: int, expansions: int, closest_m: float) -> str:
    """Why a search ended without an answer: the budget, and how near the goal it got."""
    return (
        f"the search gave up: it spent its budget of {budget_moves / 1e6:.3g} M moves (the plan"
        f" gets {BUDGET_MOVES_PER_CELL} a free cell, at least {MIN_BUDGET_MOVES / 1e6:g} M) in"
        f" {expansions} expansions, the nearest {closest_m / 1000:.2f} km from the goal; no"
        " route was found and none is ruled out"
    )


def budget_grid(world: RasterWorld, metres: float) -> float:
    return math.inf if math.isinf(metres) else metres / world.cell_m


def unreachable_reason(world: RasterWorld, s_cell: int, g_cell: int) -> str | None:
    """A one-line reason when no grid path at all joins start and goal, else None."""
    if not world.free_u8.ravel()[s_cell]:
        return "the start's cell is blocked (outside the corridor band or in a no-fly zone)"
    if not world.free_u8.ravel()[g_cell]:
        return "the goal's cell is blocked (outside the corridor band or in a no-fly zone)"
    if not grid_reachable(world.free_u8, s_cell, g_cell):
        return (
            "the goal is unreachable: no path through the corridor avoids the blocked cells "
            "(corridor edges and no-fly zones separate start and goal)"
        )
    return None


REJ_NAMES = ("corridor/no-fly", "turn", "min-leg", "storage")


def closed_by(rejections: NDArray[np.int64]) -> str:
    """Name the constraint that refused the most moves (the likeliest to bind)."""
    names = REJ_NAMES
    order = np.argsort(-rejections[1:]) + 1  # blocked moves are the grid's edge, always many
    worst = int(order[0])
    detail = ", ".join(
        f"{names[i]} {int(rejections[i])}" for i in range(len(names)) if rejections[i]
    )
    lead = names[worst] if rejections[worst] else names[0]
    return f"the {lead} constraint refused the most moves ({detail or 'none'})"
