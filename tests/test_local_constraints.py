"""Local planning constraints (planner.local): each bound holds in its chainage range only."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from planner import (
    EdgeMargin,
    HoleStretch,
    LocalConstraints,
    PlannerError,
    PlanStatus,
    TurnLimit,
    ZoneClearance,
    plan,
    verify_route,
)
from scenarios.model import Algorithm

from .planner_cases import CONCAVE, HEAD, hole_case
from .test_planner import longest_hole_stretch_m, scenario

COVERED = """
[[base_station]]
name = "all"
position = [1500, 0]
max_range_m = 5000
"""
STRAIGHT = HEAD.format(name="straight", sx=100, sy=175, gx=2900, gy=175) + COVERED


def _separation_at(s, waypoints: np.ndarray, x_m: np.ndarray) -> np.ndarray:
    """The route's separation from the line (y = 0) where it passes each x (it runs east)."""
    return np.abs(np.interp(x_m, waypoints[:, 0], waypoints[:, 1]))


def test_no_local_bound_plans_the_same_route() -> None:
    s = scenario(CONCAVE)
    a = plan(s, Algorithm.CONSTRAINED_THETA)
    b = plan(s, Algorithm.CONSTRAINED_THETA, LocalConstraints())
    assert a.found and b.found
    np.testing.assert_array_equal(a.waypoints_m, b.waypoints_m)


def test_an_edge_margin_holds_in_its_range_and_nowhere_else() -> None:
    s = scenario(STRAIGHT)
    free = plan(s, Algorithm.CONSTRAINED_THETA)
    assert free.found and np.allclose(free.waypoints_m[:, 1], 175.0)  # straight along y = 175
    local = LocalConstraints(margins=(EdgeMargin(1200.0, 1800.0, row_margin_m=200.0),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert r.status is PlanStatus.FOUND
    assert verify_route(s, r.waypoints_m) == []
    inside = _separation_at(s, r.waypoints_m, np.arange(1200.0, 1801.0, 5.0))
    assert inside.min() >= s.infrastructure.row_m + 200.0
    # outside the range (less the legs it takes to get there) the route is free to come back
    assert _separation_at(s, r.waypoints_m, np.array([150.0]))[0] < 200.0


def test_a_dof_margin_keeps_the_route_nearer_the_line() -> None:
    s = scenario(HEAD.format(name="far", sx=100, sy=280, gx=2900, gy=280) + COVERED)
    local = LocalConstraints(margins=(EdgeMargin(1000.0, 2000.0, dof_margin_m=150.0),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert r.found
    inside = _separation_at(s, r.waypoints_m, np.arange(1000.0, 2001.0, 5.0))
    assert inside.max() <= s.infrastructure.dof_m - 150.0


def test_a_zone_clearance_keeps_the_route_that_far_from_the_zone() -> None:
    s = scenario(CONCAVE)
    base = plan(s, Algorithm.CONSTRAINED_THETA)
    local = LocalConstraints(clearances=(ZoneClearance("u-block", 45.0),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert base.found and r.found
    assert base.clearance_m is not None and base.clearance_m < 45.0
    assert r.clearance_m is not None and r.clearance_m > 45.0
    # another zone's name asks nothing
    other = plan(s, Algorithm.CONSTRAINED_THETA, LocalConstraints((), (ZoneClearance("x", 45),)))
    np.testing.assert_array_equal(other.waypoints_m, base.waypoints_m)


@pytest.mark.slow
def test_a_local_hole_stretch_bound_shortens_the_stretch_there() -> None:
    s = scenario(hole_case(1400, 1500))
    base = plan(s, Algorithm.CONSTRAINED_THETA)
    crossing = longest_hole_stretch_m(s, base.waypoints_m)
    assert base.found and crossing > 60.0
    local = LocalConstraints(hole_stretches=(HoleStretch(1000.0, 2000.0, max_run_m=60.0),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert r.found and verify_route(s, r.waypoints_m) == []
    assert longest_hole_stretch_m(s, r.waypoints_m) <= 60.0
    assert r.waypoints_m[:, 1].min() < 110  # through the covered lane near the line


def _turns_deg(waypoints: np.ndarray) -> np.ndarray:
    d = np.diff(waypoints, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.degrees(np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi))


def test_a_turn_limit_reaches_the_search() -> None:
    s = scenario(STRAIGHT)
    detour = (EdgeMargin(1200.0, 1800.0, row_margin_m=200.0),)
    base = plan(s, Algorithm.CONSTRAINED_THETA, LocalConstraints(margins=detour))
    assert base.found and 5.0 < _turns_deg(base.waypoints_m).max() <= 20.0
    wide = LocalConstraints(margins=detour, turn_limits=(TurnLimit(0, 1, 20),))
    np.testing.assert_array_equal(plan(s, None, wide).waypoints_m, base.waypoints_m)
    tight = LocalConstraints(margins=detour, turn_limits=(TurnLimit(0, 1, 5),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, tight)
    # no 5 deg route on the cell-centre lattice; off it, one that keeps the tight limit
    assert r.status is PlanStatus.FOUND and r.off_lattice
    assert _turns_deg(r.waypoints_m).max() <= 5.0 + 1e-6


def test_constraints_merge_in_one_order() -> None:
    a = LocalConstraints(margins=(EdgeMargin(5, 6, 1), EdgeMargin(1, 2, 3)))
    b = LocalConstraints(margins=(EdgeMargin(1, 2, 3),), turn_limits=(TurnLimit(0, 1, 20),))
    assert a.plus(b) == b.plus(a)
    assert len(a.plus(b)) == 3 and not a.plus(b).empty and LocalConstraints().empty


@pytest.mark.parametrize(
    "make",
    [
        lambda: EdgeMargin(10, 5),
        lambda: EdgeMargin(0, math.inf),
        lambda: EdgeMargin(0, 1, row_margin_m=-1),
        lambda: ZoneClearance("", 5),
        lambda: HoleStretch(0, 1, -5),
        lambda: TurnLimit(0, 1, 0),
        lambda: LocalConstraints(margins=[EdgeMargin(0, 1)]),  # a list, not a tuple
    ],
)
def test_bad_bounds_are_refused(make) -> None:
    with pytest.raises(PlannerError):
        make()


def test_the_margin_range_is_along_the_line_not_along_x() -> None:
    # the sanity of the chainage: a point's chainage is its distance along the line
    s = scenario(STRAIGHT)
    assert shapely.line_locate_point(s.infrastructure.line, shapely.Point(1500, 175)) == 1500
