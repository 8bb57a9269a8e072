"""Flight quality and speed: real JSBSim flights through flightsim.fly (issues 6 and 13).

Run from the repository root: ``python -m bench.flight [-o bench/results/flight.txt]``
(``--part lateral|models|speed``, repeatable, for some parts only; as a module: run as a script,
bench/logs.py would shadow the logs package). Several minutes on a light machine.

- lateral: straight legs in calm air, cross-track RMS after capture (target <= 2 m); fly-by turns
  of max_turn at 50 m/s (c172x): largest distance from the route (target <= 25 m), and with a
  10 m/s wind from four directions (target <= 35 m);
- vertical: a route climbing 500 m and descending 500 m (2.5% gradients, a turn at the top),
  every aircraft the models part finds flyable: largest altitude error against the route's
  (target: within mission.altitude_tol_m throughout) and the airspeed range (a climb does not
  cost airspeed, a descent does not overspeed);
- models: every aircraft the jsbsim package ships, on every bundled scenario, at the scenario's
  airspeed or else the lowest of CANDIDATE_MPS its envelope check accepts: refused before flight
  (the reason) / flies clean / fails (the violations); powerline also in a 10 m/s wind. Target:
  every model that is not refused flies powerline clean in both, max cross-track <= 25 m;
- speed: a whole flight of the default scenario (fly()'s wall time: the envelope check, the
  flight and its log; no process start-up) against bare JSBSim stepping the same aircraft for
  the same simulated seconds with output directives disabled, best of SPEED_RUNS each,
  interleaved, as a ratio in one run (target <= 1.25); then the same on one core (`taskset -c
  0`, target <= 1.5). The load average is printed beside the figures; so are CPU-time ratios
  (the flight process's, and with its children's: the log writer and the envelope check's
  turns), which a loaded machine inflates less than wall time, and where the flight process's
  CPU goes: JSBSim's steps (timed in SPEED_SPLIT_RUNS more flights, the envelope check's in
  this process included: its turns fly in a forked child) and the rest, Python.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import multiprocessing
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from bench._common import bare_simulator, emit
from flightsim import FlightEnd, FlightError, check_envelope, envelope, fly, logsession, loop
from flightsim.errors import EnvelopeError
from flightsim.sim import Simulator
from logs import check_log, read_log
from planner import PlanStatus, plan
from scenarios import bundled_scenarios, load_scenario, parse_scenario, resolve_scenario
from scenarios.aircraft_dirs import available_aircraft
from scenarios.model import Scenario

TURN_DEG = 30.0
LEG_M = 1500.0
SPEED_RUNS = 5  # a shared 2-core machine: the best of a few runs is the machine's own speed
SPEED_SPLIT_RUNS = 3  # flights with JSBSim's steps timed (apart: the timing costs a little)
CANDIDATE_MPS = (45.0, 50.0, 55.0, 60.0)  # above 60 m/s a 60-300 m corridor is no place to fly
CROSSTRACK_TARGET_M = 25.0
CLIMB_M = 500.0
CLIMB_GRADIENT = 0.025
WIND = (10.0, 270.0)


def bench_scenario(model: str, airspeed_mps: float) -> Scenario:
    return parse_scenario(
        {
            "name": "bench-flight",
            "crs": "local",
            "origin": [10.0, 50.0],
            "infrastructure": {"line": [[-2000.0, 600.0], [60000.0, 600.0]], "row_m": 0,
                               "dof_m": 5000},
            "mission": {"start": [0.0, 0.0], "goal": [9000.0, 0.0], "altitude_m": 150,
                        "airspeed_mps": airspeed_mps},
            "aircraft": {"model": model, "max_turn_deg": TURN_DEG, "max_bank_deg": 30},
            # never planned (the routes are made by hand), but its planning grid is bounded
            # like any scenario's: 100 m cells keep this 62 x 10 km corridor well inside
            "planner": {"cell_m": 100},
        },
        "bench-flight",
        None,
    )  # fmt: skip


def with_goal(scenario: Scenario, route: np.ndarray) -> Scenario:
    """``scenario`` with its goal at the route's end (a bench route is not a planned one)."""
    goal = (float(route[-1, 0]), float(route[-1, 1]))
    return dataclasses.replace(scenario, mission=dataclasses.replace(scenario.mission, goal=goal))


def at_airspeed(scenario: Scenario, airspeed_mps: float) -> Scenario:
    mission = dataclasses.replace(scenario.mission, airspeed_mps=airspeed_mps)
    return dataclasses.replace(scenario, mission=mission)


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


def climb_route(base_m: float) -> np.ndarray:
    """Level for 1 km, up CLIMB_M at CLIMB_GRADIENT heading 10 degrees left of east, a
    20-degree turn at the top, down again as far, level for 1 km (x_m, y_m, alt_m)."""
    run_m = CLIMB_M / CLIMB_GRADIENT
    up, down = math.radians(10.0), math.radians(-10.0)
    top = (1000.0 + run_m * math.cos(up), run_m * math.sin(up))
    bottom = (top[0] + run_m * math.cos(down), top[1] + run_m * math.sin(down))
    return np.array(
        [
            [0.0, 0.0, base_m],
            [1000.0, 0.0, base_m],  # level first: the climb starts from a settled trim
            [top[0], top[1], base_m + CLIMB_M],
            [bottom[0], bottom[1], base_m],
            [bottom[0] + 1000.0, bottom[1], base_m],
        ]
    )


def track(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    st = read_log(path).frames["/aircraft/state"]
    return st.t_s.to_numpy(), st.x_m.to_numpy(), st.y_m.to_numpy()


def max_distance_m(route: np.ndarray, x: np.ndarray, y: np.ndarray) -> float:
    return float(shapely.distance(shapely.points(x, y), LineString(route[:, :2])).max())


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


def verdict(good: bool) -> str:
    return "PASS" if good else "FAIL"


def lateral(out: list[str], tmp: Path) -> bool:
    ok = True
    route = straight_route()
    path = tmp / "straight.mcap"
    outcome = fly(with_goal(bench_scenario("c172x", 50.0), route), route, path)
    rms = straight_rms_m(route, *track(path))
    good = outcome.end is FlightEnd.GOAL_REACHED and rms <= 2.0
    ok &= good
    out.append(f"straight legs, c172x 50 m/s, no wind: cross-track RMS after capture "
               f"{rms:.2f} m (target <= 2)  {verdict(good)}")  # fmt: skip

    route = zigzag_route()
    sc = with_goal(bench_scenario("c172x", 50.0), route)
    path = tmp / "turns.mcap"
    outcome = fly(sc, route, path)
    _, x, y = track(path)
    worst = max_distance_m(route, x, y)
    good = outcome.end is FlightEnd.GOAL_REACHED and worst <= 25.0
    ok &= good
    out.append(f"fly-by turns of {TURN_DEG:g} deg, c172x 50 m/s, no wind: max distance from "
               f"route {worst:.1f} m (target <= 25)  {verdict(good)}")  # fmt: skip
    for from_deg in (0.0, 90.0, 180.0, 270.0):
        outcome = fly(sc, route, path, wind=(10.0, from_deg))
        _, x, y = track(path)
        worst = max_distance_m(route, x, y)
        good = outcome.end is FlightEnd.GOAL_REACHED and worst <= 35.0
        ok &= good
        out.append(f"  with 10 m/s wind from {from_deg:3.0f} deg: max distance {worst:.1f} m "
                   f"(target <= 35)  {verdict(good)}")  # fmt: skip
    return ok


def shipped_models() -> list[str]:
    return available_aircraft()


# refusals no airspeed changes: no candidate is tried after one of these
WHATEVER_THE_AIRSPEED = ("not an aircraft", "has no engine", "JSBSim cannot")


def choose_airspeed(scenario: Scenario, model: str) -> tuple[float | None, str]:
    """(airspeed the model can hold on this scenario, or None; the refusal at the scenario's
    own airspeed). Candidates below a refusal's "needs at least N m/s" are not tried."""
    first = check_envelope(scenario, model)
    if first.flyable:
        return scenario.mission.airspeed_mps, ""
    if first.reason.startswith(WHATEVER_THE_AIRSPEED):
        return None, first.reason
    floor_mps = scenario.mission.airspeed_mps
    if "needs at least" in first.reason:
        floor_mps = float(first.reason.split("needs at least ")[1].split(" ")[0])
    for v in CANDIDATE_MPS:
        faster = v > max(floor_mps, scenario.mission.airspeed_mps)
        if faster and check_envelope(at_airspeed(scenario, v), model).flyable:
            return v, ""
    return None, first.reason


def fly_and_judge(
    scenario: Scenario, route: np.ndarray, path: Path, model: str, wind: tuple[float, float]
) -> tuple[str, float, float]:
    """(verdict words, max cross-track m, max altitude error m) of one flight; "refused (...)"
    where fly() refuses it before flight for this route or wind (its fuel, its turns)."""
    try:
        outcome = fly(scenario, route, path, aircraft_model=model, wind=wind)
    except EnvelopeError as e:
        return f"refused ({str(e).removeprefix(f'aircraft {model!r}: ')})", math.nan, math.nan
    except FlightError as e:
        return f"refused in flight ({e})", math.nan, math.nan
    log = read_log(path)
    report = check_log(log)
    st = log.frames["/aircraft/state"]
    xt = float(np.nanmax(np.abs(st.crosstrack_m.to_numpy())))
    alt_err = float(np.nanmax(np.abs(st.alt_m.to_numpy() - scenario.mission.altitude_m)))
    if report.ok:
        return "clean", xt, alt_err
    kinds = sorted({v.kind.value for v in report.violations})
    return f"fails ({', '.join(kinds)}; {outcome.end.value})", xt, alt_err


def models(out: list[str], tmp: Path) -> tuple[bool, dict[str, float]]:
    """The model table; returns (target met, {flyable model: its powerline airspeed})."""
    ok = True
    flyable: dict[str, float] = {}
    scenarios = {name: load_scenario(path) for name, path in bundled_scenarios().items()}
    routes = {}
    for name, sc in scenarios.items():
        result = plan(sc)
        routes[name] = result.waypoints_m if result.status is PlanStatus.FOUND else None
    out.append("")
    out.append("every aircraft the jsbsim package ships, on every bundled scenario (its own "
               "wind; powerline also in a 10 m/s wind from 270 deg)")  # fmt: skip
    out.append(f"  airspeed: the scenario's, else the lowest of {CANDIDATE_MPS} m/s the envelope "
               "check accepts; xt = max cross-track, m")  # fmt: skip
    counts = {"refused": 0, "clean": 0, "fails": 0}
    for model in shipped_models():
        t0 = time.perf_counter()
        cells = []
        for name, sc in scenarios.items():
            v, why = choose_airspeed(sc, model)
            if v is None:
                cells.append(f"{name}: refused ({why})")
                counts["refused"] += 1
                continue
            if routes[name] is None:
                cells.append(f"{name}: no route planned")
                continue
            flown = at_airspeed(sc, v)
            winds = [(sc.sim.wind_mps, sc.sim.wind_from_deg)]
            if name == "powerline":
                winds.append(WIND)
                flyable[model] = v
            for wind in winds:
                words, xt, _ = fly_and_judge(flown, routes[name], tmp / "m.mcap", model, wind)
                label = f"{name} {v:g} m/s wind {wind[0]:g}"
                if words.startswith("refused"):
                    counts["refused"] += 1
                    cells.append(f"{label}: {words}")
                    continue
                counts["clean" if words == "clean" else "fails"] += 1
                cells.append(f"{label}: {words}, xt {xt:.1f}")
                if name == "powerline":
                    good = words == "clean" and xt <= CROSSTRACK_TARGET_M
                    ok &= good
                    cells[-1] += f"  {verdict(good)}"
        out.append(f"{model} ({time.perf_counter() - t0:.0f} s)")
        out.extend(f"    {c}" for c in cells)
        print("\n".join(out[-len(cells) - 1 :]), file=sys.stderr, flush=True)
    out.append(f"  cells: {counts['refused']} refused before flight, {counts['clean']} flights "
               f"clean, {counts['fails']} flights with violations")  # fmt: skip
    out.append(f"  target: every model not refused flies powerline clean at 0 and 10 m/s, xt <= "
               f"{CROSSTRACK_TARGET_M:g} m  {verdict(ok)}")  # fmt: skip
    return ok, flyable


def vertical(out: list[str], tmp: Path, flyable: dict[str, float]) -> bool:
    ok = True
    out.append("")
    out.append(f"climb {CLIMB_M:g} m and descend {CLIMB_M:g} m at {CLIMB_GRADIENT:.1%} from 150 m "
               "(calm air): max altitude error against the route's, airspeed range")  # fmt: skip
    for model, v in flyable.items():
        route = climb_route(150.0)
        sc = with_goal(bench_scenario(model, v), route)
        tol = sc.mission.altitude_tol_m
        path = tmp / "climb.mcap"
        try:
            outcome = fly(sc, route, path)
        except EnvelopeError as e:  # refused before flight (its fuel): not a failure to fly it
            out.append(f"  {model} {v:g} m/s: refused ({e})")
            continue
        except FlightError as e:
            out.append(f"  {model} {v:g} m/s: refused in flight ({e})  FAIL")
            ok = False
            continue
        st = read_log(path).frames["/aircraft/state"]
        line = LineString(route)  # 3D: shapely interpolates z along it
        want = np.array([line.interpolate(line.project(Point(x, y))).z
                         for x, y in zip(st.x_m, st.y_m, strict=True)])  # fmt: skip
        err = float(np.max(np.abs(st.alt_m.to_numpy() - want)))
        env = check_envelope(sc)
        good = outcome.end is FlightEnd.GOAL_REACHED and err <= tol
        ok &= good
        out.append(f"  {model} {v:g} m/s (climb limit {env.max_climb_mps:.1f} m/s, needs "
                   f"{CLIMB_GRADIENT * v:.1f}): max altitude error {err:.1f} m (tol {tol:g}), "
                   f"airspeed {st.airspeed_mps.min():.1f}-{st.airspeed_mps.max():.1f} m/s, "
                   f"{outcome.end.value}  {verdict(good)}")  # fmt: skip
    return ok


def default_route(scenario: Scenario) -> np.ndarray:
    result = plan(scenario)
    if result.status is not PlanStatus.FOUND:
        raise SystemExit(f"bench: no route on {scenario.name}: {result.reason}")
    return result.waypoints_m


def _children_cpu_s() -> float:
    """CPU seconds of this process's ended children (the log writer: fly() returns once the
    log is closed, before the writer has exited, so it is waited for here)."""
    for child in multiprocessing.active_children():
        child.join()
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@contextlib.contextmanager
def _jsbsim_cpu_s() -> Iterator[list[float]]:
    """[CPU seconds spent in ``Simulator.run`` (JSBSim's own steps), steps run] while the
    block runs."""
    spent = [0.0, 0.0]
    run = Simulator.run

    def timed(self: Simulator, steps: int) -> None:
        c0 = time.process_time()
        try:
            run(self, steps)
        finally:
            spent[0] += time.process_time() - c0
            spent[1] += steps

    Simulator.run = timed  # type: ignore[method-assign]
    try:
        yield spent
    finally:
        Simulator.run = run  # type: ignore[method-assign]


@contextlib.contextmanager
def _wall_parts_s() -> Iterator[dict[str, float]]:
    """Wall seconds of fly()'s parts while the block runs: the envelope check (until the flight
    can start), waiting for the verdict of its turns (flown beside the flight's start, read
    before the log opens), handing the log its batches (in a child: the sends; in-process: the
    writing itself) and the log's finish (in a child: the wait for its last batch and its
    close)."""
    spent = {"check": 0.0, "turns": 0.0, "hand-off": 0.0, "finish": 0.0}
    patched = [
        (loop, "begin_envelope_check", "check"),
        (envelope._TurnTest, "result", "turns"),
        (logsession.ChildLog, "write", "hand-off"),
        (logsession.LogSession, "write", "hand-off"),
        (logsession.ChildLog, "finish", "finish"),
        (logsession.LogSession, "finish", "finish"),
    ]
    originals = [getattr(owner, name) for owner, name, _ in patched]

    def timed(f: Any, part: str) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - t0

        return call

    for (owner, name, part), f in zip(patched, originals, strict=True):
        setattr(owner, name, timed(f, part))
    try:
        yield spent
    finally:
        for (owner, name, _), f in zip(patched, originals, strict=True):
            setattr(owner, name, f)


def _runs(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values)


def speed(out: list[str], tmp: Path) -> None:
    scenario = load_scenario(resolve_scenario(None))
    route = default_route(scenario)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load0 = os.getloadavg()[0]
    walls: list[float] = []
    cpus: list[float] = []
    child_cpus: list[float] = []
    bares: list[float] = []
    bare_cpus: list[float] = []
    for _ in range(SPEED_RUNS):
        c0, k0 = time.process_time(), _children_cpu_s()
        outcome = fly(scenario, route, tmp / "default.mcap")
        cpus.append(time.process_time() - c0)
        child_cpus.append(_children_cpu_s() - k0)
        walls.append(outcome.wall_time_s)
        steps = round(outcome.duration_s * scenario.sim.rate_hz)
        sim = bare_simulator(scenario)
        t0, c0 = time.perf_counter(), time.process_time()
        sim.run(steps)
        bares.append(time.perf_counter() - t0)
        bare_cpus.append(time.process_time() - c0)
    split: list[tuple[float, float]] = []
    parts: list[tuple[float, dict[str, float]]] = []
    for _ in range(SPEED_SPLIT_RUNS):
        with _jsbsim_cpu_s() as jsbsim_s:
            c0 = time.process_time()
            fly(scenario, route, tmp / "default.mcap")
            split.append((time.process_time() - c0, jsbsim_s[0]))
        with _wall_parts_s() as spent:
            parts.append((fly(scenario, route, tmp / "default.mcap").wall_time_s, spent))
    bare_s, best = min(bares), min(walls)
    bare_cpu = min(bare_cpus)
    cpu, child_cpu = min(cpus), min(child_cpus)
    total_cpu = min(c + k for c, k in zip(cpus, child_cpus, strict=True))
    split_cpu, jsbsim_cpu = min(split, key=lambda cs: cs[0])
    mode = "log in a child process" if loop.LOG_IN_CHILD else "log in-process"
    target = 1.25 if cores and cores > 1 else 1.5
    out.append(f"  on {cores} core(s), {mode}: {outcome.duration_s:.0f} s simulated, "
               f"{outcome.distance_m / 1000:.2f} km, {outcome.end.value}; load average "
               f"{load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")  # fmt: skip
    out.append(f"    bare JSBSim, same steps: {bare_s:.2f} s (runs {_runs(bares)})")
    out.append(f"    flight: {best:.2f} s (runs {_runs(walls)}): ratio to bare JSBSim "
               f"{best / bare_s:.2f} (target <= {target:g})  "
               f"{verdict(best / bare_s <= target)}")  # fmt: skip
    out.append(f"    CPU time, best of {SPEED_RUNS}: bare {bare_cpu:.2f} s; flight process "
               f"{cpu:.2f} s = {cpu / bare_cpu:.2f}x"
               f"; with its children's ({'the log writer, ' if loop.LOG_IN_CHILD else ''}the "
               f"check's turns) {child_cpu:.2f} s, {total_cpu:.2f} s = "
               f"{total_cpu / bare_cpu:.2f}x")  # fmt: skip
    out.append(f"    where the flight process's CPU goes (best of {SPEED_SPLIT_RUNS} more): "
               f"{split_cpu:.2f} s = JSBSim's steps {jsbsim_cpu:.2f} s "
               f"({jsbsim_cpu / bare_cpu:.2f}x bare: the flight's manoeuvres and the envelope "
               f"check's steps) + the rest, Python, {split_cpu - jsbsim_cpu:.2f} s "
               f"({(split_cpu - jsbsim_cpu) / bare_cpu:.2f}x bare)")  # fmt: skip
    wall, spent = min(parts, key=lambda ws: ws[0])
    rest = wall - sum(spent.values())
    handed = "the sends to the child" if loop.LOG_IN_CHILD else "writing it"
    waited = "waiting for the child's last batch and close" if loop.LOG_IN_CHILD else "its close"
    out.append(f"    where fly()'s wall time goes (best of {SPEED_SPLIT_RUNS} more, {wall:.2f} s): "
               f"envelope check {spent['check']:.3f} s ({spent['check'] / bare_s:.3f}x bare), "
               f"waiting for its turns' verdict (flown beside) {spent['turns']:.3f} s "
               f"({spent['turns'] / bare_s:.3f}x), "
               f"the log's batches ({handed}) {spent['hand-off']:.3f} s "
               f"({spent['hand-off'] / bare_s:.3f}x), its finish ({waited}) "
               f"{spent['finish']:.3f} s ({spent['finish'] / bare_s:.3f}x), the flight loop and "
               f"its start {rest:.2f} s ({rest / bare_s:.2f}x)")  # fmt: skip


def speed_parts(out: list[str], tmp: Path) -> None:
    scenario = load_scenario(resolve_scenario(None))
    with _jsbsim_cpu_s() as jsbsim:
        check_envelope(scenario)
    out.append("")
    out.append(f"speed: default scenario ({scenario.name}, {scenario.aircraft.model}, "
               f"{scenario.sim.rate_hz:g} Hz), best of {SPEED_RUNS} interleaved runs; fly()'s wall "
               f"time includes its envelope check ({jsbsim[1] / scenario.sim.rate_hz:.0f} s "
               "simulated in the flight's process; where it forks, the turns fly beside it in a "
               "child)")  # fmt: skip
    speed(out, tmp)
    taskset = shutil.which("taskset")
    if taskset is None:
        out.append("  one core: taskset not found, not measured")
        return
    done = subprocess.run(
        [taskset, "-c", "0", sys.executable, "-m", "bench.flight", "--part", "speed-here"],
        capture_output=True,
        text=True,
        check=False,
    )
    out.extend(done.stdout.splitlines() or [f"  one core: failed: {done.stderr.strip()}"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    parser.add_argument(
        "--part",
        action="append",
        choices=["all", "lateral", "models", "speed", "speed-here"],
        help="one part (repeat for more); default: all",
    )
    args = parser.parse_args()
    parts = set(args.part or ["all"])
    if "all" in parts:
        parts = {"lateral", "models", "speed"}
    out: list[str] = []
    ok = True
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        if "speed-here" in parts:  # the one-core child of the speed part
            speed(out, tmp)
            print("\n".join(out))
            return 0
        out.append(
            f"bench/flight.py  {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  "
            f"python {platform.python_version()}  {platform.machine()}  "
            f"load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)"
        )
        if "lateral" in parts:
            ok &= lateral(out, tmp)
        if "models" in parts:
            models_ok, flyable = models(out, tmp)
            ok &= models_ok
            ok &= vertical(out, tmp, flyable)
        if "speed" in parts:
            speed_parts(out, tmp)
    emit(out, args.output)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
