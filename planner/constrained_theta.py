"""The seed's angle-constrained Theta* (seed report, "Angle-Constrained Theta*" and
"Degenerate Cases during Constrained Expansion").

Basic Theta* (Nash et al., "Theta*: Any-Angle Path Planning on Grids", JAIR 2010) with:

- grandparent check: the shortcut parent(c) -> n is taken only if the heading change at
  parent(c), between grandparent->parent and parent->n, is within ``max_turn``;
- parent check: otherwise fall back to the A* step c -> n, if the turn at c is within limit;
- min-leg check, on non-collinear steps only: a leg that now ends in a turn must be at least
  ``min_leg`` long (the seed's Theorem: grandparent, parent, current are never collinear,
  so only the newest leg needs checking);
- unit-step backtracking: a node none of whose neighbours can be reached is a dead end; the
  shortcut that led to it is rescinded (blocked for good) and the neighbour that took part in
  the triangle inequality (the node whose expansion produced it) is reopened, so it can try
  the detour through itself;
- coverage holes: a path entering a hole switches the search to an inner open list seeded
  with the entry node, which explores the hole exhaustively before any node outside it; the
  exits it finds are merged into the main open list afterwards. Entry and exit nodes are
  forced parents: no shortcut joins nodes on different sides of a hole boundary. The hole
  stretch is carried along exactly (the length inside hole cells of every leg, reset in
  covered cells) and a move that would make it longer than ``max_hole_run`` is refused.

Where the seed is ambiguous, and what this module does:

1. One parent per cell. The seed keeps Theta*'s single parent per cell; with a turn limit
   that closes a cell reached at the wrong heading and makes the search fail in narrow
   places, which the seed answers with backtracking described only for one greedy path. Here
   the closed list is keyed by (cell, heading sector) with ``HEADING_BINS`` sectors, so a
   cell may hold one parent per incoming heading sector, and both the shortcut (path 2) and
   the A* step (path 1) are kept when they land in different sectors (the seed tries path 1
   only when path 2 fails). A straight run of A* steps carries its total length (``leg``),
   so the min-leg check sees the whole straight leg, not its last cell.
2. "Backtrack to the neighbour that took part in the triangle inequality": read as the node
   whose expansion generated the dead end (Theta*'s A* predecessor). A node is reopened at
   most ``MAX_REOPEN`` times so the search terminates.
3. The seed's distance-based rollback inside holes ("go back the distance to the nearest
   boundary") is subsumed by 2 and by refusing a move as soon as the stretch would exceed
   the bound; it is not implemented separately.
4. "Exhaustive" inner exploration: every node inside the hole reachable from the entry within
   the storage bound is expanded (closed list rules as usual), in f-order.
5. The rescinded segments are (parent node, cell) pairs; a rescinded shortcut is never
   retried, the A* step through the reopened node still is.
6. Ring steps. Path 1 steps go to the 8 neighbours, 45 deg apart: with a turn limit under
   22.5 deg a node whose incoming heading lies between grid directions has no legal path-1
   step, and the search cannot turn there (measured: 5 of 12 Milan strips solved with 16
   sectors and no ring). A node whose straight leg is already ``min_leg`` long also steps to
   the cells on a ring one min-leg out (at least 4 cells) within the turn limit, i.e. it
   turns by any angle the ring resolves.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from . import _search_common as sc
from ._kernels import (
    NEIGHBOURS,
    STRAIGHT_RAD,
    heading_bin,
    hole_run,
    hole_run_fast,
    segment_clear,
    segment_clear_fast,
    turn_rad,
)
from .world import XY, Constraints, RasterWorld, SearchOutcome, grid_endpoints

MAX_REOPEN = 3
HEADING_BINS = 16
MAX_EXPANSIONS = 20_000_000  # a bound on the run time, far above any corridor's cell count


@njit(cache=True)
def _h(flat, nx, s_cell, g_cell, sx, sy, gx, gy):
    x, y = sc.cell_pos(flat, nx, s_cell, g_cell, sx, sy, gx, gy)
    return math.hypot(gx - x, gy - y)


@njit(cache=True)
def _search(  # one loop, kept together so numba compiles it as one unit
    free,
    hole,
    clear,
    uniform,
    sx,
    sy,
    gx,
    gy,
    s_cell,
    g_cell,
    max_turn,
    min_leg,
    budget,
    ring,
    parent,
    rej,
):
    # parent, rej (out): the search tree (-1: root or unreached), the rejection counters;
    # only scalars come back (see _search_common)
    n_bins = HEADING_BINS
    ny, nx = free.shape
    hole_flat = hole.ravel()
    cid, flat_of = sc.compact_ids(free)
    n_cells = flat_of.size
    n_states = n_cells * n_bins
    if parent.size != n_states or rej.size != sc.N_REJ:
        raise ValueError("parent must hold one entry a state, rej one a rejection counter")
    parent[:] = -1
    rej[:] = 0
    g = np.full(n_states, np.inf)
    local = np.full(n_states, -1, np.int64)
    run = np.zeros(n_states)
    leg = np.zeros(n_states)  # length of the straight leg ending at the state
    closed = np.zeros(n_states, np.uint8)
    reopened = np.zeros(n_states, np.uint8)
    rescinded = {np.int64(-1)}

    start = np.int64(cid[s_cell]) * n_bins
    g[start] = 0.0
    main = [(0.0, np.int64(0))]
    main.pop()
    inner = [(0.0, np.int64(0))]
    inner.pop()
    exits = [np.int64(0)]
    exits.pop()
    heapq.heappush(main, (_h(s_cell, nx, s_cell, g_cell, sx, sy, gx, gy), np.int64(start)))
    in_inner = False
    expansions = 0
    backtracks = 0
    found = -1
    end = sc.END_EXHAUSTED

    while True:
        if in_inner:
            if len(inner) == 0:
                for e in exits:
                    if closed[e] == 0:
                        fe = g[e] + _h(flat_of[e // n_bins], nx, s_cell, g_cell, sx, sy, gx, gy)
                        heapq.heappush(main, (fe, e))
                exits.clear()
                in_inner = False
                continue
            f, s = heapq.heappop(inner)
        else:
            if len(main) == 0:
                break
            f, s = heapq.heappop(main)
        if closed[s] != 0:
            continue
        c_flat = flat_of[s // n_bins]
        hs = _h(c_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
        if f > g[s] + hs + 1e-9:
            continue  # a stale entry: s was reached more cheaply since
        p = parent[s]
        if in_inner and hole_flat[c_flat] == 0:
            exits.append(s)  # an exit of the hole: it waits for the main open list
            continue
        if c_flat == g_cell:
            found = s
            end = sc.END_FOUND
            break
        if (
            not in_inner
            and hole_flat[c_flat] != 0
            and p >= 0
            and hole_flat[flat_of[p // n_bins]] == 0
        ):
            in_inner = True  # s entered a hole: explore it from this entry alone
            heapq.heappush(inner, (f, s))
            continue
        closed[s] = 1
        expansions += 1
        if expansions > MAX_EXPANSIONS:
            end = sc.END_CAPPED
            break

        cx, cy = sc.cell_pos(c_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
        ix = c_flat % nx
        iy = c_flat // nx
        has_p = p >= 0
        px = py = 0.0
        p_flat = -1
        if has_p:
            p_flat = flat_of[p // n_bins]
            px, py = sc.cell_pos(p_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
        heap = inner if in_inner else main
        n_valid = 0
        for k in range(8):
            jx = ix + NEIGHBOURS[k, 0]
            jy = iy + NEIGHBOURS[k, 1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                rej[sc.REJ_BLOCKED] += 1
                continue
            n_flat = jy * nx + jx
            cn = cid[n_flat]
            if cn < 0:
                rej[sc.REJ_BLOCKED] += 1
                continue
            qx, qy = sc.cell_pos(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
            any_ok = False
            # path 1: the A* step c -> n, with the turn at c (tried first: when c lies on the
            # parent's line the two are the same leg, and c as parent keeps more turns open)
            why = -1
            straight1 = True
            if has_p:
                tr = turn_rad(px, py, cx, cy, qx, qy)
                straight1 = tr <= STRAIGHT_RAD
                if tr > max_turn:
                    why = sc.REJ_TURN
                elif not straight1 and leg[s] < min_leg:
                    why = sc.REJ_LEG
            if why < 0 and not segment_clear(free, cx, cy, qx, qy):
                why = sc.REJ_BLOCKED
            if why < 0:
                worst, run_end = hole_run(hole, cx, cy, qx, qy, run[s])
                if worst > budget:
                    why = sc.REJ_STORAGE
                else:
                    any_ok = True
                    t = cn * n_bins + heading_bin(cx, cy, qx, qy, n_bins)
                    if closed[t] == 0:
                        d = math.hypot(qx - cx, qy - cy)
                        gn = g[s] + d
                        if gn < g[t] - 1e-12:
                            g[t] = gn
                            parent[t] = s
                            local[t] = s
                            run[t] = run_end
                            leg[t] = leg[s] + d if straight1 else d
                            hn = _h(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
                            heapq.heappush(heap, (gn + hn, t))
            # path 2: the shortcut p -> n, if the turn at p (from its own parent) allows it;
            # not when path 1 took the same straight leg, and never across a hole boundary
            # (entry and exit nodes of a hole are forced parents)
            ok2 = (
                has_p
                and p_flat != n_flat
                and not (why < 0 and straight1)
                and hole_flat[p_flat] == hole_flat[c_flat]
                and hole_flat[c_flat] == hole_flat[n_flat]
                and (p * n_cells + cn) not in rescinded
            )
            straight2 = True
            pp = parent[p] if has_p else -1
            if ok2 and pp >= 0:
                bx, by = sc.cell_pos(flat_of[pp // n_bins], nx, s_cell, g_cell, sx, sy, gx, gy)
                tr = turn_rad(bx, by, px, py, qx, qy)
                straight2 = tr <= STRAIGHT_RAD
                ok2 = tr <= max_turn and (straight2 or leg[p] >= min_leg)
            if ok2:
                ok2 = segment_clear_fast(free, clear, px, py, qx, qy)
            if ok2:
                worst, run_end = hole_run_fast(hole, uniform, px, py, qx, qy, run[p])
                ok2 = worst <= budget
            if ok2:
                any_ok = True
                t = cn * n_bins + heading_bin(px, py, qx, qy, n_bins)
                if closed[t] == 0:
                    d = math.hypot(qx - px, qy - py)
                    gn = g[p] + d
                    if gn < g[t] - 1e-12:
                        g[t] = gn
                        parent[t] = p
                        local[t] = s
                        run[t] = run_end
                        leg[t] = leg[p] + d if straight2 else d
                        hn = _h(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
                        heapq.heappush(heap, (gn + hn, t))
            if why >= 0 and not any_ok:
                rej[why] += 1
            if not any_ok:
                continue
            n_valid += 1
        # ring steps (ambiguity 6): turn at c by any angle the ring resolves, not only toward
        # the 8 grid directions
        if has_p and c_flat != s_cell and (leg[s] >= min_leg or min_leg <= 0.0):
            h_in = math.atan2(cy - py, cx - px)
            for k in range(ring.shape[0]):
                jx = ix + ring[k, 0]
                jy = iy + ring[k, 1]
                if jx < 0 or jy < 0 or jx >= nx or jy >= ny:
                    continue
                n_flat = jy * nx + jx
                cn = cid[n_flat]
                if cn < 0:
                    continue
                qx, qy = sc.cell_pos(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
                dh = math.atan2(qy - cy, qx - cx) - h_in
                dh = abs((dh + math.pi) % (2.0 * math.pi) - math.pi)
                if dh > max_turn or dh <= STRAIGHT_RAD:
                    continue
                t = cn * n_bins + heading_bin(cx, cy, qx, qy, n_bins)
                if closed[t] != 0:
                    continue
                d = math.hypot(qx - cx, qy - cy)
                gn = g[s] + d
                if gn >= g[t] - 1e-12:
                    continue
                if not segment_clear_fast(free, clear, cx, cy, qx, qy):
                    continue
                worst, run_end = hole_run_fast(hole, uniform, cx, cy, qx, qy, run[s])
                if worst > budget:
                    continue
                n_valid += 1
                g[t] = gn
                parent[t] = s
                local[t] = s
                run[t] = run_end
                leg[t] = d
                hn = _h(n_flat, nx, s_cell, g_cell, sx, sy, gx, gy)
                heapq.heappush(heap, (gn + hn, t))
        if n_valid == 0 and has_p:
            # a dead end: rescind the shortcut that led here, retry through the A* neighbour
            backtracks += 1
            rescinded.add(p * n_cells + s // n_bins)
            lo = local[s]
            if lo >= 0 and lo != p and reopened[lo] < MAX_REOPEN:
                reopened[lo] += 1
                closed[lo] = 0
                flo = flat_of[lo // n_bins]
                heapq.heappush(heap, (g[lo] + _h(flo, nx, s_cell, g_cell, sx, sy, gx, gy), lo))

    return end, found, expansions, backtracks


def ring_radius_cells(constraints: Constraints, world: RasterWorld) -> int:
    """Ring steps reach one min-leg out (at least 4 cells, for an angular step <= 14 deg)."""
    return int(min(32, max(4, math.ceil(constraints.min_leg_m / world.cell_m - 1e-9))))


def ring_offsets(radius: int) -> np.ndarray:
    """Cell offsets at distance in [radius, radius + 1) (empty for radius 0)."""
    if radius <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    r = np.arange(-radius - 1, radius + 2)
    dx, dy = np.meshgrid(r, r)
    d = np.hypot(dx, dy)
    keep = (d >= radius) & (d < radius + 1)
    return np.ascontiguousarray(np.column_stack([dx[keep], dy[keep]]).astype(np.int64))


def search(
    world: RasterWorld,
    start_m: XY,
    goal_m: XY,
    constraints: Constraints,
    *,
    relax: bool = True,
) -> SearchOutcome:
    """Plan from ``start_m`` to ``goal_m`` (metres) on ``world`` under ``constraints``.

    On failure, ``relax`` re-plans with one bound lifted at a time to name the constraint
    that closed the search (at most two more searches).
    """
    (sx, sy), (gx, gy), s_cell, g_cell = grid_endpoints(world, start_m, goal_m)
    why = sc.unreachable_reason(world, s_cell, g_cell)
    if why is not None:
        return SearchOutcome(False, np.empty((0, 2)), 0, reason=why)
    parent = sc.parent_buffer(world.free_u8, HEADING_BINS)
    rej = np.zeros(sc.N_REJ, np.int64)
    end, found, expansions, backtracks = _search(
        world.free_u8,
        world.hole_u8,
        world.clearance,
        world.hole_uniform,
        sx,
        sy,
        gx,
        gy,
        s_cell,
        g_cell,
        math.radians(constraints.max_turn_deg) + 1e-12,
        constraints.min_leg_m / world.cell_m - 1e-9,
        sc.budget_grid(world, constraints.max_hole_run_m),
        ring_offsets(ring_radius_cells(constraints, world)),
        parent,
        rej,
    )
    if end == sc.END_FOUND:
        pts = sc.route_points(
            world.free_u8, parent, found, HEADING_BINS, s_cell, g_cell, sx, sy, gx, gy
        )
        if len(pts) == 1:  # start and goal share a cell
            pts = np.array([[sx, sy], [gx, gy]])
        pts_m = sc.path_to_metres(world, pts, start_m, goal_m)
        return SearchOutcome(True, pts_m, expansions, backtracks=backtracks)
    lead = "expansion cap reached; " if end == sc.END_CAPPED else ""
    if end == sc.END_EXHAUSTED and relax:
        why = _binding_constraint(world, start_m, goal_m, constraints)
    else:
        why = sc.closed_by(rej)
    return SearchOutcome(
        False,
        np.empty((0, 2)),
        expansions,
        backtracks=backtracks,
        reason=f"{lead}{why} (search closed after {expansions} expansions)",
    )


def _binding_constraint(
    world: RasterWorld, start_m: XY, goal_m: XY, constraints: Constraints
) -> str:
    """Which constraint closed the search: re-plan with one bound lifted at a time."""

    def solvable(c: Constraints) -> bool:
        return search(world, start_m, goal_m, c, relax=False).found

    turn, leg, budget = constraints.max_turn_deg, constraints.min_leg_m, constraints.max_hole_run_m
    if not math.isinf(budget) and solvable(Constraints(turn, leg, math.inf)):
        return (
            f"the storage constraint closed the search: no route keeps every coverage-hole "
            f"stretch <= {budget:.0f} m (d_zero less a raster margin); one exists without it"
        )
    if leg > 0 and solvable(Constraints(turn, 0.0, budget)):
        return (
            f"the min-leg constraint closed the search: no route keeps every leg that ends in "
            f"a turn >= {leg:g} m (one exists without that bound)"
        )
    return (
        f"the turn constraint closed the search: no route keeps every turn <= {turn:g} deg "
        f"with legs >= {leg:g} m inside the free cells"
    )
