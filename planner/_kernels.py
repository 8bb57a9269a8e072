"""Numba kernels on a raster world: exact line of sight, hole run along a segment, headings.

Grid units throughout: cell (iy, ix) is the closed square [ix, ix + 1] x [iy, iy + 1]; its
centre is (ix + 0.5, iy + 0.5). ``free[iy, ix]`` is nonzero where the cell is navigable,
``hole[iy, ix]`` nonzero where it is a coverage hole. Nothing here knows about scenarios.

The line-of-sight rule is SPEC.md's exact one: a segment is blocked when it touches a blocked
cell's closed square anywhere, even at a single corner. A Bresenham or Amanatides-Woo walk
visits only the cells whose interiors the segment crosses, so it lets a leg clip a corner; the
column sweep below enumerates every closed square the segment meets.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Touching within this many cells counts as touching: floating error then errs on "blocked".
TOUCH_EPS = 1e-9
# A heading change below this (radians) is "no turn" (collinear waypoints from cell centres are
# exactly collinear in floating point; start and goal points are not on the lattice).
STRAIGHT_RAD = 1e-9


@njit(cache=True)
def _y_at(x: float, ax: float, ay: float, bx: float, by: float) -> float:
    """The segment a-b's y at ``x``; exactly an end's y at that end's x. Interpolated there, it
    could round across TOUCH_EPS differently on a-b and on a piece of it ending at b, so the
    fast line of sight and the exact sweep disagreed (hypothesis found it)."""
    if x == ax:
        return ay
    if x == bx:
        return by
    return ay + (x - ax) / (bx - ax) * (by - ay)


@njit(cache=True)
def segment_clear(free: np.ndarray, ax: float, ay: float, bx: float, by: float) -> bool:
    """True if the segment a-b touches only free cells (closed squares; corners count)."""
    ny, nx = free.shape
    xmin = min(ax, bx)
    xmax = max(ax, bx)
    dx = bx - ax
    i0 = math.ceil(xmin - TOUCH_EPS) - 1
    i1 = math.floor(xmax + TOUCH_EPS)
    for i in range(i0, i1 + 1):
        if i < 0 or i >= nx:
            return False
        lo = max(float(i), xmin)
        hi = min(float(i + 1), xmax)
        if hi < lo:  # the column only grazes the segment's end within TOUCH_EPS
            hi = lo
        if abs(dx) < 1e-15:
            ylo = min(ay, by)
            yhi = max(ay, by)
        else:
            ya = _y_at(lo, ax, ay, bx, by)
            yb = _y_at(hi, ax, ay, bx, by)
            ylo = min(ya, yb)
            yhi = max(ya, yb)
        j0 = math.ceil(ylo - TOUCH_EPS) - 1
        j1 = math.floor(yhi + TOUCH_EPS)
        for j in range(j0, j1 + 1):
            if j < 0 or j >= ny or free[j, i] == 0:
                return False
    return True


@njit(cache=True)
def _walk_axis(a: float, d: float) -> tuple[int, float, float]:
    """One axis of the Amanatides-Woo walk from coordinate ``a`` moving ``d`` per unit t:
    (cell step, t at the first cell edge, t per cell)."""
    if d > 0:
        return 1, (math.floor(a) + 1 - a) / d, 1.0 / d
    if d < 0:
        return -1, (a - math.floor(a)) / -d, -1.0 / d
    return 0, math.inf, math.inf


# No bound by place: the bounded walks with this and a budget of 0 measure the stretch itself.
_NO_BOUND = np.full((1, 1), np.inf, np.float32)


@njit(cache=True)
def hole_run(
    hole: np.ndarray, ax: float, ay: float, bx: float, by: float, run0: float
) -> tuple[float, float]:
    """Walk a-b through the cells its interior crosses; return (max_run, end_run).

    ``run0``: length of the contiguous hole stretch that ends at a (grid units). A stretch
    grows by the length of the segment inside hole cells and resets to 0 in a covered cell.
    (:func:`hole_run_bounded` against a bound of 0 everywhere: its excess is the stretch.)
    """
    best, run, _ = hole_run_bounded(hole, _NO_BOUND, 0.0, ax, ay, bx, by, run0, 0.0)
    return best, run


@njit(cache=True)
def turn_rad(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    """Heading change at b between a->b and b->c, radians in [0, pi]."""
    ux = bx - ax
    uy = by - ay
    vx = cx - bx
    vy = cy - by
    return abs(math.atan2(ux * vy - uy * vx, ux * vx + uy * vy))


@njit(cache=True)
def heading_bin(ax: float, ay: float, bx: float, by: float, n_bins: int) -> int:
    """Which of ``n_bins`` equal heading sectors the direction a->b falls in."""
    if n_bins == 1:
        return 0
    ang = math.atan2(by - ay, bx - ax) + math.pi  # [0, 2 pi]
    b = int(ang / (2.0 * math.pi) * n_bins)
    return b % n_bins


# The 8-neighbourhood, as (dx, dy) in cells.
NEIGHBOURS = np.array(
    [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]], dtype=np.int64
)


@njit(cache=True)
def chebyshev_clearance(free: np.ndarray) -> np.ndarray:
    """c[iy, ix]: Chebyshev distance (cells, capped at 255) to the nearest blocked cell or the
    raster's outside; 0 on blocked cells. Every cell within c - 1 rings of a cell is free.

    Two-pass chamfer transform with unit weights (exact for the chessboard metric;
    Rosenfeld & Pfaltz, "Sequential operations in digital picture processing", JACM 1966).
    """
    ny, nx = free.shape
    c = np.zeros((ny, nx), np.uint8)
    for j in range(ny):
        for i in range(nx):
            if free[j, i] == 0:
                continue
            best = 255
            for di, dj in ((-1, -1), (0, -1), (1, -1), (-1, 0)):
                a, b = i + di, j + dj
                v = 0 if (a < 0 or b < 0 or a >= nx or b >= ny) else c[b, a]
                best = min(best, v)
            c[j, i] = min(255, best + 1)
    for j in range(ny - 1, -1, -1):
        for i in range(nx - 1, -1, -1):
            if free[j, i] == 0:
                continue
            best = int(c[j, i]) - 1
            for di, dj in ((1, 1), (0, 1), (-1, 1), (1, 0)):
                a, b = i + di, j + dj
                v = 0 if (a < 0 or b < 0 or a >= nx or b >= ny) else c[b, a]
                best = min(best, v)
            c[j, i] = min(255, best + 1)
    return c


@njit(cache=True)
def segment_clear_fast(
    free: np.ndarray, clear: np.ndarray, ax: float, ay: float, bx: float, by: float
) -> bool:
    """:func:`segment_clear`, skipping ahead through open space (same answer, fewer cells).

    From a point in cell (i, j) whose clearance is c, every point less than r = c - 1 cells
    away in max-norm lies inside the free (2r + 1)^2 block around the cell, so the segment can
    advance that far unchecked (sphere tracing on the chessboard metric). Within a cell of an
    obstacle it falls back to the exact column sweep, two cells at a time.
    """
    dx = bx - ax
    dy = by - ay
    m = max(abs(dx), abs(dy))
    if m < 8.0:
        return segment_clear(free, ax, ay, bx, by)
    ny, nx = free.shape
    t = 0.0
    while t < 1.0:
        x = ax + t * dx
        y = ay + t * dy
        i = math.floor(x)
        j = math.floor(y)
        r = 0
        if 0 <= i < nx and 0 <= j < ny:
            r = int(clear[j, i]) - 1
        if r >= 2:
            t += (r - 0.01) / m
        else:
            t_next = min(1.0, t + 2.0 / m)
            # the last piece ends at b itself: a + 1.0 * (b - a) can round past b, and b within
            # TOUCH_EPS of a cell edge must touch that cell as in segment_clear
            ex, ey = (bx, by) if t_next >= 1.0 else (ax + t_next * dx, ay + t_next * dy)
            if not segment_clear(free, x, y, ex, ey):
                return False
            t = t_next
    return True


@njit(cache=True)
def uniform_radius(mask: np.ndarray) -> np.ndarray:
    """u[iy, ix]: every cell within u - 1 rings has the same mask value (u capped at 255).

    Cells next to a different value or to the raster's outside get 1; two-pass chamfer.
    """
    ny, nx = mask.shape
    u = np.full((ny, nx), 255, np.uint8)
    for j in range(ny):
        for i in range(nx):
            edge = i == 0 or j == 0 or i == nx - 1 or j == ny - 1
            if not edge:
                v = mask[j, i]
                for dj in range(-1, 2):
                    for di in range(-1, 2):
                        if mask[j + dj, i + di] != v:
                            edge = True
            if edge:
                u[j, i] = 1
    for j in range(ny):
        for i in range(nx):
            for di, dj in ((-1, -1), (0, -1), (1, -1), (-1, 0)):
                a, b = i + di, j + dj
                if 0 <= a < nx and 0 <= b < ny:
                    u[j, i] = min(int(u[j, i]), int(u[b, a]) + 1)
    for j in range(ny - 1, -1, -1):
        for i in range(nx - 1, -1, -1):
            for di, dj in ((1, 1), (0, 1), (-1, 1), (1, 0)):
                a, b = i + di, j + dj
                if 0 <= a < nx and 0 <= b < ny:
                    u[j, i] = min(int(u[j, i]), int(u[b, a]) + 1)
    return u


@njit(cache=True)
def hole_run_fast(
    hole: np.ndarray, uniform: np.ndarray, ax: float, ay: float, bx: float, by: float, run0: float
) -> tuple[float, float]:
    """:func:`hole_run`, skipping through stretches where the hole mask does not change.

    ``uniform`` is :func:`uniform_radius` of ``hole``: from a point in a cell with value u,
    the segment's next r = u - 1 cells (max-norm) are all hole or all covered.
    """
    best, run, _ = hole_run_bounded_fast(hole, uniform, _NO_BOUND, 0.0, ax, ay, bx, by, run0, 0.0)
    return best, run


@njit(cache=True)
def _point_segment_distance(px, py, ax, ay, bx, by) -> float:
    ux = bx - ax
    uy = by - ay
    uu = ux * ux + uy * uy
    t = 0.0 if uu == 0.0 else min(1.0, max(0.0, ((px - ax) * ux + (py - ay) * uy) / uu))
    return math.hypot(px - ax - t * ux, py - ay - t * uy)


@njit(cache=True)
def segment_distance(ax, ay, bx, by, cx, cy, dx, dy) -> float:
    """Distance between the closed segments a-b and c-d (0 when they meet)."""
    d1x = bx - ax
    d1y = by - ay
    d2x = dx - cx
    d2y = dy - cy
    den = d1x * d2y - d1y * d2x
    if den != 0.0:
        t = ((cx - ax) * d2y - (cy - ay) * d2x) / den
        u = ((cx - ax) * d1y - (cy - ay) * d1x) / den
        if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
            return 0.0
    return min(
        _point_segment_distance(ax, ay, cx, cy, dx, dy),
        _point_segment_distance(bx, by, cx, cy, dx, dy),
        _point_segment_distance(cx, cy, ax, ay, bx, by),
        _point_segment_distance(dx, dy, ax, ay, bx, by),
    )


@njit(cache=True)
def segment_usable(passable, passable_clear, far, far_clear, edges, clearance, ax, ay, bx, by):
    """The exact searches' segment test: a-b crosses only passable cells, and its distance
    to every zone edge exceeds ``clearance`` (and TOUCH_EPS: touching is not allowed).

    Both ends are vertices (outside every zone), so a segment that meets no zone edge stays
    outside every zone: the edges decide. Only a segment touching a cell near a zone is
    tested against the edges; the others are clear by construction of ``far``.
    """
    if not segment_clear_fast(passable, passable_clear, ax, ay, bx, by):
        return False
    if edges.shape[0] == 0 or segment_clear_fast(far, far_clear, ax, ay, bx, by):
        return True
    limit = max(clearance, TOUCH_EPS)
    xmin = min(ax, bx) - limit
    xmax = max(ax, bx) + limit
    ymin = min(ay, by) - limit
    ymax = max(ay, by) + limit
    for k in range(edges.shape[0]):
        ex0, ey0, ex1, ey1 = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
        if max(ex0, ex1) < xmin or min(ex0, ex1) > xmax:
            continue
        if max(ey0, ey1) < ymin or min(ey0, ey1) > ymax:
            continue
        if segment_distance(ax, ay, bx, by, ex0, ey0, ex1, ey1) <= limit:
            return False
    return True


@njit(cache=True)
def turn_cos_at(turn_deg: np.ndarray, x: float, y: float, max_turn: float, cos_max: float) -> float:
    """The cosine of the turn limit at the vertex (x, y): the route's (``max_turn`` rad,
    ``cos_max`` its cosine, returned unchanged) or the smaller local one of its cell
    (``turn_deg``, degrees; :attr:`planner.world.RasterWorld.turn_limit_deg`)."""
    lim = turn_limit_at(turn_deg, x, y, max_turn)
    return math.cos(lim) if lim < max_turn else cos_max


@njit(cache=True)
def turn_limit_at(turn_deg: np.ndarray, x: float, y: float, max_turn: float) -> float:
    """The turn limit (rad) at the vertex (x, y): the route's ``max_turn`` or the smaller
    local one of its cell."""
    ny, nx = turn_deg.shape
    i = math.floor(x)
    j = math.floor(y)
    if 0 <= i < nx and 0 <= j < ny:
        return min(max_turn, math.radians(turn_deg[j, i]))
    return max_turn


@njit(cache=True)
def _hole_bound(bound: np.ndarray, ix: int, iy: int, budget: float) -> float:
    """The hole-run bound (grid units) in cell (ix, iy): ``budget`` or the cell's smaller one."""
    ny, nx = bound.shape
    if 0 <= ix < nx and 0 <= iy < ny:
        return min(budget, bound[iy, ix])
    return budget


@njit(cache=True)
def hole_run_bounded(
    hole: np.ndarray,
    bound: np.ndarray,
    budget: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    run0: float,
    least0: float,
) -> tuple[float, float, float]:
    """:func:`hole_run` against bounds that vary by place: (excess, end_run, end_least).

    A contiguous hole stretch is held to the least bound of the hole cells it crosses
    (``bound[iy, ix]``, grid units, and ``budget`` everywhere): ``least0`` is that least
    bound of the stretch ending at a so far (inf: none), ``excess`` the most any stretch on
    a-b exceeds its least bound (<= 0: kept; -inf: no hole crossed), ``end_least`` the
    least bound of the stretch at b (inf when b is covered). Cell walk after Amanatides &
    Woo, "A fast voxel traversal algorithm" (Eurographics 1987).
    """
    ny, nx = hole.shape
    dx = bx - ax
    dy = by - ay
    length = math.hypot(dx, dy)
    run = run0
    least = least0
    excess = run0 - least0 if least0 < math.inf else -math.inf
    if length == 0.0:
        return excess, run, least
    ix = math.floor(ax)
    iy = math.floor(ay)
    step_x, t_max_x, t_dx = _walk_axis(ax, dx)
    step_y, t_max_y, t_dy = _walk_axis(ay, dy)
    t = 0.0
    while True:
        t_next = min(t_max_x, t_max_y, 1.0)
        piece = (t_next - t) * length
        if piece > 1e-12:
            in_hole = True
            if 0 <= ix < nx and 0 <= iy < ny:
                in_hole = hole[iy, ix] != 0
            if in_hole:
                run += piece
                least = min(least, _hole_bound(bound, ix, iy, budget))
                excess = max(excess, run - least)
            else:
                run = 0.0
                least = math.inf
        if t_next >= 1.0:
            break
        if t_max_x < t_max_y:
            ix += step_x
            t_max_x += t_dx
        else:
            iy += step_y
            t_max_y += t_dy
        t = t_next
    return excess, run, least


@njit(cache=True)
def hole_run_bounded_fast(
    hole: np.ndarray,
    uniform: np.ndarray,
    bound: np.ndarray,
    budget: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    run0: float,
    least0: float,
) -> tuple[float, float, float]:
    """:func:`hole_run_bounded`, skipping as :func:`hole_run_fast` does; ``uniform`` is
    :func:`uniform_radius` of the hole mask and the bound together (a block skipped is all
    covered, or all hole of one bound)."""
    dx = bx - ax
    dy = by - ay
    m = max(abs(dx), abs(dy))
    if m < 8.0:
        return hole_run_bounded(hole, bound, budget, ax, ay, bx, by, run0, least0)
    ny, nx = hole.shape
    length = math.hypot(dx, dy)
    run = run0
    least = least0
    excess = run0 - least0 if least0 < math.inf else -math.inf
    t = 0.0
    while t < 1.0:
        x = ax + t * dx
        y = ay + t * dy
        i = math.floor(x)
        j = math.floor(y)
        r = 0
        if 0 <= i < nx and 0 <= j < ny:
            r = int(uniform[j, i]) - 1
        if r >= 2:
            t_next = min(1.0, t + (r - 0.01) / m)
            if hole[j, i] != 0:
                run += (t_next - t) * length
                least = min(least, _hole_bound(bound, i, j, budget))
                excess = max(excess, run - least)
            else:
                run = 0.0
                least = math.inf
        else:
            t_next = min(1.0, t + 2.0 / m)
            e, run, least = hole_run_bounded(
                hole, bound, budget, x, y, ax + t_next * dx, ay + t_next * dy, run, least
            )
            excess = max(excess, e)
        t = t_next
    return excess, run, least
