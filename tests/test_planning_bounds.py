"""The planner's bounds (its grid fits in memory and resolves the corridor) are checked by what
plans, not by loading a scenario: a route flown from a ground station needs no grid."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fitl.cli import main
from planner import PlannerError, plan
from routes import waypoints_to_geojson
from scenarios import load_scenario
from scenarios.planning import planning_problem

from .conftest import BASE_TOML, FLYABLE_TOML

WIDE = "dof_m = 20000\n[planner]\ncell_m = 1"  # a 12 km corridor of 1 m cells: far over 4 GiB
COARSE = "dof_m = 300\n[planner]\ncell_m = 5000"  # cells wider than the 250 m corridor


@pytest.mark.parametrize(
    ("edit", "phrase"), [(WIDE, "planning grid of about"), (COARSE, "cannot resolve")]
)
def test_a_scenario_past_the_planners_bounds_loads_and_plan_refuses_it(
    write_scenario, capsys: pytest.CaptureFixture[str], tmp_path: Path, edit: str, phrase: str
) -> None:
    path = write_scenario(BASE_TOML.replace("dof_m = 300", edit))
    scenario = load_scenario(path)  # a valid scenario: a given route flies in it
    assert planning_problem(scenario) is not None
    out = tmp_path / "route.geojson"
    for argv in (["plan", str(path), "-o", str(out)], ["run", str(path), "-o", str(tmp_path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"fitl {argv[0]}: {path}: planner.cell_m: ") and phrase in err, err
        assert "Traceback" not in err
    assert not out.exists() and not (tmp_path / "flight.mcap").exists()
    with pytest.raises(PlannerError, match=rf"unit: planner\.cell_m: .*{phrase}"):
        plan(scenario)  # the library's own refusal, before the grid is allocated
    assert main(["validate", str(path)]) == 0
    assert "planning        not at these cells" in capsys.readouterr().out


def test_a_scenario_within_the_bounds_has_no_planning_problem(write_scenario) -> None:
    assert planning_problem(load_scenario(write_scenario(BASE_TOML))) is None


@pytest.mark.slow
def test_a_given_route_flies_in_a_corridor_too_wide_to_plan(
    write_scenario, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """The case a new user met: a route imported over a 12 km corridor, flown, not refused."""
    path = write_scenario(FLYABLE_TOML.replace("dof_m = 300", WIDE))
    scenario = load_scenario(path)
    route = tmp_path / "route.geojson"
    ends = [scenario.mission.start, scenario.mission.goal]
    route.write_text(json.dumps(waypoints_to_geojson(scenario, ends, {})), encoding="utf-8")
    log = tmp_path / "flight.mcap"
    assert main(["fly", str(path), "--route", str(route), "-o", str(log)]) == 0
    assert "goal_reached" in capsys.readouterr().out
    assert main(["check", str(log)]) == 0
