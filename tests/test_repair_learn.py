"""What a failed case teaches (fitl.repair_learn), from real check reports of synthetic logs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from fitl.repair_learn import MARGIN_SAFETY_M, Learner
from flightsim.terrain_following import TerrainWarning
from logs import check_log, read_log
from logs.synthetic import synthetic_flight, write_flight
from planner import EdgeMargin, LocalConstraints, TurnLimit, ZoneClearance
from scenarios import load_scenario
from scenarios.model import NoFlyZone

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "repair"
ROW = {"case": "wind=20@270,seed=0", "wind_mps": 20.0, "wind_from_deg": 270.0}


def _case(tmp_path: Path, scenario, offset_m: float) -> Path:
    """A case folder as a sweep keeps it: the flight's log and its check report."""
    folder = tmp_path / "case"
    folder.mkdir()
    write_flight(folder / "flight.mcap", scenario, synthetic_flight(scenario, offset_m=offset_m))
    report = check_log(read_log(folder / "flight.mcap"))
    (folder / "check.json").write_text(json.dumps(report.to_dict()))
    return folder


def _route(scenario, offset_m: float) -> np.ndarray:
    """The planned route: the line's parallel at ``offset_m`` on the start's (right) side."""
    return np.asarray(scenario.infrastructure.line.offset_curve(-offset_m).coords)


@pytest.fixture(scope="module")
def bend70():
    return load_scenario(EXAMPLES / "bend70.toml")


def test_a_dof_excursion_asks_the_flown_cross_track_error_as_margin(tmp_path, bend70) -> None:
    case = _case(tmp_path, bend70, 290.0)  # 5 m beyond dof_m 285 all the way
    learner = Learner(bend70, _route(bend70, 272.0), LocalConstraints())
    findings = learner.learn(ROW, case)
    assert findings and {f.kind for f in findings} == {"dof"}
    assert not any(f.unmet for f in findings)
    (margin,) = set(learner.constraints().margins)
    # 18 m flown off a route that kept 13 m from the DOF: 18 m from it, and the safety
    assert margin.dof_margin_m == pytest.approx(18.0 + MARGIN_SAFETY_M, abs=0.6)
    assert margin.row_margin_m == 0.0
    assert (
        "from the DOF" in findings[0].constraint and "in 20 m/s from 270 deg" in findings[0].line()
    )
    assert learner.tries()[0] == learner.constraints()  # what the next round plans under first


def test_a_corridor_narrower_than_the_flown_error_cannot_be_repaired(tmp_path, bend70) -> None:
    case = _case(tmp_path, bend70, 290.0)
    learner = Learner(bend70, _route(bend70, 215.5), LocalConstraints())  # 74.5 m off
    (finding,) = {f.unmet for f in learner.learn(ROW, case)}
    assert finding.startswith("the corridor (70 m) is narrower than the flown cross-track error")
    assert "in 20 m/s from 270 deg" in finding
    assert learner.constraints().empty


def test_a_margin_with_no_room_beside_the_other_edges_becomes_a_smaller_turn(
    tmp_path, bend70
) -> None:
    case = _case(tmp_path, bend70, 290.0)
    planned = _route(bend70, 250.0)
    bend = float(shapely.line_locate_point(bend70.infrastructure.line, shapely.Point(2000, 0)))
    # the ROW side already asks 30 m there: 42 m more from the DOF leaves no 14 m cell
    asked = LocalConstraints(margins=(EdgeMargin(0.0, 5000.0, row_margin_m=30.0),))
    corner = [2000.0 + 250.0 * np.tan(np.radians(17.5)), -250.0]  # the parallels' corner
    planned_bent = np.vstack([planned[:1], [corner], planned[-1:]])
    learner = Learner(bend70, planned_bent, asked)
    findings = learner.learn(ROW, case)
    assert all(not f.unmet for f in findings), [f.line() for f in findings]
    limits = learner.constraints().turn_limits
    assert limits and all(isinstance(t, TurnLimit) for t in limits)
    assert all(t.from_m <= bend <= t.to_m for t in limits)
    assert all(t.max_turn_deg < 35.0 for t in limits)


def test_a_no_fly_incursion_asks_a_clearance_of_that_zone(tmp_path, bend70) -> None:
    zone = shapely.Polygon([(500, -300), (800, -300), (800, -270), (500, -270)])
    scenario = dataclasses.replace(bend70, no_fly=(NoFlyZone("tower", zone),))
    case = _case(tmp_path, scenario, 285.0 - 1.0)  # flies through the zone's top
    learner = Learner(scenario, _route(scenario, 250.0), LocalConstraints())
    findings = [f for f in learner.learn(ROW, case) if f.kind == "no_fly"]
    assert findings and not findings[0].unmet
    (clearance,) = set(learner.constraints().clearances)
    assert isinstance(clearance, ZoneClearance) and clearance.zone == "tower"
    # the planned route kept 20 m from it; the flight went 14 m in: at least 34 m
    assert clearance.clearance_m >= 20.0 + 14.0


def test_a_storage_overflow_asks_a_shorter_hole_stretch_there(tmp_path) -> None:
    from planner.scenario_world import scenario_constraints

    from .planner_cases import hole_case
    from .test_planner import scenario

    s = scenario(hole_case(1000, 2000))  # a 1 km hole at y = 175; d_zero 300 m
    case = _case(tmp_path, s, 175.0)
    learner = Learner(s, _route(s, -175.0), LocalConstraints())  # the left side: y = +175
    findings = [f for f in learner.learn(ROW, case) if f.kind == "storage_overflow"]
    assert findings and not findings[0].unmet, [f.line() for f in findings]
    (stretch,) = set(learner.constraints().hole_stretches)
    assert stretch.max_run_m < scenario_constraints(s).max_hole_run_m
    assert stretch.from_m < 2000.0 and stretch.to_m > 1300.0  # where the buffer was full


def test_a_loss_of_control_asks_a_smaller_turn_where_it_happened(tmp_path, bend70) -> None:
    folder = tmp_path / "case"
    folder.mkdir()
    lost = {"kind": "loss_of_control", "t_start_s": 40.0, "t_end_s": 41.0, "worst": 60.0,
            "limit": 45.0, "chainage_m": 2000.0, "chainage_from_m": 1990.0,
            "chainage_to_m": 2010.0, "detail": "upset"}  # fmt: skip
    (folder / "check.json").write_text(json.dumps({"ok": False, "violations": [lost]}))
    route = np.array([[0.0, -250.0], [2078.8, -250.0], [3658.8, 856.3]])  # one 35 deg turn
    learner = Learner(bend70, route, LocalConstraints())
    (finding,) = learner.learn(ROW, folder)
    (limit,) = learner.constraints().turn_limits
    assert limit.from_m <= 2000.0 <= limit.to_m and limit.to_m - limit.from_m < 1000.0
    assert limit.max_turn_deg == pytest.approx(0.75 * 35.0, abs=0.2)
    assert "turns <= 26" in finding.constraint and "upset" in finding.line()


def _ground_case(tmp_path: Path, chainage_m: tuple[float, float]) -> Path:
    folder = tmp_path / "ground"
    folder.mkdir()
    v = {"kind": "altitude", "chainage_from_m": chainage_m[0], "chainage_to_m": chainage_m[1],
         "detail": "59 m above the route's 258 m", "worst": 59.0, "limit": 30.0}  # fmt: skip
    (folder / "check.json").write_text(json.dumps({"violations": [v]}))
    return folder


def test_an_altitude_violation_over_the_ground_says_the_warning_of_its_place(
    tmp_path, bend70
) -> None:
    warnings = (
        TerrainWarning(
            "terrain too steep: the ground climbs 18% at its steepest, near km 0.5 of the route"
            " (chainage km 1.00 of the line; lon 0, lat 0)",
            1000.0,
        ),
        TerrainWarning(
            "terrain too steep: the ground falls 20% at its steepest, near km 2.5 of the route"
            " (chainage km 3.00 of the line; lon 0, lat 0)",
            3000.0,
        ),
    )
    case = _ground_case(tmp_path, (2800.0, 3400.0))
    learner = Learner(bend70, _route(bend70, 250.0), LocalConstraints(), warnings)
    (finding,) = learner.learn(ROW, case)
    assert finding.unmet == f"{warnings[1].text}: no planning bound changes the ground"
    assert not learner.constraints().margins  # nothing learnt: the ground is not a bound
    # without a warning (flat ground) nothing is claimed of the ground
    (plain,) = Learner(bend70, _route(bend70, 250.0), LocalConstraints()).learn(ROW, case)
    assert plain.unmet == "the repair learns nothing from an 'altitude' violation"
