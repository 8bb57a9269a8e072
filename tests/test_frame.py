"""The local frame: round trips, conformality, and crs = "local" vs "EPSG:4326"."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

from scenarios import load_scenario
from scenarios.frame import local_to_lonlat, lonlat_to_local

ORIGINS = [(77.59, 12.97), (10.0, 50.0), (-70.6, -33.4), (24.9, 60.2), (-179.5, 0.0)]
GEOD = Geod(ellps="WGS84")


@pytest.mark.parametrize("origin", ORIGINS)
def test_round_trip_below_a_millimetre_over_100_km(origin: tuple[float, float]) -> None:
    rng = np.random.default_rng(7)
    x = rng.uniform(-100_000, 100_000, 2000)
    y = rng.uniform(-100_000, 100_000, 2000)
    lon, lat = local_to_lonlat(x, y, origin)
    x2, y2 = lonlat_to_local(lon, lat, origin)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3


@pytest.mark.parametrize("origin", ORIGINS)
def test_origin_maps_to_zero_and_axes_point_east_and_north(origin: tuple[float, float]) -> None:
    x, y = lonlat_to_local(origin[0], origin[1], origin)
    assert abs(x) < 1e-6 and abs(y) < 1e-6
    # 1 km north along the meridian: y grows by ~1 km, x stays ~0
    lon_n, lat_n, _ = GEOD.fwd(origin[0], origin[1], 0.0, 1000.0)
    xn, yn = lonlat_to_local(lon_n, lat_n, origin)
    assert abs(float(xn)) < 1e-3 and abs(float(yn) - 1000.0) < 1.0
    lon_e, lat_e, _ = GEOD.fwd(origin[0], origin[1], 90.0, 1000.0)
    xe, _ = lonlat_to_local(lon_e, lat_e, origin)
    assert abs(float(xe) - 1000.0) < 1.0


@pytest.mark.parametrize("origin", ORIGINS)
@pytest.mark.parametrize("offset_km", [(0, 0), (60, 40), (-80, 55)])
def test_conformal_a_right_angle_stays_one(origin, offset_km) -> None:
    # a corner 100 m legs on the ellipsoid (geodesic azimuths a and a + 90) far from the origin
    cx, cy = offset_km[0] * 1000.0, offset_km[1] * 1000.0
    lon_c, lat_c = (float(v) for v in local_to_lonlat(cx, cy, origin))
    for azimuth in (0.0, 33.0, 71.0):
        lon_a, lat_a, _ = GEOD.fwd(lon_c, lat_c, azimuth, 100.0)
        lon_b, lat_b, _ = GEOD.fwd(lon_c, lat_c, azimuth + 90.0, 100.0)
        x, y = lonlat_to_local([lon_c, lon_a, lon_b], [lat_c, lat_a, lat_b], origin)
        ax, ay, bx, by = x[1] - x[0], y[1] - y[0], x[2] - x[0], y[2] - y[0]
        angle = math.degrees(math.atan2(ax * by - ay * bx, ax * bx + ay * by))
        assert abs(abs(angle) - 90.0) < 0.01
        # and lengths are kept to the scale factor of a tmerc with k = 1 within 100 km (< 1e-3)
        assert abs(math.hypot(ax, ay) / 100.0 - 1.0) < 1e-3


def test_local_and_wgs84_versions_of_one_scenario_load_to_the_same_geometry(
    write_scenario,
) -> None:
    wgs = load_scenario(
        write_scenario(
            """\
name = "twin"
crs = "EPSG:4326"
origin = [10.0, 50.0]
[infrastructure]
line = [[10.0, 50.0], [10.03, 50.01], [10.05, 50.0]]
row_m = 50
dof_m = 300
[mission]
start = [10.002, 49.9985]
goal = [10.048, 49.9985]
[aircraft]
model = "c172x"
[[no_fly]]
name = "box"
polygon = [[10.02, 49.9975], [10.022, 49.9975], [10.022, 49.998], [10.02, 49.998]]
[[base_station]]
name = "bs"
position = [10.025, 49.99]
""",
            name="wgs.toml",
        )
    )
    o = wgs.origin

    def local(pts):
        x, y = lonlat_to_local([p[0] for p in pts], [p[1] for p in pts], o)
        return (
            "["
            + ", ".join(f"[{float(a)!r}, {float(b)!r}]" for a, b in zip(x, y, strict=True))
            + "]"
        )

    text = f"""\
name = "twin"
crs = "local"
origin = [10.0, 50.0]
[infrastructure]
line = {local([(10.0, 50.0), (10.03, 50.01), (10.05, 50.0)])}
row_m = 50
dof_m = 300
[mission]
start = {local([(10.002, 49.9985)])[1:-1]}
goal = {local([(10.048, 49.9985)])[1:-1]}
[aircraft]
model = "c172x"
[[no_fly]]
name = "box"
polygon = {local([(10.02, 49.9975), (10.022, 49.9975), (10.022, 49.998), (10.02, 49.998)])}
[[base_station]]
name = "bs"
position = {local([(10.025, 49.99)])[1:-1]}
"""
    loc = load_scenario(write_scenario(text, name="local.toml"))
    assert loc.infrastructure.line.equals_exact(wgs.infrastructure.line, 1e-6)
    assert loc.no_fly[0].polygon.equals_exact(wgs.no_fly[0].polygon, 1e-6)
    assert np.allclose(loc.mission.start, wgs.mission.start, atol=1e-6)
    assert np.allclose(loc.mission.goal, wgs.mission.goal, atol=1e-6)
    assert np.allclose(loc.base_stations[0].position, wgs.base_stations[0].position, atol=1e-6)
    assert loc.infrastructure.corridor.symmetric_difference(wgs.infrastructure.corridor).area < 1e-3
