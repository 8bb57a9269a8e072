"""The off-lattice fallback of constrained-theta: it fires where the lattice closes, finds the
planted routes the lattice misses, returns only routes the independent verifier accepts, and
the statuses say "no feasible route" only where that is proved."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner import constrained_theta, offlattice
from planner.registry import PlanStatus, _status
from planner.verify import verify_grid_route
from planner.world import Constraints, RasterWorld

CELL_M = 3.0
CONS = Constraints(max_turn_deg=20.0, min_leg_m=15.0)
# the planted route keeps the rules with these margins (the "margin-complete"),
# and its cells within TUBE_M of it are left free (every other cell may be blocked)
TURN_MARGIN_DEG = 0.5
LEG_MARGIN_M = 0.1
TUBE_M = 0.05


def planted(seed: int, clutter: float, ny: int = 30, nx: int = 110):
    """(world, start, goal, witness): a route of legs >= min leg + margin and turns <= limit -
    margin across the map, every cell farther than TUBE_M from it blocked at random."""
    rng = np.random.default_rng(seed)
    x, y = 2.0 * CELL_M, rng.uniform(0.35, 0.65) * ny * CELL_M
    heading = rng.uniform(-0.3, 0.3)
    pts = [(x, y)]
    lo_y, hi_y = 5 * CELL_M, (ny - 5) * CELL_M
    max_turn = math.radians(CONS.max_turn_deg - TURN_MARGIN_DEG)
    while x < (nx - 16) * CELL_M:
        for _ in range(30):
            leg = rng.uniform(CONS.min_leg_m + LEG_MARGIN_M, 2.5 * CONS.min_leg_m)
            nh = heading + (rng.uniform(-max_turn, max_turn) if len(pts) > 1 else 0.0)
            if abs(nh) < 1.0 and lo_y < y + leg * math.sin(nh) < hi_y:
                break
        else:  # steer back toward the middle
            leg = CONS.min_leg_m + LEG_MARGIN_M
            nh = heading - math.copysign(max_turn, heading) if heading else heading
        heading = nh
        x, y = x + leg * math.cos(heading), y + leg * math.sin(heading)
        pts.append((x, y))
    line = shapely.LineString(pts)
    jj, ii = np.mgrid[0:ny, 0:nx]
    boxes = shapely.box(ii * CELL_M, jj * CELL_M, (ii + 1) * CELL_M, (jj + 1) * CELL_M)
    near = shapely.distance(boxes, line) <= TUBE_M
    free = near | (rng.random((ny, nx)) >= clutter)
    world = RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)
    return world, pts[0], pts[-1], np.array(pts)


def valid(world: RasterWorld, pts: np.ndarray, cons: Constraints = CONS) -> bool:
    viol = verify_grid_route(
        world.free, world.cell_m, world.origin_m, pts, cons.max_turn_deg, cons.min_leg_m
    )
    return not viol


def test_the_planted_witness_keeps_the_rules() -> None:
    world, _, _, witness = planted(1, 0.5)
    assert valid(world, witness)


FIRED: list[bool] = []


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(st.integers(0, 10_000), st.sampled_from([0.3, 0.5, 0.7]))
def check_planted(seed: int, clutter: float) -> None:
    world, start, goal, _ = planted(seed, clutter)
    out = constrained_theta.search(world, start, goal, CONS, relax=False)
    assert out.found, out.reason
    assert valid(world, out.waypoints_m)
    FIRED.append(out.off_lattice)


@pytest.mark.slow
def test_planted_routes_are_found_and_verify_and_the_fallback_fires() -> None:
    FIRED.clear()
    check_planted()
    assert len(FIRED) >= 20
    assert sum(FIRED) >= 10  # the off-lattice fallback found most (the lattice had none)


def test_the_fallback_finds_what_the_lattice_misses() -> None:
    # a planted route in dense clutter: the lattice closes, the off-lattice search finds one
    for seed in range(40):
        world, start, goal, _ = planted(seed, 0.6)
        out = constrained_theta.search(world, start, goal, CONS, relax=False)
        assert out.found and valid(world, out.waypoints_m)
        if out.off_lattice:
            return
    pytest.fail("the off-lattice fallback never fired on 40 dense planted maps")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.floats(0.0, 0.7))
def test_every_route_the_off_lattice_search_returns_verifies(seed: int, clutter: float) -> None:
    world, start, goal, _ = planted(seed, clutter, ny=20, nx=60)
    rng = np.random.default_rng(seed)
    world = RasterWorld(
        free=world.free & (rng.random(world.shape) >= clutter / 3),  # the witness may be cut
        hole=world.hole,
        cell_m=CELL_M,
    )
    if not (world.free[int(start[1] / CELL_M), int(start[0] / CELL_M)]):
        return
    from planner._distance_field import distance_to

    out = offlattice.search(world, start, goal, CONS, distance_to(world, goal), 2_000_000)
    if out.found:
        assert valid(world, out.waypoints_m)
        np.testing.assert_allclose(out.waypoints_m[[0, -1]], [start, goal])


def test_shortcuts_remove_a_zig_zag_and_keep_the_rules() -> None:
    free = np.ones((20, 80), bool)
    world = RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)
    zig = np.array([[3.0 + 20 * k, 30.0 + (1.0 if k % 2 else -1.0)] for k in range(12)])
    zig[0], zig[-1] = (3.0, 30.0), (223.0, 30.0)
    assert valid(world, zig)
    out = offlattice.shortcut(world, zig, CONS)
    assert len(out) == 2  # one straight leg: nothing in the way
    assert valid(world, out)


def test_an_enclosed_start_is_proved_infeasible() -> None:
    free = np.ones((30, 60), bool)
    free[8:13, 8:13] = False
    free[9:12, 9:12] = True  # a free pocket round the start, walled all round
    world = RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)
    out = constrained_theta.search(world, (31.5, 31.5), (150.0, 60.0), CONS)
    assert not out.found and out.proved
    assert _status(out) is PlanStatus.INFEASIBLE


def test_a_route_the_rules_forbid_here_is_not_found_not_infeasible() -> None:
    # an L-shaped corridor two cells wide: connected, but a 20 deg, 15 m route cannot take
    # its corner; the searches end without a route and prove nothing about other routes
    free = np.zeros((40, 40), bool)
    free[2:4, 2:38] = True
    free[2:38, 34:36] = True
    world = RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)
    out = constrained_theta.search(world, (9.0, 9.0), (103.5, 105.0), CONS)
    assert not out.found and not out.proved and out.off_lattice
    assert _status(out) in (PlanStatus.NOT_FOUND, PlanStatus.GAVE_UP)
    assert "not ruled out" in out.reason and "off-lattice" in out.reason


def test_the_off_lattice_share_is_kept_back_from_a_lattice_that_would_spend_it_all() -> None:
    # this lattice closes only after ~33,000 moves, the off-lattice search finds a route in
    # ~2,000: with 30,000 the lattice alone gives up, and the route comes from the share kept
    # back for the search off it
    world, start, goal, _ = planted(5, 0.3, ny=60, nx=200)
    budget = 30_000
    lattice = constrained_theta.search(
        world, start, goal, CONS, relax=False, off_lattice=False, max_moves=budget
    )
    assert not lattice.found and lattice.gave_up  # the lattice would spend it all
    out = constrained_theta.search(world, start, goal, CONS, relax=False, max_moves=budget)
    assert out.found and out.off_lattice and out.moves <= budget
    assert valid(world, out.waypoints_m)


def test_a_search_out_of_budget_gave_up_and_proves_nothing() -> None:
    world, start, goal, _ = planted(3, 0.6)
    from planner._distance_field import distance_to

    out = offlattice.search(world, start, goal, CONS, distance_to(world, goal), 500)
    assert not out.found and out.gave_up and not out.proved
    assert _status(out) is PlanStatus.GAVE_UP


@pytest.mark.parametrize(("turn", "step", "k"), [(20.0, 1.8, 11), (30.0, 2.25, 13), (2.0, 2.0, 1)])
def test_the_heading_grid_turns_as_far_as_the_limit_allows(turn, step, k) -> None:
    s, kk = offlattice.heading_step_deg(turn)
    assert (s, kk) == (step, k)
    assert kk * s <= turn and 360.0 / s == round(360.0 / s)


def pocket_world() -> RasterWorld:
    """A start cell (10, 15) in a ring of blocked cells whose one gap leads, round a corner,
    out: connected, but no straight 15 m leg leaves the start in any heading."""
    free = np.ones((30, 60), bool)
    for iy in range(13, 18):
        for ix in range(8, 13):
            if max(abs(ix - 10), abs(iy - 15)) == 2:
                free[iy, ix] = False
    free[15, 12] = True  # the gap, east
    free[14:18, 14] = False  # a wall behind it
    free[14, 13] = False
    return RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)


def test_a_start_no_min_leg_leaves_is_proved_infeasible() -> None:
    from planner._search_common import grid_reachable

    world = pocket_world()
    start, goal = (31.5, 46.5), (151.5, 46.5)
    nx = world.shape[1]
    assert grid_reachable(world.free_u8, 15 * nx + 10, 15 * nx + 50)  # not the connectivity
    out = constrained_theta.search(world, start, goal, CONS)
    assert not out.found and out.proved and "start is enclosed" in out.reason
    assert _status(out) is PlanStatus.INFEASIBLE
    # a 6 m leg leaves through the gap: not enclosed, nothing claimed
    from planner.enclosure import start_enclosed

    assert not start_enclosed(world, start, goal, 6.0)


# A start in the pocket of a no-fly ring (the ring's inner square 40 m, the start at its
# centre) whose one mouth, east, faces a wall 20 m beyond it: connected to the goal round the
# wall, but no straight 80 m leg leaves the start in any heading.
POCKET_RING = """
[[no_fly]]
name = "ring"
polygon = [[1460, 160], [1540, 160], [1540, 190], [1520, 190], [1520, 180], [1480, 180],
           [1480, 220], [1520, 220], [1520, 210], [1540, 210], [1540, 240], [1460, 240]]
"""
POCKET_WALL = """
[[no_fly]]
name = "wall"
polygon = [[1560, 170], [1570, 170], [1570, 230], [1560, 230]]
"""
POCKET_COVER = """
[[base_station]]
name = "all"
position = [1500, 0]
max_range_m = 5000
"""


def _pocket(*zones: str):
    from scenarios.model import Algorithm

    from .planner_cases import HEAD
    from .test_planner import scenario

    head = HEAD.format(name="pocket", sx=1500, sy=200, gx=2900, gy=175)
    head = head.replace("cell_m = 10", "cell_m = 5").replace("min_leg_m = 50", "min_leg_m = 80")
    from planner import plan

    return plan(scenario(head + "".join(zones) + POCKET_COVER), Algorithm.CONSTRAINED_THETA)


def test_a_start_in_a_no_fly_pocket_is_proved_enclosed() -> None:
    r = _pocket(POCKET_RING, POCKET_WALL)
    assert r.status is PlanStatus.INFEASIBLE and "start is enclosed" in r.reason
    assert "no-fly zone" in r.reason and r.headline.startswith("no feasible route")
    # without the wall an 80 m leg leaves through the mouth: a route, nothing claimed
    assert _pocket(POCKET_RING).found


def test_a_zone_edge_blocks_the_headings_that_reach_it() -> None:
    # a zone's edges 5 cells round the start block the headings whose legs reach them, no
    # more: a box of edges encloses the start, the box with one side open does not
    from planner.enclosure import start_enclosed
    from planner.world import ExactZones

    free = np.ones((30, 30), bool)
    start, goal = (15 * CELL_M, 15 * CELL_M), (28 * CELL_M, 15 * CELL_M)

    def world_with(edges: list[tuple[float, float, float, float]]) -> RasterWorld:
        exact = ExactZones(
            vertex=free, passable=free, edges=np.array(edges, float), near=np.ones_like(free)
        )
        return RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M, exact=exact)

    box = [(10, 10, 20, 10), (20, 10, 20, 20), (20, 20, 10, 20), (10, 20, 10, 10)]
    assert start_enclosed(world_with(box), start, goal, 8 * CELL_M)
    assert not start_enclosed(world_with(box[:3]), start, goal, 8 * CELL_M)  # west open
    # 6 cells: the legs toward the corners (7.1 cells away) end short of them
    assert not start_enclosed(world_with(box), start, goal, 6 * CELL_M)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.2, 0.8), st.floats(3.0, 20.0))
def test_an_enclosed_start_has_no_usable_leg_in_any_heading(seed, clutter, leg_m) -> None:
    from planner._kernels import segment_clear
    from planner.enclosure import start_enclosed

    rng = np.random.default_rng(seed)
    free = rng.random((24, 24)) >= clutter
    free[12, 12] = True
    world = RasterWorld(free=free, hole=np.zeros_like(free), cell_m=CELL_M)
    sx, sy = 12 + rng.uniform(0.05, 0.95), 12 + rng.uniform(0.05, 0.95)
    start, goal = (sx * CELL_M, sy * CELL_M), (70.5, 2.0)
    r = leg_m / CELL_M
    angles = np.linspace(0, 2 * math.pi, 3600, endpoint=False)
    clear = [
        segment_clear(world.free_u8, sx, sy, sx + r * math.cos(a), sy + r * math.sin(a))
        for a in angles
    ]
    # a proof must hold on every heading (not claiming one where no sampled heading is
    # clear is allowed: a gap between the samples, or the leg straight to the goal)
    assert not (start_enclosed(world, start, goal, leg_m) and any(clear))
