"""Planner hand cases on scenarios: backtracking, coverage holes, unreachable goals, files."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from planner import (
    ALGORITHMS,
    PlanStatus,
    RouteError,
    constrained_theta,
    plan,
    read_route,
    route_to_geojson,
    verify_route,
)
from planner.scenario_world import scenario_constraints, scenario_world
from routes import Constraint
from scenarios import load_scenario
from scenarios.catalog import resolve_scenario
from scenarios.coverage import hole_mask
from scenarios.loader import parse_scenario
from scenarios.model import Algorithm, Scenario

from .planner_cases import CONCAVE, HEAD, UNREACHABLE, hole_case


def scenario(text: str) -> Scenario:
    return parse_scenario(tomllib.loads(text), "case.toml")


def longest_hole_stretch_m(s: Scenario, pts: np.ndarray, step_m: float = 1.0) -> float:
    seg = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.arange(0.0, along[-1], step_m)
    inside = hole_mask(s, np.interp(d, along, pts[:, 0]), np.interp(d, along, pts[:, 1]))
    best = run = 0
    for v in inside:
        run = run + 1 if v else 0
        best = max(best, run)
    return best * step_m


def test_every_algorithm_is_registered() -> None:
    assert set(ALGORITHMS) == set(Algorithm)


def test_concave_obstacle_is_rounded() -> None:
    # the seed's greedy search ran into the U's pocket and had to backtrack; the heuristic
    # (path length to the goal round the obstacles) never leads into it
    s = scenario(CONCAVE)
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND
    assert verify_route(s, r.waypoints_m) == []
    x, y = r.waypoints_m.T
    assert not ((x > 1400) & (x < 1650) & (y > 140) & (y < 210)).any()  # not in the pocket
    np.testing.assert_allclose(r.waypoints_m[0], s.mission.start)
    np.testing.assert_allclose(r.waypoints_m[-1], s.mission.goal)


@pytest.mark.slow
def test_hole_longer_than_d_zero_is_skirted() -> None:
    s = scenario(hole_case(1000, 2000))
    straight = np.array([s.mission.start, s.mission.goal])
    assert longest_hole_stretch_m(s, straight) > s.d_zero_m  # the straight line would overflow
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND
    assert verify_route(s, r.waypoints_m) == []
    assert longest_hole_stretch_m(s, r.waypoints_m) <= s.d_zero_m
    # it dips into the covered lane near the line to get past the hole
    assert r.waypoints_m[:, 1].min() < 110


def test_hole_shorter_than_d_zero_is_crossed_straight() -> None:
    s = scenario(hole_case(1400, 1500))
    straight = np.array([s.mission.start, s.mission.goal])
    crossing = longest_hole_stretch_m(s, straight)
    assert 0 < crossing < s.d_zero_m
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND
    assert verify_route(s, r.waypoints_m) == []
    assert r.length_m < 1.01 * math.dist(s.mission.start, s.mission.goal)


@pytest.mark.parametrize("algorithm", list(Algorithm))
def test_unreachable_goal_is_no_route_with_a_reason(algorithm: Algorithm) -> None:
    r = plan(scenario(UNREACHABLE), algorithm)
    assert r.status is PlanStatus.INFEASIBLE  # proved: no free connection at all
    assert r.headline.startswith("no feasible route")
    assert len(r.waypoints_m) == 0
    assert "unreachable" in r.reason and "\n" not in r.reason


@pytest.mark.slow  # an exhausted search of every (cell, heading, stretch) label, 3 times
def test_storage_bound_closes_the_search_when_no_lane_exists() -> None:
    # the hole spans the whole corridor height once the lane stations are gone
    text = hole_case(1000, 2000).split('\n[[base_station]]\nname = "lane0"')[0]
    text += "".join(
        f'\n[[base_station]]\nname = "up{x}"\nposition = [{x}, 250]\nmax_range_m = 110\n'
        for x in list(range(0, 1000, 100)) + list(range(2100, 3001, 100))
    )
    s = scenario(text)
    out = constrained_theta.search(
        scenario_world(s), s.mission.start, s.mission.goal, scenario_constraints(s)
    )
    assert not out.found and not out.gave_up and not out.proved
    assert "storage constraint binds" in out.reason and "not ruled out" in out.reason
    # the plan (two worlds, one budget) ends without a route and proves nothing either way
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status in (PlanStatus.NOT_FOUND, PlanStatus.GAVE_UP)
    assert r.headline.startswith("no route found")


def test_baselines_ignore_the_turn_limit_but_not_the_corridor() -> None:
    s = scenario(hole_case(1000, 2000))
    r = plan(s, Algorithm.THETA)
    assert r.status is PlanStatus.FOUND
    kinds = {v.constraint for v in verify_route(s, r.waypoints_m)}
    assert Constraint.STORAGE in kinds  # Theta* flies straight through the long hole
    assert not kinds & {Constraint.CORRIDOR, Constraint.NO_FLY}


@pytest.mark.slow
def test_default_scenario_plans_a_valid_route(tmp_path) -> None:
    s = load_scenario(resolve_scenario("powerline"))
    r = plan(s)
    assert r.status is PlanStatus.FOUND and r.algorithm is Algorithm.CONSTRAINED_THETA
    assert verify_route(s, r.waypoints_m) == []
    doc = route_to_geojson(s, r)
    line = doc["features"][0]
    assert line["geometry"]["type"] == "LineString"
    assert all(
        len(c) == 3 and c[2] == s.mission.altitude_m for c in line["geometry"]["coordinates"]
    )
    for key in ("scenario", "algorithm", "length_m", "plan_time_s", "expansions", "iterations"):
        assert key in line["properties"]
    path = tmp_path / "route.geojson"
    path.write_text(json.dumps(doc))
    back = read_route(path, s)
    np.testing.assert_allclose(back[:, :2], r.waypoints_m, atol=1e-3)
    np.testing.assert_allclose(back[:, 2], s.mission.altitude_m)
    np.testing.assert_allclose(back[0, :2], s.mission.start, atol=1e-3)
    np.testing.assert_allclose(back[-1, :2], s.mission.goal, atol=1e-3)


@pytest.mark.parametrize(
    "content, expected",
    [
        ("{not json", "not valid JSON"),
        ('{"type": "FeatureCollection", "features": []}', "no features"),
        ('{"type": "Point", "coordinates": [1, 2]}', "expected a FeatureCollection"),
        ('{"type": "LineString", "coordinates": [[10, 50]]}', "at least 2"),
        ('{"type": "LineString", "coordinates": [[10, 50], [10, "x"]]}', "position 1"),
        ('{"type": "LineString", "coordinates": [[10, 50], [10, 95]]}', "lon/lat"),
    ],
)
def test_read_route_names_the_file_and_the_problem(tmp_path, content: str, expected: str) -> None:
    s = scenario(UNREACHABLE)
    path = tmp_path / "bad.geojson"
    path.write_text(content)
    with pytest.raises(RouteError) as e:
        read_route(path, s)
    assert str(e.value).startswith(str(path)) and expected in str(e.value)


def test_a_no_fly_zone_off_the_planning_grid_is_ignored() -> None:
    # issue 9: a zone beyond the grid's edge crashed the rasterizer (negative dimensions)
    far = '\n[[no_fly]]\nname = "far"\npolygon = [[9e3, 9e3], [9.1e3, 9e3], [9.1e3, 9.1e3]]\n'
    far += '\n[[base_station]]\nname = "all"\nposition = [1500, 0]\nmax_range_m = 5000\n'
    s = scenario(HEAD.format(name="far", sx=100, sy=175, gx=2900, gy=175) + far)
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND
    assert verify_route(s, r.waypoints_m) == []


# Two zones across the corridor leave a 4 m gap at y in [173.3, 177.3], under half a 10 m cell
# and off the cell grid: every cell of the gap touches a zone.
NARROW_GAP = """
[[no_fly]]
name = "south"
polygon = [[1500, -400], [1520, -400], [1520, 173.3], [1500, 173.3]]

[[no_fly]]
name = "north"
polygon = [[1500, 177.3], [1520, 177.3], [1520, 400], [1500, 400]]

[[base_station]]
name = "all"
position = [1500, 0]
max_range_m = 5000
"""


def test_a_passage_narrower_than_a_cell_is_flown_through() -> None:
    # counterexample: the world blocked every cell touching a zone, so the gap disappeared
    s = scenario(HEAD.format(name="gap", sx=100, sy=175.3, gx=2900, gy=175.3) + NARROW_GAP)
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND, r.reason
    assert verify_route(s, r.waypoints_m) == []
    # no clearance fits in a 4 m gap: the fallback plans touching-forbidden only, and says so
    assert r.clearance_m is not None and 0 < r.clearance_m < 2.0
    props = route_to_geojson(s, r)["features"][0]["properties"]
    assert props["clearance_m"] == round(r.clearance_m, 2)


def test_the_route_keeps_the_clearance_where_there_is_room() -> None:
    s = scenario(CONCAVE)
    assert s.planner.clearance_m == 20.0
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.FOUND
    assert r.clearance_m is not None and r.clearance_m > s.planner.clearance_m
