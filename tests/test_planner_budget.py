"""Every plan ends: one move budget bounds all the searches a plan runs, and a search that
spends it gives up (a NO-route outcome that says so), never runs on."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import PlanStatus, _search_common, bruteforce, constrained_theta, plan, theta
from planner.constrained_theta import annulus_offsets, annulus_radii
from planner.scenario_world import flight_margin_m, scenario_constraints, scenario_world
from planner.verify import verify_grid_route
from planner.world import Constraints, RasterWorld
from scenarios.loader import parse_scenario
from scenarios.model import Algorithm, Scenario

from .planner_cases import HEAD, hole_case

# The reviewer's lb3.toml: a 4 km corridor whose 200 m legs and 30 deg turns must weave round
# a 1.1 km coverage hole in the 240 m bands; before the budget, its search found no route in
# more than 10 minutes (a lattice of ~530 headings a cell).
LB3 = """\
name = "lb"
crs = "EPSG:4326"
[infrastructure]
line = [[10.000, 50.000], [10.030, 50.000], [10.056, 50.006]]
row_m = 60
dof_m = 300
[mission]
start = [10.002, 49.9985]
goal = [10.054, 50.0043]
altitude_m = 150
airspeed_mps = 40
[aircraft]
model = "c172x"
[[base_station]]
name = "west-sector"
position = [9.995, 49.997]
height_m = 20
gain_dbi = 5
azimuth_deg = 80
beamwidth_deg = 20
[[base_station]]
name = "mid-range"
position = [10.028, 49.996]
height_m = 30
gain_dbi = 3
max_range_m = 1200
[[base_station]]
name = "east-weak"
position = [10.06, 50.01]
height_m = 10
gain_dbi = -20
[radio]
model = "free-space"
frequency_mhz = 5800
bandwidth_mhz = 20
tx_power_dbm = 10
min_snr_db = 3
[storage]
capacity_mb = 60
video_mbps = 20
"""


def scenario(text: str) -> Scenario:
    return parse_scenario(tomllib.loads(text), "case.toml")


def moves_per_expansion(s: Scenario, world: RasterWorld) -> int:
    """What one constrained-theta expansion costs of the budget: its annulus and the goal."""
    offsets, _ = annulus_offsets(*annulus_radii(scenario_constraints(s), world))
    return len(offsets) + 1


def test_a_search_that_spends_its_budget_gives_up_and_says_so() -> None:
    s = scenario(hole_case(1000, 2000))  # found after ~50,000 expansions unbounded
    world = scenario_world(s)
    per = moves_per_expansion(s, world)
    args = (world, s.mission.start, s.mission.goal, scenario_constraints(s))
    budget = 1000 * per
    out = constrained_theta.search(*args, max_moves=budget)
    assert not out.found and out.gave_up and out.off_lattice
    # the lattice spent all but the off-lattice search's share, kept back for it (half the
    # budget at most); that search spent its share: all of the budget, and never more
    reserve = min(_search_common.off_lattice_budget(world), budget // 2)
    assert f"{(budget - reserve) // per} expansions" in out.reason
    assert budget - 2 * per < out.moves <= budget
    assert "the search gave up" in out.reason and "none is ruled out" in out.reason
    assert "off-lattice search" in out.reason and "gave up after its share" in out.reason


@pytest.mark.slow
def test_the_diagnosis_draws_from_the_same_budget() -> None:
    # no route keeps the 280 m storage bound here: the search closes, then re-plans without
    # each bound to name the binding one; those searches spend what is left of the budget
    s = scenario(HEAD.format(name="plain", sx=100, sy=175, gx=2900, gy=175))
    world = scenario_world(s)
    args = (world, s.mission.start, s.mission.goal, scenario_constraints(s))
    closed = constrained_theta.search(*args, relax=False)
    assert not closed.found and not closed.gave_up
    full = constrained_theta.search(*args)
    assert "storage constraint binds" in full.reason
    assert full.moves > closed.moves  # the diagnosis ran, and is counted
    # budget for the closing search and a few expansions more: the diagnosis gives up
    tight = closed.moves + 10 * moves_per_expansion(s, world)
    out = constrained_theta.search(*args, max_moves=tight)
    assert not out.found and not out.gave_up  # the search itself did close
    assert out.expansions == closed.expansions
    assert "which one binds is unknown" in out.reason
    assert out.moves <= tight


@pytest.mark.slow
def test_brute_force_runs_share_one_budget() -> None:
    s = scenario(hole_case(1000, 2000))
    world = scenario_world(s)
    args = (world, s.mission.start, s.mission.goal, scenario_constraints(s))
    full = bruteforce.search(*args)
    assert full.found and full.iterations > 3  # it re-plans many times
    first = theta.search(world, s.mission.start, s.mission.goal)
    budget = 3 * first.moves  # enough for about three Theta* runs, not all of them
    out = bruteforce.search(*args, max_moves=budget)
    assert out.gave_up and not out.found
    assert 2 <= out.iterations < full.iterations
    assert out.moves <= budget
    assert "the search gave up" in out.reason and "Theta* run" in out.reason


# slow: two plans of a 3 km world (1.2 s); the quick subset has a plan giving up on its budget
# through the command line (test_input_refusals.py) and the kernels' budget tests above
@pytest.mark.slow
def test_a_plan_that_spends_its_budget_is_gave_up_and_skips_the_fallback(monkeypatch) -> None:
    s = scenario(hole_case(1000, 2000))
    first_world = scenario_world(s, flight_margin_m(s), s.planner.clearance_m)
    per = moves_per_expansion(s, first_world)
    found = plan(s, Algorithm.CONSTRAINED_THETA)
    assert found.found and found.moves == found.expansions * per <= found.budget_moves
    # a budget of 2 moves a cell: the search on the first world spends it
    monkeypatch.setattr(_search_common, "BUDGET_MOVES_PER_CELL", 2)
    monkeypatch.setattr(_search_common, "MIN_BUDGET_MOVES", 0)
    r = plan(s, Algorithm.CONSTRAINED_THETA)
    assert r.status is PlanStatus.GAVE_UP and not r.found
    assert "the search gave up" in r.reason
    assert r.budget_moves == 2 * int(np.count_nonzero(first_world.free))
    # one search's worth (the lattice's and the share off it): no fallback after giving up
    assert r.off_lattice and r.budget_moves - 2 * per < r.moves <= r.budget_moves


def test_the_budget_scales_with_the_world() -> None:
    small = RasterWorld(free=np.ones((10, 10), bool), hole=np.zeros((10, 10), bool), cell_m=10)
    big = RasterWorld(
        free=np.ones((1000, 1000), bool), hole=np.zeros((1000, 1000), bool), cell_m=10
    )
    assert _search_common.move_budget(small) == _search_common.MIN_BUDGET_MOVES
    assert _search_common.move_budget(big) == _search_common.BUDGET_MOVES_PER_CELL * 1_000_000


def _open_world() -> RasterWorld:
    free = np.ones((14, 50), dtype=bool)
    free[3:11, 24:26] = False  # a wall to go round
    hole = np.zeros_like(free)
    hole[:, 10:14] = True
    return RasterWorld(free=free, hole=hole, cell_m=10.0)


OPEN_START_M, OPEN_GOAL_M = (15.0, 70.0), (485.0, 70.0)
OPEN_CONSTRAINTS = Constraints(max_turn_deg=45.0, min_leg_m=20.0, max_hole_run_m=60.0)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(budget=st.integers(min_value=0, max_value=20_000))
def test_a_budget_either_changes_nothing_or_gives_up_within_it(budget: int) -> None:
    world = _open_world()
    for search in (constrained_theta.search, theta.search, bruteforce.search):
        free = search(world, OPEN_START_M, OPEN_GOAL_M, OPEN_CONSTRAINTS)
        assert free.found
        out = search(world, OPEN_START_M, OPEN_GOAL_M, OPEN_CONSTRAINTS, max_moves=budget)
        if out.found and not (out.off_lattice and not free.off_lattice):
            # the budget sufficed: the very same search
            np.testing.assert_array_equal(out.waypoints_m, free.waypoints_m)
            assert out.expansions == free.expansions and out.moves == free.moves
        elif out.found:  # the lattice spent all but the share kept back off it: found there
            assert out.moves <= budget < free.moves + _search_common.off_lattice_budget(world)
            assert not verify_grid_route(world.free, world.cell_m, world.origin_m,
                                         out.waypoints_m, OPEN_CONSTRAINTS.max_turn_deg,
                                         OPEN_CONSTRAINTS.min_leg_m)  # fmt: skip
        else:  # constrained-theta's lattice had all but the share kept back off it
            kept = 0
            if search is constrained_theta.search:
                kept = min(_search_common.off_lattice_budget(world), budget // 2)
            assert out.gave_up and out.moves <= budget < free.moves + kept
            assert math.isfinite(out.length_m)


@pytest.mark.slow
def test_the_reviewers_corridor_gives_up_instead_of_hanging() -> None:
    s = scenario(LB3)
    r = plan(s)
    assert r.status is PlanStatus.GAVE_UP
    assert "the search gave up" in r.reason
    world = scenario_world(s, flight_margin_m(s), s.planner.clearance_m)  # plan's first world
    assert 0 < r.moves <= _search_common.move_budget(world) == r.budget_moves
