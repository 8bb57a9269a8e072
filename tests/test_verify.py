"""The independent route verifier: each constraint caught where it fails, clean routes pass."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from planner._kernels import segment_clear
from planner.verify import verify_grid_route
from routes import Constraint, RouteViolation, verify_route
from scenarios.loader import parse_scenario

from .planner_cases import CONCAVE, HEAD, hole_case

PLAIN = (
    HEAD.format(name="plain", sx=100, sy=175, gx=2900, gy=175)
    + """
[[base_station]]
name = "all"
position = [1500, 0]
max_range_m = 5000
"""
)
S = parse_scenario(tomllib.loads(PLAIN), "plain.toml")  # max_turn 30, min_leg 50
U = parse_scenario(tomllib.loads(CONCAVE), "concave.toml")  # S with a U-shaped no-fly zone


def kinds(violations: list[RouteViolation]) -> list[tuple[Constraint, int]]:
    return [(v.constraint, v.index) for v in violations]


def test_clean_route_passes() -> None:
    route = [(100, 175), (1000, 175), (1300, 90), (1800, 90), (2900, 175)]
    assert verify_route(S, route) == []
    assert verify_route(U, route) == []


def test_turn_over_the_limit_is_reported_at_its_waypoint() -> None:
    route = [(100, 175), (1000, 175), (1100, 275), (2900, 275)]  # 45 deg at waypoint 1
    v = verify_route(S, route)
    assert (Constraint.TURN, 1) in kinds(v)
    msg = next(x.message for x in v if x.constraint is Constraint.TURN)
    assert "waypoint 1" in msg and "45.0 deg" in msg and "900 m along" in msg


def test_short_leg_ending_in_a_turn_is_reported_but_the_last_leg_is_exempt() -> None:
    v = verify_route(S, [(100, 175), (130, 175), (800, 200), (2900, 175)])
    assert (Constraint.LEG, 0) in kinds(v)
    assert verify_route(S, [(100, 175), (2870, 170), (2900, 175)]) == []


def test_straight_on_waypoints_do_not_split_a_leg() -> None:
    assert verify_route(S, [(100, 175), (120, 175), (140, 175), (2900, 175)]) == []


def test_corridor_both_edges_and_no_fly() -> None:
    near = verify_route(S, [(100, 175), (800, 40), (2900, 175)])  # dips under row_m = 50
    assert (Constraint.CORRIDOR, 0) in kinds(near)
    far = verify_route(S, [(100, 175), (800, 310), (2900, 175)])  # over dof_m = 300
    assert (Constraint.CORRIDOR, 0) in kinds(far)
    # how far: the worst of the leg's points, its end 310 m north of the line
    assert "leg 0 (0-713 m along the route) goes 310.0 m from the line; dof_m is 300" in [
        x.message for x in far
    ]
    through = verify_route(U, [(100, 175), (2900, 175)])  # the U-shaped zone's pocket wall
    assert (Constraint.NO_FLY, 0) in kinds(through)
    assert "u-block" in next(x.message for x in through if x.constraint is Constraint.NO_FLY)


def test_long_hole_stretch_is_a_storage_violation() -> None:
    s = parse_scenario(tomllib.loads(hole_case(1000, 2000)), "hole.toml")
    v = verify_route(s, [s.mission.start, s.mission.goal])
    assert [x.constraint for x in v] == [Constraint.STORAGE]
    assert "d_zero_m 300" in v[0].message


def test_grid_verifier_refuses_a_leg_that_clips_a_corner() -> None:
    free = np.ones((4, 4), dtype=bool)
    free[2, 2] = False  # the square [2, 3] x [2, 3]
    # through the corner (2, 2) exactly, diagonally past the blocked cell
    v = verify_grid_route(free, 1.0, (0.0, 0.0), [(0.5, 3.5), (3.5, 0.5)], 180.0, 0.0)
    assert [x.constraint for x in v] == [Constraint.NO_FLY]
    assert verify_grid_route(free, 1.0, (0.0, 0.0), [(0.5, 0.5), (3.5, 0.5)], 180.0, 0.0) == []


coords = st.floats(0.0, 6.0, allow_nan=False).map(lambda v: round(v * 4) / 4)


@settings(deadline=None)
@given(
    cells=st.lists(st.booleans(), min_size=36, max_size=36),
    ax=coords,
    ay=coords,
    bx=coords,
    by=coords,
)
def test_line_of_sight_kernel_agrees_with_exact_geometry(cells, ax, ay, bx, by) -> None:
    # quarter-cell coordinates put many segments exactly through corners and along edges
    free = np.array(cells, dtype=bool).reshape(6, 6)
    seg = LineString([(ax, ay), (bx, by)]) if (ax, ay) != (bx, by) else None
    if seg is None:
        return
    blocked = [box(i, j, i + 1, j + 1) for j, i in zip(*np.nonzero(~free), strict=True)]
    inside = min(ax, bx) >= 0 and max(ax, bx) <= 6 and max(ay, by) <= 6
    touches = any(seg.intersects(b) for b in blocked)
    expected = inside and not touches
    got = segment_clear(free.astype(np.uint8), ax, ay, bx, by)
    # on the raster's outer edge the kernel counts the outside as blocked, shapely does not
    on_edge = min(ax, bx, ay, by) == 0 or max(ax, bx, ay, by) == 6
    if not on_edge:
        assert got == expected


@pytest.mark.parametrize("n", [0, 1])
def test_too_few_waypoints(n: int) -> None:
    assert verify_route(S, [(100, 175)] * n)[0].constraint is Constraint.LEG


def two_discs(radius_m: float) -> str:
    """Covered within ``radius_m`` of (0, 175) and of (3000, 175): one hole between, exactly
    3000 - 2 radius_m long on y = 175 (a disc polygon has a vertex on its x axis)."""
    return HEAD.format(name="two", sx=100, sy=175, gx=2900, gy=175) + "".join(
        f'\n[[base_station]]\nname = "s{x}"\nposition = [{x}, 175]\nmax_range_m = {radius_m}\n'
        for x in (0, 3000)
    )


@pytest.mark.parametrize("over_m", [0.5, -0.5])
def test_hole_stretch_is_measured_exactly_not_sampled(over_m: float) -> None:
    # counterexample: the sampled stretch accepted a 280 m stretch against d_zero 276 m
    s = parse_scenario(tomllib.loads(two_discs((3000 - 300 - over_m) / 2)), "two.toml")
    assert s.d_zero_m == 300
    route = [s.mission.start, (1500, 175), s.mission.goal]  # a waypoint inside the hole
    v = verify_route(s, route)
    if over_m > 0:
        assert kinds(v) == [(Constraint.STORAGE, 0)]
        assert "stretch of 300.5 m" in v[0].message
    else:
        assert v == []


def test_route_ends_must_be_the_mission_start_and_goal() -> None:
    # counterexample: a valid-looking route from somewhere else passed
    v = verify_route(S, [(150, 175), (2900, 175)])
    assert kinds(v) == [(Constraint.ENDPOINT, 0)]
    assert "start" in v[0].message
    v = verify_route(S, [(100, 175), (2800, 175)])
    assert kinds(v) == [(Constraint.ENDPOINT, 1)]
    assert "goal" in v[0].message
