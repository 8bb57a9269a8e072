"""Inputs the commands refuse in one line with exit 2, found by an independent review."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from fitl.cli import main

from .conftest import BASE_TOML, FLYABLE_TOML


@pytest.mark.parametrize("command", ["check", "report"])
def test_a_log_that_is_a_pipe_fifo_or_device_is_refused_before_it_is_opened(
    command: str, tmp_path: Path, capsys
) -> None:
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)  # opening it for reading would wait for a writer forever
    read_end, write_end = os.pipe()
    try:
        for path in (str(fifo), f"/dev/fd/{read_end}", os.devnull):
            assert main([command, path, "-o", str(tmp_path / "r.html")] if command == "report"
                        else [command, path]) == 2  # fmt: skip
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "is not a regular file" in err and path in err
    finally:
        os.close(read_end)
        os.close(write_end)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.mcap"]  # nothing written


RMA_AV_TOML = FLYABLE_TOML + '\n[radio]\nmodel = "3gpp-rma-av"\n'


def _route_file(path: Path, scenario, alt_m: list[float]) -> Path:
    """A straight route file from the scenario's start to its goal at ``alt_m``, as fitl
    writes one."""
    from routes import waypoints_to_geojson

    (x0, y0), (x1, y1) = scenario.mission.start, scenario.mission.goal
    n = len(alt_m)
    waypoints = np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), alt_m])
    path.write_text(json.dumps(waypoints_to_geojson(scenario, waypoints, {})), encoding="utf-8")
    return path


def test_a_route_above_the_radio_models_range_is_refused_as_its_mission_altitude_is(
    write_scenario, tmp_path: Path, capsys
) -> None:
    # SPEC.md: 3gpp-rma-av holds for 10 < h <= 300 m, "else bad input"; the mission altitude
    # was held to it, a route's own altitudes were flown with the formula outside its range
    from flightsim import FlightError, fly
    from routes import RouteError, load_route
    from scenarios import load_scenario

    path = write_scenario(RMA_AV_TOML)
    scenario = load_scenario(path)
    good = load_route(_route_file(tmp_path / "ok.geojson", scenario, [150.0, 300.0, 150.0]),
                      scenario)  # fmt: skip
    assert good.waypoints_m[:, 2].max() == 300.0  # the range's top is in it
    high = _route_file(tmp_path / "high.geojson", scenario, [150.0, 350.0, 150.0])
    with pytest.raises(RouteError, match=r"waypoint 1 at 350 m is outside the 3gpp-rma-av"):
        load_route(high, scenario)
    with pytest.raises(FlightError, match=r"waypoint 1 at 350 m is outside the 3gpp-rma-av"):
        fly(scenario, good.waypoints_m + np.array([0.0, 0.0, 50.0]), tmp_path / "f.mcap")
    out = tmp_path / "f.mcap"
    assert main(["fly", str(path), "--route", str(high), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "high.geojson: waypoint 1 at 350 m" in err
    assert not list(tmp_path.glob("f.mcap*"))  # refused before anything is written
    # another radio model takes the same route
    free = load_scenario(write_scenario(FLYABLE_TOML, name="free.toml"))
    assert load_route(high, free).waypoints_m[1, 2] == 350.0


@given(
    lat0=st.floats(-70, 70),
    east_km=st.floats(-1000, 1000),
    north_km=st.floats(-300, 300),
)
def test_the_frames_stretch_is_projs_scale_factor(
    lat0: float, east_km: float, north_km: float
) -> None:
    from pyproj import Proj

    from scenarios.frame import local_to_lonlat, scale_error_at, tmerc_proj_string

    origin = (10.0, lat0)
    lon, lat = local_to_lonlat(east_km * 1000, north_km * 1000, origin)
    assume(abs(float(lat)) < 80)
    factors = Proj(tmerc_proj_string(origin)).get_factors(float(lon), float(lat))
    ellipsoid = factors.meridional_scale - 1.0
    assert float(scale_error_at(east_km * 1000)) == pytest.approx(ellipsoid, rel=0.02, abs=1e-9)


def test_an_origin_that_stretches_the_corridor_beyond_one_percent_is_refused(
    write_scenario, capsys
) -> None:
    # the same corridor, its origin 2,000 km away: distances 5 % long, and a log checked
    # against it failed (or passed) ROW where the near origin gave the other verdict
    far = write_scenario(
        BASE_TOML.replace('crs = "EPSG:4326"', 'crs = "EPSG:4326"\norigin = [40, 20]')
    )
    assert main(["validate", str(far)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ": origin: the local frame centred at [40.0, 20.0]" in err
    assert "stretches distances by 5." in err
    near = write_scenario(
        BASE_TOML.replace('crs = "EPSG:4326"', 'crs = "EPSG:4326"\norigin = [11, 50]'), "near.toml"
    )  # 70 km west of the origin's meridian: 0.006 %
    assert main(["validate", str(near)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("local frame"))
    assert "reaches 72." in line and "stretched by 0.006" in line


def test_a_route_exported_as_geojson_has_specs_route_properties(
    write_scenario, tmp_path: Path, capsys
) -> None:
    # SPEC.md "Route file": its properties include scenario, algorithm, length_m,
    # plan_time_s, expansions; an export from a ground station's file had none of the last four
    from scenarios import load_scenario

    path = write_scenario(FLYABLE_TOML)
    scenario = load_scenario(path)
    route = _route_file(tmp_path / "in.geojson", scenario, [150.0, 160.0, 150.0])
    out = tmp_path / "out.geojson"
    args = ["export", str(route), "--scenario", str(path), "--format", "geojson", "-o", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    props = json.loads(out.read_text(encoding="utf-8"))["features"][0]["properties"]
    assert {"scenario", "algorithm", "length_m", "plan_time_s", "expansions"} <= set(props)
    assert props["algorithm"] == "imported" and props["expansions"] == 0
    (x0, y0), (x1, y1) = scenario.mission.start, scenario.mission.goal
    assert props["length_m"] == pytest.approx(np.hypot(x1 - x0, y1 - y0), abs=0.01)


def test_a_line_of_the_wrong_type_is_named_as_such_not_as_missing(write_scenario) -> None:
    from scenarios import ScenarioError, load_scenario

    text = BASE_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'line = "abc"')
    with pytest.raises(
        ScenarioError, match=r"infrastructure\.line: must be a list of \[lon, lat\]"
    ):
        load_scenario(write_scenario(text))


def test_a_refusal_at_a_coarse_jsbsim_rate_says_the_rate_may_be_why(write_scenario) -> None:
    from flightsim import check_envelope
    from scenarios import load_scenario

    coarse = load_scenario(write_scenario(FLYABLE_TOML + "\n[sim]\nrate_hz = 5\nlog_rate_hz = 5\n"))
    envelope = check_envelope(coarse)
    assert not envelope.flyable
    assert envelope.reason.endswith("(at sim.rate_hz = 5 Hz: JSBSim's aircraft are integrated at"
                                    " 50-120 Hz, and may not fly below that)")  # fmt: skip


def test_a_plan_that_gave_up_is_not_said_to_have_no_feasible_route(
    write_scenario, monkeypatch, capsys, tmp_path: Path
) -> None:
    # the search gave up: nothing is ruled out, so the line must not say "no feasible route"
    from planner import _search_common

    from .planner_cases import hole_case

    path = write_scenario(hole_case(1000, 2000))
    monkeypatch.setattr(_search_common, "BUDGET_MOVES_PER_CELL", 2)
    monkeypatch.setattr(_search_common, "MIN_BUDGET_MOVES", 0)
    assert main(["plan", str(path), "-o", str(tmp_path / "r.geojson")]) == 1
    err = capsys.readouterr().err
    assert "no route found (constrained-theta): " in err and "the search gave up" in err
    assert "no feasible route" not in err
    assert not (tmp_path / "r.geojson").exists()
