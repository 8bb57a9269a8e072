"""Flying over terrain: the terrain-following demand (pure, fast), and real JSBSim flights
over DEMs written by rasterio in the test (slow)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightsim.terrain_following import terrain_profile
from logs import ViolationKind, check_log, read_log
from scenarios import Terrain, load_scenario
from tests.dem import hill, ramp, write_dem
from tests.test_terrain import ORIGIN, scenario_file

ROUTE = np.array([[0.0, -150.0], [3500.0, -150.0]])


def _profile(heights, gradient=0.06, sink=0.04, agl_m=120.0):
    """The profile of ROUTE at ``agl_m`` over a constant-free ground ``heights`` (x -> m)."""
    from scenarios.terrain import TerrainGrid

    xs = np.arange(-1000.0, 5000.0, 30.0)
    ys = np.arange(-600.0, 300.0, 30.0)
    gx, gy = np.meshgrid(xs, ys)
    grid = TerrainGrid(-1000.0, -600.0, 30.0, np.asarray(heights(gx, gy), dtype=float))
    terrain = Terrain(file="synthetic", grid=grid)
    wp = np.column_stack([ROUTE, [agl_m, agl_m]])
    return terrain_profile(terrain, wp, gradient, sink)


def test_a_slope_the_aircraft_can_climb_is_followed_exactly():
    p = _profile(ramp(1000.0, 2000.0, 50.0))  # 5 % < 6 %
    assert np.allclose(p.demand_m, p.asked_m)
    assert p.too_steep(30.0) == []


def test_before_a_wall_the_demand_climbs_early_at_the_gradient_and_says_where():
    p = _profile(ramp(1500.0, 1530.0, 200.0), gradient=0.05)  # a 200 m wall
    top = 200.0 + 120.0
    # it must be at the top's height at the top: climbing at 5 %, it has to start 200 m / 5 %
    # = 4 km before, further back than the route's start, which so starts 5 % of 1.55 km lower
    i_wall = int(np.searchsorted(p.s_m, 1500.0))
    i_top = int(np.searchsorted(p.s_m, 1560.0))  # (the ramp's top, between two posts)
    assert p.demand_m[i_top] == pytest.approx(top, abs=0.5)
    assert p.demand_m[0] == pytest.approx(top - 0.05 * 1550.0, abs=2.0)
    assert np.all(np.diff(p.demand_m[: i_wall + 1]) > 0)  # climbing all the way to it
    (stretch,) = p.too_steep(30.0)
    assert stretch.from_m == 0.0 and stretch.to_m + 60.0 >= 1500.0
    # the steepest place is on the wall, where the warning names it
    assert 1470.0 <= stretch.at_m <= 1590.0
    assert stretch.steep_from_m <= stretch.at_m <= stretch.steep_to_m <= 1620.0
    # 200 m over 30 m, as steep as 30 m posts show it (two bilinear steps: over ~80 m)
    assert 200.0 / 90.0 < stretch.slope <= 200.0 / 30.0


@settings(max_examples=40, deadline=None)
@given(st.floats(10.0, 400.0), st.floats(100.0, 800.0), st.floats(0.02, 0.2), st.floats(0.02, 0.2))
def test_the_demand_never_leaves_the_ground_below_the_asked_height(peak, sigma, up, down):
    p = _profile(hill(1500.0, -150.0, peak, sigma), gradient=up, sink=down)
    assert np.all(p.demand_m >= p.asked_m - 1e-9)
    # and no steeper than the aircraft can climb or sink, anywhere
    slope = np.diff(p.demand_m) / p.step_m
    assert slope.max() <= up + 1e-9 and slope.min() >= -down - 1e-9


# -- real flights --------------------------------------------------------------------------------


def _fly(tmp_path, heights, *, altitude, ref):
    from flightsim.loop import fly

    write_dem(tmp_path / "dem.tif", ORIGIN, heights, extent_m=(-1500, -1000, 5000, 1000))
    s = load_scenario(
        scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=altitude, ref=ref)
    )
    out = fly(s, ROUTE, tmp_path / "f.mcap")
    log = read_log(tmp_path / "f.mcap")
    st_ = log.state
    x, alt = st_.x_m.to_numpy(), st_.alt_m.to_numpy()
    agl = alt - s.terrain.height_m(x, st_.y_m.to_numpy())
    return s, out, check_log(log), x, alt, agl


@pytest.mark.slow
def test_a_hill_it_can_climb_is_flown_at_its_height_above_the_ground(tmp_path):
    _, out, report, _, _, agl = _fly(
        tmp_path, hill(1700.0, -150.0, 60.0, 900.0, base_m=100.0), altitude=120, ref="agl"
    )
    assert out.end.value == "goal_reached" and out.warnings == ()
    assert report.ok, report.violations
    assert np.abs(agl - 120.0).max() < 30.0


@pytest.mark.slow
def test_a_wall_too_steep_is_announced_and_climbed_before(tmp_path):
    s, out, report, x, alt, agl = _fly(
        tmp_path, ramp(1500.0, 1560.0, 200.0, base_m=100.0), altitude=120, ref="agl"
    )
    (warning,) = [w for w in out.warnings if w.startswith("terrain too steep")]
    assert "climbs" in warning and ("km 1.4" in warning or "km 1.5" in warning)
    # it climbed before the wall: at its foot it is already far above the plain's 220 m
    at_foot = alt[np.searchsorted(x, 1490.0)]
    assert at_foot > 100.0 + 120.0 + 100.0
    assert agl.min() > s.aircraft.min_agl_m  # and never low over the ground
    kinds = {v.kind for v in report.violations}
    assert ViolationKind.TERRAIN not in kinds and ViolationKind.LOSS_OF_CONTROL not in kinds


@pytest.mark.slow
def test_flown_level_into_a_wall_it_hits_the_terrain(tmp_path):
    # 250 m MSL, level, toward a wall whose top is 400 m
    _, out, report, _, _, _ = _fly(
        tmp_path, ramp(1500.0, 1560.0, 300.0, base_m=100.0), altitude=250, ref="msl"
    )
    assert out.end.value == "loss_of_control" and "hit the terrain" in out.reason
    terrain = [v for v in report.violations if v.kind is ViolationKind.TERRAIN]
    assert terrain and terrain[0].worst < 0.0
    assert terrain[0].chainage_m == pytest.approx(2000.0, abs=120.0)


@pytest.mark.slow
def test_fitl_plan_says_the_terrain_is_too_steep_before_flying(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, ramp(1500.0, 1560.0, 200.0, base_m=100.0))
    path = scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=120, ref="agl")
    out = subprocess.run(
        [sys.executable, "-m", "fitl", "plan", str(path), "-o", str(tmp_path / "r.geojson")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "terrain too steep: the ground climbs" in out.stderr and "lon 10.0" in out.stderr


@pytest.mark.parametrize(
    ("altitude", "said"),
    [(250, "above the route's 250 m MSL"), (420, "less than aircraft.min_agl_m 50 m below"),
     (500, None)],
)  # fmt: skip
def test_a_route_above_msl_into_a_ridge_is_named_before_flying(tmp_path, altitude, said):
    from flightsim.terrain_following import terrain_warnings

    # a wall 60 m deep from 100 to 400 m MSL at x 1500-1560 m (5:1), flown east at y -150 m
    write_dem(tmp_path / "dem.tif", ORIGIN, ramp(1500.0, 1560.0, 300.0, base_m=100.0))
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=altitude))
    found = [w.text for w in terrain_warnings(s, ROUTE)]
    if said is None:  # 100 m above the ridge's top: clear of min_agl_m 50 m
        assert found == []
        return
    (warning,) = found
    assert warning.startswith("terrain in the way: the ground rises to") and said in warning
    assert "to 400 m MSL" in warning and "lon 10.02" in warning and "lat 49.99" in warning
    # the place: along the route (which starts at x 0), along the line (which starts at -500)
    near_km = float(warning.split("near km ")[1].split()[0])
    chainage_km = float(warning.split("chainage km ")[1].split()[0])
    assert 1.5 <= near_km <= 1.7 and chainage_km == pytest.approx(near_km + 0.5, abs=0.01)
    slope = float(warning.split("climbing ")[1].split("%")[0]) / 100.0
    steepest_km = float(warning.split("at its steepest, near km ")[1].split(":")[0])
    assert 1.47 <= steepest_km <= 1.59
    assert slope > 2.0  # 5:1, as steep as 30 m posts and two bilinear steps show it
    # and the stretch from the foot of the wall to the route's end
    assert "to 3.5" in warning.split("MSL from km ")[1]


@pytest.mark.slow
def test_fitl_run_says_a_route_above_msl_meets_a_ridge_and_the_check_finds_it(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, ramp(1500.0, 1560.0, 300.0, base_m=100.0))
    path = scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=420)
    out = subprocess.run(
        [sys.executable, "-m", "fitl", "run", str(path), "-o", str(tmp_path / "run")],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert "warning: terrain in the way: the ground rises to" in out.stderr
    # and found by the check: too low over it (20 m above its top), not into it
    assert out.returncode == 1 and "\n  terrain " in out.stdout, out.stdout


@pytest.mark.slow
def test_the_planner_sees_a_hole_a_ridge_makes(tmp_path):
    """A ridge on the line hides the north station from the corridor's south side for 1.5 km,
    longer than d_zero (1 km): no route on that side, where flat ground gives one."""
    from planner import PlanStatus, plan

    def ridge(x, y):
        on = (x >= 1000) & (x <= 2500) & (np.abs(y) <= 20)
        return np.where(on, 400.0, 100.0)

    station = '[[base_station]]\nname = "north"\nposition = [1750.0, 1500.0]\ngain_dbi = 15\n'
    storage = "\n[storage]\ncapacity_mb = 34\nvideo_mbps = 8\n"  # d_zero = 34 * 30 = 1020 m
    write_dem(tmp_path / "dem.tif", ORIGIN, ridge, extent_m=(-1500, -1000, 5000, 2000))
    text = '[terrain]\nfile = "dem.tif"'
    hilly = load_scenario(scenario_file(tmp_path, text, altitude=150, ref="agl",
                                        extra=station + storage))  # fmt: skip
    (tmp_path / "flat").mkdir()
    flat = load_scenario(scenario_file(tmp_path / "flat", "", altitude=250,
                                       extra=station + storage))  # fmt: skip
    assert plan(flat).status is PlanStatus.FOUND
    assert plan(hilly).status is not PlanStatus.FOUND
    # why: the ridge's hole, as the planner's mask has it, is longer than d_zero on the side
    from scenarios.coverage import corridor_coverage

    holes = corridor_coverage(hilly).holes
    assert [h.within_d_zero for h in holes] == [False] and holes[0].length_m > 1400.0
    assert corridor_coverage(flat).holes == ()


# A Gaussian hill on the track (x 1700 m, y -150 m; 120 m high, sigma 300 m): along the route
# (which starts at x 0, so km along it = x / 1000) its slope is steepest at x = 1700 -+ 300 m,
# peak / sigma * exp(-1/2) = 24.3 % there.
GAUSS_CX_M, GAUSS_PEAK_M, GAUSS_SIGMA_M = 1700.0, 120.0, 300.0
GAUSS_STEEPEST = GAUSS_PEAK_M / GAUSS_SIGMA_M * np.exp(-0.5)


def _gauss_scenario(tmp_path, crs, *, altitude, ref):
    heights = hill(GAUSS_CX_M, -150.0, GAUSS_PEAK_M, GAUSS_SIGMA_M, base_m=100.0)
    write_dem(tmp_path / "dem.tif", ORIGIN, heights, crs=crs)
    path = scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=altitude, ref=ref)
    return load_scenario(path)


def _km_after(text, marker):
    return float(text.split(marker)[1].split()[0].rstrip(":;,"))


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_too_steep_names_where_the_hill_is_steepest_climbing_and_falling(tmp_path, crs):
    from flightsim.terrain_following import follow_terrain

    s = _gauss_scenario(tmp_path, crs, altitude=120, ref="agl")
    wp = np.column_stack([ROUTE, [120.0, 120.0]])
    # 1 m/s: a gradient of a few per cent, far below the hill's 24 %
    warnings = [w.text for w in follow_terrain(s, wp, max_climb_mps=1.0, max_sink_mps=1.0)[2]]
    climb = [w for w in warnings if w.startswith("terrain too steep: the ground climbs")]
    fall = [w for w in warnings if w.startswith("terrain too steep: the ground falls")]
    assert len(climb) == 1 and len(fall) == 1, warnings
    for (warning,), true_km in (
        (climb, GAUSS_CX_M - GAUSS_SIGMA_M),
        (fall, GAUSS_CX_M + GAUSS_SIGMA_M),
    ):
        said_km = _km_after(warning, "at its steepest, near km ")
        assert said_km == pytest.approx(true_km / 1000.0, abs=0.061), warning  # two posts
        slope = float(warning.split(" at its steepest")[0].split()[-1].rstrip("%")) / 100.0
        assert slope == pytest.approx(GAUSS_STEEPEST, abs=0.02), warning
        # the stretch steeper than the aircraft climbs holds the steepest place
        steep_from_km = _km_after(warning, "over the ground from km ")
        steep_to_km = float(warning.split("over the ground from km ")[1].split()[2].rstrip(";"))
        assert steep_from_km < said_km < steep_to_km


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_terrain_in_the_way_names_the_top_and_the_steepest_climb_to_it(tmp_path, crs):
    from flightsim.terrain_following import terrain_warnings

    s = _gauss_scenario(tmp_path, crs, altitude=200, ref="msl")  # the top is 220 m MSL
    (warning,) = [w.text for w in terrain_warnings(s, ROUTE)]
    assert "to 220 m MSL" in warning and "the flight would hit it" in warning
    assert _km_after(warning, "MSL near km ") == pytest.approx(GAUSS_CX_M / 1000.0, abs=0.061)
    steepest_km = _km_after(warning, "at its steepest, near km ")
    assert steepest_km == pytest.approx((GAUSS_CX_M - GAUSS_SIGMA_M) / 1000.0, abs=0.061)
    slope = float(warning.split("climbing ")[1].split("%")[0]) / 100.0
    assert slope == pytest.approx(GAUSS_STEEPEST, abs=0.02)
