"""What a user waits for per `fitl fly`: whole processes, against a bare JSBSim process that
loads, starts and flies the same aircraft for as long, on a short and a long route, so the
fixed cost (the interpreter, imports, the envelope check, the log) and the marginal cost (each
further second flown) separate.

Run from the repository root: ``python -m bench.fly_process [-o bench/results/fly_process.txt]``
(``--rounds N``). About a minute. The long route is the default scenario's planned one
(powerline, 40 km); the short one is its first legs, to the first waypoint past
SHORT_ROUTE_M with at least two turns before it, flown in a copy of the scenario whose goal is
that waypoint. Each process is timed round robin (one run of each per round, ``python -c
pass`` too), best of the rounds: on a shared machine the fastest run is the closest to the
machine's own speed, and a change in its load touches every figure of a round alike. The
processes run with bytecode caching on, as an installed fitl runs (:data:`ENV`).

The bare process imports jsbsim and nothing else of ours: it loads the model as flightsim
does (output directives to the null device and disabled), sets the same initial conditions
at the route's start, trims, starts the engine and runs the same number of steps with the
controls held. Per process, time = fixed + marginal x simulated seconds; from the two routes:

- fixed cost above bare: fitl's intercept minus bare JSBSim's (target <= FIXED_ABOVE_S);
- marginal: fitl's slope over bare JSBSim's (target <= MARGINAL_RATIO).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# run as a script, sys.path[0] is bench/, where bench/logs.py would shadow the `logs` package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import emit  # noqa: E402

FIXED_ABOVE_S = 0.5
MARGINAL_RATIO = 1.2
SHORT_ROUTE_M = 7000.0
ROUNDS = 5

# a bare JSBSim process: argv = model, rate_hz, steps, lat, lon, alt_ft, heading_deg, speed_fps
BARE = """
import math, os, sys
import jsbsim
model, rate_hz, steps = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
lat, lon, alt_ft, heading, speed_fps = map(float, sys.argv[4:9])
jsbsim.FGJSBBase().debug_lvl = 0
fdm = jsbsim.FGFDMExec(None)
fdm.set_debug_level(0)
root = jsbsim.get_default_root_dir()
fdm.load_model_with_paths(model, os.path.join(root, "aircraft"), os.path.join(root, "engine"),
                          os.path.join(root, "systems"), True)
n = 0
while fdm.set_output_filename(n, os.devnull):
    n += 1
fdm.disable_output()
fdm.set_dt(1.0 / rate_hz)
fdm["ic/terrain-elevation-ft"] = 0.0
fdm["ic/lat-geod-deg"], fdm["ic/long-gc-deg"], fdm["ic/h-sl-ft"] = lat, lon, alt_ft
fdm["ic/psi-true-deg"] = heading
fdm["ic/vn-fps"] = speed_fps * math.cos(math.radians(heading))
fdm["ic/ve-fps"] = speed_fps * math.sin(math.radians(heading))
fdm["ic/vd-fps"] = 0.0
fdm.run_ic()
fdm["propulsion/set-running"] = -1
try:
    fdm["simulation/do_simple_trim"] = 1
except jsbsim.TrimFailureError:
    fdm.run_ic()
run = fdm.run
for _ in range(steps):
    run()
"""


def _fitl() -> list[str]:
    beside = Path(sys.executable).with_name("fitl")  # the console script of this environment
    found = str(beside) if beside.exists() else shutil.which("fitl")
    return [found] if found else [sys.executable, "-m", "fitl"]


# as a user's install runs: with its modules' bytecode cached (a machine that sets
# PYTHONDONTWRITEBYTECODE compiles every module of every process again; the warm-up writes it)
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _cpu_children_s() -> float:
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def _run_s(argv: list[str]) -> tuple[float, float]:
    """(wall, cpu) seconds of one process: cpu is user + system of it and every child it
    waited for (the flight's log writer and the envelope check's turns)."""
    c0, t0 = _cpu_children_s(), time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    return time.perf_counter() - t0, _cpu_children_s() - c0


def _routes(tmp: Path) -> dict[str, tuple[Path, Path]]:
    """{"short": (scenario file, route file), "long": ...} in ``tmp``."""
    import numpy as np

    from planner import PlanStatus, plan
    from routes import waypoints_to_geojson
    from scenarios import load_scenario, resolve_scenario
    from scenarios.frame import local_to_lonlat

    path = resolve_scenario(None)
    scenario = load_scenario(path)
    result = plan(scenario)
    if result.status is not PlanStatus.FOUND:
        raise SystemExit(f"bench: no route on {scenario.name}: {result.reason}")
    wp = np.asarray(result.waypoints_m)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
    end = int(np.flatnonzero(along >= SHORT_ROUTE_M)[0])
    end = max(end, 3)  # two turns at least: waypoints 1 and 2
    lon, lat = (float(v) for v in local_to_lonlat(wp[end, 0], wp[end, 1], scenario.origin))
    text = path.read_text(encoding="utf-8")
    short_text, n = re.subn(r"(?m)^goal = .*$", f"goal = [{lon!r}, {lat!r}]", text)
    if n != 1:
        raise SystemExit(f"bench: {path} has no one goal line to move")
    out = {}
    for name, toml, route in (("long", text, wp), ("short", short_text, wp[: end + 1])):
        scenario_file = tmp / f"{name}.toml"
        scenario_file.write_text(toml, encoding="utf-8")
        flown = load_scenario(scenario_file)
        route_file = tmp / f"{name}.geojson"
        route_file.write_text(json.dumps(waypoints_to_geojson(flown, route, {})), "utf-8")
        out[name] = (scenario_file, route_file)
    return out


def _flown(log: Path) -> tuple[float, float, float, float, float]:
    """(simulated seconds, start lat, lon (deg), altitude (ft), heading (deg)) of a flight log."""
    from logs import read_log

    flight = read_log(log)
    state = flight.table("/aircraft/state")
    fix = flight.table("/aircraft/fix")
    t = state["t_s"]
    return (
        float(t[-1] - t[0]),
        float(fix["latitude"][0]),
        float(fix["longitude"][0]),
        float(state["alt_m"][0]) / 0.3048,
        float(state["heading_deg"][0]),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    parser.add_argument("--rounds", type=int, default=ROUNDS)
    args = parser.parse_args()
    from scenarios import load_scenario, resolve_scenario

    scenario = load_scenario(resolve_scenario(None))
    model, rate_hz = scenario.aircraft.model, scenario.sim.rate_hz
    speed_fps = scenario.mission.airspeed_mps / 0.3048
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="fitl-bench-") as name:
        tmp = Path(name)
        routes = _routes(tmp)
        commands: dict[str, list[str]] = {"python -c pass": [sys.executable, "-c", "pass"]}
        flown: dict[str, float] = {}
        for route, (scenario_file, route_file) in routes.items():
            log = tmp / f"{route}.mcap"
            fly = [*_fitl(), "fly", str(scenario_file), "--route", str(route_file), "-o", str(log)]
            _run_s(fly)  # warm-up: file caches; its log gives the flight's length and start
            duration_s, lat, lon, alt_ft, heading = _flown(log)
            flown[route] = duration_s
            steps = round(duration_s * rate_hz)
            bare = [sys.executable, "-c", BARE, model, str(rate_hz), str(steps)]
            bare += [repr(v) for v in (lat, lon, alt_ft, heading, speed_fps)]
            _run_s(bare)
            commands[f"fitl fly, {route} route"] = fly
            commands[f"bare JSBSim, {route} route"] = bare
        best = dict.fromkeys(commands, math.inf)
        cpu = dict.fromkeys(commands, math.inf)
        for _ in range(args.rounds):
            for label, argv in commands.items():
                wall_s, cpu_s = _run_s(argv)
                best[label] = min(best[label], wall_s)
                cpu[label] = min(cpu[label], cpu_s)
    t_short, t_long = flown["short"], flown["long"]

    def line(kind: str, figures: dict[str, float] = best) -> tuple[float, float]:
        """(intercept s, slope s per simulated s) through the short and long figures."""
        short, long = figures[f"{kind}, short route"], figures[f"{kind}, long route"]
        slope = (long - short) / (t_long - t_short)
        return short - slope * t_short, slope

    fixed_fly, slope_fly = line("fitl fly")
    fixed_bare, slope_bare = line("bare JSBSim")
    fixed_above = fixed_fly - fixed_bare
    marginal = slope_fly / slope_bare
    cpu_fixed_fly, cpu_slope_fly = line("fitl fly", cpu)
    cpu_fixed_bare, cpu_slope_bare = line("bare JSBSim", cpu)
    out = [
        "fitl fly as whole processes against bare JSBSim (bench/fly_process.py)",
        f"  {sys.platform}, {len(os.sched_getaffinity(0))} core(s), best of {args.rounds} rounds;"
        f" load average {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end",
        f"  {scenario.name}, {model} at {rate_hz:g} Hz: short route {t_short:.0f} s simulated,"
        f" long route {t_long:.0f} s",
    ]
    out.append(f"    {'best of the rounds':<28} {'wall':>6}   {'cpu':>6}")
    out += [f"    {label:<28} {best[label]:6.2f} s {cpu[label]:6.2f} s" for label in commands]
    out += [
        f"  fixed cost (intercept): fitl fly {fixed_fly:.2f} s, bare JSBSim {fixed_bare:.2f} s:"
        f" {fixed_above:.2f} s above bare (target <= {FIXED_ABOVE_S:g} s)"
        f"  {'PASS' if fixed_above <= FIXED_ABOVE_S else 'FAIL'}",
        f"  marginal cost per simulated second: fitl fly {slope_fly * 1000:.2f} ms, bare JSBSim"
        f" {slope_bare * 1000:.2f} ms: {marginal:.2f}x bare (target <= {MARGINAL_RATIO:g})"
        f"  {'PASS' if marginal <= MARGINAL_RATIO else 'FAIL'}",
        f"  in CPU seconds (user + system, the flight's child processes included; a busy machine"
        f" inflates them less): fixed {cpu_fixed_fly - cpu_fixed_bare:.2f} s above bare,"
        f" marginal {cpu_slope_fly / cpu_slope_bare:.2f}x",
    ]
    emit(out, args.output)
    return 0 if fixed_above <= FIXED_ABOVE_S and marginal <= MARGINAL_RATIO else 1


if __name__ == "__main__":
    sys.exit(main())
