"""The planner benchmark on public MovingAI maps (seed report, "Performance Benchmarking"),
against a reference search and the any-angle optimum.

Sets (3 m cells, turn limit 20 deg, min leg 15 m, the strict no-touch rule): 30 strips of
650 x 105 cells of Milan_1_1024 (an OpenStreetMap street map), start and goal >= 1500 m
apart and connected on the grid (and the strips among them whose straight line is blocked);
30 windows of 500 x 105 cells of random512-20-0 (20 % random obstacles), start and goal
>= 400 cells apart in one 4-connected free component. Per algorithm: routes the independent
grid verifier accepts, out of the tasks the reference finds a route for; invalid routes
returned; tasks said to be infeasible; length against the reference's; median and longest
time.

The reference finds routes; it proves nothing where it finds none. It is the lattice
reference (``_reference``: an exhaustive A* over (cell centre, exact heading) with every leg
from the min leg to REFERENCE_REACH times the planner's inner radius, so its lattice holds
the planner's, and its route is the lattice's shortest) and, where that has no route, the
off-lattice search run finer and unweighted (``REFERENCE_OFF``: states binned at half a cell,
legs in half-cell steps, f = g + h, its own budget), its route checked by the verifier. On
the random windows every route is also measured against the any-angle optimum
(``_any_angle_optimum``, Anya-style: the shortest path that ignores the turn and leg limits,
on the visibility graph of the obstacles' convex corners; a lower bound on every valid
route's length). Also: success against other turn and leg limits, two coverage holes on the
way, and the bundled scenarios' plan time and length.

    python bench/planner.py [--maps DIR] [--strips 30] [--out bench/results/planner.md]

Maps: ``--maps``, else $FITL_BENCHMARKS, else ../shared/benchmarks/movingai from the repo root.
Times are single-core wall times on a shared machine; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

# Run as a script, this file's folder heads sys.path and its name would shadow the package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from planner import bruteforce, constrained_theta, offlattice, theta  # noqa: E402
from planner._distance_field import distance_to  # noqa: E402
from planner._kernels import segment_clear  # noqa: E402
from planner._search_common import grid_reachable  # noqa: E402
from planner.movingai import read_map, strip_world  # noqa: E402
from planner.verify import verify_grid_route  # noqa: E402
from planner.world import Constraints, RasterWorld  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CELL_M = 3.0
CONSTRAINTS = Constraints(max_turn_deg=20.0, min_leg_m=15.0)
# The reference's longest leg, in min legs: its lattice holds every leg of the planner's.
REFERENCE_REACH = 1.5
REFERENCE_MAX_POPS = 30_000_000
# The off-lattice reference: finer and unweighted, with its own budget (moves).
REFERENCE_OFF = {"weight": 1.0, "bin_cells": 0.5, "leg_step_cells": 0.5}
REFERENCE_OFF_MOVES = 40_000_000
# The any-angle optimum's longest visibility edge, in cells (the goal is tried from any
# distance): on these windows a longer one shortened no optimum by more than 0.1 m.
OPTIMUM_REACH_CELLS = 30.0


@njit(cache=True)
def _reference(free, sx, sy, gx, gy, offsets, prim, dirs, cos_max, r_lo, r_hi, max_pops):
    """Exhaustive A* over (cell centre, exact incoming direction): every leg from r_lo to r_hi
    cells (all cell centres in that annulus), any turn up to the limit, exact line of sight
    (closed squares); the straight-line heuristic is consistent, so the first goal taken out
    is the shortest. Returns (shortest length in cells or inf, pops, capped)."""
    ny, nx = free.shape
    n_off = offsets.shape[0]
    s = int(sy) * nx + int(sx)
    goal = int(gy) * nx + int(gx)
    n_keys = 0
    for k in range(n_off):
        n_keys = max(n_keys, prim[k] + 2)  # a slot per primitive direction, then "no heading"
    best = np.full(nx * ny * n_keys, np.inf)
    best[np.int64(s) * n_keys + n_keys - 1] = 0.0
    heap = [(math.hypot(gx - sx, gy - sy), 0.0, np.int64(s) * n_keys + n_keys - 1)]
    pops = 0
    while len(heap) > 0:
        _, d, key = heapq.heappop(heap)
        if d > best[key]:
            continue
        c = key // n_keys
        slot = key % n_keys
        if c == goal:
            return d, pops, False
        pops += 1
        if pops > max_pops:
            return np.inf, pops, True
        cx = c % nx + 0.5
        cy = c // nx + 0.5
        hx = hy = 0.0
        if slot < n_keys - 1:
            hx = float(dirs[slot, 0])
            hy = float(dirs[slot, 1])
        for k in range(n_off):
            jx = c % nx + offsets[k, 0]
            jy = c // nx + offsets[k, 1]
            if jx < 0 or jy < 0 or jx >= nx or jy >= ny or free[jy, jx] == 0:
                continue
            n = jy * nx + jx
            vx = float(offsets[k, 0])
            vy = float(offsets[k, 1])
            ln = math.hypot(vx, vy)
            if ln < r_lo and n != goal:
                continue
            hn = math.hypot(hx, hy)
            if hn > 0 and hx * vx + hy * vy < (cos_max - 1e-12) * hn * ln:
                continue
            nkey = np.int64(n) * n_keys + prim[k]
            nd = d + ln
            if best[nkey] <= nd:
                continue
            if not segment_clear(free, cx, cy, cx + vx, cy + vy):
                continue
            best[nkey] = nd
            f = nd + math.hypot(gx - (cx + vx), gy - (cy + vy))
            heapq.heappush(heap, (f, nd, nkey))
    return np.inf, pops, False


def lattice_reference_m(case: Case, constraints: Constraints = CONSTRAINTS) -> tuple[float, bool]:
    """(the lattice reference's shortest route length in metres or inf, whether it hit its
    cap)."""
    r_lo = max(1.0, constraints.min_leg_m / CELL_M)
    r_hi = REFERENCE_REACH * max(r_lo, 4.0)
    n = math.ceil(r_hi)
    r = np.arange(-n, n + 1)
    dx, dy = (a.ravel() for a in np.meshgrid(r, r))
    d = np.hypot(dx, dy)
    keep = (d > 0) & (d <= r_hi)  # short legs too: the last leg (into the goal) is exempt
    dx, dy = dx[keep], dy[keep]
    div = np.gcd(dx, dy)
    dirs, prim = np.unique(np.column_stack([dx // div, dy // div]), axis=0, return_inverse=True)
    offsets = np.ascontiguousarray(np.column_stack([dx, dy]).astype(np.int64))
    length, _, capped = _reference(
        case.world.free_u8,
        case.start[0] / CELL_M,
        case.start[1] / CELL_M,
        case.goal[0] / CELL_M,
        case.goal[1] / CELL_M,
        offsets,
        np.ascontiguousarray(prim.ravel().astype(np.int64)),
        np.ascontiguousarray(dirs.astype(np.int64)),
        math.cos(math.radians(constraints.max_turn_deg)),
        r_lo - 1e-9,
        r_hi,
        REFERENCE_MAX_POPS,
    )
    return length * CELL_M, bool(capped)


@dataclass(frozen=True)
class Reference:
    """What the reference found: the route's length (inf: none found, nothing proved), and
    which of its searches found it ("lattice", "off-lattice" or "")."""

    length_m: float
    by: str
    capped: bool
    time_s: float

    @property
    def found(self) -> bool:
        return math.isfinite(self.length_m)


def reference(case: Case, constraints: Constraints = CONSTRAINTS) -> Reference:
    """The lattice reference, and where it has no route the finer off-lattice search."""
    t0 = time.perf_counter()
    length, capped = lattice_reference_m(case, constraints)
    if math.isfinite(length):
        return Reference(length, "lattice", capped, time.perf_counter() - t0)
    w = case.world
    out = offlattice.search(
        w,
        case.start,
        case.goal,
        constraints,
        distance_to(w, case.goal),
        REFERENCE_OFF_MOVES,
        **REFERENCE_OFF,
    )
    dt = time.perf_counter() - t0
    if out.found and not verify_grid_route(
        w.free, w.cell_m, w.origin_m, out.waypoints_m, constraints.max_turn_deg,
        constraints.min_leg_m,
    ):  # fmt: skip
        return Reference(out.length_m, "off-lattice", capped, dt)
    return Reference(math.inf, "", capped or out.gave_up, dt)


@njit(cache=True)
def _cell_free(free, i, j):
    ny, nx = free.shape
    return 0 <= i < nx and 0 <= j < ny and free[j, i] != 0


@njit(cache=True)
def _diagonal_pinch(free, x, y):
    """Is grid vertex (x, y) where two blocked cells meet diagonally between two free ones?"""
    b00 = not _cell_free(free, x - 1, y - 1)
    b10 = not _cell_free(free, x, y - 1)
    b01 = not _cell_free(free, x - 1, y)
    b11 = not _cell_free(free, x, y)
    return b00 == b11 and b10 == b01 and b00 != b10


@njit(cache=True)
def _closure_clear(free, ax, ay, bx, by):
    """Is a-b a limit of valid segments: it crosses no blocked cell's interior, runs along
    no edge between two blocked cells, and squeezes through no diagonal pinch? (Touching a
    blocked cell from free space is allowed: the optimum is the infimum of valid routes.)
    The segment is cut where it crosses the grid lines; each piece lies in one cell's
    interior or along one edge, tested at its middle."""
    dx = bx - ax
    dy = by - ay
    sx = 1 if dx > 1e-12 else (-1 if dx < -1e-12 else 0)
    sy = 1 if dy > 1e-12 else (-1 if dy < -1e-12 else 0)
    kx = math.floor(ax) + 1 if sx > 0 else math.ceil(ax) - 1
    ky = math.floor(ay) + 1 if sy > 0 else math.ceil(ay) - 1
    t0 = 0.0
    while True:
        tx = (kx - ax) / dx if sx != 0 else np.inf
        ty = (ky - ay) / dy if sy != 0 else np.inf
        t1 = min(tx, ty, 1.0)
        if t1 - t0 > 1e-12:
            tm = 0.5 * (t0 + t1)
            mx = ax + tm * dx
            my = ay + tm * dy
            rx = round(mx)
            ry = round(my)
            if abs(mx - rx) < 1e-9:  # along a vertical edge: one side must be free
                j = math.floor(my)
                if not (_cell_free(free, rx - 1, j) or _cell_free(free, rx, j)):
                    return False
            elif abs(my - ry) < 1e-9:
                i = math.floor(mx)
                if not (_cell_free(free, i, ry - 1) or _cell_free(free, i, ry)):
                    return False
            elif not _cell_free(free, math.floor(mx), math.floor(my)):
                return False
        if t1 >= 1.0:
            return True
        if abs(tx - ty) < 1e-12 and _diagonal_pinch(free, kx, ky):
            return False
        if tx <= ty:
            kx += sx
        if ty <= tx:
            ky += sy
        t0 = t1


@njit(cache=True)
def _any_angle_optimum(free, sx, sy, gx, gy, reach):
    """The shortest obstacle-avoiding path length (cells) from s to g, ignoring turn and leg
    limits: A* on the visibility graph of the convex corners (grid vertices with exactly one
    blocked cell of four: the only places a taut path bends), edges up to ``reach`` cells,
    the goal from any distance (``_closure_clear``). Euclidean h: the first goal taken out is
    the graph's shortest."""
    ny, nx = free.shape
    node = np.full((ny + 1, nx + 1), -1, np.int64)
    n_nodes = 0
    for y in range(ny + 1):
        for x in range(nx + 1):
            n = 0
            for i, j in ((x - 1, y - 1), (x, y - 1), (x - 1, y), (x, y)):
                n += not _cell_free(free, i, j)
            if n == 1:
                node[y, x] = n_nodes
                n_nodes += 1
    px = np.empty(n_nodes + 2)
    py = np.empty(n_nodes + 2)
    for y in range(ny + 1):
        for x in range(nx + 1):
            if node[y, x] >= 0:
                px[node[y, x]] = x
                py[node[y, x]] = y
    s, goal = n_nodes, n_nodes + 1
    px[s], py[s], px[goal], py[goal] = sx, sy, gx, gy
    g = np.full(n_nodes + 2, np.inf)
    closed = np.zeros(n_nodes + 2, np.uint8)
    g[s] = 0.0
    heap = [(math.hypot(gx - sx, gy - sy), np.int64(s))]
    r = math.ceil(reach)
    while len(heap) > 0:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        if u == goal:
            return g[u]
        closed[u] = 1
        ux, uy = px[u], py[u]
        d = math.hypot(gx - ux, gy - uy)
        if g[u] + d < g[goal] and _closure_clear(free, ux, uy, gx, gy):
            g[goal] = g[u] + d
            heapq.heappush(heap, (g[goal], np.int64(goal)))
        cx = math.floor(ux + 0.5)
        cy = math.floor(uy + 0.5)
        for y in range(max(0, cy - r), min(ny, cy + r) + 1):
            for x in range(max(0, cx - r), min(nx, cx + r) + 1):
                v = node[y, x]
                if v < 0 or v == u or closed[v]:
                    continue
                dv = math.hypot(x - ux, y - uy)
                if dv > reach or g[u] + dv >= g[v]:
                    continue
                if not _closure_clear(free, ux, uy, float(x), float(y)):
                    continue
                g[v] = g[u] + dv
                heapq.heappush(heap, (g[v] + math.hypot(gx - x, gy - y), np.int64(v)))
    return np.inf


def any_angle_optimum_m(case: Case) -> float:
    """The any-angle optimum of the task (metres), the turn and leg limits ignored."""
    return CELL_M * _any_angle_optimum(
        case.world.free_u8,
        case.start[0] / CELL_M,
        case.start[1] / CELL_M,
        case.goal[0] / CELL_M,
        case.goal[1] / CELL_M,
        OPTIMUM_REACH_CELLS,
    )


@dataclass(frozen=True)
class Case:
    map_name: str
    x0: int
    y0: int
    start: tuple[float, float]  # metres in the strip
    goal: tuple[float, float]
    straight_clear: bool
    world: RasterWorld

    @property
    def distance_m(self) -> float:
        return math.dist(self.start, self.goal)


def maps_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("FITL_BENCHMARKS")
    if env:
        return Path(env) / "movingai"
    return REPO.parent / "shared" / "benchmarks" / "movingai"


def cut_cases(
    free: np.ndarray, name: str, n: int, w: int, h: int, min_cells: float, seed: int
) -> list[Case]:
    """``n`` strips with a connected start-goal pair at least ``min_cells`` apart."""
    rng = np.random.default_rng(seed)
    cases: list[Case] = []
    while len(cases) < n:
        x0 = int(rng.integers(0, free.shape[1] - w + 1))
        y0 = int(rng.integers(0, free.shape[0] - h + 1))
        world = strip_world(free, x0, y0, w, h, CELL_M)
        jj, ii = np.nonzero(world.free)
        if jj.size < 100:
            continue
        for _ in range(200):
            a, b = rng.integers(0, jj.size, 2)
            if math.hypot(ii[a] - ii[b], jj[a] - jj[b]) < min_cells:
                continue
            s_cell = int(jj[a] * w + ii[a])
            g_cell = int(jj[b] * w + ii[b])
            if not grid_reachable(world.free_u8, s_cell, g_cell):
                continue
            start = ((ii[a] + 0.5) * CELL_M, (jj[a] + 0.5) * CELL_M)
            goal = ((ii[b] + 0.5) * CELL_M, (jj[b] + 0.5) * CELL_M)
            clear = bool(
                segment_clear(world.free_u8, ii[a] + 0.5, jj[a] + 0.5, ii[b] + 0.5, jj[b] + 0.5)
            )
            cases.append(Case(name, x0, y0, start, goal, clear, world))
            break
    return cases


def run(algo: str, case: Case, constraints: Constraints = CONSTRAINTS) -> dict:
    t0 = time.perf_counter()
    if algo == "constrained-theta":
        out = constrained_theta.search(case.world, case.start, case.goal, constraints, relax=False)
    elif algo == "bruteforce":
        out = bruteforce.search(case.world, case.start, case.goal, constraints)
    else:
        out = theta.search(case.world, case.start, case.goal)
    dt = time.perf_counter() - t0
    rec = {
        "algo": algo,
        "found": out.found,
        "time_s": dt,
        "expansions": out.expansions,
        "iterations": out.iterations,
        "backtracks": out.backtracks,
        "off_lattice": out.off_lattice,
        # said "no feasible route": a proof (start or goal enclosed, no free connection)
        "infeasible": out.proved,
    }
    if out.found:
        w = case.world
        viol = verify_grid_route(
            w.free,
            w.cell_m,
            w.origin_m,
            out.waypoints_m,
            constraints.max_turn_deg,
            constraints.min_leg_m,
        )
        rec["obstacle_ok"] = not any(v.constraint.value in ("no_fly", "corridor") for v in viol)
        rec["valid"] = not viol
        rec["rel_length"] = out.length_m / case.distance_m
        rec["length_m"] = out.length_m
        rec["waypoints"] = out.waypoints_m.tolist()
    else:
        rec["valid"] = False
        rec["reason"] = out.reason
    return rec


def stretch_ok(world: RasterWorld, pts: list, limit_m: float) -> bool:
    """Longest hole stretch along the route, from the hole raster sampled every cell / 8."""
    p = np.asarray(pts)
    seg = np.hypot(*np.diff(p, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, along[-1], world.cell_m / 8)
    x = np.interp(s, along, p[:, 0]) / world.cell_m
    y = np.interp(s, along, p[:, 1]) / world.cell_m
    inside = world.hole[
        np.clip(y.astype(int), 0, world.shape[0] - 1), np.clip(x.astype(int), 0, world.shape[1] - 1)
    ]
    best = cur = 0
    for v in inside:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best * world.cell_m / 8 <= limit_m + world.cell_m / 8


def outcome(rec: dict) -> str:
    return "ok" if rec["valid"] else ("found" if rec["found"] else "fail")


def summarize(recs: list[dict]) -> dict:
    ok = [r for r in recs if r["valid"]]
    found = [r for r in recs if r["found"]]
    return {
        "n": len(recs),
        "found": len(found),
        "valid": len(ok),
        "success": len(ok) / len(recs) if recs else float("nan"),
        "invalid_returned": sum(1 for r in found if not r["valid"]),
        "rel_length_valid": statistics.fmean(r["rel_length"] for r in ok) if ok else float("nan"),
        "rel_length_found": statistics.fmean(r["rel_length"] for r in found)
        if found
        else float("nan"),
        "median_time_s": statistics.median(r["time_s"] for r in recs) if recs else float("nan"),
        "mean_time_s": statistics.fmean(r["time_s"] for r in recs) if recs else float("nan"),
        "mean_iterations": statistics.fmean(r["iterations"] for r in recs)
        if recs
        else float("nan"),
    }


def with_two_holes(case: Case, radius_cells: float, rng: np.random.Generator) -> Case:
    """The strip emptied of obstacles, with two round holes on the straight start-goal line."""
    w = case.world
    ny, nx = w.shape
    free = np.ones((ny, nx), dtype=bool)
    yy, xx = np.mgrid[0:ny, 0:nx] + 0.5
    hole = np.zeros_like(free)
    sx, sy = case.start[0] / CELL_M, case.start[1] / CELL_M
    gx, gy = case.goal[0] / CELL_M, case.goal[1] / CELL_M
    for frac in (rng.uniform(0.25, 0.4), rng.uniform(0.6, 0.75)):
        cx, cy = sx + frac * (gx - sx), sy + frac * (gy - sy)
        hole |= (xx - cx) ** 2 + (yy - cy) ** 2 <= radius_cells**2
    world = RasterWorld(free=free, hole=hole, cell_m=CELL_M)
    return Case(case.map_name, case.x0, case.y0, case.start, case.goal, True, world)


ALGOS = ["theta", "constrained-theta", "bruteforce"]


def table(title: str, groups: dict[str, list[dict]]) -> list[str]:
    lines = [
        f"### {title}",
        "",
        "| algorithm | success (valid) | found | invalid returned | rel. length (valid) | "
        "rel. length (found) | median time s | mean iterations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for algo, recs in groups.items():
        s = summarize(recs)
        lines.append(
            f"| {algo} | {s['valid']}/{s['n']} ({100 * s['success']:.0f}%) | {s['found']} | "
            f"{s['invalid_returned']} | {s['rel_length_valid']:.3f} | "
            f"{s['rel_length_found']:.3f} | {s['median_time_s']:.3f} | "
            f"{s['mean_iterations']:.1f} |"
        )
    return [*lines, ""]


def solved_table(
    title: str,
    groups: dict[str, list[dict]],
    ref: list[Reference],
    optimum_m: list[float] | None = None,
) -> list[str]:
    """Per algorithm: valid routes among the tasks the reference found a route for, invalid
    ones, tasks said infeasible, mean length over the reference's (tasks both found) and
    over the any-angle optimum, median and longest time."""
    found = [r.found for r in ref]
    n_found = sum(found)
    by_off = sum(r.by == "off-lattice" for r in ref)
    capped = sum(r.capped and not r.found for r in ref)
    lines = [
        f"### {title}",
        "",
        f"found by the reference: {n_found}/{len(ref)} ({n_found - by_off} on its lattice,"
        f" {by_off} off it)"
        + (f"; {capped} of the rest hit a cap" if capped else "")
        + f"; median reference time {statistics.median(r.time_s for r in ref):.2f} s. Where"
        " the reference finds nothing, nothing is proved.",
        "",
        "| algorithm | valid where the reference found one | valid, all tasks | "
        "invalid returned | said infeasible | length / reference | "
        + ("length / any-angle optimum | " if optimum_m else "")
        + "median time s | max time s |",
        "|---|---|---|---|---|---|" + ("---|" if optimum_m else "") + "---|---|",
    ]
    for algo, recs in groups.items():
        ok = [r["valid"] and f for r, f in zip(recs, found, strict=True)]
        ratios = [
            r["length_m"] / rf.length_m
            for r, rf in zip(recs, ref, strict=True)
            if r["valid"] and rf.found
        ]
        share = f"{100 * sum(ok) / n_found:.0f}%" if n_found else "n/a"
        row = (
            f"| {algo} | {sum(ok)}/{n_found} ({share}) | {sum(r['valid'] for r in recs)}/"
            f"{len(recs)} | {sum(1 for r in recs if r['found'] and not r['valid'])} | "
            f"{sum(r.get('infeasible', False) for r in recs)} | "
            f"{statistics.fmean(ratios) if ratios else float('nan'):.4f} | "
        )
        if optimum_m:
            opt = [r["length_m"] / o for r, o in zip(recs, optimum_m, strict=True) if r["valid"]]
            row += f"{statistics.fmean(opt) if opt else float('nan'):.4f} | "
        row += (
            f"{statistics.median(r['time_s'] for r in recs):.3f} | "
            f"{max(r['time_s'] for r in recs):.2f} |"
        )
        lines.append(row)
    return [*lines, ""]


def run_set(
    name: str, cases: list[Case], raw: dict, optimum: bool = False
) -> tuple[dict[str, list[dict]], list[Reference], list[float]]:
    groups: dict[str, list[dict]] = {a: [] for a in ALGOS}
    refs: list[Reference] = []
    optima: list[float] = []
    for k, case in enumerate(cases):
        ref = reference(case)
        refs.append(ref)
        best = any_angle_optimum_m(case) if optimum else math.nan
        optima.append(best)
        for algo in ALGOS:
            rec = run(algo, case)
            rec.update(map=name, strip=k, x0=case.x0, y0=case.y0, reference_m=ref.length_m)
            rec.update(reference_by=ref.by, any_angle_optimum_m=best)
            rec.update(straight_clear=case.straight_clear, distance_m=case.distance_m)
            groups[algo].append(rec)
            raw.setdefault(name, []).append(rec)
        print(
            f"{name} {k}: reference {ref.length_m:.0f} m ({ref.by or 'none'}, "
            f"{ref.time_s:.1f}s), "
            + ", ".join(
                f"{a}={outcome(groups[a][-1])} {groups[a][-1]['time_s']:.2f}s" for a in ALGOS
            ),
            file=sys.stderr,
        )
    return groups, refs, optima


def scenario_rows() -> list[str]:
    """The bundled scenarios: constrained-theta's plan time (best of 3) and length."""
    from planner import plan
    from routes import verify_route
    from scenarios import load_scenario
    from scenarios.catalog import resolve_scenario
    from scenarios.model import Algorithm

    lines = [
        "### bundled scenarios (constrained-theta, fitl's default planner)",
        "",
        "| scenario | length m | plan time s (best of 3) | expansions | waypoints | verifier |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("powerline", "pipeline", "rail", "holes"):
        s = load_scenario(resolve_scenario(name))
        results = [plan(s, Algorithm.CONSTRAINED_THETA) for _ in range(3)]
        r = results[-1]
        problems = verify_route(s, r.waypoints_m) if r.found else ["no route"]
        lines.append(
            f"| {name} | {r.length_m:.1f} | {min(x.plan_time_s for x in results):.3f} | "
            f"{r.expansions} | {len(r.waypoints_m)} | {'ok' if not problems else 'FAIL'} |"
        )
    return [*lines, ""]


# The limits table's rows: (max turn deg, min leg m).
LIMITS = ((20.0, 0.0), (30.0, 15.0), (30.0, 0.0), (45.0, 15.0))


def _limits_key(turn: float, leg: float) -> str:
    return f"{turn:g} deg / {leg:g} m"


def limits_row(rcases: list[Case], turn: float, leg: float) -> tuple[str, list[dict]]:
    """One row of the limits table (markdown) and its records: the reference and
    constrained-theta on every window under ``turn`` deg and ``leg`` m."""
    cons = Constraints(max_turn_deg=turn, min_leg_m=leg)
    refs = [reference(c, cons) for c in rcases]
    got = [run("constrained-theta", c, cons) for c in rcases]
    for r, rf in zip(got, refs, strict=True):
        r.update(reference_m=rf.length_m, reference_by=rf.by)
    n_ref = sum(r.found for r in refs)
    by_off = sum(r.by == "off-lattice" for r in refs)
    both = sum(r["valid"] and rf.found for r, rf in zip(got, refs, strict=True))
    share = f" ({100 * both / n_ref:.0f}%)" if n_ref else ""
    print(f"limits {turn:g}/{leg:g}: reference {n_ref}, ours {both}", file=sys.stderr)
    line = (
        f"| {turn:g} | {leg:g} | {n_ref}/{len(rcases)} ({by_off} off the lattice) | "
        f"{both}/{n_ref}{share} | {sum(r['valid'] for r in got)}/{len(got)} | "
        f"{sum(r['infeasible'] for r in got)} | "
        f"{statistics.median(r['time_s'] for r in got):.3f} | "
        f"{max(r['time_s'] for r in got):.2f} |"
    )
    return line, got


def rerun_limits_row(out: Path, rcases: list[Case], turn: float, leg: float) -> int:
    """Rerun one row of the limits table and put it in place in ``out`` (and its .json)."""
    key = _limits_key(turn, leg)
    lead = f"| {turn:g} | {leg:g} | "
    text = out.read_text(encoding="utf-8").split("\n")
    at = [i for i, t in enumerate(text) if t.startswith(lead)]
    if len(at) != 1:
        print(f"{out}: no single limits row for {turn:g} deg / {leg:g} m", file=sys.stderr)
        return 2
    line, got = limits_row(rcases, turn, leg)
    text[at[0]] = line
    raw_path = out.with_suffix(".json")
    raw = json.loads(raw_path.read_text(encoding="utf-8"))
    rows = [r for r in raw.get("random512-20-0 limits", []) if r.get("limits") != key]
    for r in got:
        r.pop("waypoints", None)
    raw["random512-20-0 limits"] = rows + [dict(r, limits=key) for r in got]
    out.write_text("\n".join(text), encoding="utf-8")
    raw_path.write_text(json.dumps(raw, indent=1), encoding="utf-8")
    print(line)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", help="folder of MovingAI .map files")
    ap.add_argument("--strips", type=int, default=30)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "planner.md"))
    ap.add_argument(
        "--scenarios-only",
        action="store_true",
        help="print the bundled scenarios' table alone (run it under PYTHONPATH=an older "
        "checkout to compare that planner with this one)",
    )
    ap.add_argument(
        "--limits-row",
        metavar="TURN/LEG",
        help="rerun one row of the limits table (e.g. 30/0: 30 deg, 0 m) and update it in "
        "--out (and its .json) in place",
    )
    args = ap.parse_args(argv)
    if args.scenarios_only:
        print("\n".join(scenario_rows()))
        return 0
    mdir = maps_dir(args.maps)
    if not mdir.is_dir():
        print(f"{mdir}: no such folder (use --maps or FITL_BENCHMARKS)", file=sys.stderr)
        return 2

    # compile (or load the cache of) every kernel before timing anything
    warm = Case(
        "warm",
        0,
        0,
        (1.5, 1.5),
        (55.5, 10.5),
        True,
        RasterWorld(free=np.ones((8, 20), bool), hole=np.zeros((8, 20), bool), cell_m=CELL_M),
    )
    for algo in ALGOS:
        run(algo, warm)
    reference(warm)
    offlattice.search(
        warm.world, warm.start, warm.goal, CONSTRAINTS, distance_to(warm.world, warm.goal), 1000
    )
    any_angle_optimum_m(warm)
    if args.limits_row:
        try:
            turn, leg = (float(v) for v in args.limits_row.split("/"))
        except ValueError:
            print(f"--limits-row {args.limits_row!r}: expected TURN/LEG", file=sys.stderr)
            return 2
        rnd = read_map(mdir / "random512-20-0.map")
        rcases = cut_cases(rnd, "random512-20-0", args.strips, 500, 105, 400.0, args.seed)
        return rerun_limits_row(Path(args.out), rcases, turn, leg)

    report = [
        "# Planner benchmark (bench/planner.py)",
        "",
        f"turn limit {CONSTRAINTS.max_turn_deg:g} deg, min leg {CONSTRAINTS.min_leg_m:g} m, "
        f"{CELL_M:g} m cells, {args.strips} tasks per set, seed {args.seed}. Valid = a route "
        "the independent grid verifier accepts (turn, leg, no blocked cell touched, corners "
        "included). theta ignores the turn and leg limits (the baseline). The reference "
        f"finds routes: an exhaustive A* over (cell centre, exact heading) with legs up to "
        f"{REFERENCE_REACH:g}x the planner's inner radius (`_reference`), and where it has "
        "none, the off-lattice search run finer and unweighted (states told apart at half a "
        f"cell, legs in half-cell steps, {REFERENCE_OFF_MOVES / 1e6:g} M moves); where it "
        "finds none, nothing is proved. The any-angle optimum (`_any_angle_optimum`, "
        "Anya-style: the visibility graph of the obstacles' convex corners) ignores the turn "
        "and leg limits: no valid route is shorter. constrained-theta runs with relax=False "
        "(no re-plans to name the binding constraint); it searches its cell-centre lattice, "
        "then off it where that has no route (`off-lattice` counts those routes). Times are "
        "one core of a shared machine: compare ratios within this run.",
        "",
    ]
    raw: dict[str, list[dict]] = {}
    milan = read_map(mdir / "Milan_1_1024.map")
    cases = cut_cases(milan, "Milan_1_1024", args.strips, 650, 105, 1500.0 / CELL_M, args.seed)
    groups, ref, _ = run_set("Milan_1_1024", cases, raw)
    report += solved_table("Milan_1_1024: 650 x 105 strips, start-goal >= 1500 m", groups, ref)
    blocked = [i for i, c in enumerate(cases) if not c.straight_clear]
    report += solved_table(
        f"Milan_1_1024: the {len(blocked)} strips whose straight start-goal line is blocked",
        {a: [recs[i] for i in blocked] for a, recs in groups.items()},
        [ref[i] for i in blocked],
    )
    ratios = [
        c["time_s"] / t["time_s"]
        for c, t in zip(groups["constrained-theta"], groups["theta"], strict=True)
        if t["time_s"] > 0
    ]
    med_ct = statistics.median(r["time_s"] for r in groups["constrained-theta"])
    report += [
        f"constrained-theta / theta time on the Milan strips, median of per-task ratios: "
        f"{statistics.median(ratios):.2f}x (target <= 3x; the seed reports 2-3x). "
        f"Median constrained-theta time {1000 * med_ct:.0f} ms a task; LIAN (C++, Yakovlev "
        "& Andreychuk) is reported at ~1 ms a Milan task.",
        "",
    ]

    rnd = read_map(mdir / "random512-20-0.map")
    rcases = cut_cases(rnd, "random512-20-0", args.strips, 500, 105, 400.0, args.seed)
    groups, ref, optima = run_set("random512-20-0", rcases, raw, optimum=True)
    report += solved_table(
        "random512-20-0: 500 x 105 windows, start-goal >= 400 cells, one 4-connected component",
        groups,
        ref,
        optima,
    )
    ct = groups["constrained-theta"]
    report += [
        f"constrained-theta on the random windows: {sum(r['valid'] for r in ct)}/{len(ct)} "
        f"valid routes, {sum(r['valid'] and r['off_lattice'] for r in ct)} of them from the "
        f"off-lattice search; {sum(r['infeasible'] for r in ct)} said infeasible. The "
        "any-angle optimum is on average "
        f"{statistics.fmean(o / c.distance_m for o, c in zip(optima, rcases, strict=True)):.4f}"
        " x the straight start-goal distance.",
        "",
    ]

    report += [
        "### random512-20-0 windows: tasks solved against the turn and leg limits",
        "",
        "| max turn deg | min leg m | found by the reference (lattice + off it) | "
        "constrained-theta valid where the reference found one | constrained-theta valid, "
        "all | said infeasible | constrained-theta median s | max s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    limits: dict[str, list[dict]] = {}
    for turn, leg in LIMITS:
        line, limits[_limits_key(turn, leg)] = limits_row(rcases, turn, leg)
        report.append(line)
    raw["random512-20-0 limits"] = [dict(r, limits=k) for k, v in limits.items() for r in v]
    report.append("")

    cases = cut_cases(milan, "Milan_1_1024", args.strips, 650, 105, 500, args.seed + 1)
    rng = np.random.default_rng(args.seed)
    hole_cons = Constraints(max_turn_deg=20.0, min_leg_m=15.0, max_hole_run_m=20 * CELL_M)
    hgroups: dict[str, list[dict]] = {a: [] for a in ALGOS}
    for case in cases:
        hc = with_two_holes(case, 15, rng)
        for algo in hgroups:
            rec = run(algo, hc, hole_cons)
            if rec["found"]:
                rec["valid"] = rec["valid"] and stretch_ok(hc.world, rec["waypoints"], 20 * CELL_M)
            hgroups[algo].append(rec)
    report += table(
        "two round coverage holes (radius 15 cells) on the start-goal line, no "
        "obstacles, hole stretch <= 20 cells (theta ignores the holes)",
        hgroups,
    )
    report += scenario_rows()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(report), encoding="utf-8")
    for recs in raw.values():
        for r in recs:
            r.pop("waypoints", None)
    Path(args.out).with_suffix(".json").write_text(json.dumps(raw, indent=1), encoding="utf-8")
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
