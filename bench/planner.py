"""The seed's planner benchmark on public MovingAI maps (seed report, "Performance Benchmarking").

30 strips of 650 x 105 cells (1950 m x 315 m at 3 m cells) cut from Milan_1_1024 (an
OpenStreetMap street map), start and goal at least 1500 m apart and connected on the grid,
turn limit 20 deg, min leg 15 m; the same on random512-20-0 (512 x 105 strips, 1200 m apart:
the map is 512 cells wide). Per algorithm: success (a route that passes the independent grid
verifier), relative length (length / straight start-goal distance), time. Also the seed's
other figures: constrained-theta's slowdown against theta and bruteforce's iteration count,
with and without two coverage holes on the way.

    python bench/planner.py [--maps DIR] [--strips 30] [--out bench/results/planner.md]

Maps: ``--maps``, else $FITL_BENCHMARKS, else ../shared/benchmarks/movingai from the repo root.
Times are single-core wall times on a shared machine; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
        out = constrained_theta.search(case.world, case.start, case.goal, constraints)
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", help="folder of MovingAI .map files")
    ap.add_argument("--strips", type=int, default=30)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "planner.md"))
    args = ap.parse_args(argv)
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

    configs = [("Milan_1_1024", 650, 105, 1500.0), ("random512-20-0", 512, 105, 1200.0)]
    report = [
        "# Planner benchmark (bench/planner.py)",
        "",
        f"turn limit {CONSTRAINTS.max_turn_deg:g} deg, min leg {CONSTRAINTS.min_leg_m:g} m, "
        f"{CELL_M:g} m cells, {args.strips} strips per map, seed {args.seed}. "
        "Success = a route the independent grid verifier accepts (turn, leg, no blocked "
        "cell touched, corners included). theta ignores the turn and leg limits (baseline).",
        "",
    ]
    raw: dict[str, list[dict]] = {}
    for name, w, h, min_m in configs:
        free = read_map(mdir / f"{name}.map")
        cases = cut_cases(free, name, args.strips, w, h, min_m / CELL_M, args.seed)
        groups: dict[str, list[dict]] = {a: [] for a in ALGOS}
        blocked_groups: dict[str, list[dict]] = {a: [] for a in ALGOS}
        for k, case in enumerate(cases):
            for algo in ALGOS:
                rec = run(algo, case)
                rec.update(
                    map=name,
                    strip=k,
                    x0=case.x0,
                    y0=case.y0,
                    straight_clear=case.straight_clear,
                    distance_m=case.distance_m,
                )
                groups[algo].append(rec)
                if not case.straight_clear:
                    blocked_groups[algo].append(rec)
                raw.setdefault(name, []).append(rec)
            print(
                f"{name} strip {k}: "
                + ", ".join(
                    f"{a}={outcome(groups[a][-1])} {groups[a][-1]['time_s']:.2f}s" for a in ALGOS
                ),
                file=sys.stderr,
            )
        report += table(f"{name}: {w} x {h} strips, start-goal >= {min_m:g} m", groups)
        nb = len(blocked_groups[ALGOS[0]])
        report += table(
            f"{name}: the {nb} strips whose straight start-goal line is blocked", blocked_groups
        )
        ct = [r["time_s"] for r in groups["constrained-theta"]]
        th = [r["time_s"] for r in groups["theta"]]
        ratios = [a / b for a, b in zip(ct, th, strict=True) if b > 0]
        report.append(
            f"constrained-theta / theta time, median over strips: "
            f"{statistics.median(ratios):.2f}x (seed: 2-3x)"
        )
        rl = [
            (c["length_m"] / t["length_m"])
            for c, t in zip(groups["constrained-theta"], groups["theta"], strict=True)
            if c["valid"] and t["found"]
        ]
        if rl:
            report.append(
                f"constrained-theta length / theta length (theta ~ the any-angle "
                f"optimum without a turn limit), mean: {statistics.fmean(rl):.3f}"
            )
        report.append("")

    # where the turn limit bites: random512-20-0 under other limits
    free = read_map(mdir / "random512-20-0.map")
    cases = cut_cases(free, "random512-20-0", args.strips, 512, 105, 400.0, args.seed)
    report += [
        "### random512-20-0: success against the turn and leg limits",
        "",
        "| max turn deg | min leg m | constrained-theta | bruteforce | "
        "constrained-theta median s |",
        "|---|---|---|---|---|",
    ]
    for turn, leg in ((20.0, 0.0), (30.0, 15.0), (30.0, 0.0), (45.0, 15.0)):
        cons = Constraints(max_turn_deg=turn, min_leg_m=leg)
        got = {a: [run(a, c, cons) for c in cases] for a in ALGOS[1:]}
        cells = [f"{sum(r['valid'] for r in got[a])}/{len(cases)}" for a in ALGOS[1:]]
        med = statistics.median(r["time_s"] for r in got["constrained-theta"])
        report.append(f"| {turn:g} | {leg:g} | {' | '.join(cells)} | {med:.3f} |")
    report.append("")

    free = read_map(mdir / "Milan_1_1024.map")
    cases = cut_cases(free, "Milan_1_1024", args.strips, 650, 105, 500, args.seed + 1)
    rng = np.random.default_rng(args.seed)
    hole_cons = Constraints(max_turn_deg=20.0, min_leg_m=15.0, max_hole_run_m=20 * CELL_M)
    hgroups: dict[str, list[dict]] = {a: [] for a in ("theta", "constrained-theta", "bruteforce")}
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
    report.append("")
    Path(args.out).write_text("\n".join(report), encoding="utf-8")
    for recs in raw.values():
        for r in recs:
            r.pop("waypoints", None)
    Path(args.out).with_suffix(".json").write_text(json.dumps(raw, indent=1), encoding="utf-8")
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
