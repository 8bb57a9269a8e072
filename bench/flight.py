"""Flight quality and speed: real JSBSim flights through flightsim.fly (issue 6 targets).

Run from the repository root: ``python -m bench.flight [-o bench/results/flight.txt]`` (as a
module: run as a script, bench/logs.py would shadow the logs package).

- straight legs, zero wind: cross-track RMS after capture (target <= 2 m);
- fly-by turns of max_turn at 50 m/s (c172x): largest distance from the route polyline
  (target <= 25 m), and with a 10 m/s wind from four directions (target <= 35 m);
- the same route by c172x and by J3Cub: completes without loss of control;
- speed: a full flight of the default scenario against bare JSBSim stepping the same aircraft
  for the same simulated time at the same rate, measured in one run (best of SPEED_RUNS each,
  interleaved, so that a busy spell of a shared machine hits all three alike).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString

from bench._common import bare_simulator, emit
from flightsim import FlightEnd, fly, loop
from logs import read_log
from scenarios import load_scenario, parse_scenario, resolve_scenario
from scenarios.model import Scenario

TURN_DEG = 30.0
LEG_M = 1500.0
SPEED_RUNS = 5  # a shared 2-core machine: the best of a few runs is the machine's own speed


def bench_scenario(model: str, airspeed_mps: float) -> Scenario:
    return parse_scenario(
        {
            "name": "bench-flight",
            "crs": "local",
            "origin": [10.0, 50.0],
            "infrastructure": {"line": [[-2000.0, 600.0], [14000.0, 600.0]], "row_m": 0,
                               "dof_m": 5000},
            "mission": {"start": [0.0, 0.0], "goal": [9000.0, 0.0], "altitude_m": 150,
                        "airspeed_mps": airspeed_mps},
            "aircraft": {"model": model, "max_turn_deg": TURN_DEG, "max_bank_deg": 30},
        },
        "bench-flight",
        None,
    )  # fmt: skip


def zigzag_route() -> np.ndarray:
    """Legs of LEG_M with heading changes of +-TURN_DEG: two left, two right, ... so both
    directions and back-to-back turns the same way appear."""
    headings = [0.0]
    for turn in (TURN_DEG, TURN_DEG, -TURN_DEG, -TURN_DEG, -TURN_DEG, TURN_DEG):
        headings.append(headings[-1] + turn)
    pts = [np.zeros(2)]
    for h in headings:  # heading as the math angle from +x (east), counter-clockwise
        pts.append(
            pts[-1] + LEG_M * np.array([math.cos(math.radians(h)), math.sin(math.radians(h))])
        )
    return np.array(pts)


def straight_route() -> np.ndarray:
    return np.array([[0.0, 0.0], [4000.0, 0.0], [8000.0, 1000.0]])


def track(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    st = read_log(path).frames["/aircraft/state"]
    return st.t_s.to_numpy(), st.x_m.to_numpy(), st.y_m.to_numpy()


def max_distance_m(route: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    return float(shapely.distance(shapely.points(x, y), LineString(route)).max())


def straight_rms_m(route: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    """Cross-track RMS on the straight parts after capture: samples after 30 s and more than
    400 m from every inner waypoint (outside the turns)."""
    pts = shapely.points(x, y)
    d = shapely.distance(pts, LineString(route))
    inner = route[1:-1]
    far = np.ones(len(x), dtype=bool)
    for wx, wy in inner:
        far &= np.hypot(x - wx, y - wy) > 400.0
    keep = far & (t > 30.0)
    return float(np.sqrt(np.mean(d[keep] ** 2)))


def quality(out: list[str], tmp: Path) -> bool:
    ok = True
    route = straight_route()
    path = tmp / "straight.mcap"
    outcome = fly(bench_scenario("c172x", 50.0), route, path)
    rms = straight_rms_m(route, *track(path))
    good = outcome.end is FlightEnd.GOAL_REACHED and rms <= 2.0
    ok &= good
    out.append(f"straight legs, c172x 50 m/s, no wind: cross-track RMS after capture "
               f"{rms:.2f} m (target <= 2)  {'PASS' if good else 'FAIL'}")  # fmt: skip

    route = zigzag_route()
    sc = bench_scenario("c172x", 50.0)
    path = tmp / "turns.mcap"
    outcome = fly(sc, route, path)
    _, x, y = track(path)
    worst = max_distance_m(route, x, y)
    good = outcome.end is FlightEnd.GOAL_REACHED and worst <= 25.0
    ok &= good
    out.append(f"fly-by turns of {TURN_DEG:g} deg, c172x 50 m/s, no wind: max distance from "
               f"route {worst:.1f} m (target <= 25)  {'PASS' if good else 'FAIL'}")  # fmt: skip
    for from_deg in (0.0, 90.0, 180.0, 270.0):
        outcome = fly(sc, route, path, wind=(10.0, from_deg))
        _, x, y = track(path)
        worst = max_distance_m(route, x, y)
        good = outcome.end is FlightEnd.GOAL_REACHED and worst <= 35.0
        ok &= good
        out.append(f"  with 10 m/s wind from {from_deg:3.0f} deg: max distance {worst:.1f} m "
                   f"(target <= 35)  {'PASS' if good else 'FAIL'}")  # fmt: skip

    for model, speed in (("c172x", 40.0), ("J3Cub", 25.0)):
        path = tmp / f"{model}.mcap"
        outcome = fly(bench_scenario(model, speed), route, path)
        _, x, y = track(path)
        good = outcome.end is FlightEnd.GOAL_REACHED
        ok &= good
        out.append(f"same route by {model} at {speed:g} m/s: {outcome.end.value}, "
                   f"max distance {max_distance_m(route, x, y):.1f} m, "
                   f"{outcome.duration_s:.0f} s  {'PASS' if good else 'FAIL'}")  # fmt: skip
    return ok


def speed(out: list[str], tmp: Path) -> None:
    scenario = load_scenario(resolve_scenario(None))
    try:
        from planner import PlanStatus, plan

        result = plan(scenario)
        route = result.waypoints_m if result.status is PlanStatus.FOUND else None
        source = f"planned ({len(route)} waypoints)" if route is not None else "no route"
    except ImportError:
        route = None
    if route is None:  # fall back to a hand-made route 150 m right of the line
        coords = np.array(scenario.infrastructure.line.offset_curve(-150.0).coords)
        route = np.vstack([scenario.mission.start, coords[1:-1], scenario.mission.goal])
        source = "hand-made offset route"
    load0 = os.getloadavg()[0]
    walls: dict[str, list[float]] = {"in-process log": [], "log in a child process": []}
    bares = []
    default_mode = loop.LOG_IN_CHILD
    try:
        for _ in range(SPEED_RUNS):
            for mode, runs in walls.items():
                child = mode != "in-process log"
                loop.LOG_IN_CHILD = child
                outcome = fly(scenario, route, tmp / "default.mcap")
                runs.append(outcome.wall_time_s)
            steps = round(outcome.duration_s * scenario.sim.rate_hz)
            sim = bare_simulator(scenario)
            t0 = time.perf_counter()
            sim.run(steps)
            bares.append(time.perf_counter() - t0)
    finally:
        loop.LOG_IN_CHILD = default_mode
    bare_s = min(bares)
    km = outcome.distance_m / 1000
    out.append(f"default scenario ({scenario.name}, {scenario.aircraft.model}, "
               f"{scenario.sim.rate_hz:g} Hz, {source}): {outcome.end.value}, "
               f"{outcome.duration_s:.0f} s simulated, {km:.2f} km")  # fmt: skip
    out.append(f"  load average {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end "
               f"({os.cpu_count()} cores); best of {SPEED_RUNS} interleaved runs each")  # fmt: skip
    out.append(f"  bare JSBSim, same steps: {bare_s:.2f} s ({steps / bare_s:,.0f} steps/s; runs "
               f"{', '.join(f'{v:.2f}' for v in bares)})")  # fmt: skip
    for mode, runs in walls.items():
        best = min(runs)
        out.append(f"  flight, {mode}: {best:.2f} s (runs {', '.join(f'{v:.2f}' for v in runs)}): "
                   f"real-time factor {outcome.duration_s / best:.0f}x, ratio to bare JSBSim "
                   f"{best / bare_s:.2f} (target <= 1.25)")  # fmt: skip
    out.append(
        "  fly() writes the log in a child process where fork and a second core exist, "
        "else in-process"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    args = parser.parse_args()
    out = [
        f"bench/flight.py  {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  "
        f"python {platform.python_version()}  {platform.machine()}"
    ]
    with tempfile.TemporaryDirectory() as tmp:
        ok = quality(out, Path(tmp))
        speed(out, Path(tmp))
    emit(out, args.output)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
