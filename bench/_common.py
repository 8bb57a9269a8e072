"""What the benchmark scripts share: best-of-N timing, bare JSBSim, writing the results."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from flightsim.sim import Environment, InitialState, Simulator
from scenarios.frame import local_to_lonlat
from scenarios.model import Scenario


def best_time_s(fn: Callable[[], object], repeats: int) -> float:
    """Fastest of ``repeats`` calls, after one warm-up call (caches, JIT, numpy dispatch): on
    a shared machine the fastest run is the closest to the machine's own speed."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bare_simulator(scenario: Scenario) -> Simulator:
    """The scenario's aircraft at its rate, trimmed at the mission start, calm air: JSBSim as
    the flight loop drives it, with nothing of ours in between steps."""
    sim = Simulator(scenario.aircraft.model, scenario.sim.rate_hz)
    start = scenario.mission.start
    lon, lat = (float(v) for v in local_to_lonlat(start[0], start[1], scenario.origin))
    m = scenario.mission
    sim.start(InitialState(lat, lon, m.altitude_m, m.airspeed_mps, 45.0), Environment())
    return sim


def emit(lines: list[str], output: Path | None) -> None:
    """Print the results; also write them to ``output`` (bench/results/...) if given."""
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if output:
        output.write_text(text, encoding="utf-8")
