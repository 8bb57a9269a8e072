"""The planner benchmark on public MovingAI maps (seed report, "Performance Benchmarking"),
against an exhaustive reference.

Sets (3 m cells, turn limit 20 deg, min leg 15 m, the strict no-touch rule): 30 strips of
650 x 105 cells of Milan_1_1024 (an OpenStreetMap street map), start and goal >= 1500 m
apart and connected on the grid (and the strips among them whose straight line is blocked);
30 windows of 500 x 105 cells of random512-20-0 (20 % random obstacles), start and goal
>= 400 cells apart in one 4-connected free component. Per algorithm: routes the independent
grid verifier accepts, out of the tasks the reference proves feasible; invalid routes
returned; length against the reference's shortest; median time. The reference
(``_reference``) is an A* over (cell centre, exact heading) with every leg from the min leg
to REFERENCE_REACH times the planner's inner radius, so its lattice holds the planner's: a
task it finds infeasible has no route on the planner's lattice either. Also: success against
other turn and leg limits, two coverage holes on the way, and the bundled scenarios' plan
time and length.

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

from planner import bruteforce, constrained_theta, theta  # noqa: E402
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


def reference_length_m(case: Case, constraints: Constraints = CONSTRAINTS) -> tuple[float, bool]:
    """(the reference's shortest route length in metres or inf, whether it hit its cap)."""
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
    title: str, groups: dict[str, list[dict]], ref: list[tuple[float, bool]]
) -> list[str]:
    """Per algorithm: valid routes among the reference-feasible tasks, invalid ones, mean
    length over the reference's shortest (tasks both solved), median time."""
    feasible = [math.isfinite(length) for length, _ in ref]
    n_feasible = sum(feasible)
    capped = sum(c for _, c in ref)
    ref_times = [r["ref_time_s"] for r in groups["reference"]]
    lines = [
        f"### {title}",
        "",
        f"reference: {n_feasible}/{len(ref)} feasible"
        + (f" ({capped} capped, counted infeasible)" if capped else "")
        + f"; median reference time {statistics.median(ref_times):.2f} s",
        "",
        "| algorithm | valid on reference-feasible | valid, all tasks | invalid returned | "
        "length / reference | median time s |",
        "|---|---|---|---|---|---|",
    ]
    for algo, recs in groups.items():
        if algo == "reference":
            continue
        ok = [r["valid"] and f for r, f in zip(recs, feasible, strict=True)]
        ratios = [
            r["length_m"] / length
            for r, (length, _), f in zip(recs, ref, feasible, strict=True)
            if r["valid"] and f
        ]
        share = f"{100 * sum(ok) / n_feasible:.0f}%" if n_feasible else "n/a"
        lines.append(
            f"| {algo} | {sum(ok)}/{n_feasible} ({share}) | {sum(r['valid'] for r in recs)}/"
            f"{len(recs)} | {sum(1 for r in recs if r['found'] and not r['valid'])} | "
            f"{statistics.fmean(ratios) if ratios else float('nan'):.4f} | "
            f"{statistics.median(r['time_s'] for r in recs):.3f} |"
        )
    return [*lines, ""]


def run_set(name: str, cases: list[Case], raw: dict) -> tuple[dict[str, list[dict]], list]:
    groups: dict[str, list[dict]] = {a: [] for a in [*ALGOS, "reference"]}
    ref = []
    for k, case in enumerate(cases):
        t0 = time.perf_counter()
        length, capped = reference_length_m(case)
        ref.append((length, capped))
        groups["reference"].append({"ref_time_s": time.perf_counter() - t0})
        for algo in ALGOS:
            rec = run(algo, case)
            rec.update(map=name, strip=k, x0=case.x0, y0=case.y0, reference_m=length)
            rec.update(straight_clear=case.straight_clear, distance_m=case.distance_m)
            groups[algo].append(rec)
            raw.setdefault(name, []).append(rec)
        print(
            f"{name} {k}: reference {length:.0f} m, "
            + ", ".join(
                f"{a}={outcome(groups[a][-1])} {groups[a][-1]['time_s']:.2f}s" for a in ALGOS
            ),
            file=sys.stderr,
        )
    return groups, ref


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
    reference_length_m(warm)

    report = [
        "# Planner benchmark (bench/planner.py)",
        "",
        f"turn limit {CONSTRAINTS.max_turn_deg:g} deg, min leg {CONSTRAINTS.min_leg_m:g} m, "
        f"{CELL_M:g} m cells, {args.strips} tasks per set, seed {args.seed}. Valid = a route "
        "the independent grid verifier accepts (turn, leg, no blocked cell touched, corners "
        "included). theta ignores the turn and leg limits (the baseline). The reference is "
        f"an exhaustive A* over (cell, exact heading) with legs up to {REFERENCE_REACH:g}x "
        "the planner's inner radius (bench/planner.py, `_reference`). constrained-theta runs "
        "with relax=False (no re-plans to name the binding constraint). Times are one core "
        "of a shared machine: compare ratios within this run.",
        "",
    ]
    raw: dict[str, list[dict]] = {}
    milan = read_map(mdir / "Milan_1_1024.map")
    cases = cut_cases(milan, "Milan_1_1024", args.strips, 650, 105, 1500.0 / CELL_M, args.seed)
    groups, ref = run_set("Milan_1_1024", cases, raw)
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
    groups, ref = run_set("random512-20-0", rcases, raw)
    report += solved_table(
        "random512-20-0: 500 x 105 windows, start-goal >= 400 cells, one 4-connected component",
        groups,
        ref,
    )

    report += [
        "### random512-20-0 windows: tasks solved against the turn and leg limits",
        "",
        "| max turn deg | min leg m | reference feasible | constrained-theta valid | "
        "constrained-theta median s |",
        "|---|---|---|---|---|",
    ]
    for turn, leg in ((20.0, 0.0), (30.0, 15.0), (30.0, 0.0), (45.0, 15.0)):
        cons = Constraints(max_turn_deg=turn, min_leg_m=leg)
        refs = [reference_length_m(c, cons) for c in rcases]
        got = [run("constrained-theta", c, cons) for c in rcases]
        feasible = [math.isfinite(length) for length, _ in refs]
        both = sum(r["valid"] and f for r, f in zip(got, feasible, strict=True))
        capped = sum(c for _, c in refs)
        med = statistics.median(r["time_s"] for r in got)
        report.append(
            f"| {turn:g} | {leg:g} | {sum(feasible)}/{len(rcases)}"
            + (f" ({capped} capped)" if capped else "")
            + f" | {both}/{sum(feasible)} (all: {sum(r['valid'] for r in got)}) | {med:.3f} |"
        )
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
    Path(args.out).write_text("\n".join(report), encoding="utf-8")
    for recs in raw.values():
        for r in recs:
            r.pop("waypoints", None)
    Path(args.out).with_suffix(".json").write_text(json.dumps(raw, indent=1), encoding="utf-8")
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
