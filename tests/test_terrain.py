"""Terrain: a DEM written by rasterio in the test (UTM and EPSG:4326), read through the
scenario, refused where it has no data the flight needs, and the `terrain` check of a log
flown over it."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

from logs import ViolationKind, check_log, read_log
from logs.synthetic import synthetic_flight, write_flight
from scenarios import ScenarioError, load_scenario, parse_scenario
from tests.dem import hill, ramp, write_dem

ORIGIN = (10.0, 50.0)
# a 4.5 km line east from the origin; the mission flies 1.5 km of it 150 m south of it
SCENARIO = """
name = "terrain-test"
crs = "local"
origin = [10.0, 50.0]

[infrastructure]
line = [[-500.0, 0.0], [4000.0, 0.0]]
row_m = 60
dof_m = 300

[mission]
start = [0.0, -150.0]
goal = [3500.0, -150.0]
altitude_m = {altitude}
altitude_ref = "{ref}"

[aircraft]
model = "c172x"
min_agl_m = 50

{terrain}
"""
HILL = hill(1500.0, -150.0, 250.0, 300.0, base_m=100.0)  # 350 m MSL at its top, on the track


def scenario_file(
    folder: Path, terrain: str, *, altitude: float = 450.0, ref: str = "msl", extra: str = ""
) -> Path:
    path = folder / "scenario.toml"
    path.write_text(SCENARIO.format(altitude=altitude, ref=ref, terrain=terrain) + extra)
    return path


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_heights_are_the_dems_bilinear_ones_in_either_crs(tmp_path, crs):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, crs=crs)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"'))
    assert s.terrain is not None and s.terrain.post_m == pytest.approx(30.0, rel=1e-6)
    rng = np.random.default_rng(1)
    x = rng.uniform(-500.0, 4000.0, 200)
    y = rng.uniform(-300.0, 300.0, 200)
    got = s.terrain.height_m(x, y)
    # two bilinear steps (the reprojection, then the lookup) of 30 m posts on a 300 m hill
    assert np.abs(got - HILL(x, y)).max() < 2.0
    assert float(s.terrain.height_m(1500.0, -150.0)) == pytest.approx(350.0, abs=2.0)
    assert np.isnan(s.terrain.height_m(1e6, 0.0))  # outside what was loaded: not known


def test_a_constant_ground_and_the_station_above_it(tmp_path):
    from scenarios.altitudes import antenna_altitude_m, mission_altitude_msl_m

    station = '[[base_station]]\nname = "a"\nposition = [1000.0, 400.0]\nheight_m = 30\n'
    s = load_scenario(
        scenario_file(tmp_path, "[terrain]\nelevation_m = 420", altitude=150, ref="agl",
                      extra=station)
    )  # fmt: skip
    assert float(s.terrain.height_m(3.0, 4.0)) == 420.0
    assert antenna_altitude_m(s, s.base_stations[0]) == 450.0
    assert float(mission_altitude_msl_m(s, 0.0, 0.0)) == 570.0


def test_the_scenario_round_trips_and_without_terrain_has_every_default_too(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', ref="agl",
                                    altitude=150))  # fmt: skip
    data = s.to_dict()
    dem = tmp_path / "dem.tif"
    assert data["terrain"]["file"] == str(dem.resolve())
    assert data["terrain"]["sha256"] == hashlib.sha256(dem.read_bytes()).hexdigest()
    assert data["mission"]["altitude_ref"] == "agl" and data["aircraft"]["min_agl_m"] == 50
    dem.unlink()  # a log's /scenario carries the grid: the file is never read back
    again = parse_scenario(json.loads(json.dumps(data)))  # as a log's /scenario reads back
    assert again == s and again.terrain.sha256 == data["terrain"]["sha256"]
    got, flown = again.terrain.grid, s.terrain.grid
    assert (got.x0_m, got.y0_m, got.post_m) == (flown.x0_m, flown.y0_m, flown.post_m)
    # the very heights the flight used, bit for bit (NaN, no data, included)
    assert got.heights_m.dtype == flown.heights_m.dtype == np.float64
    assert got.heights_m.tobytes() == flown.heights_m.tobytes()
    flat = load_scenario(scenario_file(tmp_path, ""))
    flat_data = flat.to_dict()
    assert "terrain" not in flat_data
    # SPEC: every default filled in, with or without [terrain]
    assert flat_data["mission"]["altitude_ref"] == "msl"
    assert flat_data["aircraft"]["min_agl_m"] == 50
    assert parse_scenario(json.loads(json.dumps(flat_data))) == flat


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_no_data_where_the_flight_needs_it_is_refused_with_the_place(tmp_path, crs):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, crs=crs, nodata_box_m=(2000, -100, 2200, 100))
    with pytest.raises(ScenarioError) as e:
        load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"'))
    text = str(e.value)
    assert "terrain.file" in text and "no data where the flight needs it" in text
    # the box starts 2000 m east of lon 10 (1 deg of longitude is 71.7 km at lat 50), 2.5 km along
    assert "lon 10.02" in text and "km 2.5" in text


def test_no_data_away_from_the_corridor_is_not_refused(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, nodata_box_m=(2000, 900, 2200, 1500))
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"'))
    assert np.isnan(s.terrain.height_m(2100.0, 1000.0))


def test_a_station_on_no_data_is_refused(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, nodata_box_m=(2000, 900, 2200, 1500))
    station = '[[base_station]]\nname = "a"\nposition = [2100.0, 1000.0]\n'
    with pytest.raises(ScenarioError, match=r"base_station\[0\]\.position: .*no data at the sta"):
        load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', extra=station))


@pytest.mark.parametrize(
    ("terrain", "message"),
    [
        ('[terrain]\nfile = "dem.tif"\nelevation_m = 3', "terrain.file: give file or elevation_m"),
        ("[terrain]\nfresnel = 0.6", "terrain.fresnel: unknown key"),
        ("[terrain]\n", "terrain.file: is required"),
        ('[terrain]\nfile = "../dem.tif"', "outside the scenario's folder"),
        ('[terrain]\nfile = "missing.tif"', "terrain.file: missing.tif: cannot read"),
        ('[terrain]\nfile = "scenario.toml"', "not a readable elevation model"),
        ("[terrain]\nelevation_m = 1e5", "terrain.elevation_m: must be a ground height"),
        ("[terrain]\nelevation_m = 1\nfresnel_clearance = 2", "fresnel_clearance: must be in"),
    ],
)
def test_bad_terrain_input_is_one_clear_line(tmp_path, terrain, message):
    (tmp_path / "inner").mkdir()
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(")):
        load_scenario(scenario_file(tmp_path / "inner" if ".." in terrain else tmp_path, terrain))


def test_a_dem_that_does_not_reach_the_corridor_is_refused(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, extent_m=(20000, 20000, 22000, 22000))
    with pytest.raises(ScenarioError, match=r"terrain\.file: dem\.tif does not cover the corridor"):
        load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"'))


# -- the terrain check ---------------------------------------------------------------------------


def _terrain_violations(log_path: Path, scenario_path: Path | None = None):
    log = read_log(log_path)
    if scenario_path is not None:  # as `fitl check --scenario` replaces it
        other = load_scenario(scenario_path)
        log = dataclasses.replace(
            log, scenario=other.to_dict(), scenario_model=other, own_scenario=log.scenario_model
        )
    report = check_log(log)
    return [v for v in report.violations if v.kind is ViolationKind.TERRAIN], report


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_flying_low_over_a_hill_is_a_terrain_violation_where_it_is(tmp_path, crs):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL, crs=crs)
    # 380 m MSL over a 350 m hill: 30 m above its top, under the 50 m minimum near it
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=380))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    found, report = _terrain_violations(tmp_path / "f.mcap")
    assert len(found) == 1
    v = found[0]
    assert v.worst == pytest.approx(30.0, abs=2.5) and v.limit == 50.0
    assert v.chainage_m == pytest.approx(2000.0, abs=40.0)  # the hill's top, 2 km along the line
    # where the hill is 330 m or more high: |x - 1500| <= sigma * sqrt(2 ln(250 / 230))
    half_m = 300.0 * np.sqrt(2 * np.log(250 / 230))
    assert v.chainage_from_m == pytest.approx(2000 - half_m, abs=40.0)
    assert v.chainage_to_m == pytest.approx(2000 + half_m, abs=40.0)
    assert not report.ok
    assert report.to_dict()["violations"][0]["kind"] in {"terrain", "incomplete"}


def test_flying_into_the_hill_is_said_below_the_ground_never_minus_zero_above(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    # 347.5 m MSL into the hill: a few decimetres under it where the track crosses its top
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=347.5))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    [v], report = _terrain_violations(tmp_path / "f.mcap")
    assert -0.5 < v.worst < 0
    assert v.detail.startswith(f"{-v.worst:.1f} m below the ground (348 m MSL), at least 50 m")
    assert "-0 m" not in "\n".join(report.summary_lines())


def test_high_enough_over_the_hill_is_clean_and_flat_ground_has_no_terrain_check(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=420))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    assert _terrain_violations(tmp_path / "f.mcap")[0] == []
    # the same log against the flat world: no ground to be low over
    (tmp_path / "flat").mkdir()
    flat = scenario_file(tmp_path / "flat", "", altitude=420)
    assert _terrain_violations(tmp_path / "f.mcap", flat)[0] == []


def test_agl_altitudes_follow_the_ground_in_the_altitude_check(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(
        scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=120, ref="agl")
    )
    flight = synthetic_flight(s, rate_hz=2.0)  # 120 m above the ground all along
    assert np.ptp(flight.alt_m) > 200  # it climbed the hill
    write_flight(tmp_path / "f.mcap", s, flight)
    found, report = _terrain_violations(tmp_path / "f.mcap")
    kinds = {v.kind for v in report.violations}
    assert found == [] and ViolationKind.ALTITUDE not in kinds


@pytest.mark.slow
def test_a_foreign_log_is_checked_against_the_scenarios_terrain(tmp_path):
    """`fitl check LOG --scenario S`: the ground is S's, though the log was flown flat."""
    flat_dir = tmp_path / "flat"
    flat_dir.mkdir()
    flat = load_scenario(scenario_file(flat_dir, "", altitude=380))
    write_flight(tmp_path / "f.mcap", flat, synthetic_flight(flat, rate_hz=2.0))
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    hilly = scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=380)
    out = subprocess.run(
        [sys.executable, "-m", "fitl", "check", str(tmp_path / "f.mcap"), "--json",
         "--scenario", str(hilly)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert out.returncode == 1, out.stderr
    kinds = [v["kind"] for v in json.loads(out.stdout)["violations"]]
    assert "terrain" in kinds


def _fitl_check(log_path: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "fitl", "check", str(log_path), "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip


@pytest.mark.slow
def test_a_log_carries_its_ground_a_changed_or_gone_dem_changes_nothing(tmp_path):
    """The checker reads only the log: overwriting the DEM with flat ground, then deleting
    it, leaves the verdict on a flight low over the hill exactly what it was."""
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=380))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    before = _fitl_check(tmp_path / "f.mcap")
    assert before.returncode == 1, before.stderr
    assert "terrain" in [v["kind"] for v in json.loads(before.stdout)["violations"]]
    write_dem(tmp_path / "dem.tif", ORIGIN, lambda x, y: np.zeros_like(x))  # the ground levelled
    assert load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"')).terrain.top_m < 1
    overwritten = _fitl_check(tmp_path / "f.mcap")
    (tmp_path / "dem.tif").unlink()
    gone = _fitl_check(tmp_path / "f.mcap")
    for out in (overwritten, gone):
        assert (out.returncode, out.stdout) == (before.returncode, before.stdout), out.stderr


@pytest.mark.slow
def test_an_older_log_naming_only_its_dem_is_refused_not_read(tmp_path):
    """A /scenario whose terrain names a file but holds no grid (logs before they carried
    their ground): exit 2 with one line, though the file is there and would pass."""
    from tests.test_hostile_logs import replacing, rewrite

    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=420))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    logged = read_log(tmp_path / "f.mcap").scenario
    older = {**logged, "terrain": {k: v for k, v in logged["terrain"].items() if k != "grid"}}
    payload = json.dumps(older).encode()
    rewrite(tmp_path / "f.mcap", tmp_path / "old.mcap", replacing("/scenario", 0, payload))
    out = _fitl_check(tmp_path / "old.mcap")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert "terrain.grid: missing" in out.stderr and "dem.tif" in out.stderr


def test_a_logged_grid_that_does_not_fit_its_shape_is_refused(tmp_path):
    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    data = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"')).to_dict()
    grid = data["terrain"]["grid"]
    grid["shape"] = [grid["shape"][0] + 1, grid["shape"][1]]
    with pytest.raises(ScenarioError, match=r"terrain\.grid\.heights_m_base64: holds \d+ bytes"):
        parse_scenario(json.loads(json.dumps(data)))
    grid["heights_m_base64"] = "not base64!"
    with pytest.raises(ScenarioError, match=r"terrain\.grid\.heights_m_base64: is not base64"):
        parse_scenario(data)


def test_a_logged_grid_is_float32_where_every_height_is_one_and_float64_else(tmp_path):
    import base64

    from scenarios.terrain import TerrainGrid, grid_to_dict

    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    data = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"')).to_dict()
    grid = data["terrain"]["grid"]
    ny, nx = grid["shape"]
    # a loaded DEM's heights are float32s: half the bytes of float64
    assert grid["dtype"] == "<f4"
    assert len(base64.b64decode(grid["heights_m_base64"])) == ny * nx * 4
    flown = parse_scenario(json.loads(json.dumps(data))).terrain.grid.heights_m
    # a log written before the dtype was stated holds float64 and reads back the same
    grid["heights_m_base64"] = base64.b64encode(flown.astype("<f8").tobytes()).decode()
    del grid["dtype"]
    older = parse_scenario(json.loads(json.dumps(data))).terrain.grid.heights_m
    assert older.tobytes() == flown.tobytes()
    grid["dtype"] = ">f8"
    with pytest.raises(ScenarioError, match=r"terrain\.grid\.dtype: must be one of <f4, <f8"):
        parse_scenario(data)
    # heights no float32 holds (a grid made in code) are stored as float64, bit for bit
    fine = np.array([[0.1, 1.0 / 3.0], [np.nan, 2.0]])
    as_dict = grid_to_dict(TerrainGrid(0.0, 0.0, 10.0, fine))
    assert as_dict["dtype"] == "<f8"
    again = np.frombuffer(base64.b64decode(as_dict["heights_m_base64"]), "<f8")
    assert again.tobytes() == fine.tobytes()


def test_ramp_helper_is_a_slope(tmp_path):
    f = ramp(1000.0, 1100.0, 200.0)
    assert f(np.array([900.0, 1050.0, 1200.0]), np.zeros(3)).tolist() == [0.0, 100.0, 200.0]


# -- the link sees the ground --------------------------------------------------------------------

STATION = """
[[base_station]]
name = "south"
position = [1000.0, -1500.0]
height_m = 30
gain_dbi = 15
"""


def wall(x, y):
    """A 300 m ridge over a 100 m plain, east-west between the station and the corridor's
    middle: x in [1500, 3000], y in [-900, -700]."""
    on = (x >= 1500) & (x <= 3000) & (y >= -900) & (y <= -700)
    return np.where(on, 400.0, 100.0)


@pytest.mark.parametrize("crs", ["utm", "4326"])
def test_a_ridge_hides_the_station_from_the_corridor_behind_it(tmp_path, crs):
    from scenarios.coverage import hole_mask, hole_polygons
    from scenarios.link import link_at

    write_dem(tmp_path / "dem.tif", ORIGIN, wall, crs=crs)
    s = load_scenario(
        scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=150, ref="agl",
                      extra=STATION)
    )  # fmt: skip
    x = np.array([-400.0, 500.0, 2000.0, 2500.0])
    y = np.full(4, -150.0)
    alt = np.full(4, 250.0)  # 150 m over the plain
    seen = link_at(s, x, y, alt)
    # the lines to x = 2000 and 2500 cross the ridge at 190-200 m, under its 400 m top
    assert seen.station_index.tolist() == [0, 0, -1, -1]
    assert seen.rate_mbps[2] == 0.0 and np.isnan(seen.snr_db[2])
    # one point at a time (the flight's path through the budget) agrees
    assert [int(link_at(s, xi, -150.0, 250.0).station_index) for xi in x] == [0, 0, -1, -1]
    flat = load_scenario(scenario_file(tmp_path, "", extra=STATION))
    assert link_at(flat, x, y, alt).station_index.tolist() == [0, 0, 0, 0]
    # the planner's holes: from the same budget, at the mission height above the ground
    assert hole_mask(s, x, y).tolist() == [False, False, True, True]
    holes = hole_polygons(s)
    assert holes.contains(shapely.Point(2200.0, -150.0))
    assert not holes.contains(shapely.Point(500.0, -150.0))
    # and the station's antenna is 30 m above its own ground: at 130 m MSL
    assert float(seen.distance_m[1]) == pytest.approx(np.hypot(np.hypot(500, 1350), 120), abs=0.5)


def test_the_holes_over_terrain_are_traced_once_per_scenario_and_ground(tmp_path, monkeypatch):
    import scenarios.hole_raster
    from scenarios.coverage import hole_polygons

    traced = []
    real = scenarios.hole_raster.hole_cells
    monkeypatch.setattr(
        scenarios.hole_raster, "hole_cells", lambda *a: traced.append(1) or real(*a)
    )
    write_dem(tmp_path / "dem.tif", ORIGIN, wall)
    text = '[terrain]\nfile = "dem.tif"'
    s = load_scenario(scenario_file(tmp_path, text, altitude=150, ref="agl", extra=STATION))
    first = hole_polygons(s)
    assert first.contains(shapely.Point(2200.0, -150.0))
    # the route check's and the log's map layers': traced once
    assert hole_polygons(dataclasses.replace(s)).equals(first) and len(traced) == 1
    # a log carrying other ground under the same file's name: its own holes
    data = s.to_dict()
    level = parse_scenario(json.loads(json.dumps(data)))
    assert level == s and level.terrain.grid is not s.terrain.grid
    assert hole_polygons(level).equals(first) and len(traced) == 2
    write_dem(tmp_path / "dem.tif", ORIGIN, lambda x, y: np.full_like(x, 100.0))
    flat_ground = load_scenario(scenario_file(tmp_path, text, altitude=150, ref="agl",
                                              extra=STATION))  # fmt: skip
    assert flat_ground == s and hole_polygons(flat_ground).is_empty and len(traced) == 3


def test_the_first_fresnel_zone_as_an_option(tmp_path):
    from scenarios.link import link_at

    low = STATION.replace("height_m = 30", "height_m = 3")
    # 2.4 GHz over a level ground: at 1.4 km the zone's radius mid-way is 6.6 m; the line
    # from 3 m to 8 m passes 5.5 m above the ground there (0.6 of the zone is 4.0 m)
    for clearance, expect in ((0.0, 0), (0.6, 0), (1.0, -1)):
        text = f"[terrain]\nelevation_m = 0\nfresnel_clearance = {clearance}"
        s = load_scenario(scenario_file(tmp_path, text, altitude=150, extra=low))
        assert int(link_at(s, 1000.0, -100.0, 8.0).station_index) == expect, clearance


def test_a_log_flown_past_a_ridge_is_its_own_evidence(tmp_path):
    """The logged /link, made by the flight's budget, is the checker's recomputation."""
    write_dem(tmp_path / "dem.tif", ORIGIN, wall)
    s = load_scenario(
        scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=150, ref="agl",
                      extra=STATION)
    )  # fmt: skip
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    report = check_log(read_log(tmp_path / "f.mcap"))
    kinds = {v.kind for v in report.violations}
    assert ViolationKind.EVIDENCE not in kinds and ViolationKind.TERRAIN not in kinds
    assert report.metrics["max_buffer_mb"] > 0  # the video waited behind the ridge


def test_a_horizon_samples_only_the_sectors_asked_and_answers_as_the_whole_one():
    from scenarios.line_of_sight import Horizon, station_horizon
    from scenarios.terrain import TerrainGrid

    xs, ys = np.meshgrid(np.arange(200) * 30.0, np.arange(150) * 30.0)
    ridges = 100 + 80 * np.sin(xs / 400.0) * np.cos(ys / 300.0)
    grid = TerrainGrid(0.0, 0.0, 30.0, ridges)
    antenna = (3000.0, 500.0, 230.0)
    rng = np.random.default_rng(5)
    n = 3000
    x, y = rng.uniform(0.0, 5970.0, n), rng.uniform(1500.0, 4470.0, n)  # north of the antenna
    alt = grid.bilinear_m(x, y) + rng.uniform(5.0, 150.0, n)
    lazy = station_horizon(grid, *antenna)
    got = lazy.clear(x, y, alt)
    asked = int(lazy._ready.sum())
    assert 0 < asked < 0.75 * lazy._ready.size  # the bearings south were never sampled
    whole = Horizon(grid, *antenna, lazy.step_m, lazy.n_az, lazy.n_d,
                    np.full_like(lazy._tan_max, np.nan), np.zeros_like(lazy._ready))  # fmt: skip
    assert whole.tan_max.shape == (lazy.n_az + 1, lazy.n_d + 1)  # every sector at once
    assert whole._ready.all()
    assert np.array_equal(got, whole.clear(x, y, alt)) and 0.1 < got.mean() < 0.95
    # the other side later: sampled then, the same verdicts as the whole horizon's
    south = rng.uniform(0.0, 5970.0, n), rng.uniform(0.0, 400.0, n)
    alt_s = grid.bilinear_m(*south) + 20.0
    assert np.array_equal(lazy.clear(*south, alt_s), whole.clear(*south, alt_s))
    assert lazy._ready.sum() > asked
    assert np.array_equal(lazy.tan_max, whole.tan_max, equal_nan=True)


@pytest.mark.slow
def test_the_stations_horizon_agrees_with_the_sampled_line_of_sight(tmp_path):
    """The horizon (one lookup a point) against the line sampled post by post: the same
    verdict wherever the line clears, or misses, the ground by more than a few metres."""
    from scenarios.line_of_sight import _clear_block, station_horizon

    ridges = lambda x, y: 100 + 80 * np.sin(x / 400.0) * np.cos(y / 300.0) + 0.02 * x  # noqa: E731
    write_dem(tmp_path / "dem.tif", ORIGIN, ridges)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', extra=STATION))
    rng = np.random.default_rng(3)
    n = 4000
    x, y = rng.uniform(-500, 4000, n), rng.uniform(-300, 300, n)
    alt = s.terrain.height_m(x, y) + rng.uniform(5, 150, n)
    station = (1000.0, -1500.0, float(s.terrain.height_m(1000.0, -1500.0)) + 30.0)
    horizon = station_horizon(s.terrain.grid, *station).clear(x, y, alt)
    d = np.hypot(x - station[0], y - station[1])
    n_samples = int(np.ceil(d.max() / 10.0))  # a sample every 10 m or closer: near the truth
    sampled = _clear_block(s.terrain, station, x, y, alt, d, n_samples, 0.0, 0.125)
    # the margin: how far the line passes above (+) or below (-) the highest ground on it
    t = (np.arange(n_samples) + 0.5) / n_samples
    px = station[0] + np.multiply.outer(x - station[0], t)
    py = station[1] + np.multiply.outer(y - station[1], t)
    line = station[2] + np.multiply.outer(alt - station[2], t)
    margin = (line - s.terrain.height_m(px, py)).min(axis=1)
    clear_cut = np.abs(margin) > 5.0
    assert 0.2 < sampled.mean() < 0.9  # both verdicts are common here
    assert np.array_equal(horizon[clear_cut], sampled[clear_cut])
    assert clear_cut.mean() > 0.8 and (horizon != sampled).mean() < 0.02


# -- ground-station missions with altitudes above the terrain ------------------------------------


def _terrain_plan(path: Path, frame: int, alt_m: float) -> Path:
    from scenarios.frame import local_to_lonlat

    items = []
    for x in (0.0, 1500.0, 3500.0):
        lon, lat = (float(v) for v in local_to_lonlat(x, -150.0, ORIGIN))
        items.append({"type": "SimpleItem", "command": 16, "frame": frame,
                      "params": [0, 0, 0, None, lat, lon, alt_m]})  # fmt: skip
    plan = {"fileType": "Plan", "version": 1,
            "mission": {"items": items, "plannedHomePosition": [50.0, 10.0, 100.0]}}  # fmt: skip
    path.write_text(json.dumps(plan), encoding="utf-8")
    return path


@pytest.mark.parametrize("ref", ["msl", "agl"])
def test_a_qgc_plan_above_the_terrain_is_flown_over_the_scenarios_ground(tmp_path, ref):
    from routes.exchange import read_plan
    from routes.exchange.mission_route import mission_route

    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', ref=ref))
    path = _terrain_plan(tmp_path / "m.plan", 10, 120.0)
    plan = read_plan(json.loads(path.read_text(encoding="utf-8")), "m.plan")
    route = mission_route(plan, s)
    x, y = route.waypoints_m[:, 0], route.waypoints_m[:, 1]
    ground = s.terrain.height_m(x, y)
    want = np.full(3, 120.0) if ref == "agl" else 120.0 + ground  # the route's own reference
    assert np.allclose(route.waypoints_m[:, 2], want, atol=0.01)
    assert "120 m above the terrain" in route.notes[1] and "ground 349" in route.notes[1]
    # the same plan against a flat scenario: refused, as there is no terrain to be above
    (tmp_path / "flat").mkdir()
    flat = load_scenario(scenario_file(tmp_path / "flat", ""))
    with pytest.raises(Exception, match=r"above terrain .*the scenario has no \[terrain\]"):
        mission_route(plan, flat)


@pytest.mark.slow
def test_the_report_draws_the_terrain_profile_with_the_violation(tmp_path):
    from logs.report import report_html
    from logs.report_profile import profile_figure

    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    s = load_scenario(scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=380))
    write_flight(tmp_path / "f.mcap", s, synthetic_flight(s, rate_hz=2.0))
    log = read_log(tmp_path / "f.mcap")
    report = check_log(log)
    fig = profile_figure(log, report)
    names = [trace.name for trace in fig.data]
    assert names == ["ground (m MSL)", "min AGL 50 m", "route altitude (m MSL)",
                     "altitude flown (m MSL)"]  # fmt: skip
    ground = np.asarray(fig.data[0].y)
    assert ground.max() == pytest.approx(350.0, abs=3.0)  # the hill's top, under the track
    assert np.allclose(np.asarray(fig.data[1].y), ground + 50.0)
    (shade,) = fig.layout.shapes  # the terrain violation, along the chainage
    assert shade.x0 < 2.0 < shade.x1
    page = report_html(log, report)
    assert 'id="profile"' in page and "Terrain profile along the line" in page
    (tmp_path / "flat").mkdir()
    flat = load_scenario(scenario_file(tmp_path / "flat", "", altitude=380))
    write_flight(tmp_path / "flat.mcap", flat, synthetic_flight(flat, rate_hz=2.0))
    flat_log = read_log(tmp_path / "flat.mcap")
    assert profile_figure(flat_log, check_log(flat_log)) is None


def test_an_agl_route_is_exported_above_msl_over_the_ground(tmp_path):
    from fitl.cli import main
    from scenarios.frame import local_to_lonlat

    write_dem(tmp_path / "dem.tif", ORIGIN, HILL)
    path = scenario_file(tmp_path, '[terrain]\nfile = "dem.tif"', altitude=120, ref="agl")
    coords = [[float(v) for v in local_to_lonlat(x, -150.0, ORIGIN)] for x in (0, 1500, 3500)]
    route = {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {},
             "geometry": {"type": "LineString", "coordinates": coords}}]}  # fmt: skip
    (tmp_path / "r.geojson").write_text(json.dumps(route), encoding="utf-8")
    out = tmp_path / "r.plan"
    assert main(["export", str(tmp_path / "r.geojson"), "--scenario", str(path),
                 "--format", "plan", "-o", str(out)]) == 0  # fmt: skip
    items = json.loads(out.read_text(encoding="utf-8"))["mission"]["items"]
    alts = [item["params"][6] for item in items if item.get("command") == 16]
    assert alts == pytest.approx([220.2, 469.0, 220.0], abs=1.5)  # 120 m over 100-350 m ground
