"""The seed's brute-force baseline (seed report, "Algorithm for Brute Force Path Planning").

Iterate: plan with basic Theta* (obstacles only), walk the route from start to goal checking
the constraints in the seed's priority order, storage > turn > leg, and at the first waypoint
that fails, block cells there and re-plan. The number of Theta* runs is ``iterations``.

Where the seed is ambiguous, and what this module does:

1. Storage failure: the seed blocks "the entire line segment up to the node of failure in the
   coverage hole". Here: the cells of the in-hole stretch of the failing leg, from where the
   stretch passes ``d_zero`` to the end of the leg inside the hole, are blocked (blocking all
   of it would also cut off routes that skirt the hole through its first cells).
2. Turn or leg failure at waypoint t2 (t1 before it, t3 after): the seed first backtracks
   from t2 toward t1 "one step at a time" looking for a point from which t3 can be reached
   within the constraints, and splices it in (read here as: the first point b on t1-t2, one
   cell apart, with t3 in sight and the turn at b within the limit replaces t2; checking
   then resumes on the whole route, storage first). When no such b exists the seed blocks
   the nodes between t2 and t1; here t2's cell and the last 2 min-legs of the leg into it
   are blocked, and Theta* re-plans from scratch (in place of the restored open list).
3. The start and goal cells are never blocked, nor a cell whose blocking would cut the start
   from the goal (the seed's blocking would then end the search); when nothing is left to
   block, or after
   ``max_iterations`` runs, the search gives up with the last failure as the reason.
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from . import theta
from ._kernels import STRAIGHT_RAD, turn_rad
from ._search_common import grid_reachable, move_budget
from .world import XY, Constraints, RasterWorld, SearchOutcome

DEFAULT_MAX_ITERATIONS = 200
MAX_REPAIRS = 100  # local detours tried on one Theta* route before re-planning


class Failure(Enum):
    """The constraint a route fails first, in the seed's priority order."""

    STORAGE = "storage"
    TURN = "turn"
    MIN_LEG = "min-leg"


def _turn_at(pts: NDArray[np.float64], i: int) -> float:
    """Heading change at inner waypoint ``i``, radians in [0, pi]."""
    (ax, ay), (bx, by), (cx, cy) = pts[i - 1], pts[i], pts[i + 1]
    return turn_rad(ax, ay, bx, by, cx, cy)


def _cells_along(world: RasterWorld, a_m: XY, b_m: XY, n: int) -> list[tuple[int, int]]:
    ts = np.linspace(0.0, 1.0, n)
    pts = np.outer(1 - ts, a_m) + np.outer(ts, b_m)
    return sorted({world.cell_of(x, y) for x, y in pts})


def first_failure(
    world: RasterWorld, pts: NDArray[np.float64], constraints: Constraints
) -> tuple[Failure, int, list[tuple[int, int]]] | None:
    """(constraint, waypoint index, cells to block) of the first failure by priority, or None.

    The turn at a waypoint is held to the limit of its cell and a hole stretch to the least
    bound of the hole cells it crosses (the world's limits by place,
    :class:`planner.world.RasterWorld`)."""
    # storage first: the leg whose hole stretch passes the bound
    run = 0.0
    least = math.inf
    for i in range(len(pts) - 1):
        if world.local_holes:
            excess, end, least = world.hole_excess_m(
                tuple(pts[i]), tuple(pts[i + 1]), constraints.max_hole_run_m, run, least
            )
            worst, _ = world.hole_run_m(tuple(pts[i]), tuple(pts[i + 1]), run)
            failed = excess > 0
            bound_m = worst - max(excess, 0.0)  # where the excess peaks, roughly
        else:
            worst, end = world.hole_run_m(tuple(pts[i]), tuple(pts[i + 1]), run)
            failed = worst > constraints.max_hole_run_m
            bound_m = constraints.max_hole_run_m
        if failed:
            a = np.asarray(pts[i])
            b = np.asarray(pts[i + 1])
            length = float(np.hypot(*(b - a)))
            # where along the leg the stretch reaches the bound
            frac = max(0.0, min(1.0, (bound_m - run) / max(length, 1e-9)))
            frac = max(0.0, frac - 1e-6)
            cut = tuple(a + frac * (b - a))
            n = max(2, int(length / world.cell_m * 2) + 2)
            cells = [
                c
                for c in _cells_along(world, cut, tuple(b), n)
                if world.is_free(*c) and world.hole[c[1], c[0]]
            ]
            return Failure.STORAGE, i + 1, cells
        run = end
    for i in range(1, len(pts) - 1):
        limit_deg = world.turn_limit_at_deg(*pts[i], constraints.max_turn_deg)
        if _turn_at(pts, i) > math.radians(limit_deg) + 1e-9:
            return Failure.TURN, i, [world.cell_of(*pts[i])]
    for i in range(1, len(pts) - 1):
        leg = float(np.hypot(*(pts[i] - pts[i - 1])))
        if _turn_at(pts, i) > STRAIGHT_RAD and leg < constraints.min_leg_m - 1e-9:
            return Failure.MIN_LEG, i, [world.cell_of(*pts[i])]
    return None


def _local_repair(
    world: RasterWorld, pts: NDArray[np.float64], i: int, constraints: Constraints
) -> NDArray[np.float64] | None:
    """The seed's local detour for a turn or leg failure at t2 = pts[i] (t1 before, t3 after).

    Step back from t2 toward t1 one cell at a time; the first point b from which t3 is in
    sight, with the turn at b within the limit and the leg t1-b long enough, replaces t2.
    """
    if i + 1 >= len(pts):
        return None
    t1, t2, t3 = pts[i - 1], pts[i], pts[i + 1]
    leg = float(np.hypot(*(t2 - t1)))
    before = pts[i - 2] if i >= 2 else None
    k = 1
    while k * world.cell_m < leg:
        b = t2 + (t1 - t2) * (k * world.cell_m / leg)
        k += 1
        if float(np.hypot(*(b - t1))) < constraints.min_leg_m and before is not None:
            break  # t1 turns, so the leg t1-b must keep min_leg
        max_turn = math.radians(world.turn_limit_at_deg(*b, constraints.max_turn_deg))
        if turn_rad(t1[0], t1[1], b[0], b[1], t3[0], t3[1]) > max_turn + 1e-9:
            continue
        if not world.segment_clear(tuple(b), tuple(t3)):
            continue
        return np.vstack([pts[:i], b, pts[i + 1 :]])
    return None


def _keeping_connected(
    world: RasterWorld,
    free: NDArray[np.bool_],
    cells: list[tuple[int, int]],
    start_m: XY,
    goal_m: XY,
) -> list[tuple[int, int]]:
    """The cells of ``cells`` that can be blocked, in order, without cutting start from goal."""
    nx = world.shape[1]
    s_ix, s_iy = world.cell_of(*start_m)
    g_ix, g_iy = world.cell_of(*goal_m)
    trial = free.astype(np.uint8)
    kept = []
    for ix, iy in cells:
        trial[iy, ix] = 0
        if grid_reachable(trial, s_iy * nx + s_ix, g_iy * nx + g_ix):
            kept.append((ix, iy))
        else:
            trial[iy, ix] = 1
    return kept


def search(
    world: RasterWorld,
    start_m: XY,
    goal_m: XY,
    constraints: Constraints,
    *,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    max_moves: int | None = None,
) -> SearchOutcome:
    """Theta*, check, block, re-plan, until a route meets ``constraints``; all the Theta* runs
    together give up after ``max_moves`` (None: the world's ``move_budget``)."""
    if max_moves is None:
        max_moves = move_budget(world)
    free = world.free.copy()
    keep = {world.cell_of(*start_m), world.cell_of(*goal_m)}
    expansions = 0
    moves = 0
    last = "no failure"
    for iteration in range(1, max_iterations + 1):
        w = world.with_free(free)
        out = theta.search(w, start_m, goal_m, max_moves=max_moves - moves)
        expansions += out.expansions
        moves += out.moves
        if out.gave_up:
            reason = (
                f"{out.reason} (in Theta* run {iteration}, {expansions} expansions over all"
                f" runs; last failure: {last})"
            )
            return SearchOutcome(
                False,
                np.empty((0, 2)),
                expansions,
                iteration,
                reason=reason,
                gave_up=True,
                moves=moves,
            )
        if not out.found:
            reason = out.reason if iteration == 1 else f"after blocking for {last}: {out.reason}"
            return SearchOutcome(
                False,
                np.empty((0, 2)),
                expansions,
                iteration,
                reason=reason,
                moves=moves,
                proved=iteration == 1 and out.proved,  # later runs had cells blocked
            )
        pts = out.waypoints_m
        for _ in range(MAX_REPAIRS):
            failure = first_failure(w, pts, constraints)
            if failure is None:
                return SearchOutcome(True, pts, expansions, iteration, moves=moves)
            kind, index, cells = failure
            last = f"the {kind.value} constraint at waypoint {index}"
            repaired = (
                None if kind is Failure.STORAGE else _local_repair(w, pts, index, constraints)
            )
            if repaired is None:
                break
            pts = repaired
        if kind is not Failure.STORAGE:
            # no local detour: block the failing vertex and the end of the leg into it
            t1, t2 = pts[index - 1], pts[index]
            back = min(float(np.hypot(*(t2 - t1))), 2 * constraints.min_leg_m + 2 * w.cell_m)
            unit = (t1 - t2) / max(float(np.hypot(*(t1 - t2))), 1e-9)
            tail = tuple(t2 + back * unit)
            n = max(2, int(back / w.cell_m * 2) + 2)
            cells = [world.cell_of(*pts[index]), *_cells_along(w, tuple(t2), tail, n)]
        cells = [c for c in cells if c not in keep and free[c[1], c[0]]]
        cells = _keeping_connected(world, free, cells, start_m, goal_m)
        if not cells:
            return SearchOutcome(
                False,
                np.empty((0, 2)),
                expansions,
                iteration,
                reason=f"{last} fails and blocking more cells there would cut start from goal",
                moves=moves,
            )
        for ix, iy in cells:
            free[iy, ix] = False
    return SearchOutcome(
        False,
        np.empty((0, 2)),
        expansions,
        max_iterations,
        reason=f"gave up after {max_iterations} iterations; last failure: {last}",
        moves=moves,
    )
