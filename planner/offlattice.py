"""The off-lattice angle-constrained search: waypoints anywhere, headings in fine steps.

Why. The lattice search (:mod:`planner.constrained_theta`) puts every waypoint on a cell
centre. With a 20 deg turn limit and 5-cell legs few headings join two cell centres, so on a
cluttered map it closes with no route where routes exist between the centres. This search is
run when the lattice's closes without a route (``constrained_theta.search`` calls it); it sees
the world only through :mod:`planner.world` (the exact segment test and the hole stretch).

State. An exact position (grid units, continuous), a heading index ``h`` (heading
``h * step``, ``step`` a divisor of 360 between 1.5 and 2.5 deg, :func:`heading_step_deg`;
the start has none: its first leg may take any), cost g, hole stretch, parent.

Successors. From a state with heading h: every heading h + k, 0 < |k| * step within the
turn limit (``k_max``), with a leg of the min leg (or MIN_LEG_CELLS, :func:`shortest_leg_cells`);
and straight on, one LEG_STEP_CELLS step (so a leg is the min leg plus any number of steps,
and every state has a leg of at least the min leg behind it, ready to turn). A successor's
segment must be usable (``_kernels.segment_usable``: passable cells only, no zone within
the clearance) and keep the hole stretch within its budget. And the goal itself, from any
state whose exact heading to it is within the limit and whose segment to it is usable (the
last leg is exempt from the min leg). Every inner vertex thus turns by at most
``k_max * step`` and ends a leg of at least the min leg: a route from this search keeps
every rule by construction (and ``planner.verify`` checks it independently).

Limits by place (:mod:`planner.local`, the world's ``turn_limit_deg`` / ``hole_bound_m``).
At a vertex whose cell has a smaller turn limit, turns take at most as many heading steps as
fit in it (and the goal's exact heading is held to it); a hole stretch is held to the least
bound of the hole cells it crosses (a state carries that least bound so far). The shortcuts
keep both.

Duplicates. Two states are one when their positions fall in one POSITION_BIN_CELLS square
and their headings are equal: the first with a lower (g, stretch) and at least as much room
under its least hole bound is kept, a later one that it dominates is dropped. Open states
leave in order of f = g + w h, ties to the larger g, h the obstacle-aware 16-connected
distance to the goal (``_distance_field``) and w = HEURISTIC_WEIGHT a little above 1
(weighted A*, Pohl 1970: the route is found in a fraction of the expansions, at a cost of a
few per cent of length; bench/planner.py measures it).

Shortcuts (:func:`shortcut`). A fine-heading chain zig-zags round its heading grid; the route
is then shortened as Theta* would, by replacing a run of waypoints with one straight leg,
and by pulling each waypoint toward the middle of its neighbours, wherever every rule
(segment usable, turn limit, min leg, hole stretch over the whole route) still holds on the
new route.

What is proved. A route returned keeps every rule (above). Nothing is proved when it ends
without one: the binning drops states that differ from a kept one by less than a bin, and
legs and headings are quantised, so a route needing a position or heading between the steps
can be missed. The search is "margin-complete" in practice only, measured, not proved: a
route that keeps every rule with a margin (turns <= max_turn - 0.5 deg, legs >= min_leg +
0.1 m, 5 cm from every blocked cell) was found wherever one was planted in clutter
(tests/test_planner_offlattice.py), and on bench/planner.py's random512 windows this search
finds a route wherever a finer, unweighted run of it does. So an empty outcome is "no route
found", never "no feasible route".
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from . import _search_common as sc
from ._distance_field import geometry
from ._kernels import (
    STRAIGHT_RAD,
    hole_run_bounded_fast,
    hole_run_fast,
    segment_usable,
    turn_cos_at,
    turn_limit_at,
    turn_rad,
)
from ._stoppable import run_stoppable
from .world import XY, Constraints, RasterWorld, SearchOutcome, simplify_collinear

# Heading steps tried (deg, each divides 360); the one that lets the largest turn within the
# limit is taken (ties: the coarser, fewer successors).
HEADING_STEPS_DEG = (2.5, 2.4, 2.25, 2.0, 1.8, 1.6, 1.5)
# Turns on the heading grid stay this far inside the limit (floating error, never a breach).
TURN_MARGIN_DEG = 1e-3
# States whose positions share a square this wide (cells) and whose headings are equal are one.
POSITION_BIN_CELLS = 0.75
# Legs: from max(min leg, MIN_LEG_CELLS) to twice that (at least + 2 cells), in these steps.
MIN_LEG_CELLS = 1.0
LEG_STEP_CELLS = 0.75
# f = g + HEURISTIC_WEIGHT * h: a weighted best-first search (Pohl 1970)
HEURISTIC_WEIGHT = 1.2
# Shortening rounds (each: skip what can be skipped, pull each waypoint toward its
# neighbours' middle by the first of these fractions that keeps the rules).
SHORTCUT_ROUNDS = 4
PULL_FRACTIONS = (1.0, 0.5, 0.25, 0.1)
# Labels the store starts with (it doubles when full).
STORE_SIZE = 1 << 16
MAX_PATH = 1 << 20


def heading_step_deg(max_turn_deg: float) -> tuple[float, int]:
    """(step, k_max): the heading grid's step (deg, a divisor of 360) and the most steps a
    turn may take, maximising the largest turn ``k_max * step`` within the limit."""
    best = (-1.0, 0.0, 0)
    for step in HEADING_STEPS_DEG:
        k = max(1, math.floor((max_turn_deg - TURN_MARGIN_DEG) / step))
        k = min(k, round(180.0 / step))
        if k * step > max_turn_deg:  # a limit below the smallest step: no turn at all
            k = 0
        if k * step > best[0] + 1e-9:
            best = (k * step, step, k)
    return best[1], best[2]


def shortest_leg_cells(constraints: Constraints, world: RasterWorld) -> float:
    """The leg a turn takes (grid units): the min leg, at least MIN_LEG_CELLS."""
    return max(MIN_LEG_CELLS, constraints.min_leg_m / world.cell_m + 1e-9)


@njit(cache=True, nogil=True)
def _hole_kept(hole, uniform, local, budget, ax, ay, bx, by, run0, least0):
    """(kept, stretch at b, its least bound): does the segment a-b keep the hole stretch
    (``run0`` at a) within ``budget``, and (``local``'s flag) within the least bound of the
    hole cells it crosses (``least0`` so far)? ``uniform``: the world's
    ``hole_bound_uniform``."""
    _, _, hole_bound, local_holes = local
    if local_holes:
        excess, run, least = hole_run_bounded_fast(hole, uniform, hole_bound, budget,
                                                   ax, ay, bx, by, run0, least0)  # fmt: skip
        return excess <= 0.0, run, least
    worst, run = hole_run_fast(hole, uniform, ax, ay, bx, by, run0)
    return worst <= budget, run, math.inf


@njit(cache=True, nogil=True)
def _room(least, run):
    """What a stretch may still grow by under its least bound (inf: no bound by place)."""
    return math.inf if least == math.inf else least - run


@njit(cache=True, nogil=True)
def _k_at(local, x, y, max_turn, k_max, step_deg):
    """The most heading steps a turn at (x, y) may take: ``k_max``, or fewer where a
    smaller local limit holds (``local``: the world's per-cell limits and their flags)."""
    turn_deg, local_turns, _, _ = local
    if not local_turns:
        return k_max
    lim = turn_limit_at(turn_deg, x, y, max_turn)
    if lim >= max_turn:
        return k_max
    return min(k_max, max(0, math.floor((math.degrees(lim) - TURN_MARGIN_DEG) / step_deg)))


# lab_f columns; LEAST: the least bound of the hole cells the stretch RUN crossed (inf: none)
X, Y, G, RUN, LEAST = 0, 1, 2, 3, 4
HEAD, PARENT = 0, 1  # lab_i columns; HEAD -1: the start (no heading), -2: the goal
OPEN, CLOSED, DOMINATED = 0, 1, 2


@njit(cache=True, nogil=True)
def _h(to_goal, vertex, x, y, gx, gy):
    """f's estimate from (x, y): the 16-connected distance of its cell, never below the
    straight line; -1 when the cell is a vertex cell with no path to the goal at all."""
    ny, nx = to_goal.shape
    i = min(max(math.floor(x), 0), nx - 1)
    j = min(max(math.floor(y), 0), ny - 1)
    d = math.hypot(gx - x, gy - y)
    t = to_goal[j, i]
    if t == np.inf:
        return -1.0 if vertex[j, i] != 0 else d
    return max(d, t)


@njit(cache=True, nogil=True)
def _search(
    geo,
    hole,
    uniform,
    to_goal,
    sx,
    sy,
    gx,
    gy,
    n_head,
    k_max,
    max_turn,
    cos_max,
    local,
    leg_lo,
    step_len,
    bin_cells,
    weight,
    budget,
    max_moves,
    path,
    stop,
):
    """(end, path length, expansions, moves, closest). Out: ``path`` (n x 2) the route's
    vertices, start first. Grid units. ``local``: (turn_deg, local_turns, hole_bound,
    local_holes), the world's limits by place (:class:`planner.world.RasterWorld`). Ends
    END_CAPPED once ``max_moves`` successors were examined, END_STOPPED once ``stop[0]`` is
    set; ``closest``: the least distance to the goal of an expanded state's cell
    (16-connected)."""
    vertex, passable, passable_clear, far, far_clear, edges, clearance = geo
    ny, nx = vertex.shape
    nbx = int(nx / bin_cells) + 2
    cos_t = np.empty(n_head)
    sin_t = np.empty(n_head)
    for h in range(n_head):
        a = 2.0 * math.pi * h / n_head
        cos_t[h] = math.cos(a)
        sin_t[h] = math.sin(a)
    has_holes = budget < np.inf or local[3]
    step_deg = 360.0 / n_head
    turn_deg, local_turns, _, _ = local
    lab_i = np.empty((STORE_SIZE, 2), np.int64)
    lab_f = np.empty((STORE_SIZE, 5))
    lab_state = np.empty(STORE_SIZE, np.uint8)
    best = {np.int64(-1): np.int64(-1)}  # key -> the label kept for it
    heap = [(0.0, 0.0, np.int64(0))]
    heap.pop()
    lab_i[0, HEAD] = -1
    lab_i[0, PARENT] = -1
    lab_f[0, X] = sx
    lab_f[0, Y] = sy
    lab_f[0, G] = 0.0
    lab_f[0, RUN] = 0.0
    lab_f[0, LEAST] = math.inf
    lab_state[0] = OPEN
    n_lab = 1
    heapq.heappush(heap, (math.hypot(gx - sx, gy - sy), 0.0, np.int64(0)))
    expansions = 0
    moves = 0
    end = sc.END_EXHAUSTED
    found = -1
    closest = math.inf
    while len(heap) > 0:
        _, _, lab = heapq.heappop(heap)
        if lab_state[lab] != OPEN:
            continue
        if lab_i[lab, HEAD] == -2:
            found = lab
            end = sc.END_FOUND
            break
        halt = sc.halted(stop, moves, max_moves)
        if halt >= 0:
            end = halt
            break
        lab_state[lab] = CLOSED
        expansions += 1
        if n_lab + n_head + 2 > lab_state.size:
            lab_i, lab_f, lab_state = sc.grown(lab_i, lab_f, lab_state)
        x = lab_f[lab, X]
        y = lab_f[lab, Y]
        g = lab_f[lab, G]
        run0 = lab_f[lab, RUN]
        least0 = lab_f[lab, LEAST]
        h0 = lab_i[lab, HEAD]
        closest = min(closest, max(0.0, _h(to_goal, vertex, x, y, gx, gy)))
        # the limit of the place: the turn at this vertex (the aircraft turns round it)
        cos_here = cos_max
        k_here = k_max
        if local_turns and h0 >= 0:
            cos_here = turn_cos_at(turn_deg, x, y, max_turn, cos_max)
            k_here = _k_at(local, x, y, max_turn, k_max, step_deg)
        # the goal, when its exact heading is within the limit
        vx = gx - x
        vy = gy - y
        d = math.hypot(vx, vy)
        moves += 1
        if d > 0.0:
            ok = h0 < 0 or vx * cos_t[h0] + vy * sin_t[h0] >= (cos_here - 1e-12) * d
            if ok and segment_usable(passable, passable_clear, far, far_clear, edges, clearance,
                                     x, y, gx, gy):  # fmt: skip
                kept, run, least = _hole_kept(hole, uniform, local, budget, x, y, gx, gy, run0,
                                              least0)  # fmt: skip
                if kept:
                    lab_i[n_lab, HEAD] = -2
                    lab_i[n_lab, PARENT] = lab
                    lab_f[n_lab, X] = gx
                    lab_f[n_lab, Y] = gy
                    lab_f[n_lab, G] = g + d
                    lab_f[n_lab, RUN] = run
                    lab_f[n_lab, LEAST] = least
                    lab_state[n_lab] = OPEN
                    heapq.heappush(heap, (g + d, -(g + d), np.int64(n_lab)))
                    n_lab += 1
        lo = -k_here
        hi = k_here
        if h0 < 0:
            lo = 0
            hi = n_head - 1
        for k in range(lo, hi + 1):
            hn = (h0 + k) % n_head if h0 >= 0 else k
            ux = cos_t[hn]
            uy = sin_t[hn]
            # a turn takes the shortest leg; straight on, one step more of the leg so far
            leg = step_len if (h0 >= 0 and k == 0) else leg_lo
            qx = x + leg * ux
            qy = y + leg * uy
            moves += 1
            if not (0.0 <= qx < nx and 0.0 <= qy < ny) or not segment_usable(
                passable, passable_clear, far, far_clear, edges, clearance, x, y, qx, qy
            ):
                continue
            run = 0.0
            least = math.inf
            if has_holes:
                kept, run, least = _hole_kept(hole, uniform, local, budget, x, y, qx, qy, run0,
                                              least0)  # fmt: skip
                if not kept:
                    continue
            hq = _h(to_goal, vertex, qx, qy, gx, gy)
            if hq < 0.0:
                continue  # its cell has no path to the goal at all
            gq = g + leg
            key = (
                np.int64(int(qy / bin_cells)) * nbx + np.int64(int(qx / bin_cells))
            ) * n_head + hn
            if key in best:
                o = best[key]
                room_o = _room(lab_f[o, LEAST], lab_f[o, RUN])
                room = _room(least, run)
                if (lab_f[o, G] <= gq + 1e-9 and lab_f[o, RUN] <= run + 1e-9
                        and room_o >= room - 1e-9):  # fmt: skip
                    continue
                if (lab_state[o] == OPEN and gq <= lab_f[o, G] and run <= lab_f[o, RUN]
                        and room >= room_o):  # fmt: skip
                    lab_state[o] = DOMINATED
            lab_i[n_lab, HEAD] = hn
            lab_i[n_lab, PARENT] = lab
            lab_f[n_lab, X] = qx
            lab_f[n_lab, Y] = qy
            lab_f[n_lab, G] = gq
            lab_f[n_lab, RUN] = run
            lab_f[n_lab, LEAST] = least
            lab_state[n_lab] = OPEN
            best[key] = np.int64(n_lab)
            heapq.heappush(heap, (gq + weight * hq, -gq, np.int64(n_lab)))
            n_lab += 1

    n_path = 0
    if found >= 0:
        st = found
        while st >= 0:
            n_path += 1
            st = lab_i[st, PARENT]
        if n_path > path.shape[0]:
            return sc.END_CAPPED, 0, expansions, moves, closest
        st = found
        i = n_path - 1
        while st >= 0:
            path[i, 0] = lab_f[st, X]
            path[i, 1] = lab_f[st, Y]
            i -= 1
            st = lab_i[st, PARENT]
    return end, n_path, expansions, moves, closest


def search(
    world: RasterWorld,
    start_m: XY,
    goal_m: XY,
    constraints: Constraints,
    to_goal: NDArray[np.float64],
    max_moves: int,
    *,
    weight: float = HEURISTIC_WEIGHT,
    bin_cells: float = POSITION_BIN_CELLS,
    leg_step_cells: float = LEG_STEP_CELLS,
) -> SearchOutcome:
    """The off-lattice search from ``start_m`` to ``goal_m`` (metres); ``to_goal`` the
    heuristic field (``_distance_field.distance_to`` of the goal); gives up after
    ``max_moves`` successors. ``reason`` names what was searched. ``weight``, ``bin_cells``
    and ``leg_step_cells``: f's weight on h, the duplicate square, the legs' step (a finer,
    slower search for bench/planner.py's reference)."""
    step, k_max = heading_step_deg(constraints.max_turn_deg)
    sx, sy = world.to_grid(*start_m)
    gx, gy = world.to_grid(*goal_m)
    path = np.empty((MAX_PATH, 2))
    end, n_path, expansions, moves, closest = run_stoppable(
        _search,
        geometry(world),
        world.hole_u8,
        world.hole_bound_uniform,
        to_goal,
        sx,
        sy,
        gx,
        gy,
        round(360.0 / step),
        k_max,
        math.radians(constraints.max_turn_deg),
        math.cos(math.radians(constraints.max_turn_deg)),
        _local(world),
        shortest_leg_cells(constraints, world),
        leg_step_cells,
        bin_cells,
        weight,
        sc.budget_grid(world, constraints.max_hole_run_m),
        # an expansion examines at most n_head + 1 successors past the check: never more
        # than the share
        max(0, max_moves - round(360.0 / step) - 1),
        path,
    )
    what = searched(world, constraints, bin_cells, leg_step_cells)
    if end == sc.END_FOUND:
        pts = world.to_metres(path[:n_path, 0], path[:n_path, 1])
        pts[0] = start_m
        pts[-1] = goal_m
        pts = shortcut(world, simplify_collinear(pts), constraints)
        return SearchOutcome(True, pts, expansions, moves=moves)
    if end == sc.END_CAPPED:
        return SearchOutcome(
            False,
            np.empty((0, 2)),
            expansions,
            reason=f"{what} gave up after its share of {max_moves / 1e6:.3g} M moves, "
            f"the nearest {closest * world.cell_m / 1000:.2f} km from the goal",
            gave_up=True,
            moves=moves,
        )
    return SearchOutcome(
        False,
        np.empty((0, 2)),
        expansions,
        reason=f"{what} closed after {expansions} expansions",
        moves=moves,
    )


def searched(
    world: RasterWorld,
    constraints: Constraints,
    bin_cells: float = POSITION_BIN_CELLS,
    leg_step_cells: float = LEG_STEP_CELLS,
) -> str:
    """What this search covers, for a reason that says what was (and was not) ruled out."""
    step, k_max = heading_step_deg(constraints.max_turn_deg)
    shortest_m = shortest_leg_cells(constraints, world) * world.cell_m
    return (
        f"the off-lattice search (headings in {step:g} deg steps, turns up to "
        f"{k_max * step:g} deg, legs from {shortest_m:.1f} m in "
        f"{leg_step_cells * world.cell_m:g} m steps, positions told apart at "
        f"{bin_cells * world.cell_m:g} m)"
    )


@njit(cache=True)
def _rules_hold(geo, hole, uniform, local, pts, lo, hi, max_turn, min_leg, budget):
    """Do waypoints lo..hi-1 of ``pts`` (grid units) keep every rule the search keeps:
    usable segments, turns within ``max_turn`` (rad; less at a vertex where a smaller local
    limit holds, ``local``), legs that end in a turn at least ``min_leg``, and (``budget``
    finite, or local hole bounds) the hole stretch over the whole route within its bound?"""
    _, passable, passable_clear, far, far_clear, edges, clearance = geo
    turn_deg, local_turns, _, local_holes = local
    for i in range(lo, hi - 1):
        ax, ay, bx, by = pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1]
        if not segment_usable(passable, passable_clear, far, far_clear, edges, clearance,
                              ax, ay, bx, by):  # fmt: skip
            return False
        if i + 2 < hi:
            turn = turn_rad(ax, ay, bx, by, pts[i + 2, 0], pts[i + 2, 1])
            limit = turn_limit_at(turn_deg, bx, by, max_turn) if local_turns else max_turn
            if turn > limit:
                return False
            if turn > STRAIGHT_RAD and math.hypot(bx - ax, by - ay) < min_leg - 1e-9:
                return False
    if budget < np.inf or local_holes:
        run = 0.0
        least = math.inf
        for i in range(pts.shape[0] - 1):
            kept, run, least = _hole_kept(hole, uniform, local, budget, pts[i, 0], pts[i, 1],
                                          pts[i + 1, 0], pts[i + 1, 1], run, least)  # fmt: skip
            if not kept:
                return False
    return True


@njit(cache=True)
def _skipped(geo, hole, uniform, local, pts, max_turn, min_leg, budget):
    """Runs of waypoints replaced by one straight leg where every rule still holds: from
    each waypoint the farthest such leg (as Theta* takes one)."""
    i = 0
    while i < pts.shape[0] - 2:
        for j in range(pts.shape[0] - 1, i + 1, -1):
            trial = np.concatenate((pts[: i + 1], pts[j:]))
            lo = max(0, i - 1)
            hi = min(trial.shape[0], i + 3)
            if _rules_hold(geo, hole, uniform, local, trial, lo, hi, max_turn, min_leg, budget):
                pts = trial
                break
        i += 1
    return pts


@njit(cache=True)
def _pulled(geo, hole, uniform, local, pts, max_turn, min_leg, budget, fractions):
    """Each inner waypoint moved toward the middle of its neighbours where every rule still
    holds (the sum of its two legs is convex in its position, least at the middle)."""
    trial = pts.copy()
    for i in range(1, pts.shape[0] - 1):
        mx = 0.5 * (pts[i - 1, 0] + pts[i + 1, 0])
        my = 0.5 * (pts[i - 1, 1] + pts[i + 1, 1])
        for frac in fractions:
            trial[i, 0] = pts[i, 0] + frac * (mx - pts[i, 0])
            trial[i, 1] = pts[i, 1] + frac * (my - pts[i, 1])
            lo = max(0, i - 2)
            hi = min(pts.shape[0], i + 3)
            if _rules_hold(geo, hole, uniform, local, trial, lo, hi, max_turn, min_leg, budget):
                pts[i, 0] = trial[i, 0]
                pts[i, 1] = trial[i, 1]
                break
            trial[i, 0] = pts[i, 0]
            trial[i, 1] = pts[i, 1]
    return pts


def _local(world: RasterWorld) -> tuple:
    """The world's limits by place, as the kernels take them."""
    return (world.turn_limit_grid, world.local_turns, world.hole_bound_cells, world.local_holes)


def _rule_args(world: RasterWorld, constraints: Constraints) -> tuple:
    return (
        geometry(world),
        world.hole_u8,
        world.hole_bound_uniform,
        _local(world),
    ), (
        math.radians(constraints.max_turn_deg) + 1e-12,
        constraints.min_leg_m / world.cell_m,
        sc.budget_grid(world, constraints.max_hole_run_m),
    )


def route_ok(world: RasterWorld, pts: NDArray[np.float64], constraints: Constraints) -> bool:
    """Does the route (grid units) keep every rule the searches keep: usable segments, turns
    within the limit, legs that end in a turn at least the min leg, hole stretch within the
    budget?"""
    arrays, limits = _rule_args(world, constraints)
    p = np.ascontiguousarray(pts, dtype=np.float64)
    return bool(_rules_hold(*arrays, p, 0, len(p), *limits))


def shortcut(
    world: RasterWorld, pts_m: NDArray[np.float64], constraints: Constraints
) -> NDArray[np.float64]:
    """The route (metres), shortened while the whole route keeps every rule
    (:func:`route_ok`): runs of waypoints replaced by one straight leg (from each waypoint
    the farthest such shortcut, as Theta* takes one), and each inner waypoint pulled toward
    the middle of its neighbours (which never lengthens the route), until neither helps."""
    arrays, limits = _rule_args(world, constraints)
    gx, gy = world.to_grid(pts_m[:, 0], pts_m[:, 1])
    pts = np.ascontiguousarray(np.column_stack([gx, gy]))
    fractions = np.array(PULL_FRACTIONS)
    for _ in range(SHORTCUT_ROUNDS):
        before = _length(pts)
        pts = _skipped(*arrays, pts, *limits)
        pts = _pulled(*arrays, pts, *limits, fractions)
        pts = np.ascontiguousarray(simplify_collinear(pts))
        if _length(pts) > before - 1e-6:
            break
    out = world.to_metres(pts[:, 0], pts[:, 1])
    out[0] = pts_m[0]
    out[-1] = pts_m[-1]
    return simplify_collinear(out)


def _length(pts: NDArray[np.float64]) -> float:
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
