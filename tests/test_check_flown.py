"""The checker on real JSBSim flights (flightsim's fly()): a flight the time limit cuts short,
and the same flight in calm air, which gets there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fitl.cli import main
from flightsim import FlightEnd, fly, loop
from logs import ViolationKind, check_log, read_log
from scenarios import parse_scenario
from scenarios.model import Scenario

SCENARIO = {
    "name": "flown-check",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[-500.0, 0.0], [4000.0, 0.0]], "row_m": 60, "dof_m": 300},
    "mission": {"start": [0.0, -150.0], "goal": [1500.0, -150.0], "altitude_m": 150,
                "airspeed_mps": 40},
    "aircraft": {"model": "c172x"},
}  # fmt: skip
ROUTE = np.array([[0.0, -150.0], [1500.0, -150.0]])


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "flown-check", None)


@pytest.mark.slow
def test_a_flight_cut_by_the_time_limit_is_incomplete(
    scenario, tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
):
    path = tmp_path / "cut.mcap"
    # the time limit at half the expected duration ends the flight half way (a wind that
    # would hold it back that long is refused before flight: no headway into it)
    monkeypatch.setattr(loop, "TIME_LIMIT_FACTOR", 0.5)
    outcome = fly(scenario, ROUTE, path)
    assert outcome.end is FlightEnd.TIME_LIMIT
    log = read_log(path)
    report = check_log(log)
    (v,) = [v for v in report.violations if v.kind is ViolationKind.INCOMPLETE]
    last = log.state.iloc[-1]
    assert v.t_start_s == v.t_end_s == pytest.approx(last.t_s)
    assert v.worst == pytest.approx(np.hypot(1500.0 - last.x_m, -150.0 - last.y_m))
    assert v.worst > v.limit == 120.0  # max(3 s at 40 m/s, 30 m)
    assert main(["check", str(path)]) == 1
    assert "incomplete" in capsys.readouterr().out


@pytest.mark.slow
def test_the_same_flight_in_calm_air_reaches_the_goal(scenario, tmp_path: Path):
    path = tmp_path / "calm.mcap"
    assert fly(scenario, ROUTE, path).end is FlightEnd.GOAL_REACHED
    report = check_log(read_log(path))
    assert ViolationKind.INCOMPLETE not in {v.kind for v in report.violations}
    assert report.ok
