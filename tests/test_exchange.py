"""Route exchange with ground stations (issue 15): QGroundControl .plan, QGC WPL 110 and KML out,
.plan and WPL in, told apart by content; round trips, independent readers (pymavlink, fastkml),
every mission item of QGroundControl's own test plan handled, bad files one line and exit 2."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
from fastkml import kml as fastkml
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp
from shapely.geometry import Polygon

from fitl.cli import main
from routes import RouteFormat, load_route, read_route
from routes.errors import RouteError
from routes.exchange import (
    Firmware,
    Geofence,
    HomePosition,
    MavCmd,
    mission_route,
    plan_document,
    read_plan,
    read_wpl,
    scenario_geofence,
    wpl_text,
)
from routes.exchange.mission_route import LOITER_GRADIENT, LOITER_STEP_DEG, tangent_angle
from scenarios import load_scenario
from scenarios.catalog import bundled_scenarios
from scenarios.frame import local_to_lonlat, lonlat_to_local

from .conftest import BASE_TOML

ROOT = Path(__file__).resolve().parent.parent
SITL_SCENARIO = ROOT / "tests" / "data" / "canberra-sitl.toml"


def shared_plan() -> Path:
    """QGroundControl's own ArduPlane SITL test plan, in shared/exchange/ beside the repo."""
    for parent in ROOT.parents:
        path = parent / "shared" / "exchange" / "ArduPilotSITL-ArduPlane.plan"
        if path.is_file():
            return path
    if os.environ.get("CI"):
        pytest.fail("shared/exchange/ArduPilotSITL-ArduPlane.plan is missing beside the repo")
    pytest.skip("shared/exchange/ is not beside this checkout")


@pytest.fixture(scope="module")
def unit(tmp_path_factory):
    return load_scenario(_write(tmp_path_factory.mktemp("unit") / "s.toml", BASE_TOML))


@pytest.fixture(scope="module")
def sitl():
    return load_scenario(SITL_SCENARIO)


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _geojson(lon_lat_alt: list[tuple[float, float, float]]) -> str:
    line = {"type": "LineString", "coordinates": [list(p) for p in lon_lat_alt]}
    feature = {"type": "Feature", "geometry": line, "properties": {}}
    return json.dumps({"type": "FeatureCollection", "features": [feature]})


def _lon_lat_alt(waypoints_m: np.ndarray, origin) -> np.ndarray:
    lon, lat = local_to_lonlat(waypoints_m[:, 0], waypoints_m[:, 1], origin)
    return np.column_stack([lon, lat, waypoints_m[:, 2]])


# -- round trips -------------------------------------------------------------------------------

# a route of 2-40 waypoints within ~50 km of an origin anywhere but the poles
origins = st.tuples(st.floats(-179.0, 179.0), st.floats(-75.0, 75.0))
offsets = st.lists(
    st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(1.0, 5000.0)),
    min_size=2,
    max_size=40,
)


@settings(deadline=None)
@given(origin=origins, offsets=offsets, fmt=st.sampled_from(["plan", "wpl"]))
def test_geojson_to_mission_and_back_keeps_every_waypoint(
    unit, tmp_path_factory, origin, offsets, fmt
):
    """GeoJSON -> plan/WPL -> route keeps every waypoint to 1e-7 deg and 0.01 m."""
    scenario = dataclasses.replace(unit, origin=origin)
    original = [(origin[0] + dx, origin[1] + dy, alt) for dx, dy, alt in offsets]
    folder = tmp_path_factory.mktemp("trip")
    source = folder / "route.geojson"
    source.write_text(_geojson(original), encoding="utf-8")
    ours = read_route(source, scenario)
    lla = _lon_lat_alt(ours, scenario.origin)
    lat_lon_alt = [(b, a, h) for a, b, h in lla]
    home = HomePosition(lat_lon_alt[0][0], lat_lon_alt[0][1], 0.0)
    mission_file = folder / f"route.{fmt}"
    if fmt == "plan":
        doc = plan_document(
            lat_lon_alt,
            home=home,
            cruise_speed_mps=30.0,
            firmware=Firmware.ARDUPILOT,
            fence=Geofence(),
        )
        mission_file.write_text(json.dumps(doc), encoding="utf-8")
    else:
        mission_file.write_text(wpl_text(lat_lon_alt, home), encoding="utf-8")
    loaded = load_route(mission_file, scenario)
    assert loaded.format is (RouteFormat.QGC_PLAN if fmt == "plan" else RouteFormat.WPL)
    assert loaded.notes == ()  # every item a plain AMSL waypoint: nothing to tell
    back = _lon_lat_alt(loaded.waypoints_m, scenario.origin)
    want = np.asarray(original)
    assert back.shape == want.shape
    assert np.abs(back[:, :2] - want[:, :2]).max() <= 1e-7
    assert np.abs(back[:, 2] - want[:, 2]).max() <= 0.01


def test_cli_round_trip_geojson_plan_wpl_geojson(tmp_path: Path, capsys) -> None:
    scenario = _write(tmp_path / "s.toml", BASE_TOML)
    s = load_scenario(scenario)
    lon, lat = local_to_lonlat(
        np.array([s.mission.start[0], 1500.0, s.mission.goal[0]]),
        np.array([s.mission.start[1], -150.0, s.mission.goal[1]]),
        s.origin,
    )
    original = [
        (float(a), float(b), h) for a, b, h in zip(lon, lat, (150.0, 180.5, 140.25), strict=True)
    ]
    route = tmp_path / "route.geojson"
    route.write_text(_geojson(original), encoding="utf-8")
    for args in (
        ["export", str(route), "--scenario", str(scenario), "--format", "plan"],
        ["export", str(tmp_path / "route.plan"), "--scenario", str(scenario), "--format", "wpl"],
        ["export", str(tmp_path / "route.waypoints"), "--scenario", str(scenario),
         "--format", "geojson", "-o", str(tmp_path / "back.geojson")],
    ):  # fmt: skip
        assert main(args) == 0, capsys.readouterr().err
    doc = json.loads((tmp_path / "back.geojson").read_text(encoding="utf-8"))
    back = np.asarray(doc["features"][0]["geometry"]["coordinates"])
    assert np.abs(back[:, :2] - np.asarray(original)[:, :2]).max() <= 1e-7
    assert np.abs(back[:, 2] - np.asarray(original)[:, 2]).max() <= 0.01
    # fitl's route is a waypoint list: nothing to warn about on the way
    assert "warning" not in capsys.readouterr().err


def _route_with_a_leg_at_min_leg(scenario, leg_m: float, heading_deg: float = 0.0) -> np.ndarray:
    """start, leg_m at heading_deg (from east), 300 m at 15 deg to the left, east, 300 m back to
    the right, goal: the first leg ends in a turn and is ``leg_m`` long."""
    start, goal = np.asarray(scenario.mission.start), np.asarray(scenario.mission.goal)
    slant = 300.0 * np.array([math.cos(math.radians(15)), math.sin(math.radians(15))])
    a = start + leg_m * np.array(
        [math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))]
    )
    b = a + slant
    d = np.array([goal[0] - 400.0, start[1]])
    c = d - slant * [1, -1]
    return np.array([start, a, b, c, d, goal])


@pytest.mark.parametrize("fmt", ["wpl", "plan", "geojson"])
def test_a_leg_exactly_at_min_leg_stays_valid_through_a_ground_station_file(
    unit, tmp_path: Path, capsys, fmt: str
) -> None:
    from fitl.route_input import route_for_flight
    from routes import verify_route, waypoints_to_geojson

    scenario = _write(tmp_path / "s.toml", BASE_TOML)
    short = 0
    for heading_deg in range(-10, 11, 2):  # the first leg's way: the rounding differs
        exact = _route_with_a_leg_at_min_leg(unit, unit.aircraft.min_leg_m, heading_deg)
        assert verify_route(unit, exact) == []
        route = tmp_path / "route.geojson"
        route.write_text(json.dumps(waypoints_to_geojson(unit, exact, {})), encoding="utf-8")
        out = tmp_path / f"r.{fmt}"
        args = ["export", str(route), "--scenario", str(scenario), "--format", fmt, "-o", str(out)]
        assert main(args) == 0, capsys.readouterr().err
        capsys.readouterr()
        loaded = load_route(out, unit)
        assert loaded.rounding_m < 1e-4
        first_leg_m = math.dist(*loaded.waypoints_m[:2, :2])
        if first_leg_m < unit.aircraft.min_leg_m - 1e-6:  # short by the file's rounding alone
            assert verify_route(unit, loaded.waypoints_m[:, :2]) != []
            short += 1
        route_for_flight(unit, str(out))  # what fly and sweep read it with
        assert "route check" not in capsys.readouterr().err, heading_deg
    if fmt == "wpl":  # 1e-10 deg: some come back a hair short (GeoJSON and .plan: exact)
        assert short > 0


def test_a_leg_short_of_min_leg_is_said_short_at_the_printed_precision(unit) -> None:
    from routes import verify_route

    [finding] = verify_route(unit, _route_with_a_leg_at_min_leg(unit, 199.99))
    assert verify_route(unit, _route_with_a_leg_at_min_leg(unit, 199.99), rounding_m=0.01) == []
    assert "is 199.9 m long and ends in a turn; min_leg_m is 200" in finding.message


def test_a_file_with_fewer_digits_rounds_its_waypoints_farther() -> None:
    from routes.precision import decimal_digits, waypoint_rounding_m

    assert [decimal_digits(v) for v in (12.800559, 10.0, 1e-05, 77.4547434724)] == [6, 1, 5, 10]
    # RFC 7946's 6 digits: a waypoint within sqrt(2) x 0.5e-6 deg, 8 cm
    assert 0.07 < waypoint_rounding_m([10.0, 12.800559]) < 0.08
    assert waypoint_rounding_m([10.0, 12.8005591234]) == pytest.approx(
        waypoint_rounding_m([12.800559]) * 1e-4
    )


# -- what we write, read by others -------------------------------------------------------------


@pytest.fixture
def powerline_route(tmp_path):
    """A 40-waypoint zigzag from the powerline's start to its goal at changing altitudes (not a
    valid route: export warns about that, and writes it)."""
    scenario = load_scenario(bundled_scenarios()["powerline"])
    start, goal = np.asarray(scenario.mission.start), np.asarray(scenario.mission.goal)
    t = np.linspace(0.0, 1.0, 40)
    side = np.array([-(goal - start)[1], (goal - start)[0]]) / np.linalg.norm(goal - start)
    zig = np.where(np.arange(40) % 2, 150.0, -150.0) * (t > 0) * (t < 1)
    xy = start + np.outer(t, goal - start) + np.outer(zig, side)
    lon, lat = local_to_lonlat(xy[:, 0], xy[:, 1], scenario.origin)
    alt = 150.0 + 40.0 * np.sin(np.arange(40) / 3.0)
    route = tmp_path / "zigzag.geojson"
    route.write_text(
        _geojson([(float(a), float(b), float(h)) for a, b, h in zip(lon, lat, alt, strict=True)])
    )
    return route


def _route_coords(route: Path) -> np.ndarray:
    doc = json.loads(route.read_text(encoding="utf-8"))
    return np.asarray(doc["features"][0]["geometry"]["coordinates"], dtype=float)


def test_pymavlink_reads_our_wpl_with_the_same_waypoints(powerline_route, tmp_path) -> None:
    out = tmp_path / "route.waypoints"
    assert main(["export", str(powerline_route), "--scenario", "powerline",
                 "--format", "wpl", "-o", str(out)]) == 0  # fmt: skip
    loader = mavwp.MAVWPLoader()
    count = loader.load(str(out))
    want = _route_coords(powerline_route)
    assert count == len(want) + 1  # home, then the waypoints
    for i, (lon, lat, alt) in enumerate(want, start=1):
        item = loader.wp(i)
        assert item.command == MavCmd.NAV_WAYPOINT and item.frame == 0 and item.seq == i
        assert abs(item.x - lat) <= 1e-7 and abs(item.y - lon) <= 1e-7
        assert abs(item.z - alt) <= 0.01
    home = loader.wp(0)
    assert (home.x, home.y, home.z) == pytest.approx((want[0][1], want[0][0], 0.0), abs=1e-7)


def _kml_folders(text: str) -> dict[str, list]:
    doc = fastkml.KML.from_string(text.encode("utf-8")).features[0]
    return {folder.name: list(folder.features) for folder in doc.features}


def test_fastkml_reads_our_kml_back(powerline_route, tmp_path) -> None:
    out = tmp_path / "route.kml"
    assert main(["export", str(powerline_route), "--scenario", "powerline",
                 "--format", "kml", "-o", str(out)]) == 0  # fmt: skip
    folders = _kml_folders(out.read_text(encoding="utf-8"))
    scenario = load_scenario(bundled_scenarios()["powerline"])
    want = _route_coords(powerline_route)
    line = folders["Route"][0]
    assert line.name == "route"
    assert np.abs(np.asarray(line.geometry.coords) - want).max() <= 1e-9
    assert line.kml_geometry.altitude_mode.value == "absolute"
    assert len(folders["Route"]) == 1 + len(want)  # the line and one point per waypoint
    assert [p.name for p in folders["Base stations"]] == [s.name for s in scenario.base_stations]
    assert [p.geometry.coords[0][2] for p in folders["Base stations"]] == [
        s.height_m for s in scenario.base_stations
    ]
    assert len(folders["Coverage holes"]) >= 1  # the powerline has a coverage hole
    for hole in folders["Coverage holes"]:
        assert {c[2] for c in hole.geometry.exterior.coords} == {scenario.mission.altitude_m}
    corridor = folders["Corridor"][0].geometry
    assert len(list(corridor.interiors)) == 1  # the ROW band cut out of the DOF band


def test_kml_has_every_no_fly_zone(tmp_path, capsys) -> None:
    """pipeline has no-fly zones: each is a placemark polygon (KML read back by fastkml)."""
    scenario = load_scenario(bundled_scenarios()["pipeline"])
    route = _straight_route(tmp_path, scenario)
    out = tmp_path / "route.kml"
    assert main(["export", str(route), "--scenario", "pipeline", "--format", "kml",
                 "-o", str(out)]) == 0  # fmt: skip
    folders = _kml_folders(out.read_text(encoding="utf-8"))
    names = [p.name for p in folders["No-fly zones"]]
    assert {z.name for z in scenario.no_fly} <= set(names)
    assert all(p.kml_geometry.extrude for p in folders["No-fly zones"])


def _straight_route(tmp_path: Path, scenario) -> Path:
    """Start to goal in one leg (it need not be valid: export warns, and writes)."""
    lon, lat = local_to_lonlat(
        np.array([scenario.mission.start[0], scenario.mission.goal[0]]),
        np.array([scenario.mission.start[1], scenario.mission.goal[1]]),
        scenario.origin,
    )
    route = tmp_path / "straight.geojson"
    route.write_text(_geojson([(float(a), float(b), 150.0) for a, b in zip(lon, lat, strict=True)]))
    return route


def test_plan_has_the_geofence_and_the_firmware(tmp_path, capsys) -> None:
    scenario = load_scenario(bundled_scenarios()["pipeline"])
    route = _straight_route(tmp_path, scenario)
    out = tmp_path / "route.plan"
    assert main(["export", str(route), "--scenario", "pipeline", "--format", "plan",
                 "--firmware", "px4", "-o", str(out)]) == 0  # fmt: skip
    doc = json.loads(out.read_text(encoding="utf-8"))
    mission = doc["mission"]
    assert (doc["fileType"], doc["version"], mission["version"]) == ("Plan", 1, 2)
    assert mission["firmwareType"] == Firmware.PX4 == 12
    assert mission["vehicleType"] == 1  # MAV_TYPE_FIXED_WING
    assert mission["cruiseSpeed"] == scenario.mission.airspeed_mps
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    items = mission["items"]
    assert [(i["command"], i["frame"], i["AltitudeMode"]) for i in items] == [(16, 0, 2)] * 2
    assert [i["doJumpId"] for i in items] == [1, 2]
    polygons = doc["geoFence"]["polygons"]
    parts = sum(len(getattr(z.polygon, "geoms", [z.polygon])) for z in scenario.no_fly)
    assert [p["inclusion"] for p in polygons] == [True] + [False] * parts
    for polygon in polygons:
        ring = [(lon, lat) for lat, lon in polygon["polygon"]]
        assert Polygon(ring).exterior.is_ccw is False  # clockwise, as QGroundControl wants
        assert ring[0] != ring[-1]
    # the same warnings fitl fly gives: a straight line breaks the pipeline's no-fly zones
    assert "route check:" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["powerline", "pipeline", "rail", "holes"])
def test_the_inclusion_fence_lies_inside_the_corridor_outer_edge(name: str) -> None:
    scenario = load_scenario(bundled_scenarios()[name])
    fence = scenario_geofence(scenario)
    assert len(fence.inclusion) == 1
    lat, lon = np.asarray(fence.inclusion[0]).T
    x, y = lonlat_to_local(lon, lat, scenario.origin)
    polygon = Polygon(np.column_stack([x, y]))
    infra = scenario.infrastructure
    exact = infra.line.buffer(infra.dof_m + 0.01, quad_segs=512)
    assert polygon.difference(exact).area < 1.0  # m^2: inscribed, never outside
    assert polygon.area > 0.97 * exact.area  # and not much smaller
    assert len(fence.inclusion[0]) < 200  # ground stations store fences in kilobytes
    zones = shapely.union_all([z.polygon for z in scenario.no_fly]) if scenario.no_fly else None
    if zones is not None:
        back = []
        for ring in fence.exclusion:
            r_lat, r_lon = np.asarray(ring).T
            back.append(Polygon(np.column_stack(lonlat_to_local(r_lon, r_lat, scenario.origin))))
        assert shapely.union_all(back).symmetric_difference(zones).area < 1.0


# -- QGroundControl's own plan -----------------------------------------------------------------


def test_qgc_plan_is_refused_without_the_flag(sitl, tmp_path, capsys) -> None:
    plan = shared_plan()
    out = tmp_path / "flight.mcap"
    code = main(["fly", str(SITL_SCENARIO), "--route", str(plan), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not out.exists()
    assert len(err.splitlines()) == 1
    # the first item it cannot fly: a loiter whose height above terrain QGC never resolved
    assert err.startswith(f"fitl fly: {plan}: item 4 (MAV_CMD_NAV_LOITER_TURNS (18)): ")
    assert "terrain" in err and "--skip-unsupported" in err


def test_a_mission_for_another_place_gets_the_route_message(tmp_path, capsys) -> None:
    plan = shared_plan()
    args = ["fly", "powerline", "--route", str(plan), "--skip-unsupported"]
    assert main([*args, "-o", str(tmp_path / "f.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("warning: ") for line in err[:-1])  # the items, as ever
    assert err[-1].startswith(f"fitl fly: {plan}: the route starts ")
    assert err[-1].endswith("is it a route for 'powerline'?")


def test_sweep_takes_ground_station_routes_as_fly_does(tmp_path, capsys) -> None:
    plan = shared_plan()
    out = tmp_path / "sweep"
    assert main(["sweep", str(SITL_SCENARIO), "--route", str(plan), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and not out.exists()
    assert err.startswith(f"fitl sweep: {plan}: item 4 (MAV_CMD_NAV_LOITER_TURNS (18)): ")


def test_qgc_plan_with_the_flag_handles_every_item(sitl) -> None:
    plan = shared_plan()
    loaded = load_route(plan, sitl, skip_unsupported=True)
    assert loaded.format is RouteFormat.QGC_PLAN
    by_item = {}
    for note in loaded.notes:
        assert note.startswith(f"{plan}: item ")
        number = int(note.split(": item ")[1].split()[0])
        assert number not in by_item, "one line per item"
        by_item[number] = note
    # item 3 is a plain AMSL waypoint (nothing to say); every other item is told
    assert sorted(by_item) == [1, 2, 4, 5, 6, 7, 8, 9, 10]
    expect = {
        1: ("skipped", "airborne"),  # takeoff
        2: ("applied", "120 m above home -> 704 m AMSL (home 584 m AMSL)"),
        4: ("skipped", "terrain"),  # calculated above terrain, unresolved
        5: ("skipped", "MAV_FRAME_GLOBAL_TERRAIN_ALT (10)"),
        6: ("applied", "200 m counter-clockwise at 80 m above home -> 664 m AMSL"),
        7: ("skipped", "groundspeed of 18 m/s"),
        8: ("applied", "-> 644 m AMSL"),
        9: ("applied", "-> 624 m AMSL"),
        10: ("skipped", "ends at the last waypoint"),  # land
    }
    for number, (how, what) in expect.items():
        assert f": {how}: " in by_item[number] and what in by_item[number], by_item[number]
    wp = loaded.waypoints_m
    lon_lat_alt = _lon_lat_alt(wp, sitl.origin)
    # start: item 2 (relative 120 m), then item 3 (AMSL 784 m) as written
    assert lon_lat_alt[0] == pytest.approx((149.1817532, -35.3497863, 704.0), abs=1e-7)
    assert lon_lat_alt[1] == pytest.approx((149.1982764, -35.363261, 784.0), abs=1e-7)
    assert lon_lat_alt[-2] == pytest.approx((149.1321836, -35.363261, 644.0), abs=1e-7)
    assert lon_lat_alt[-1] == pytest.approx((149.143199, -35.3408032, 624.0), abs=1e-7)
    # item 6: its 120 m descent fits the 6.5 km way in at 2.5%, so it reaches its 200 m circle
    # at 664 m AMSL and goes round it once at most, counter-clockwise, to leave for item 8
    circle = wp[2:-2]
    cx, cy = lonlat_to_local(149.1321836, -35.3902103, sitl.origin)
    assert np.hypot(circle[:, 0] - cx, circle[:, 1] - cy) == pytest.approx(200.0, abs=1e-6)
    assert np.all(circle[:, 2] == pytest.approx(664.0))
    assert 0.0 < _swept_turns(circle, (cx, cy)) < 1.0
    assert loaded.airspeed_mps is None  # a ground speed does not set the airspeed


def _swept_turns(points: np.ndarray, centre) -> float:
    """Signed turns swept about ``centre`` (counter-clockwise positive)."""
    angles = np.unwrap(np.arctan2(points[:, 1] - centre[1], points[:, 0] - centre[0]))
    return float((angles[-1] - angles[0]) / (2 * math.pi))


# -- mission items, one by one -----------------------------------------------------------------

HOME = (50.0, 10.0, 100.0)  # lat, lon, AMSL alt


def _plan(items: list[dict], home=HOME) -> dict:
    mission = {"items": items, "plannedHomePosition": list(home), "firmwareType": 3}
    return {"fileType": "Plan", "version": 1, "mission": mission}


def _item(command: int, params: list, frame: int = 0, **extra) -> dict:
    return {"type": "SimpleItem", "command": command, "frame": frame, "params": params, **extra}


def _wp(lon: float, lat: float = 49.9985, alt: float = 150.0, frame: int = 0) -> dict:
    return _item(16, [0, 0, 0, None, lat, lon, alt], frame)


def _route(unit, items: list[dict], skip: bool = False):
    return mission_route(read_plan(_plan(items), "m.plan"), unit, skip_unsupported=skip)


def test_relative_altitudes_add_home_and_say_so(unit) -> None:
    r = _route(unit, [_wp(10.002, alt=50.0, frame=3), _wp(10.048, alt=150.0, frame=0)])
    assert list(r.waypoints_m[:, 2]) == [150.0, 150.0]
    assert r.notes == ("m.plan: item 1 (MAV_CMD_NAV_WAYPOINT (16)): applied: 50 m above home"
                       " -> 150 m AMSL (home 100 m AMSL)",)  # fmt: skip


def test_an_airspeed_change_before_the_first_leg_is_the_flights_airspeed(unit) -> None:
    speed = _item(178, [0, 25, -1, 0, 0, 0, 0], frame=2)
    r = _route(unit, [_wp(10.002), speed, _wp(10.02), _wp(10.048)])
    assert r.airspeed_mps == 25.0 and "applied: the whole flight flies at 25 m/s" in r.notes[0]


def test_an_airspeed_change_mid_route_is_refused_or_skipped(unit) -> None:
    items = [_wp(10.002), _wp(10.02), _item(178, [0, 25, -1, 0, 0, 0, 0], frame=2), _wp(10.048)]
    with pytest.raises(RouteError, match=r"m\.plan: item 3 \(MAV_CMD_DO_CHANGE_SPEED \(178\)\):"
                       r" it changes the airspeed to 25 m/s mid-route"):  # fmt: skip
        _route(unit, items)
    r = _route(unit, items, skip=True)
    assert r.airspeed_mps is None and len(r.waypoints_m) == 3
    assert r.notes[0].startswith("m.plan: item 3 (MAV_CMD_DO_CHANGE_SPEED (178)): skipped: ")


@pytest.mark.parametrize(
    ("item", "why"),
    [
        (_item(177, [1, 3, 0, 0, 0, 0, 0], frame=2), "jumps to item 1 \\(3 times\\)"),
        (_item(17, [0, 0, 100, 0, 50.0, 10.03, 150]), "loiters until told otherwise"),
        (_item(20, [0, 0, 0, 0, 0, 0, 0], frame=2), "returns to launch"),
        (_item(16, [0, 0, 0, None, 50.0, 10.03, 80], frame=10), "above terrain"),
        (_item(4242, [0, 0, 0, 0, 0, 0, 0], frame=2), "does not know this command"),
        ({"type": "ComplexItem", "complexItemType": "StructureScan"}, "saved no mission items"),
    ],
)
def test_what_fitl_cannot_fly_is_refused_and_skipped_with_the_flag(unit, item, why) -> None:
    items = [_wp(10.002), item, _wp(10.048)]
    with pytest.raises(RouteError, match=rf"^m\.plan: item 2 \(.*\): .*{why}.*--skip-unsupported"):
        _route(unit, items)
    r = _route(unit, items, skip=True)
    assert len(r.waypoints_m) == 2 and len(r.notes) == 1 and ": skipped: " in r.notes[0]


@pytest.mark.parametrize(
    ("item", "why"),
    [
        (_item(22, [15, 0, 0, None, 49.99, 10.0, 50], frame=3), "airborne"),
        (_item(21, [0, 0, 0, None, 49.99, 10.05, 0], frame=3), "last waypoint"),
        (_item(206, [20, 0, 1, 0, 0, 0, 0], frame=2), "payload"),
        (_item(178, [1, 18, -1, 0, 0, 0, 0], frame=2), "groundspeed of 18 m/s"),
    ],
)
def test_what_does_not_change_the_path_is_skipped_with_a_note(unit, item, why) -> None:
    r = _route(unit, [_wp(10.002), item, _wp(10.048)])
    assert len(r.waypoints_m) == 2
    assert r.notes[0].startswith("m.plan: item 2 (") and ": skipped: " in r.notes[0]
    assert why in r.notes[0]


def test_a_corridor_scan_flies_the_items_qgroundcontrol_saved_in_it(unit) -> None:
    saved = [
        _wp(10.02, alt=60.0, frame=3),
        _item(206, [25, 0, 1, 0, 0, 0, 0], frame=2),
        _wp(10.03, alt=70.0, frame=3),
    ]
    scan = {
        "type": "ComplexItem",
        "complexItemType": "CorridorScan",
        "polyline": [[49.9985, 10.01], [49.9985, 10.04]],
        "TransectStyleComplexItem": {"Items": saved, "version": 1},
    }
    r = _route(unit, [_wp(10.002), scan, _wp(10.048)])
    assert list(r.waypoints_m[:, 2]) == [150.0, 160.0, 170.0, 150.0]  # home 100 m AMSL
    labels = [n.split(": ")[1] for n in r.notes]
    assert labels == [
        "item 2.1 (MAV_CMD_NAV_WAYPOINT (16), in the CorridorScan ComplexItem)",
        "item 2.2 (MAV_CMD_DO_SET_CAM_TRIGG_DIST (206), in the CorridorScan ComplexItem)",
        "item 2.3 (MAV_CMD_NAV_WAYPOINT (16), in the CorridorScan ComplexItem)",
    ]
    assert ": skipped: a payload command" in r.notes[1]


# a loiter between two waypoints: centres, radii (sign: direction), turns
loiters = st.tuples(
    st.floats(-0.03, 0.03),  # centre, degrees of lon from the middle of the line
    st.floats(-0.01, 0.01),  # and of lat
    st.floats(60.0, 600.0).map(float) | st.floats(-600.0, -60.0),
    st.floats(0.0, 3.0),
)


@settings(deadline=None)
@given(loiter=loiters)
def test_a_loiter_is_flown_as_its_circles(unit, loiter) -> None:
    dlon, dlat, radius, turns = loiter
    lon, lat = 10.025 + dlon, 49.999 + dlat
    item = _item(18, [turns, 0, radius, 1, lat, lon, 170.0])
    r = _route(unit, [_wp(10.002), item, _wp(10.048)])
    wp = r.waypoints_m
    circle = wp[1:-1]
    cx, cy = lonlat_to_local(lon, lat, unit.origin)
    assert np.hypot(circle[:, 0] - cx, circle[:, 1] - cy) == pytest.approx(abs(radius), abs=1e-6)
    assert np.all(circle[:, 2] == 170.0)
    swept = _swept_turns(circle, (cx, cy))
    # positive radius: clockwise (negative swept angle); at least the turns asked, and less
    # than one more (the way round to the exit tangent)
    if abs(swept) > 1e-9:
        assert np.sign(swept) == -np.sign(radius)
    assert turns - 1e-9 <= abs(swept) < turns + 1 + 1e-9
    # joined and left on tangents: no heading change where the straight legs meet the circle
    heads = np.degrees(np.arctan2(np.diff(wp[:, 1]), np.diff(wp[:, 0])))
    turn = np.abs((np.diff(heads) + 180) % 360 - 180)
    start_inside = math.dist(wp[0, :2], (cx, cy)) <= abs(radius)
    end_inside = math.dist(wp[-1, :2], (cx, cy)) <= abs(radius)
    if not start_inside:
        assert turn[0] < LOITER_STEP_DEG / 2 + 1e-6
    if not end_inside:
        assert turn[-1] < LOITER_STEP_DEG / 2 + 1e-6
    assert turn[1:-1].max(initial=0) <= LOITER_STEP_DEG + 1e-6


@pytest.mark.parametrize("climb_m", [-300.0, -40.0, 5.0, 250.0])
def test_a_loiter_to_altitude_circles_only_for_what_its_way_in_cannot_climb(unit, climb_m) -> None:
    start = _wp(10.002, alt=400.0)
    loiter = _item(31, [0, -150.0, 0, 0, 49.9985, 10.012, 400.0 + climb_m])  # ~700 m east
    r = _route(unit, [start, loiter, _wp(10.048, alt=400.0 + climb_m)])
    wp = r.waypoints_m
    circle = wp[1:-1]
    cx, cy = lonlat_to_local(10.012, 49.9985, unit.origin)
    way_in_m = math.dist(wp[0, :2], circle[0, :2])
    reach_m = way_in_m * LOITER_GRADIENT
    turns = _swept_turns(circle, (cx, cy))
    assert turns >= 0  # radius -150: counter-clockwise
    if abs(climb_m) <= reach_m:  # the way in does it all: one pass round to the exit
        assert np.all(circle[:, 2] == pytest.approx(400.0 + climb_m)) and turns < 1
    else:  # the rest on whole circles at the same gradient
        assert circle[0, 2] == pytest.approx(400.0 + math.copysign(reach_m, climb_m))
        assert circle[-1, 2] == pytest.approx(400.0 + climb_m)
        run_m = np.sum(np.hypot(*np.diff(circle[:, :2], axis=0).T))
        assert abs(climb_m) - reach_m <= run_m * LOITER_GRADIENT * 1.01  # no steeper
        assert math.floor(turns) == math.ceil(
            (abs(climb_m) - reach_m) / (LOITER_GRADIENT * 2 * math.pi * 150.0)
        )


def test_tangent_angle_is_a_tangent_the_right_way_round() -> None:
    # a circle of 100 m about the origin, a point 200 m east: tangents at +-60 deg
    ccw_in = tangent_angle((0.0, 0.0), 100.0, (200.0, 0.0), +1, entering=True)
    cw_in = tangent_angle((0.0, 0.0), 100.0, (200.0, 0.0), -1, entering=True)
    # counter-clockwise, a circle's top runs west: a path from the east joins it at +60 deg
    assert math.degrees(ccw_in) == pytest.approx(60.0)
    assert math.degrees(cw_in) == pytest.approx(-60.0)
    # and leaving toward the same point, the other way round
    ccw_out = tangent_angle((0.0, 0.0), 100.0, (200.0, 0.0), +1, entering=False)
    assert math.degrees(ccw_out) == pytest.approx(-60.0)


# -- WPL in ------------------------------------------------------------------------------------


def _wpl(*rows: str) -> str:
    return "\n".join(["QGC WPL 110", *rows]) + "\n"


HOME_ROW = "0\t1\t0\t16\t0\t0\t0\t0\t50.0\t10.0\t100.0\t1"


def test_wpl_home_and_relative_items(unit) -> None:
    text = _wpl(
        HOME_ROW,
        "1\t0\t3\t16\t0\t0\t0\t0\t49.9985\t10.002\t50\t1",
        "2\t0\t0\t16\t0\t0\t0\t0\t49.9985\t10.048\t150\t1",
    )
    mission = read_wpl(text, "m.waypoints")
    assert mission.home == HomePosition(50.0, 10.0, 100.0)
    r = mission_route(mission, unit)
    assert list(r.waypoints_m[:, 2]) == [150.0, 150.0]
    assert r.notes[0].startswith("m.waypoints:3: item 1 (MAV_CMD_NAV_WAYPOINT (16)): applied: ")


# -- bad files: one line, exit 2, nothing written ----------------------------------------------

PLAN_WP = _wp(10.002)


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("notjson.plan", "{ this is not json", r"not valid JSON"),
        ("binary.plan", b"\x89PNG\r\n\x1a\n\x00\xff", r"not a route file \(not UTF-8 text\)"),
        ("wrong.plan", json.dumps({"fileType": "GeoFence"}),
         r"fileType: is 'GeoFence', expected 'Plan'"),
        ("empty.plan", json.dumps(_plan([])), r"the mission has no items"),
        ("lat95.plan", json.dumps(_plan([PLAN_WP, _wp(10.048, lat=95.0)])),
         r"item 2 \(MAV_CMD_NAV_WAYPOINT \(16\)\): latitude 95.0 is not in \[-90, 90\]"),
        ("noparams.plan", json.dumps(_plan([_item(16, [0, 0, 0])])),
         r"item 1 .*params: expected 7"),
        ("home.plan", json.dumps(_plan([PLAN_WP, _wp(10.048)], home=[1, 2])),
         r"plannedHomePosition"),
        ("fields11.waypoints", _wpl(HOME_ROW, "1\t0\t0\t16\t0\t0\t0\t0\t49.9985\t10.002\t150"),
         r"fields11\.waypoints:3: expected 12 tab-separated fields .* got 11"),
        ("lat95.waypoints", _wpl(HOME_ROW, "1\t0\t0\t16\t0\t0\t0\t0\t95\t10.002\t150\t1"),
         r":3: item 1 \(MAV_CMD_NAV_WAYPOINT \(16\)\): latitude 95.0"),
        ("empty.waypoints", _wpl(HOME_ROW), r"the mission has no items"),
        ("order.waypoints", _wpl(HOME_ROW, "2\t0\t0\t16\t0\t0\t0\t0\t49.9\t10.0\t150\t1"),
         r":3: INDEX is 2, expected 1"),
        ("word.waypoints", _wpl(HOME_ROW, "1\t0\t0\t16\t0\t0\t0\t0\tnorth\t10.0\t150\t1"),
         r":3: not a number"),
        ("version.waypoints", "QGC WPL 100\n" + HOME_ROW + "\n", r":1: expected the header"),
        ("ground.waypoints", _wpl(HOME_ROW, "1\t0\t0\t16\t0\t0\t0\t0\t49.9985\t10.002\t0\t1",
                                  "2\t0\t0\t16\t0\t0\t0\t0\t49.9985\t10.048\t150\t1"),
         r"item 1 .*altitude 0 m AMSL is outside"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("command", ["fly", "export"])
def test_bad_route_files_are_one_line_exit_2(tmp_path, capsys, command, name, content, message):
    scenario = _write(tmp_path / "s.toml", BASE_TOML)
    route = tmp_path / name
    if isinstance(content, bytes):
        route.write_bytes(content)
    else:
        route.write_text(content, encoding="utf-8")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "out.file"
    if command == "fly":
        args = ["fly", str(scenario), "--route", str(route), "-o", str(out)]
    else:
        args = _export(route, scenario, "plan", "-o", str(out))
    assert main(args) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"fitl {command}: {route}")
    assert re.search(message, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def _export(route: Path, scenario: Path | str, fmt: str, *more: str) -> list[str]:
    return ["export", str(route), "--scenario", str(scenario), "--format", fmt, *more]


def test_export_refuses_to_overwrite_its_route_and_a_stray_firmware(tmp_path, capsys) -> None:
    scenario = _write(tmp_path / "s.toml", BASE_TOML)
    s = load_scenario(scenario)
    route = _straight_route(tmp_path, s)
    before = route.read_bytes()
    assert main(_export(route, scenario, "geojson")) == 2
    assert "is the route being exported" in capsys.readouterr().err
    assert route.read_bytes() == before
    assert main(_export(route, scenario, "kml", "--firmware", "px4")) == 2
    assert "--firmware: only --format plan" in capsys.readouterr().err
