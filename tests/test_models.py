"""Shipped fixed-wing models on the default scenario: what issue 13's models table measures,
held by real JSBSim flights (the crosswind one flies the planned 40 km route: slow)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fitl.campaign_cases import Case, CaseJob, Verdict, fly_case
from fitl.conditions import Condition
from flightsim import FlightEnd, fly
from logs import check_log, read_log
from scenarios import load_scenario, resolve_scenario
from scenarios.model import Scenario, Turbulence


@pytest.fixture(scope="module")
def powerline() -> Scenario:
    return load_scenario(resolve_scenario("powerline"))


@pytest.fixture(scope="module")
def route(powerline_waypoints_m: np.ndarray) -> np.ndarray:
    """powerline's planned route (conftest plans it once, not at import)."""
    return powerline_waypoints_m


def at(scenario: Scenario, airspeed_mps: float) -> Scenario:
    return dataclasses.replace(
        scenario, mission=dataclasses.replace(scenario.mission, airspeed_mps=airspeed_mps)
    )


@pytest.mark.slow
def test_a_fast_trainer_holds_powerline_in_a_crosswind(tmp_path, powerline, route) -> None:
    # the t6texan2 at 50 m/s, 60 m/s over the ground downwind: with the fly-by turn begun 2 s
    # of flight per 180 degrees early it ran 33 m off the route (issue 13's target: 25)
    path = tmp_path / "t6.mcap"
    outcome = fly(at(powerline, 50.0), route, path, aircraft_model="t6texan2", wind=(10.0, 270.0))
    log = read_log(path)
    assert outcome.end is FlightEnd.GOAL_REACHED
    assert check_log(log).ok
    crosstrack_m = np.abs(log.frames["/aircraft/state"].crosstrack_m.to_numpy())
    assert np.nanmax(crosstrack_m) <= 25.0


@pytest.mark.slow
def test_a_sweep_case_the_fuel_cannot_fly_is_not_flyable(powerline) -> None:
    # the pc7 passes the envelope check, but its engine's one tank runs dry before the route ends
    # (start to goal straight: 38 km, 850 s at 45 m/s; at most 80 % of its 810 s is planned)
    m = powerline.mission
    straight = np.array([[*m.start, m.altitude_m], [*m.goal, m.altitude_m]])
    case = Case(0, Condition("pc7", 0.0, 270.0, Turbulence.NONE, 0), "aircraft=pc7")
    row = fly_case(CaseJob(at(powerline, 45.0), straight), case).row
    assert row["verdict"] == Verdict.NOT_FLYABLE.value
    assert "not enough fuel: its tank 0 runs dry" in row["reason"]
