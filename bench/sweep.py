"""Campaign speed and memory: `fitl sweep`'s engines on real JSBSim flights (issue 11 targets).

Run from the repository root: ``python -m bench.sweep [-o bench/results/sweep.txt]`` (also
writes the figures as JSON beside it). The Ray figures need the extra (``pip install -e
".[ray]"``); without it they are skipped and say so.

- scaling: the same 16-case sweep (4 wind speeds x 4 directions, a 16 km route, each case a few
  seconds) on 1 and on 2 workers, interleaved twice, the faster of each: the speed-up
  ``wall(1) / wall(2)`` (target >= 1.8 on 2 cores);
- per-case overhead of each engine, on 1 worker: the campaign's wall time against the sum of
  its cases' own wall times (each measured inside its worker: the flight, reading and checking
  its log), so the overhead (process start, scheduling, results) is a ratio within one run
  (targets: local <= 5 %, Ray <= 15 %); beside it, a bare ``fitl fly`` of the same case (a
  process of its own, as a user runs it) and the same flight and check in this process;
- memory: a 200-case Monte Carlo campaign of short cases (a 3.3 km route) on 2 workers: this
  process's resident memory after each case (the workers are processes of their own, each
  gone when its case ends), its growth per 100 cases, and the largest worker.

The machine is shared: the load average is written beside the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench._common import emit
from fitl.campaign import CampaignProgress, sweep
from fitl.campaign_engines import Engine, ray_available
from fitl.conditions import conditions
from flightsim import fly
from logs import check_log, read_log
from planner import route_to_geojson
from planner.registry import PlanResult, PlanStatus
from scenarios import load_scenario
from scenarios.model import Algorithm, Scenario, Validation

LONG_M = 16_000.0  # the scaling and overhead route: ~400 s simulated at 40 m/s
SHORT_M = 3_300.0  # the memory campaign's route
AIRSPEED_MPS = 40.0
SCALING_WIND = Validation(wind_mps=(0.0, 3.0, 6.0, 9.0), wind_from_deg=(0.0, 90.0, 180.0, 270.0))
MONTE_CARLO = Validation(wind_mps=(0.0, 12.0), wind_from_deg=(0.0, 360.0), seeds=(11,), samples=200)
BARE_RUNS = 3


BENCH_TOML = """\
name = "bench-sweep"
crs = "local"
origin = [10.0, 50.0]

[infrastructure]
line = [[-1000.0, 0.0], [{end_m}, 0.0]]
row_m = 50
dof_m = 300

[mission]
start = [0.0, -150.0]
goal = [{length_m}, -150.0]
airspeed_mps = {airspeed_mps}

[aircraft]
model = "c172x"
"""


def bench_scenario(
    length_m: float, validation: Validation, work: Path
) -> tuple[Scenario, np.ndarray, Path]:
    """A straight line and a route 150 m beside it (not planned: the campaign is measured);
    the scenario file (without its validation table) for `fitl fly`."""
    path = work / f"bench-{length_m:.0f}.toml"
    text = BENCH_TOML.format(end_m=length_m + 1000, length_m=length_m, airspeed_mps=AIRSPEED_MPS)
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    route = np.array([[0.0, -150.0], [length_m, -150.0]])
    return dataclasses.replace(scenario, validation=validation), route, path


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} ({os.cpu_count()} cores)"


def timed_sweep(scenario: Scenario, route: np.ndarray, work: Path, **kwargs) -> tuple[float, float]:
    """(campaign wall seconds, sum of the cases' own wall seconds), in a fresh folder."""
    out = Path(tempfile.mkdtemp(dir=work))
    t0 = time.perf_counter()
    result = sweep(scenario, route, out_dir=out, **kwargs)
    wall_s = time.perf_counter() - t0
    assert result.summary["done"] == len(result.rows) == scenario.validation.case_count
    return wall_s, float(result.rows["wall_time_s"].sum())


def scaling(work: Path) -> dict[str, float]:
    """Wall time of the same campaign on 1 and 2 workers, and how busy the engine keeps its
    workers: occupancy = (sum of the cases' own wall times) / (workers x campaign wall), which
    a loaded machine does not bias (a slower case is slower inside and out)."""
    scenario, route, _ = bench_scenario(LONG_M, SCALING_WIND, work)
    runs: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    for _ in range(2):
        for workers in (1, 2):
            runs[workers].append(timed_sweep(scenario, route, work, workers=workers))
    (wall1, cases1), (wall2, cases2) = min(runs[1]), min(runs[2])
    return {
        "cases": 16.0,
        "wall_1_worker_s": wall1,
        "wall_2_workers_s": wall2,
        "speedup": wall1 / wall2,
        "case_wall_ratio": cases2 / cases1,  # a case's own wall time, 2 workers over 1
        "occupancy_1": cases1 / wall1,
        "occupancy_2": cases2 / (2 * wall2),
    }


def autogroup() -> str:
    """Linux shares the CPU between sessions (autogroups) before processes: with other
    sessions busy, a second worker in ours gets no more CPU than the first had alone."""
    try:
        enabled = Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip() == "1"
    except OSError:
        return ""
    return "the kernel's autogroup scheduling is on" if enabled else ""


def bare_flights(scenario: Scenario, route: np.ndarray, path: Path, work: Path) -> dict[str, float]:
    """The first case flown bare: ``fitl fly`` in a process of its own (as a user runs it), and
    fly + read + check in this process with the log written in-process."""
    flown = conditions(scenario)[0].apply(scenario)
    route_path = work / "bare.geojson"
    found = PlanResult(PlanStatus.FOUND, route, LONG_M, 0, 0, 0.0, Algorithm.CONSTRAINED_THETA)
    route_path.write_text(json.dumps(route_to_geojson(flown, found)), encoding="utf-8")
    wind = conditions(scenario)[0].wind
    cli, inproc = [], []
    for _ in range(BARE_RUNS):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "fitl", "fly", str(path), "--route", str(route_path),
             "--wind", wind, "-o", str(work / "bare.mcap")],
            check=True, capture_output=True,
        )  # fmt: skip
        cli.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fly(flown, route, work / "bare2.mcap", log_in_child=False)
        check_log(read_log(work / "bare2.mcap"))
        inproc.append(time.perf_counter() - t0)
    return {"fitl_fly_s": min(cli), "fly_and_check_in_process_s": min(inproc)}


def overhead(work: Path) -> dict[str, float | str]:
    scenario, route, path = bench_scenario(LONG_M, SCALING_WIND, work)
    figures: dict[str, float | str] = {}
    wall_s, cases_s = timed_sweep(scenario, route, work, workers=1)
    n = scenario.validation.case_count
    figures.update(local_per_case_s=wall_s / n, local_case_own_s=cases_s / n,
                   local_overhead=wall_s / cases_s - 1.0)  # fmt: skip
    if ray_available():
        empty = dataclasses.replace(scenario, validation=Validation(wind_mps=(AIRSPEED_MPS,)))
        t0 = time.perf_counter()  # a campaign of one not-flyable case: Ray's start and stop
        sweep(empty, route, out_dir=Path(tempfile.mkdtemp(dir=work)), engine=Engine.RAY,
              workers=1)  # fmt: skip
        startup_s = time.perf_counter() - t0
        wall_s, cases_s = timed_sweep(scenario, route, work, workers=1, engine=Engine.RAY)
        figures.update(
            ray_startup_s=startup_s,
            ray_per_case_s=wall_s / n,
            ray_case_own_s=cases_s / n,
            ray_overhead=wall_s / cases_s - 1.0,
            ray_overhead_after_startup=(wall_s - startup_s) / cases_s - 1.0,
        )
    else:
        figures["ray"] = "skipped: Ray is not installed (pip install -e '.[ray]')"
    figures.update(bare_flights(scenario, route, path, work))
    return figures


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def memory(work: Path) -> dict[str, float]:
    scenario, route, _ = bench_scenario(SHORT_M, MONTE_CARLO, work)
    rss: list[float] = []

    def sample(p: CampaignProgress) -> None:
        if p.done:
            rss.append(_rss_mb())

    t0 = time.perf_counter()
    sweep(scenario, route, out_dir=Path(tempfile.mkdtemp(dir=work)), workers=2, progress=sample)
    wall_s = time.perf_counter() - t0
    cases = np.arange(1, len(rss) + 1)
    steady = cases >= 20  # past the first cases' one-time allocations (imports, caches)
    slope = float(np.polyfit(cases[steady], np.array(rss)[steady], 1)[0])
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # Linux: kilobytes
    return {
        "cases": float(len(rss)),
        "wall_s": wall_s,
        "rss_after_10_mb": rss[9],
        "rss_after_100_mb": rss[99],
        "rss_after_200_mb": rss[-1],
        "growth_mb_per_100_cases": slope * 100,
        "largest_worker_mb": child_kb / 1e3,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        work = Path(tmp)
        before = load()
        s = scaling(work)
        o = overhead(work)
        m = memory(work)
        after = load()
    per_case = o["local_per_case_s"]
    lines = [
        f"# bench/sweep.py: Python {platform.python_version()}, {platform.machine()},"
        f" {time.strftime('%Y-%m-%d %H:%M')}",
        f"# {before} at the start, {after} at the end",
        "",
        f"scaling: 16 cases (a {LONG_M / 1000:g} km route, 4 winds x 4 directions), best of 2 each",
        f"  1 worker  {s['wall_1_worker_s']:7.1f} s",
        f"  2 workers {s['wall_2_workers_s']:7.1f} s",
        f"  speed-up  {s['speedup']:7.2f}x (target >= 1.8x; meaningful on an idle machine:"
        f" {autogroup() or 'CPU shared by process'})",
        f"  a case's own wall time on 2 workers / on 1: {s['case_wall_ratio']:.2f}x (1.0 on 2 free"
        " cores; 2.0 when the two workers share one core's worth of CPU)",
        f"  occupancy (cases' own wall time / workers x campaign wall): {s['occupancy_1']:.1%} on"
        f" 1 worker, {s['occupancy_2']:.1%} on 2",
        "",
        "per-case overhead on 1 worker: campaign wall time against its cases' own wall times",
        f"  local: {o['local_per_case_s']:.2f} s per case, {o['local_case_own_s']:.2f} s in the"
        f" case itself: overhead {o['local_overhead']:+.1%} (target <= 5%)",
    ]  # fmt: skip
    if "ray_per_case_s" in o:
        lines += [
            f"  ray:   {o['ray_per_case_s']:.2f} s per case, {o['ray_case_own_s']:.2f} s in the"
            f" case itself: overhead {o['ray_overhead']:+.1%} with Ray's start and stop"
            f" ({o['ray_startup_s']:.1f} s), {o['ray_overhead_after_startup']:+.1%} without"
            " (target <= 15%)",
        ]
    else:
        lines.append(f"  ray: {o['ray']}")
    lines += [
        f"  bare, the same case: `fitl fly` {o['fitl_fly_s']:.2f} s (a process of its own, log"
        f" in a child), fly + check in one process {o['fly_and_check_in_process_s']:.2f} s"
        f" (best of {BARE_RUNS})",
        f"  local per case / `fitl fly`: {o['local_per_case_s'] / o['fitl_fly_s']:.2f}x;"
        f" / fly + check in process: {per_case / o['fly_and_check_in_process_s']:.2f}x",
        "",
        f"memory: a {int(m['cases'])}-case Monte Carlo campaign ({SHORT_M / 1000:g} km route,"
        f" 2 workers, {m['wall_s']:.0f} s)",
        f"  this process: {m['rss_after_10_mb']:.0f} MB after 10 cases,"
        f" {m['rss_after_100_mb']:.0f} MB after 100, {m['rss_after_200_mb']:.0f} MB after 200;"
        f" growth {m['growth_mb_per_100_cases']:+.2f} MB per 100 cases",
        f"  largest worker: {m['largest_worker_mb']:.0f} MB (each case a process of its own)",
    ]  # fmt: skip
    emit(lines, args.output)
    if args.output:
        figures = {"load_start": before, "load_end": after, "scaling": s, "overhead": o,
                   "memory": m}  # fmt: skip
        args.output.with_suffix(".json").write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
