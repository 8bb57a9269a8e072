"""Properties of the planners on random worlds (hypothesis).

Every route any algorithm returns passes the independent verifier (the baselines astar and
theta are held to the obstacles only: they ignore turn, leg and storage by design) and has no
inner waypoint where it goes straight on, and constrained-theta solves whatever bruteforce
solves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner import astar, bruteforce, constrained_theta, plan, theta
from planner.verify import verify_grid_route
from planner.world import Constraints, RasterWorld
from routes import Constraint, verify_route
from scenarios.loader import parse_scenario
from scenarios.model import Algorithm

NY, NX = 20, 48
CELL_M = 3.0
SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
# Most drawn worlds leave a route under every constraint set (the obstacles are thin, the
# holes short): fewer found routes than this means the property was checked on next to none.
MIN_FOUND_SHARE = 0.5


def longest_stretch_m(world: RasterWorld, pts: np.ndarray) -> float:
    """Longest contiguous run through hole cells, sampled every 1/16 cell on the raster."""
    seg = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    step = world.cell_m / 16
    d = np.arange(0.0, along[-1], step)
    ix = (np.interp(d, along, pts[:, 0]) / world.cell_m).astype(int)
    iy = (np.interp(d, along, pts[:, 1]) / world.cell_m).astype(int)
    inside = world.hole[np.clip(iy, 0, NY - 1), np.clip(ix, 0, NX - 1)]
    best = run = 0
    for v in inside:
        run = run + 1 if v else 0
        best = max(best, run)
    return best * step


@st.composite
def worlds(draw):
    free = np.ones((NY, NX), dtype=bool)
    hole = np.zeros((NY, NX), dtype=bool)
    for _ in range(draw(st.integers(0, 4))):
        x = draw(st.integers(6, NX - 10))
        y = draw(st.integers(0, NY - 3))
        free[y : y + draw(st.integers(1, 12)), x : x + draw(st.integers(1, 6))] = False
    for _ in range(draw(st.integers(0, 2))):
        x = draw(st.integers(4, NX - 12))
        y = draw(st.integers(0, NY - 4))
        hole[y : y + draw(st.integers(2, 14)), x : x + draw(st.integers(2, 12))] = True
    sy = draw(st.integers(0, NY - 1))
    gy = draw(st.integers(0, NY - 1))
    free[sy, 1] = free[gy, NX - 2] = True
    world = RasterWorld(free=free, hole=hole, cell_m=CELL_M)
    start = (1.5 * CELL_M, (sy + 0.5) * CELL_M)
    goal = ((NX - 1.5) * CELL_M, (gy + 0.5) * CELL_M)
    cons = Constraints(
        max_turn_deg=draw(st.sampled_from([20.0, 30.0, 45.0, 90.0])),
        min_leg_m=draw(st.sampled_from([0.0, 6.0, 12.0])),
        max_hole_run_m=draw(st.sampled_from([math.inf, 30.0, 60.0])),
    )
    return world, start, goal, cons


def turns_rad(pts: np.ndarray) -> np.ndarray:
    """Heading change at each inner waypoint, from the legs' cross and dot products."""
    u, v = np.diff(pts, axis=0)[:-1], np.diff(pts, axis=0)[1:]
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return np.abs(np.arctan2(cross, np.einsum("ij,ij->i", u, v)))


def assert_valid(world, pts, cons, *, full: bool) -> None:
    # a waypoint where the route goes straight on splits one leg in two for the leg check
    assert np.all(turns_rad(pts) > 1e-9), turns_rad(pts)
    v = verify_grid_route(
        world.free, world.cell_m, world.origin_m, pts, cons.max_turn_deg, cons.min_leg_m
    )
    if full:
        assert v == [], v
        assert longest_stretch_m(world, pts) <= cons.max_hole_run_m + world.cell_m / 16
    else:
        assert not [x for x in v if x.constraint in (Constraint.NO_FLY, Constraint.CORRIDOR)]


def test_every_returned_route_passes_the_verifier() -> None:
    searches = (
        (constrained_theta.search, True),
        (bruteforce.search, True),
        (theta.search, False),
        (astar.search, False),
    )
    found = {search: 0 for search, _ in searches}
    examples = 0

    @SETTINGS
    @given(worlds())
    def check(case) -> None:
        nonlocal examples
        examples += 1
        world, start, goal, cons = case
        for search, full in searches:
            out = search(world, start, goal, cons)
            if out.found:
                found[search] += 1
                np.testing.assert_allclose(out.waypoints_m[0], start)
                np.testing.assert_allclose(out.waypoints_m[-1], goal)
                assert_valid(world, out.waypoints_m, cons, full=full)
            else:
                assert out.reason

    check()
    for search, n in found.items():
        assert n >= MIN_FOUND_SHARE * examples, (search.__module__, n, examples)


@SETTINGS
@given(worlds())
def test_theta_and_astar_share_reachability_and_theta_is_no_longer(case) -> None:
    """One kernel, shortcut on or off: the same cells are reachable, the shortcut only ever
    replaces a two-leg path by a straight one (triangle inequality), and an 8-connected path
    is never shorter than the straight line.

    Not a property: a clear start-goal segment does not make Theta*'s path straight. The
    shortcut tests the line of sight to a node's parent only, and the goal's predecessor may
    have been given a parent other than the start by an obstacle beside the start-goal line
    (hypothesis found such a world: three nearly collinear waypoints)."""
    world, start, goal, _ = case
    a = astar.search(world, start, goal)
    t = theta.search(world, start, goal)
    assert a.found == t.found
    if a.found:
        assert math.dist(start, goal) - 1e-9 <= t.length_m <= a.length_m + 1e-9


@settings(
    SETTINGS, max_examples=25, derandomize=True
)  # a fixed sample: a completeness gap is a finding, not a flake
@given(worlds())
def test_constrained_theta_solves_what_bruteforce_solves(case) -> None:
    world, start, goal, cons = case
    brute = bruteforce.search(world, start, goal, cons)
    assume(brute.found)
    assert constrained_theta.search(world, start, goal, cons).found


@st.composite
def scenarios(draw):
    """A 2-3 vertex line (local frame), a corridor, no-fly boxes, a few stations."""
    n = draw(st.integers(2, 3))
    pts = [(0.0, 0.0)]
    heading = 0.0
    for _ in range(n - 1):
        heading += draw(st.floats(-25, 25))
        length = draw(st.floats(400, 800))
        x, y = pts[-1]
        pts.append(
            (
                x + length * math.cos(math.radians(heading)),
                y + length * math.sin(math.radians(heading)),
            )
        )
    row = draw(st.sampled_from([30.0, 50.0]))
    dof = row + draw(st.sampled_from([150.0, 250.0]))
    mid = (row + dof) / 2

    def offset(a, b, at_start: bool):
        dx, dy = b[0] - a[0], b[1] - a[1]
        norm = math.hypot(dx, dy)
        base = (
            (a[0] + 0.05 * dx, a[1] + 0.05 * dy)
            if at_start
            else (b[0] - 0.05 * dx, b[1] - 0.05 * dy)
        )
        return (base[0] - dy / norm * mid, base[1] + dx / norm * mid)

    start = offset(pts[0], pts[1], True)
    goal = offset(pts[-2], pts[-1], False)
    zones = []
    for k in range(draw(st.integers(0, 2))):
        i = draw(st.integers(0, n - 2))
        f = draw(st.floats(0.3, 0.7))
        a, b = pts[i], pts[i + 1]
        cx, cy = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
        w = draw(st.floats(15, 60))
        side = draw(st.sampled_from([-1, 1]))
        dx, dy = b[0] - a[0], b[1] - a[1]
        norm = math.hypot(dx, dy)
        ox, oy = cx - dy / norm * mid * side, cy + dx / norm * mid * side
        zones.append(
            (f"z{k}", [[ox - w, oy - w], [ox + w, oy - w], [ox + w, oy + w], [ox - w, oy + w]])
        )
    stations = []
    for k in range(draw(st.integers(0, 2))):
        i = draw(st.integers(0, n - 1))
        stations.append(
            {"name": f"s{k}", "position": list(pts[i]), "max_range_m": draw(st.floats(400, 1500))}
        )
    data = {
        "name": "prop",
        "crs": "local",
        "origin": [10.0, 50.0],
        "infrastructure": {"line": [list(p) for p in pts], "row_m": row, "dof_m": dof},
        "mission": {"start": list(start), "goal": list(goal), "airspeed_mps": 30},
        "aircraft": {
            "model": "c172x",
            "max_turn_deg": draw(st.sampled_from([20.0, 30.0, 45.0])),
            "min_leg_m": draw(st.sampled_from([0.0, 40.0, 100.0])),
        },
        "storage": {"capacity_mb": draw(st.sampled_from([20.0, 200.0, 2000.0])), "video_mbps": 8.0},
        "planner": {"cell_m": 20.0},
        "no_fly": [{"name": z, "polygon": poly} for z, poly in zones],
        "base_station": stations,
    }
    return parse_scenario(data, "prop.toml")


# slow: usually under a second, but an unlucky draw costs far more (--hypothesis-seed=7: a
# 1.2 km line whose storage constraint leaves no route, which constrained-theta proved only after
# 130,000-180,000 expansions, 15-25 s; 8 s under the planner's move budget), and the dev profile
# draws new examples every run. The raster worlds above hold the same properties quick.
@pytest.mark.slow
@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_scenario_routes_pass_the_verifier(s) -> None:
    for algo in (Algorithm.CONSTRAINED_THETA, Algorithm.THETA):
        r = plan(s, algo)
        if not r.found:
            assert r.reason and "\n" not in r.reason
            continue
        v = verify_route(s, r.waypoints_m)
        if algo is Algorithm.CONSTRAINED_THETA:
            assert v == [], [x.message for x in v]
        else:
            assert not [x for x in v if x.constraint in (Constraint.NO_FLY, Constraint.CORRIDOR)]
