"""Route altitudes through the pipeline (SPEC.md "Route file", "Flight log"): a route file's
[lon, lat, alt_m] survive reading, the /route layer carries them, and a 2D route is at
mission.altitude_m."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from logs import map_layers
from routes import RouteError, read_route, with_altitudes
from scenarios import load_scenario, resolve_scenario
from scenarios.frame import local_to_lonlat

SCENARIO = load_scenario(resolve_scenario("powerline"))


def _write_route(path: Path, local_xy: np.ndarray, alts: list[float] | None) -> Path:
    lon, lat = local_to_lonlat(local_xy[:, 0], local_xy[:, 1], SCENARIO.origin)
    coords = [
        [float(a), float(b)] + ([] if alts is None else [float(alts[i])])
        for i, (a, b) in enumerate(zip(lon, lat, strict=True))
    ]
    doc = {"type": "LineString", "coordinates": coords}
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


XY = np.array([[0.0, 0.0], [800.0, 100.0], [1600.0, -50.0]])


@settings(deadline=None)
@given(alts=st.lists(st.floats(1.0, 5000.0), min_size=3, max_size=3))
def test_route_altitudes_survive_reading(tmp_path_factory, alts: list[float]) -> None:
    path = _write_route(tmp_path_factory.mktemp("r") / "route.geojson", XY, alts)
    back = read_route(path, SCENARIO)
    assert back.shape == (3, 3)
    np.testing.assert_allclose(back[:, :2], XY, atol=1e-6)
    np.testing.assert_allclose(back[:, 2], alts)


def test_a_2d_route_is_at_the_mission_altitude(tmp_path: Path) -> None:
    back = read_route(_write_route(tmp_path / "flat.geojson", XY, None), SCENARIO)
    np.testing.assert_allclose(back[:, 2], SCENARIO.mission.altitude_m)


@pytest.mark.parametrize(
    "coords, expected",
    [
        ([[77.59, 12.97, 100.0], [77.6, 12.97]], "position 1 has no altitude"),
        ([[77.59, 12.97, 100.0], [77.6, 12.97, -5.0]], "position 1: altitude -5 m"),
        ([[77.59, 12.97, 1e9], [77.6, 12.97, 100.0]], "position 0: altitude"),
    ],
)
def test_bad_altitudes_are_named(tmp_path: Path, coords: list, expected: str) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps({"type": "LineString", "coordinates": coords}))
    with pytest.raises(RouteError) as e:
        read_route(path, SCENARIO)
    assert str(e.value).startswith(str(path)) and expected in str(e.value)


def test_route_layer_carries_the_waypoint_altitudes() -> None:
    wp = np.column_stack([XY, [120.0, 400.0, 250.0]])
    route = next(
        f for f in map_layers(SCENARIO, wp)["features"] if f["properties"]["kind"] == "route"
    )
    coords = np.asarray(route["geometry"]["coordinates"])
    np.testing.assert_allclose(coords[:, 2], [120.0, 400.0, 250.0])
    flat = next(
        f for f in map_layers(SCENARIO, XY)["features"] if f["properties"]["kind"] == "route"
    )
    assert {c[2] for c in flat["geometry"]["coordinates"]} == {SCENARIO.mission.altitude_m}


def test_with_altitudes_refuses_other_shapes() -> None:
    assert with_altitudes(XY, 99.0)[:, 2].tolist() == [99.0] * 3
    with pytest.raises(ValueError, match="n x 2 or n x 3"):
        with_altitudes(np.zeros((3, 4)), 99.0)
