"""Link-budget throughput: point evaluations per second per station, for each path-loss model.

Run from the repository root: ``python -m bench.link [-o bench/results/link.txt]``. The issue's
target is >= 1e6 point-evaluations per second per station on one core. Also measured: one-point
calls (the flight loop's use) and ``hole_mask`` over the default scenario's planner grid. The
machine is shared and noisy, so each figure is the best of several repeats within one run.
"""

from __future__ import annotations

import argparse
import os
import platform
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench._common import best_time_s, emit
from scenarios import RadioModel, Scenario, bundled_scenarios, load_scenario
from scenarios.coverage import hole_mask
from scenarios.link import link_at

TARGET_PER_S_PER_STATION = 1e6


def with_model(s: Scenario, model: RadioModel) -> Scenario:
    return replace(s, radio=replace(s.radio, model=model, frequency_mhz=700.0))


def run(n_points: int, repeats: int) -> list[str]:
    s = load_scenario(bundled_scenarios()["powerline"])
    n_st = len(s.base_stations)
    rng = np.random.default_rng(0)
    minx, miny, maxx, maxy = s.infrastructure.corridor.bounds
    x = rng.uniform(minx, maxx, n_points)
    y = rng.uniform(miny, maxy, n_points)
    alt = np.full(n_points, s.mission.altitude_m)
    lines = [
        f"# bench/link.py  python {platform.python_version()}  numpy {np.__version__}"
        f"  {platform.machine()}  {os.cpu_count()} cpus (shared; best of {repeats})",
        f"# scenario powerline ({n_st} stations, max_range_m set), {n_points} random points"
        " in the corridor's bounds",
        f"{'model':<14}{'points/s':>14}{'points/s/station':>20}"
        f"  target >= {TARGET_PER_S_PER_STATION:.0e}",
    ]
    for model in RadioModel:
        sm = with_model(s, model)
        t = best_time_s(lambda sm=sm: link_at(sm, x, y, alt), repeats)
        per_s = n_points / t
        ok = "ok" if per_s * n_st >= TARGET_PER_S_PER_STATION else "BELOW TARGET"
        lines.append(f"{model.value:<14}{per_s:>14.3e}{per_s * n_st:>20.3e}  {ok}")

    one = best_time_s(lambda: [link_at(s, 1000.0, 200.0, 150.0) for _ in range(1000)], repeats)
    lines.append(f"one-point link_at call: {one / 1000 * 1e6:.1f} us (the flight loop's use)")

    cell = s.planner.cell_m
    gx, gy = np.meshgrid(np.arange(minx, maxx, cell), np.arange(miny, maxy, cell))
    t = best_time_s(lambda: hole_mask(s, gx, gy), max(1, repeats // 2))
    lines.append(
        f"hole_mask on the planner grid ({gx.shape[1]} x {gx.shape[0]} cells of {cell:g} m):"
        f" {t:.2f} s, {gx.size * n_st / t:.3e} points/s/station"
    )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-n", "--points", type=int, default=1_000_000)
    ap.add_argument("-r", "--repeats", type=int, default=5)
    args = ap.parse_args()
    emit(run(args.points, args.repeats), args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
