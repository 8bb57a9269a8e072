"""The cases of a [validation] table: the grid, Monte Carlo draws, ids, applying a case."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fitl.conditions import Condition, case_ids, conditions
from scenarios import parse_scenario
from scenarios.model import Scenario, Turbulence, Validation

DOC = {
    "name": "cond",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[0, 0], [5000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [100, -150], "goal": [4900, -150]},
    "aircraft": {"model": "c172x"},
}


def _scenario(**validation: object) -> Scenario:
    return parse_scenario({**DOC, "validation": validation})


def test_the_default_table_is_one_calm_case_of_the_scenarios_aircraft() -> None:
    (case,) = conditions(parse_scenario(DOC))
    assert case == Condition("c172x", 0.0, 270.0, Turbulence.NONE, 0)
    assert case.case_id(with_aircraft=False) == "wind=0@270,seed=0"


def test_the_grid_is_every_combination_once_in_a_fixed_order() -> None:
    s = _scenario(
        wind_mps=[0, 10],
        wind_from_deg=[0, 90, 180],
        turbulence=["none", "light"],
        seeds=[1, 2],
        aircraft=["J3Cub", "c172x"],  # c172x is the scenario's own: not flown twice
    )
    cases = conditions(s)
    assert len(cases) == 2 * 2 * 3 * 2 * 2
    assert len({c.case_id() for c in cases}) == len(cases)
    assert [c.aircraft for c in cases[:24]] == ["c172x"] * 24
    assert cases[0] == Condition("c172x", 0.0, 0.0, Turbulence.NONE, 1)
    assert cases[1] == Condition("c172x", 0.0, 0.0, Turbulence.NONE, 2)
    assert cases[-1] == Condition("J3Cub", 10.0, 180.0, Turbulence.LIGHT, 2)
    assert conditions(s) == cases


def test_ids_name_turbulence_only_when_there_is_some() -> None:
    c = Condition("c172x", 12.5, 45.0, Turbulence.MODERATE, 3)
    assert c.case_id() == "wind=12.5@45,turbulence=moderate,seed=3,aircraft=c172x"
    assert c.wind == "12.5@45"


def test_monte_carlo_draws_are_reproducible_bounded_and_rounded() -> None:
    s = _scenario(wind_mps=[2, 14], wind_from_deg=[30, 120], seeds=[7], samples=50)
    cases = conditions(s)
    assert cases == conditions(s)
    assert len(cases) == 50
    assert all(2 <= c.wind_mps <= 14 and 30 <= c.wind_from_deg <= 120 for c in cases)
    assert all(round(c.wind_mps, 2) == c.wind_mps for c in cases)
    assert len({c.wind_mps for c in cases}) > 40  # drawn, not one value repeated
    other = conditions(_scenario(wind_mps=[2, 14], wind_from_deg=[30, 120], seeds=[8], samples=50))
    assert other != cases


def test_a_single_valued_range_draws_that_value() -> None:
    cases = conditions(_scenario(wind_mps=[5], wind_from_deg=[90], samples=3))
    assert {(c.wind_mps, c.wind_from_deg) for c in cases} == {(5.0, 90.0)}


@given(
    speed=st.floats(0, 100),
    direction=st.floats(0, 360),
    turbulence=st.sampled_from(list(Turbulence)),
    seed=st.integers(0, 2**31 - 1),  # JSBSim's seed is a C int (SimSettings refuses more)
)
def test_apply_sets_exactly_the_flight_conditions(
    speed: float, direction: float, turbulence: Turbulence, seed: int
) -> None:
    base = parse_scenario(DOC)
    case = Condition("J3Cub", speed, direction, turbulence, seed)
    flown = case.apply(base)
    assert (flown.sim.wind_mps, flown.sim.wind_from_deg) == (speed, direction)
    assert (flown.sim.turbulence, flown.sim.seed, flown.aircraft.model) == (
        turbulence,
        seed,
        "J3Cub",
    )
    assert dataclasses.replace(flown, sim=base.sim, aircraft=base.aircraft) == base


@pytest.mark.parametrize(
    "bad",
    [
        {"aircraft": "", "wind_mps": 0, "wind_from_deg": 0},
        {"aircraft": "c172x", "wind_mps": -1, "wind_from_deg": 0},
        {"aircraft": "c172x", "wind_mps": 0, "wind_from_deg": 400},
    ],
)
def test_a_condition_is_validated_on_construction(bad: dict) -> None:
    with pytest.raises(ValueError):
        Condition(turbulence=Turbulence.NONE, seed=0, **bad)


def test_the_case_count_matches_the_expansion() -> None:
    for table in ({}, {"wind_mps": [0, 5, 10], "aircraft": ["J3Cub"]}, {"samples": 9}):
        s = _scenario(**table)
        assert len(conditions(s)) == s.validation.case_count
    assert Validation(samples=4, turbulence=(Turbulence.NONE, Turbulence.LIGHT)).case_count == 8


def test_case_ids_name_the_aircraft_only_when_several_fly_and_are_unique() -> None:
    one = conditions(_scenario(wind_mps=[0, 5]))
    assert case_ids(one) == ["wind=0@270,seed=0", "wind=5@270,seed=0"]
    two = conditions(_scenario(aircraft=["J3Cub"]))
    assert case_ids(two) == ["wind=0@270,seed=0,aircraft=c172x", "wind=0@270,seed=0,aircraft=J3Cub"]
    same = [Condition("c172x", 5.0, 90.0, Turbulence.NONE, 3)] * 3
    assert case_ids(same) == ["wind=5@90,seed=3", "wind=5@90,seed=3,n=2", "wind=5@90,seed=3,n=3"]
