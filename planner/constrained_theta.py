"""The angle-constrained any-angle search: a best-first search over exact headings that is
complete for its lattice (after LIAN, Yakovlev & Andreychuk, "Any-Angle Pathfinding for
Multiple Agents Based on SIPP Algorithm" / "Grid-Based Angle-Constrained Path Planning",
KI 2015, with the leg lengths of the seed's problem and its storage bound).

Lattice. Vertices are the centres of free cells; the start's and the goal's cells hold the
exact start and goal points instead. An edge joins vertex u to vertex v when
``r_lo <= |v - u| <= r_hi`` (the annulus: ``r_lo`` is the min leg, at least
``MIN_INNER_CELLS``; ``r_hi`` is ``max(r_lo, MIN_OUTER_CELLS) + ANNULUS_WIDTH_CELLS``), every
cell centre in the annulus a candidate (the lattice's resolution), and the segment u-v is
usable (the world's exact test: it touches no blocked cell's closed square). The goal is also
joined from any vertex within ``r_hi`` of it, however near (the last leg is exempt from the
min leg). A lattice route is a chain of edges whose heading changes at each
inner vertex are at most ``max_turn`` and whose contiguous hole stretch (carried exactly
along each edge, reset in covered cells) never exceeds the budget.

State (``_Label``). A label is one way of reaching a vertex: its cell, its exact incoming
heading (the vector from its parent vertex: LIAN's parent-in-the-state), cost g, hole stretch
at the vertex, parent label. Labels are grouped by key = (cell, incoming direction), where a
direction is the primitive integer vector of the edge (edges touching the start or the goal
point, whose directions are not lattice directions, get a key of their own each).

Successors. Every annulus candidate within the turn limit of the incoming heading (any at the
start: its heading is free), whose segment is usable and whose hole stretch stays within the
budget; and the goal when near enough. Each edge is at least the min leg, so the leg ending
at any inner vertex is long enough to turn: the leg so far never binds and is not a label
field (two labels of one key have equally long last legs as far as any constraint can tell).

Limits by place (:mod:`planner.local`, the world's ``turn_limit_deg`` / ``hole_bound_m``).
The turn at a vertex is held to the limit of the vertex's cell (the aircraft turns round the
vertex), where it is below ``max_turn``. A hole stretch is held to the least bound of the
hole cells it crosses, so a label also carries that least bound so far (``LEAST``).

Pruning. A new label is dropped only when a label of the same key has cost <= its cost,
hole stretch <= its stretch and room (least bound less stretch) >= its room (dominance;
without bounds by place every room is infinite and the stretch alone decides); an open label
the new one dominates is dropped.
Labels whose cell has no obstacle-free path to the goal at all (``_distance_field``) are not
made. Open labels leave in order of f = g + h, ties to the larger g, where h is the
16-connected path length to the goal round the obstacles (``_distance_field.distance_to``,
never below the straight line).

What is proved. Future feasibility and cost of a label depend only on its key's vertex and
heading and on its hole stretch and room, monotonically (a smaller stretch with at least as
much room allows every continuation the other allows: a continuation adds f to the stretch,
meets cells of least bound B, and needs stretch + f <= min(least, B)). So a dominated
label's every completion is matched by the dominating label's, and dropping it loses no
lattice route; no label is dropped for any other reason, and the search is finite (per key,
the Pareto set of (g, stretch, room) is finite: cycles only raise g). Hence: if a lattice
route exists, one is found (within the plan's move budget, ``_search_common.move_budget``; a
search that spends it gives up and says so). Not proved: optimality. h over-estimates the
obstacle-free any-angle distance by at most ~2.7 % in open space (the 16-neighbour grid's
worst direction), so the route is expected within about that of the lattice's shortest, not
guaranteed (bench/planner.py measures it against an exhaustive A*); and nothing about routes
off the lattice (vertices off cell centres, legs longer than ``r_hi`` that are not chains of
annulus edges): the benchmark's reference, with a wider annulus, measures that gap.

Off the lattice. When the lattice search closes without a route, nothing is proved about
routes whose waypoints lie between cell centres (on cluttered maps with a tight turn limit
most routes do), so the search runs :mod:`planner.offlattice` (continuous positions, headings
in fine steps) within its share of the budget (``_search_common.off_lattice_budget``, kept
back from the lattice's, which gives up, not the plan, when it has spent the rest); only
when both end without a route does it re-plan on the lattice with one bound lifted at a time
to name the binding constraint. Such an outcome is "no route found", never a proof; the
proofs are the ones before any search: the start's or the goal's cell blocked, no
obstacle-free path joining them (``_unreachable``), or no min leg leaving the start in any
heading (:mod:`planner.enclosure`).

The seed's devices, and why they are gone. Unit-step backtracking with rescinded shortcuts
(the seed's single greedy path) is subsumed: no label is ever closed for good except by
dominance, so a dead end simply leaves the search to the best open label elsewhere
(``dead_ends`` counts such labels: the backtracking that happens). Forced entry and exit
parents at hole boundaries are subsumed by carrying the exact stretch in every label: a leg
across a boundary is measured, not forbidden. The inner open list that explored a hole first
is gone with them.
"""

from __future__ import annotations

import dataclasses
import heapq
import math

import numpy as np
from numba import njit

from . import _search_common as sc
from . import offlattice
from ._distance_field import distance_to, geometry
from ._kernels import hole_run_bounded_fast, hole_run_fast, segment_usable, turn_cos_at
from ._stoppable import run_stoppable
from .enclosure import start_enclosed
from .world import XY, Constraints, RasterWorld, SearchOutcome, grid_endpoints

# The annulus's outer radius is at least this (cells): below 4 cells a ring resolves headings
# more coarsely than 15 deg, and a 20 deg turn limit then leaves nearly no turn to take.
MIN_OUTER_CELLS = 4.0
# ... and its inner radius at least this: legs of one or two cells resolve headings by 27-45
# deg, too coarse to turn within most limits, and multiply the labels of a short min leg.
MIN_INNER_CELLS = 2.0
ANNULUS_WIDTH_CELLS = 1.5


def annulus_radii(constraints: Constraints, world: RasterWorld) -> tuple[float, float]:
    """(r_lo, r_hi) in cells: the shortest and the longest edge of the lattice."""
    r_lo = max(MIN_INNER_CELLS, constraints.min_leg_m / world.cell_m)
    return r_lo, max(r_lo, MIN_OUTER_CELLS) + ANNULUS_WIDTH_CELLS


def annulus_offsets(r_lo: float, r_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, direction ids): cell offsets whose centre-to-centre distance could lie in
    [r_lo, r_hi] when one end is an exact start or goal point (up to sqrt 2 / 2 cell from its
    centre), and the index of each offset's primitive direction among all of them."""
    slack = math.sqrt(2.0)
    n = math.ceil(r_hi + slack)
    r = np.arange(-n, n + 1)
    dx, dy = (a.ravel() for a in np.meshgrid(r, r))
    d = np.hypot(dx, dy)
    keep = (d >= max(0.5, r_lo - slack)) & (d <= r_hi + slack)
    dx, dy = dx[keep], dy[keep]
    order = np.argsort(np.arctan2(dy, dx), kind="stable")
    dx, dy = dx[order], dy[order]
    div = np.gcd(dx, dy)
    prim = np.column_stack([dx // div, dy // div])
    _, dir_id = np.unique(prim, axis=0, return_inverse=True)
    offsets = np.ascontiguousarray(np.column_stack([dx, dy]).astype(np.int64))
    return offsets, np.ascontiguousarray(dir_id.ravel().astype(np.int64))


# The label store (a _Label record a row): int fields, float fields, state.
CELL, PARENT, NEXT = 0, 1, 2  # lab_i columns; NEXT: the next label of the same key
# lab_f columns; (HX, HY): incoming heading, parent to vertex; LEAST: the least bound of the
# hole cells the stretch RUN crossed (inf: none; only with bounds by place)
G, RUN, HX, HY, LEAST = 0, 1, 2, 3, 4
OPEN, CLOSED, DOMINATED = 0, 1, 2  # lab_state


@njit(cache=True, nogil=True)
def _edge(geo, hole, uniform, hole_bound, local_holes, ax, ay, bx, by, run0, least0, budget):
    """(refusal, stretch at b, its least bound): refusal -1 when the segment a-b is usable and
    keeps the hole stretch (``run0`` at a) within ``budget`` (and, ``local_holes``, within
    the least bound of the hole cells it crosses, ``hole_bound``, ``least0`` so far), else
    the REJ_ counter that refused it. ``uniform``: the world's ``hole_bound_uniform``."""
    _, passable, passable_clear, far, far_clear, edges, clearance = geo
    if not segment_usable(passable, passable_clear, far, far_clear, edges, clearance,
                          ax, ay, bx, by):  # fmt: skip
        return sc.REJ_BLOCKED, 0.0, math.inf
    if local_holes:
        excess, run, least = hole_run_bounded_fast(hole, uniform, hole_bound, budget,
                                                   ax, ay, bx, by, run0, least0)  # fmt: skip
        if excess > 0.0:
            return sc.REJ_STORAGE, 0.0, math.inf
        return -1, run, least
    worst, run = hole_run_fast(hole, uniform, ax, ay, bx, by, run0)
    if worst > budget:
        return sc.REJ_STORAGE, 0.0, math.inf
    return -1, run, math.inf


@njit(cache=True, nogil=True)
def _first(head, key):
    """The newest label of ``key``, -1 if none (dict.get would type as an optional)."""
    if key in head:
        return head[key]
    return np.int64(-1)


@njit(cache=True, nogil=True)
def _dominated(head, key, lab_i, lab_f, lab_state, g, run, least):
    """Does a label of ``key`` have cost <= g, stretch <= run and room left in its stretch
    (its least bound less its stretch) >= least - run? (Without bounds by place every least
    is inf: the stretch alone decides.)"""
    m = _first(head, key)
    while m >= 0:
        if (lab_state[m] != DOMINATED and lab_f[m, G] <= g + 1e-9 and lab_f[m, RUN] <= run + 1e-9
                and _room(lab_f[m, LEAST], lab_f[m, RUN]) >= _room(least, run) - 1e-9):  # fmt: skip
            return True
        m = lab_i[m, NEXT]
    return False


@njit(cache=True, nogil=True)
def _room(least, run):
    """What a stretch may still grow by under its least bound (inf: no bound by place)."""
    return math.inf if least == math.inf else least - run


@njit(cache=True, nogil=True)
def _push(heap, head, key, lab_i, lab_f, lab_state, n_lab, cell, parent, g, run, least, hx, hy,
          h):  # fmt: skip
    """Store a label (open labels of ``key`` it dominates are dropped; key -1: the goal, no
    key) and queue it at f = g + h, ties to the larger g. Returns the store's new size."""
    m = _first(head, key) if key >= 0 else np.int64(-1)
    while m >= 0:
        if (lab_state[m] == OPEN and g <= lab_f[m, G] and run <= lab_f[m, RUN]
                and _room(least, run) >= _room(lab_f[m, LEAST], lab_f[m, RUN])):  # fmt: skip
            lab_state[m] = DOMINATED
        m = lab_i[m, NEXT]
    new = np.int64(n_lab)
    lab_i[new, CELL] = cell
    lab_i[new, PARENT] = parent
    lab_i[new, NEXT] = -1
    if key >= 0:
        lab_i[new, NEXT] = _first(head, key)
        head[key] = new
    lab_f[new, G] = g
    lab_f[new, RUN] = run
    lab_f[new, LEAST] = least
    lab_f[new, HX] = hx
    lab_f[new, HY] = hy
    lab_state[new] = OPEN
    heapq.heappush(heap, (g + h, -g, new))
    return n_lab + 1


@njit(cache=True, nogil=True)
def _within_turn(hx, hy, vx, vy, cos_max):
    """Is the heading change from (hx, hy) to (vx, vy) at most the limit? (0, 0): free."""
    hn = math.hypot(hx, hy)
    if hn == 0.0:
        return True
    return hx * vx + hy * vy >= (cos_max - 1e-12) * hn * math.hypot(vx, vy)


@njit(cache=True, nogil=True)
def _search(  # one compiled unit: numba compiles the loop and its helpers together
    geo,
    hole,
    uniform,
    to_goal,
    sx,
    sy,
    gx,
    gy,
    s_cell,
    g_cell,
    max_turn,
    turn_deg,
    local_turns,
    r_lo,
    r_hi,
    budget,
    hole_bound,
    local_holes,
    offsets,
    dir_id,
    store_size,
    max_expansions,
    path,
    rej,
    stop,
):
    """(end, path length, expansions, dead ends, labels stored, closest). Out: ``path`` the
    route's cells, start first; ``rej`` refused edges by constraint. ``local_turns``: the
    turn at a vertex is bounded by its cell's ``turn_deg`` too; ``local_holes``: a hole
    stretch by the least ``hole_bound`` of the hole cells it crosses too
    (:class:`planner.world.RasterWorld`). Only scalars come back
    (see _search_common). Grid units throughout. The label store starts at ``store_size``
    labels and doubles when full. The search gives up (END_CAPPED) after ``max_expansions``
    and stops (END_STOPPED) once ``stop[0]`` is set (see _stoppable); ``closest``: the least
    obstacle-free path length to the goal of an expanded label."""
    vertex = geo[0]
    ny, nx = vertex.shape
    n_off = offsets.shape[0]
    n_dir = 0
    for k in range(n_off):
        n_dir = max(n_dir, dir_id[k] + 1)
    keys_per_cell = n_dir + 2 * n_off  # lattice directions, then edges from/to an exact point
    lab_i = np.empty((store_size, 3), np.int64)
    lab_f = np.empty((store_size, 5))
    lab_state = np.empty(store_size, np.uint8)
    rej[:] = 0
    head = {np.int64(-1): np.int64(-1)}  # key -> the newest label of that key
    heap = [(0.0, 0.0, np.int64(0))]
    heap.pop()
    cos_max = math.cos(max_turn)
    n_lab = _push(heap, head, -1, lab_i, lab_f, lab_state, 0, s_cell, -1, 0.0, 0.0, math.inf,
                  0.0, 0.0,
                  math.hypot(gx - sx, gy - sy))  # fmt: skip
    expansions = 0
    dead_ends = 0
    found = -1
    end = sc.END_EXHAUSTED
    closest = math.inf
    while len(heap) > 0:
        _, _, lab = heapq.heappop(heap)
        if lab_state[lab] != OPEN:
            continue
        c = lab_i[lab, CELL]
        if c == g_cell:
            found = lab
            end = sc.END_FOUND
            break
        halt = sc.halted(stop, expansions, max_expansions)
        if halt >= 0:
            end = halt
            break
        lab_state[lab] = CLOSED
        expansions += 1
        if n_lab + n_off + 1 > lab_state.size:
            lab_i, lab_f, lab_state = sc.grown(lab_i, lab_f, lab_state)
        closest = min(closest, to_goal[c // nx, c % nx])
        cx, cy = sc.cell_pos(c, nx, s_cell, g_cell, sx, sy, gx, gy)
        hx = lab_f[lab, HX]
        hy = lab_f[lab, HY]
        g = lab_f[lab, G]
        run0 = lab_f[lab, RUN]
        least0 = lab_f[lab, LEAST]
        # the limit of the place: the turn at this vertex (the aircraft turns round it)
        cos_here = turn_cos_at(turn_deg, cx, cy, max_turn, cos_max) if local_turns else cos_max
        usable = 0
        # the goal from any vertex near enough (the last leg is exempt from the min leg);
        # the annulus candidates after it, the goal's cell among them skipped
        for k in range(-1, n_off):
            if k < 0:
                n = g_cell
                key = np.int64(-1)
            else:
                jx = c % nx + offsets[k, 0]
                jy = c // nx + offsets[k, 1]
                if jx < 0 or jy < 0 or jx >= nx or jy >= ny or vertex[jy, jx] == 0:
                    continue
                n = jy * nx + jx
                if n == g_cell or to_goal[jy, jx] == np.inf:
                    continue  # the goal: taken first, at any distance; inf: cut off from it
                exact = c in (s_cell, g_cell) or n == s_cell
                key = n * keys_per_cell + (n_dir + (k if c == s_cell else n_off + k) if exact
                                           else dir_id[k])  # fmt: skip
            qx, qy = sc.cell_pos(n, nx, s_cell, g_cell, sx, sy, gx, gy)
            vx = qx - cx
            vy = qy - cy
            d = math.hypot(vx, vy)
            if d > r_hi or (k >= 0 and d < r_lo) or d == 0.0:
                continue
            if not _within_turn(hx, hy, vx, vy, cos_here):
                rej[sc.REJ_TURN] += 1
                continue
            if key >= 0 and _dominated(head, key, lab_i, lab_f, lab_state, g + d, 0.0,
                                       math.inf):  # fmt: skip
                continue  # dominated even with no stretch at all: the edge cannot help
            why, run, least = _edge(geo, hole, uniform, hole_bound, local_holes, cx, cy, qx, qy,
                                    run0, least0, budget)  # fmt: skip
            if why >= 0:
                rej[why] += 1
                continue
            usable += 1
            if key >= 0 and _dominated(head, key, lab_i, lab_f, lab_state, g + d, run, least):
                continue
            h = 0.0 if k < 0 else max(math.hypot(gx - qx, gy - qy), to_goal[n // nx, n % nx])
            n_lab = _push(heap, head, key, lab_i, lab_f, lab_state, n_lab, n, lab, g + d, run,
                          least, vx, vy, h)  # fmt: skip
        if usable == 0:
            dead_ends += 1

    n_path = 0
    if found >= 0:
        st = found
        while st >= 0:
            n_path += 1
            st = lab_i[st, PARENT]
        if n_path > path.size:
            return sc.END_CAPPED, 0, expansions, dead_ends, n_lab, closest
        st = found
        i = n_path - 1
        while st >= 0:
            path[i] = lab_i[st, CELL]
            i -= 1
            st = lab_i[st, PARENT]
    return end, n_path, expansions, dead_ends, n_lab, closest


def search(
    world: RasterWorld,
    start_m: XY,
    goal_m: XY,
    constraints: Constraints,
    *,
    relax: bool = True,
    max_moves: int | None = None,
    off_lattice: bool = True,
) -> SearchOutcome:
    """Plan from ``start_m`` to ``goal_m`` (metres) on ``world`` under ``constraints``.

    On failure, ``relax`` re-plans with one bound lifted at a time to name the constraint
    that closed the search (at most two more searches). All of them together give up after
    ``max_moves`` (None: the world's ``move_budget``); an expansion is one move a candidate
    successor (the annulus's cells and the goal).
    """
    if max_moves is None:
        max_moves = sc.move_budget(world)
    (sx, sy), (gx, gy), s_cell, g_cell = grid_endpoints(world, start_m, goal_m)
    to_goal = distance_to(world, goal_m)
    why = _unreachable(world, s_cell, g_cell, to_goal)
    if why is not None:
        return SearchOutcome(False, np.empty((0, 2)), 0, reason=why, proved=True)
    r_lo, r_hi = annulus_radii(constraints, world)
    offsets, dir_id = annulus_offsets(r_lo, r_hi)
    per = len(offsets) + 1
    n_free = int(np.count_nonzero(world.vertex_u8))
    rej = np.zeros(sc.N_REJ, np.int64)
    path = np.empty(n_free + 2, np.int64)
    # the off-lattice search's share is kept back: a lattice that would spend the whole
    # budget (a tight turn limit on a cluttered map) must not leave it nothing
    reserve = min(sc.off_lattice_budget(world), max_moves // 2) if off_lattice else 0
    end, n_path, expansions, dead_ends, _, closest = run_stoppable(
        _search,
        geometry(world),
        world.hole_u8,
        world.hole_bound_uniform,
        to_goal,
        sx,
        sy,
        gx,
        gy,
        s_cell,
        g_cell,
        math.radians(constraints.max_turn_deg) + 1e-12,
        world.turn_limit_grid,
        world.local_turns,
        r_lo - 1e-9,
        r_hi,
        sc.budget_grid(world, constraints.max_hole_run_m),
        world.hole_bound_cells,
        world.local_holes,
        offsets,
        dir_id,
        max(4096, 2 * n_free),
        (max_moves - reserve) // per,
        path,
        rej,
    )
    moves = expansions * per
    if end == sc.END_FOUND:
        nx = world.shape[1]
        pts = np.array(
            [sc.cell_pos(int(c), nx, s_cell, g_cell, sx, sy, gx, gy) for c in path[:n_path]]
        )
        pts_m = sc.path_to_metres(world, pts, start_m, goal_m)
        return SearchOutcome(True, pts_m, expansions, backtracks=dead_ends, moves=moves)
    lattice = (
        f"the cell-centre lattice (legs {r_lo * world.cell_m:.1f}-{r_hi * world.cell_m:.1f} m"
        f" between cell centres)"
    )
    capped = end == sc.END_CAPPED
    spent = f"on {lattice}, " + sc.gave_up_reason(max_moves, expansions, closest * world.cell_m)
    if capped and not off_lattice:
        return _no_route(expansions, dead_ends, spent, moves, gave_up=True)
    if not capped and start_enclosed(world, start_m, goal_m, constraints.min_leg_m):
        why = (
            f"the start is enclosed: every straight leg of {constraints.min_leg_m:g} m (the min"
            " leg) from it touches a blocked cell (the corridor's edge) or a no-fly zone,"
            " whatever its heading, and so does the leg straight to the goal"
        )
        return SearchOutcome(
            False, np.empty((0, 2)), expansions, reason=why, proved=True, moves=moves
        )
    if not off_lattice:
        return _no_route(expansions, dead_ends, f"{sc.closed_by(rej)}; searched {lattice}", moves)
    # the lattice closed (or spent all but the reserve): routes between its vertices are not
    # ruled out, so search off it, within its own share of the budget (the rest is the
    # diagnosis's and the next world's)
    share = min(max_moves - moves, sc.off_lattice_budget(world))
    off = offlattice.search(world, start_m, goal_m, constraints, to_goal, share)
    moves += off.moves
    expansions += off.expansions
    if off.found:
        return SearchOutcome(
            True, off.waypoints_m, expansions, backtracks=dead_ends, moves=moves, off_lattice=True
        )
    if capped:  # nothing is left to name the binding constraint with
        why = f"{spent}; {off.reason}"
        return _no_route(expansions, dead_ends, why, moves, gave_up=True, off_lattice=True)
    # the budget ran out only if the search itself spent it (the diagnosis's share aside)
    gave_up = off.gave_up and moves >= max_moves
    if relax:
        why, diagnosis = _binding_constraint(world, start_m, goal_m, constraints, max_moves - moves)
        moves += diagnosis
    else:
        why = sc.closed_by(rej)
    why = f"{why}; searched {lattice} and {off.reason}; routes off these are not ruled out"
    return _no_route(expansions, dead_ends, why, moves, gave_up=gave_up, off_lattice=True)


def _no_route(
    expansions: int, dead_ends: int, reason: str, moves: int, **flags: bool
) -> SearchOutcome:
    """A search outcome without a route (``flags``: gave_up, off_lattice)."""
    return SearchOutcome(
        False,
        np.empty((0, 2)),
        expansions,
        backtracks=dead_ends,
        reason=reason,
        moves=moves,
        **flags,
    )


def _unreachable(world: RasterWorld, s_cell: int, g_cell: int, to_goal: np.ndarray) -> str | None:
    """A one-line reason when no obstacle-free path joins start and goal, else None."""
    vertex = world.vertex_u8.ravel()
    for cell, which in ((s_cell, "start"), (g_cell, "goal")):
        if not vertex[cell]:
            return (
                f"the {which}'s cell is blocked (outside the corridor band or too near a "
                "no-fly zone)"
            )
    if not np.isfinite(to_goal.ravel()[s_cell]):
        return (
            "the goal is unreachable: no path through the corridor avoids the no-fly zones "
            "(corridor edges and no-fly zones separate start and goal)"
        )
    return None


def _binding_constraint(
    world: RasterWorld, start_m: XY, goal_m: XY, constraints: Constraints, max_moves: int
) -> tuple[str, int]:
    """(which constraint binds, moves spent finding out): re-plan on the lattice with one
    bound lifted at a time, within ``max_moves`` in all."""
    spent = 0

    def solvable(c: Constraints, w: RasterWorld = world) -> bool | None:
        """Does a route exist without the lifted bound? None: the budget ran out first."""
        nonlocal spent
        out = search(
            w,
            start_m,
            goal_m,
            c,
            relax=False,
            max_moves=max(0, max_moves - spent),
            off_lattice=False,
        )
        spent += out.moves
        return None if out.gave_up else out.found

    turn, leg, budget = constraints.max_turn_deg, constraints.min_leg_m, constraints.max_hole_run_m
    here = " (less where a local limit holds)"
    if not math.isinf(budget) or world.local_holes:
        # the storage bound lifted everywhere: the route's and the local ones alike
        without_storage = solvable(
            Constraints(turn, leg, math.inf), dataclasses.replace(world, hole_bound_m=None)
        )
        if without_storage is None:
            return _undiagnosed("storage"), spent
        if without_storage:
            return (
                f"the storage constraint binds: no route found keeps every coverage-hole "
                f"stretch <= {budget:.0f} m (d_zero less a raster margin)"
                f"{here if world.local_holes else ''}; one was found without it"
            ), spent
    if leg > 0:
        without_leg = solvable(Constraints(turn, 0.0, budget))
        if without_leg is None:
            return _undiagnosed("min-leg"), spent
        if without_leg:
            return (
                f"the min-leg constraint binds: no route found keeps every leg that ends "
                f"in a turn >= {leg:g} m (one was found without that bound)"
            ), spent
    return (
        f"the turn constraint binds: no route found keeps every turn <= {turn:g} deg"
        f"{here if world.local_turns else ''} with legs >= {leg:g} m inside the free cells"
    ), spent


def _undiagnosed(bound: str) -> str:
    return (
        "no route found meets every constraint; which one binds is unknown: "
        f"the expansion budget ran out re-planning without the {bound} bound"
    )
