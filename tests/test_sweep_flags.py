"""The flags that set flight conditions: sweep lists and ranges, their [validation] overrides,
and the single values of run/fly."""

from __future__ import annotations

import argparse
import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fitl.cli import build_parser
from fitl.condition_flags import (
    override_validation,
    parse_number_list,
    parse_seed_list,
    parse_turbulence_list,
    parse_wind_grid,
    with_turbulence,
)
from fitl.conditions import conditions
from fitl.errors import UsageError
from scenarios import parse_scenario
from scenarios.model import Turbulence

DOC = {
    "name": "flags",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[0, 0], [5000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [100, -150], "goal": [4900, -150]},
    "aircraft": {"model": "c172x"},
}


def test_the_issue_example_is_four_speeds_by_eight_directions() -> None:
    speeds, directions = parse_wind_grid("0,5,10,15@0:315:45")
    assert speeds == (0.0, 5.0, 10.0, 15.0)
    assert directions == tuple(float(d) for d in range(0, 360, 45))


def test_a_range_includes_its_stop_and_steps_without_float_drift() -> None:
    assert parse_number_list("0:1:0.1") == tuple(round(k / 10, 9) for k in range(11))
    assert parse_number_list("0:9") == tuple(float(k) for k in range(10))
    assert parse_number_list("5,0:10:5") == (5.0, 0.0, 10.0)  # once each, in written order


@given(
    start=st.integers(0, 50),
    count=st.integers(1, 30),
    step=st.sampled_from([0.5, 1, 2.5, 5, 7.5, 45]),
)
def test_a_range_has_every_step_from_start_to_stop(start: int, count: int, step: float) -> None:
    stop = start + (count - 1) * step
    values = parse_number_list(f"{start}:{stop:g}:{step:g}")
    assert len(values) == count
    assert values[0] == start and values[-1] == pytest.approx(stop)
    assert all(b - a == pytest.approx(step) for a, b in itertools.pairwise(values))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("10", "SPEEDS@DIRECTIONS"),
        ("10@", "empty item"),
        ("x@270", "expected a number"),
        ("10@0:360:0", "step must be > 0"),
        ("10@90:0", "STOP is below START"),
        ("150@0", r"\[0, 100\]"),
        ("10@400", r"\[0, 360\]"),
        ("nan@0", "finite"),
        ("0:1000000:0.001@0", "at most"),
    ],
)
def test_bad_wind_grids_are_refused_with_what_is_wrong(text: str, message: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        parse_wind_grid(text)


def test_seeds_are_non_negative_integers_and_turbulence_a_known_severity() -> None:
    assert parse_seed_list("0:3,7") == (0, 1, 2, 3, 7)
    with pytest.raises(argparse.ArgumentTypeError, match="integers"):
        parse_seed_list("1.5")
    assert parse_turbulence_list("none,light,none") == (Turbulence.NONE, Turbulence.LIGHT)
    with pytest.raises(argparse.ArgumentTypeError, match="none, light, moderate, severe"):
        parse_turbulence_list("gusty")


def test_flags_replace_the_table_and_the_first_aircraft_is_the_scenarios() -> None:
    base = parse_scenario({**DOC, "validation": {"wind_mps": [3], "seeds": [4, 5]}})
    s = override_validation(
        base,
        wind=((0.0, 10.0), (90.0, 270.0)),
        turbulence=(Turbulence.LIGHT,),
        aircraft=("J3Cub", "c172x"),
    )
    assert s.aircraft.model == "J3Cub" and s.validation.aircraft == ("c172x",)
    assert s.validation.seeds == (4, 5)  # not given: the table's
    cases = conditions(s)
    assert len(cases) == 2 * 2 * 2 * 2  # models x speeds x directions x seeds
    assert {c.aircraft for c in cases} == {"J3Cub", "c172x"}
    assert {c.turbulence for c in cases} == {Turbulence.LIGHT}
    assert override_validation(base) == base


def test_an_override_the_table_refuses_names_the_flag() -> None:
    base = parse_scenario(DOC)
    with pytest.raises(UsageError, match=r"^--samples: "):
        override_validation(base, samples=200_000)
    with pytest.raises(UsageError, match=r"^--wind: the grid has"):
        override_validation(base, wind=(tuple(range(100)), tuple(range(361))), seeds=(0, 1, 2))


def test_run_and_fly_take_one_condition_and_sweep_takes_lists() -> None:
    parser = build_parser()
    run = parser.parse_args(["run", "--wind", "10@90", "--turbulence", "light", "--seed", "3"])
    assert (run.wind.speed_mps, run.turbulence, run.seed) == (10.0, Turbulence.LIGHT, 3)
    fly = parser.parse_args(["fly", "s.toml", "--route", "r.geojson", "--turbulence", "severe"])
    assert fly.turbulence is Turbulence.SEVERE
    sweep = parser.parse_args(["sweep", "--seed", "0:2", "--aircraft", "c172x,J3Cub"])
    assert sweep.seeds == (0, 1, 2) and sweep.aircraft == ("c172x", "J3Cub")
    s = with_turbulence(parse_scenario(DOC), Turbulence.MODERATE)
    assert s.sim.turbulence is Turbulence.MODERATE
