"""Local planning constraints (planner.local): each bound holds in its chainage range only."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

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
from planner.scenario_world import _chainage_spans, _polyline_distance, scenario_world
from planner.verify import verify_local
from routes.rules import hole_stretches_m
from scenarios.model import Algorithm

from .planner_cases import CONCAVE, HEAD, _stations
from .test_planner import scenario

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


def _turns_deg(waypoints: np.ndarray) -> np.ndarray:
    d = np.diff(waypoints, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.degrees(np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi))


def _chainage(s, pts: np.ndarray) -> np.ndarray:
    return shapely.line_locate_point(s.infrastructure.line, shapely.points(pts))


# Two detours up to the DOF edge (chainage 600-1000 and 2000-2400): the route turns at both.
DETOURS = (
    EdgeMargin(600.0, 1000.0, row_margin_m=200.0),
    EdgeMargin(2000.0, 2400.0, row_margin_m=200.0),
)


def test_a_turn_limit_holds_in_its_range_and_nowhere_else() -> None:
    s = scenario(STRAIGHT)
    limit = TurnLimit(1700.0, 3000.0, 8.0)
    local = LocalConstraints(margins=DETOURS, turn_limits=(limit,))
    base = plan(s, Algorithm.CONSTRAINED_THETA, LocalConstraints(margins=DETOURS))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert base.found and r.found
    assert verify_route(s, r.waypoints_m) == [] and verify_local(s, r.waypoints_m, local) == []
    # without the limit the route turns harder than it allows inside its range: it had to
    # route differently there
    base_at = _chainage(s, base.waypoints_m[1:-1])
    base_in = (base_at >= limit.from_m) & (base_at <= limit.to_m)
    assert (_turns_deg(base.waypoints_m)[base_in] > limit.max_turn_deg).any()
    assert verify_local(s, base.waypoints_m, local) != []
    # with it, no vertex in the range turns more; and the rest of the route is not held to it
    turns = _turns_deg(r.waypoints_m)
    at = _chainage(s, r.waypoints_m[1:-1])
    inside = (at >= limit.from_m) & (at <= limit.to_m)
    assert inside.any() and turns[inside].max() <= limit.max_turn_deg + 1e-6
    assert (turns[~inside] > limit.max_turn_deg + 1.0).any()


@pytest.mark.slow
def test_a_tight_turn_limit_off_the_lattice() -> None:
    # a 3 deg limit over the second detour: no such route joins cell centres there, the
    # off-lattice search finds one, and it keeps the limit there only
    s = scenario(STRAIGHT)
    local = LocalConstraints(margins=DETOURS, turn_limits=(TurnLimit(1700.0, 3000.0, 3.0),))
    r = plan(s, Algorithm.CONSTRAINED_THETA, local)
    assert r.status is PlanStatus.FOUND and r.off_lattice
    assert verify_route(s, r.waypoints_m) == [] and verify_local(s, r.waypoints_m, local) == []
    assert _turns_deg(r.waypoints_m).max() > 3.0 + 1.0


def _two_gaps() -> str:
    """Covered near the line and up high, but for two gaps up high (x 800-900, 1900-2000):
    the straight route at y = 250 crosses a hole stretch of ~80 m in each."""
    lane = _stations(range(0, 3001, 100), 0, 110, "lane")
    gaps = [x for x in range(0, 3001, 100) if not (800 <= x <= 900 or 1900 <= x <= 2000)]
    upper = _stations(gaps, 250, 110, "up")
    return HEAD.format(name="gaps", sx=100, sy=250, gx=2900, gy=250) + lane + upper


def _stretches(s, pts: np.ndarray) -> list[tuple[float, float, float]]:
    """(length, chainage from, to) of each of the route's hole stretches (exact)."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for a, b in hole_stretches_m(s, pts, along):
        d = np.linspace(a, b, 50)
        at = _chainage(s, np.column_stack([np.interp(d, along, pts[:, 0]),
                                           np.interp(d, along, pts[:, 1])]))  # fmt: skip
        out.append((b - a, float(at.min()), float(at.max())))
    return out


@pytest.mark.parametrize(
    "algorithm",
    [Algorithm.CONSTRAINED_THETA, pytest.param(Algorithm.BRUTEFORCE, marks=pytest.mark.slow)],
)
def test_a_hole_stretch_bound_holds_in_its_range_and_nowhere_else(algorithm) -> None:
    s = scenario(_two_gaps())
    bound = HoleStretch(1700.0, 2600.0, max_run_m=60.0)
    local = LocalConstraints(hole_stretches=(bound,))
    base = plan(s, algorithm)
    assert base.found and verify_local(s, base.waypoints_m, local) != []
    assert sorted(round(n) for n, _, _ in _stretches(s, base.waypoints_m)) == [80, 80]
    r = plan(s, algorithm, local)
    assert r.found
    assert verify_route(s, r.waypoints_m) == [] and verify_local(s, r.waypoints_m, local) == []
    stretches = _stretches(s, r.waypoints_m)
    touching = [n for n, lo, hi in stretches if lo <= bound.to_m and hi >= bound.from_m]
    elsewhere = [n for n, lo, hi in stretches if not (lo <= bound.to_m and hi >= bound.from_m)]
    assert all(n <= bound.max_run_m for n in touching)  # the second gap is not crossed
    # the first gap, outside the range, keeps a stretch longer than the bound
    assert elsewhere and max(elsewhere) > bound.max_run_m + 10.0


def test_limits_beyond_the_line_change_nothing() -> None:
    # ranges no cell reaches: the kernels take the local path and must find the same routes
    s = scenario(_two_gaps())
    far = LocalConstraints(
        turn_limits=(TurnLimit(9000.0, 9500.0, 2.0),),
        hole_stretches=(HoleStretch(9000.0, 9500.0, 1.0),),
    )
    world = scenario_world(s, local=far)
    assert world.local_turns and world.local_holes
    for algorithm in (Algorithm.CONSTRAINED_THETA, Algorithm.BRUTEFORCE):
        a = plan(s, algorithm)
        b = plan(s, algorithm, far)
        assert a.found and a.waypoints_m.tobytes() == b.waypoints_m.tobytes()


def test_no_local_limit_leaves_the_world_as_it_was() -> None:
    s = scenario(_two_gaps())
    world = scenario_world(s, local=LocalConstraints(margins=DETOURS))
    assert world.turn_limit_deg is None and world.hole_bound_m is None
    assert not world.local_turns and not world.local_holes


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(0, 3000),
    y=st.floats(-300, 300),
    angle=st.floats(0, 60),
)
def test_a_cells_chainage_span_holds_every_point_of_it(x: float, y: float, angle: float) -> None:
    # a bent line: at the bend's inner side the chainage jumps; every point of a cell must
    # still have its chainage inside the cell's span
    a = math.radians(angle)
    line = np.array([[0.0, 0.0], [1500.0, 0.0], [1500.0 + 1500 * math.cos(a), 1500 * math.sin(a)]])
    cell = 10.0
    x0, y0 = -400.0, -400.0
    nx = ny = int(3800 / cell)
    dist = _polyline_distance(line[:, 0].copy(), line[:, 1].copy(), x0, y0, cell, nx, ny, 400.0)
    ix, iy = int((x - x0) // cell), int((y - y0) // cell)
    assume(dist[iy, ix] < 300.0)  # a corridor's cell, within the reach
    mask = np.zeros((ny, nx), np.uint8)
    mask[iy, ix] = 1
    lo, hi = _chainage_spans(line[:, 0].copy(), line[:, 1].copy(), x0, y0, cell, dist, mask, 400.0)
    u = np.linspace(0.0, 1.0, 11)
    px, py = np.meshgrid(x0 + (ix + u) * cell, y0 + (iy + u) * cell)
    at = shapely.line_locate_point(shapely.LineString(line), shapely.points(px.ravel(), py.ravel()))
    assert lo[iy, ix] - 1e-6 <= at.min() and at.max() <= hi[iy, ix] + 1e-6
    # conservative, not vacuous (at the inner side of the bend the chainage jumps: the span
    # is then as wide as the jump)
    assert hi[iy, ix] - lo[iy, ix] <= at.max() - at.min() + 4 * cell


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


# (from_m, length_m, limit): a range somewhere along the 3 km line and its bound
_TURN = st.tuples(st.floats(0, 3000), st.floats(20, 1500), st.floats(2, 25))
_HOLE = st.tuples(st.floats(0, 3000), st.floats(20, 1500), st.floats(30, 150))
# Most drawn limits leave a route (the detours and gaps are wide): fewer found routes than
# this share means the property was checked on next to none.
MIN_FOUND_SHARE = 0.5


@pytest.mark.slow
def test_every_route_found_keeps_its_local_limits_and_the_scenarios_rules() -> None:
    s = scenario(_two_gaps())
    base = {a: plan(s, a, LocalConstraints(margins=DETOURS)) for a in Algorithm if a.value in (
        "constrained-theta", "bruteforce")}  # fmt: skip
    found: list[bool] = []

    @settings(max_examples=12, deadline=None)
    @given(
        turns=st.lists(_TURN, max_size=2),
        holes=st.lists(_HOLE, max_size=2),
        algorithm=st.sampled_from(sorted(base, key=lambda a: a.value)),
    )
    def check(turns, holes, algorithm) -> None:
        local = LocalConstraints(
            margins=DETOURS,
            turn_limits=tuple(TurnLimit(a, a + n, v) for a, n, v in turns),
            hole_stretches=tuple(HoleStretch(a, a + n, v) for a, n, v in holes),
        )
        r = plan(s, algorithm, local)
        found.append(r.found)
        if r.found:
            assert verify_route(s, r.waypoints_m) == []
            assert verify_local(s, r.waypoints_m, local) == []
        # the same limits beyond the line's end reach no cell: the route without them
        away = LocalConstraints(
            margins=DETOURS,
            turn_limits=tuple(TurnLimit(a + 1e4, a + n + 1e4, v) for a, n, v in turns),
            hole_stretches=tuple(HoleStretch(a + 1e4, a + n + 1e4, v) for a, n, v in holes),
        )
        far = plan(s, algorithm, away)
        assert far.waypoints_m.tobytes() == base[algorithm].waypoints_m.tobytes()

    check()
    assert sum(found) >= MIN_FOUND_SHARE * len(found), found
