"""The link budget (SPEC.md "Link budget"): path-loss models, SNR, rate, the best station."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from scenarios import Radio, RadioModel, Scenario, parse_scenario
from scenarios.frame import local_to_lonlat, meridian_convergence_deg
from scenarios.link import (
    NO_STATION,
    StationReach,
    coverage_radius_m,
    link_at,
    loss_law,
    noise_floor_dbm,
    pathloss_db,
    shannon_rate_mbps,
    station_name,
    station_reaches,
)

WGS84 = Geod(ellps="WGS84")
# the true azimuth of a straight grid segment and grid bearing + convergence at its start
# differ by the arc-to-chord correction: under 0.001 degree over the tests' ~30 km
EDGE_DEG = 1e-3


def true_bearing_deg(s: Scenario, x0: float, y0: float, x1: float, y1: float) -> float:
    """Geodesic azimuth from local (x0, y0) to (x1, y1), compass degrees from true north."""
    (lon0, lon1), (lat0, lat1) = local_to_lonlat([x0, x1], [y0, y1], s.origin)
    return WGS84.inv(float(lon0), float(lat0), float(lon1), float(lat1))[0] % 360.0


def make_scenario(
    stations: list[dict[str, Any]], radio: dict[str, Any] | None = None, altitude_m: float = 150
) -> Scenario:
    """A local-frame scenario along the x axis with the given stations and radio."""
    return parse_scenario(
        {
            "name": "link-test",
            "crs": "local",
            "origin": [10.0, 50.0],
            "infrastructure": {"line": [[0, 0], [20000, 0]], "row_m": 60, "dof_m": 300},
            "mission": {"start": [0, 150], "goal": [20000, 150], "altitude_m": altitude_m},
            "aircraft": {"model": "c172x"},
            "base_station": stations,
            "radio": radio or {},
        }
    )


def reference_link(s: Scenario, x: float, y: float, alt: float) -> tuple[int, float, float, bool]:
    """SPEC.md "Link budget" written out with scalar math and geodesic bearings:
    (station index, snr_db, rate, whether some station's sector edge is within EDGE_DEG)."""
    r = s.radio
    noise = -174 + 10 * math.log10(r.bandwidth_mhz * 1e6) + r.noise_figure_db
    best = (-1, math.nan, 0.0)
    near_edge = False
    for i, b in enumerate(s.base_stations):
        dx, dy = x - b.position[0], y - b.position[1]
        if b.max_range_m is not None and math.hypot(dx, dy) > b.max_range_m:
            continue
        if b.azimuth_deg is not None and b.beamwidth_deg is not None and b.beamwidth_deg < 360:
            bearing = true_bearing_deg(s, *b.position, x, y)
            off = abs((bearing - b.azimuth_deg + 180) % 360 - 180)
            near_edge |= abs(off - b.beamwidth_deg / 2) < EDGE_DEG or math.hypot(dx, dy) < 1.0
            if off > b.beamwidth_deg / 2:
                continue
        d = max(math.dist((x, y, alt), (*b.position, b.height_m)), 1.0)
        f = r.frequency_mhz
        if r.model.value == "free-space":
            pl = 20 * math.log10(d) + 20 * math.log10(f) - 27.55
        elif r.model.value == "log-distance":
            pl = 20 * math.log10(f) - 27.55 + 10 * r.pathloss_exponent * math.log10(d)
        else:
            n = max(23.9 - 1.8 * math.log10(alt), 20)
            pl = n * math.log10(d) + 20 * math.log10(40 * math.pi * (f / 1000) / 3)
        snr = r.tx_power_dbm + r.tx_gain_dbi + b.gain_dbi - pl - noise
        rate = 0.0
        if snr >= r.min_snr_db:
            eff = min(r.shannon_alpha * math.log2(1 + 10 ** (snr / 10)), r.max_spectral_eff)
            rate = r.bandwidth_mhz * eff
        if best[0] == -1 or rate > best[2] or (rate == best[2] and snr > best[1]):
            best = (i, snr, rate)
    return (*best, near_edge)


# -- known values --------------------------------------------------------------------------------


def loss(model: RadioModel, d_m: Any, frequency_mhz: float, h_m: Any = 150.0, **kw: Any) -> Any:
    return pathloss_db(Radio(model=model, frequency_mhz=frequency_mhz, **kw), d_m, h_m)


def test_free_space_2400_mhz_1_km() -> None:
    assert float(loss(RadioModel.FREE_SPACE, 1000.0, 2400.0)) == pytest.approx(100.05, abs=0.005)


def test_rma_av_los_known_value() -> None:
    pl = float(loss(RadioModel.RMA_AV, 1000.0, 700.0, 100.0))
    assert pl == pytest.approx(90.24, abs=0.005)


def test_rma_av_exponent_floors_at_20_high_up() -> None:
    # above h = 10^(3.9/1.8) ~ 147 m the distance factor is the free-space 20
    d = np.array([100.0, 1000.0, 10000.0])
    pl = loss(RadioModel.RMA_AV, d, 2400.0, 250.0)
    assert np.allclose(np.diff(pl), 20.0)


def test_rma_av_slope_follows_each_points_height() -> None:
    h = np.array([20.0, 100.0, 300.0])
    slope, _ = loss_law(Radio(model=RadioModel.RMA_AV, frequency_mhz=700.0), h)
    assert np.allclose(slope, [23.9 - 1.8 * math.log10(20), 23.9 - 1.8 * math.log10(100), 20.0])


@pytest.mark.parametrize("model", list(RadioModel))
def test_loss_law_is_what_pathloss_and_coverage_use(model: RadioModel) -> None:
    radio = Radio(model=model, frequency_mhz=900.0, pathloss_exponent=2.9)
    slope, intercept = loss_law(radio, 120.0)
    d = np.array([1.0, 37.0, 5e3])
    assert np.allclose(pathloss_db(radio, d, 120.0), slope * np.log10(d) + intercept)
    assert float(pathloss_db(radio, 0.2, 120.0)) == pytest.approx(intercept)  # d0 = 1 m clamp


def test_noise_floor_10_mhz_nf_5() -> None:
    assert noise_floor_dbm(10e6, 5.0) == pytest.approx(-99.0, abs=1e-9)


def test_log_distance_meets_free_space_at_d0_and_with_exponent_2() -> None:
    d = np.array([1.0, 10.0, 1234.5, 1e5])
    ld, fs = RadioModel.LOG_DISTANCE, RadioModel.FREE_SPACE
    assert float(loss(ld, 1.0, 2400, pathloss_exponent=3.5)) == pytest.approx(
        float(loss(fs, 1.0, 2400))
    )
    assert np.allclose(loss(ld, d, 900, pathloss_exponent=2.0), loss(fs, d, 900))
    # 10 n dB per decade
    assert np.allclose(np.diff(loss(ld, d[1:3], 900, pathloss_exponent=3.0)), 30 * np.log10(123.45))


# -- rate ----------------------------------------------------------------------------------------

snrs = st.floats(min_value=-40.0, max_value=80.0, allow_nan=False)


def test_rate_is_zero_below_min_snr_and_positive_at_it() -> None:
    r = shannon_rate_mbps(np.array([-5.01, -5.0, -30.0, np.nan]), 10.0, 0.6, 4.4, -5.0)
    assert r[0] == 0.0 and r[2] == 0.0 and r[3] == 0.0
    assert r[1] == pytest.approx(10 * 0.6 * math.log2(1 + 10**-0.5))


@given(snrs, snrs)
def test_rate_is_monotone_in_snr(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    r = shannon_rate_mbps(np.array([lo, hi]), 10.0, 0.6, 4.4, -5.0)
    assert r[0] <= r[1]


@given(snrs, st.floats(0.1, 100.0), st.floats(0.05, 1.0), st.floats(0.5, 8.0))
def test_rate_is_capped(snr: float, bw: float, alpha: float, cap: float) -> None:
    rate = float(shannon_rate_mbps(snr, bw, alpha, cap, -5.0))
    assert 0.0 <= rate <= bw * cap * (1 + 1e-12)


def test_rate_reaches_the_cap_at_high_snr() -> None:
    assert float(shannon_rate_mbps(60.0, 10.0, 0.6, 4.4, -5.0)) == pytest.approx(44.0)


# -- stations ------------------------------------------------------------------------------------


def test_sector_antenna_gives_nothing_behind_it() -> None:
    # a sector looking east from the origin, 90 degrees wide
    s = make_scenario(
        [{"name": "east", "position": [0, 0], "azimuth_deg": 90, "beamwidth_deg": 90}]
    )
    link = link_at(s, np.array([1000.0, -1000.0, 0.0, 1000.0]), np.array([0.0, 0, 1000, 999]), 150)
    assert link.station_index.tolist() == [0, NO_STATION, NO_STATION, 0]
    assert link.rate_mbps[1] == 0.0 and link.rate_mbps[2] == 0.0
    assert np.isnan(link.snr_db[1]) and np.isnan(link.distance_m[1])
    assert link.rate_mbps[0] > 0


@given(
    st.floats(-720, 720),
    st.floats(1, 360),
    st.floats(0, 360),
    st.floats(1.0, 1e5),
    st.one_of(st.none(), st.floats(1.0, 1e5)),
)
def test_reach_matches_the_angular_distance_and_the_range(
    az: float, bw: float, bearing: float, dist: float, max_range: float | None
) -> None:
    reach = StationReach(max_range, az, bw)
    b = math.radians(bearing)
    inside = bool(reach.contains(dist * math.sin(b), dist * math.cos(b)))
    inside_v = reach.contains(np.array([dist * math.sin(b)]), np.array([dist * math.cos(b)]))
    assert inside == bool(inside_v[0])  # floats and arrays take the same operators
    off = abs((bearing - az + 180) % 360 - 180)
    if max_range is not None and dist > max_range * (1 + 1e-9):
        assert not inside
    elif off < bw / 2 - 1e-6 and (max_range is None or dist < max_range * (1 - 1e-9)):
        assert inside
    elif off > bw / 2 + 1e-6:
        assert not inside


def test_the_sector_is_about_true_north_far_from_the_origin() -> None:
    # 60 km east of the origin at 50 N, grid north is ~0.7 degree east of true north: a
    # 2-degree sector looking true north covers grid bearings [-1 - gamma, 1 - gamma]
    x0 = 60000.0
    s = make_scenario([{"name": "n", "position": [x0, 0], "azimuth_deg": 0, "beamwidth_deg": 2}])
    gamma = meridian_convergence_deg(x0, 0.0, s.origin)
    assert 0.5 < gamma < 0.8  # east of the central meridian in the north: grid north is east
    (reach,) = station_reaches(s)
    assert reach.grid_azimuth_deg == pytest.approx(-gamma)
    # 10 km away at these grid bearings; a sector about grid north gets the last three wrong
    grid_deg = np.array([-0.95 - gamma, 0.95 - gamma, 1.05 - gamma, 0.9])
    x, y = x0 + 1e4 * np.sin(np.radians(grid_deg)), 1e4 * np.cos(np.radians(grid_deg))
    true = np.array([true_bearing_deg(s, x0, 0.0, xi, yi) for xi, yi in zip(x, y, strict=True)])
    inside = np.abs((true + 180) % 360 - 180) <= 1.0
    assert inside.tolist() == [True, True, False, False]
    assert (link_at(s, x, y, 150.0).station_index == 0).tolist() == inside.tolist()
    for xi, yi, want in zip(x, y, inside, strict=True):
        assert (int(link_at(s, xi, yi, 150.0).station_index) == 0) == want


def test_sector_wraps_through_north() -> None:
    s = make_scenario([{"name": "n", "position": [0, 0], "azimuth_deg": 350, "beamwidth_deg": 40}])
    link = link_at(s, np.array([100.0, -100.0, 500.0]), np.array([1000.0, 1000.0, 0.0]), 150)
    assert link.station_index.tolist() == [0, 0, NO_STATION]


def test_max_range_is_horizontal() -> None:
    s = make_scenario([{"name": "a", "position": [0, 0], "height_m": 30, "max_range_m": 1000}])
    # 999 m away horizontally but more than 1000 m in 3D at 150 m altitude: still in range
    link = link_at(s, np.array([999.0, 1001.0]), np.zeros(2), 150)
    assert link.station_index.tolist() == [0, NO_STATION]
    assert link.distance_m[0] == pytest.approx(math.hypot(999, 120))


def test_station_named_even_when_its_rate_is_zero() -> None:
    s = make_scenario([{"name": "far", "position": [0, 0]}])
    link = link_at(s, 1e7, 0.0, 150)
    assert link.rate_mbps == 0.0
    assert station_name(s, int(link.station_index)) == "far"
    assert station_name(s, NO_STATION) is None


def test_ties_at_the_cap_go_to_the_higher_snr() -> None:
    s = make_scenario(
        [{"name": "a", "position": [0, 0]}, {"name": "b", "position": [400, 0]}],
        radio={"tx_power_dbm": 40},
    )
    link = link_at(s, np.array([100.0, 300.0]), np.zeros(2), 150)
    assert np.allclose(link.rate_mbps, 44.0)  # both stations saturate at both points
    assert link.station_index.tolist() == [0, 1]


def test_best_station_has_the_highest_rate() -> None:
    # b is farther but has much more gain
    s = make_scenario(
        [{"name": "a", "position": [0, 0]}, {"name": "b", "position": [9000, 0], "gain_dbi": 25}]
    )
    link = link_at(s, 6000.0, 0.0, 150)
    assert station_name(s, int(link.station_index)) == "b"


stations = st.lists(
    st.fixed_dictionaries(
        {
            "position": st.tuples(st.floats(-5000, 25000), st.floats(-5000, 5000)).map(list),
            "height_m": st.floats(0, 100),
            "gain_dbi": st.floats(0, 20),
        },
        optional={
            "max_range_m": st.floats(500, 10000),
            "sector": st.tuples(st.floats(0, 360), st.floats(10, 360)),
        },
    ),
    min_size=1,
    max_size=4,
)
radios = st.sampled_from(
    [
        {"model": "free-space"},
        {"model": "log-distance", "pathloss_exponent": 2.7},
        {"model": "3gpp-rma-av", "frequency_mhz": 700},
    ]
)


def _drawn_scenario(raw: list[dict[str, Any]], radio: dict[str, Any]) -> Scenario:
    """The scenario of ``stations`` and ``radios`` draws (a sector as azimuth and beamwidth)."""
    entries = []
    for i, e in enumerate(raw):
        entry = {k: v for k, v in e.items() if k != "sector"}
        if "sector" in e:
            entry["azimuth_deg"], entry["beamwidth_deg"] = e["sector"]
        entries.append({"name": f"s{i}", **entry})
    return make_scenario(entries, radio)


@settings(deadline=None)
@given(
    stations,
    radios,
    st.lists(st.tuples(st.floats(-2000, 22000), st.floats(-3000, 3000)), min_size=1, max_size=8),
    st.floats(20, 300),
)
def test_vectorized_scalar_and_reference_agree(
    raw: list[dict[str, Any]],
    radio: dict[str, Any],
    points: list[tuple[float, float]],
    alt: float,
) -> None:
    s = _drawn_scenario(raw, radio)
    xs, ys = np.array(points).T
    vec = link_at(s, xs, ys, alt)
    for k, (x, y) in enumerate(points):
        one = link_at(s, x, y, alt)
        assert one.station_index.shape == ()
        assert int(one.station_index) == vec.station_index[k]
        for name in ("distance_m", "pathloss_db", "snr_db", "rate_mbps"):
            a, b = float(getattr(one, name)), float(getattr(vec, name)[k])
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9, nan_ok=True), name
        index, snr, rate, near_edge = reference_link(s, x, y, alt)
        if near_edge:
            continue  # grid and geodesic may disagree within the arc-to-chord correction
        if index == NO_STATION:
            assert vec.station_index[k] == NO_STATION and np.isnan(vec.snr_db[k])
            continue
        assert float(vec.rate_mbps[k]) == pytest.approx(rate, abs=1e-6)
        # a different station only on an exact tie (same rate and SNR)
        assert vec.snr_db[k] == pytest.approx(snr, abs=1e-6)


@settings(deadline=None)
@given(
    stations,
    radios,
    st.lists(
        st.tuples(st.floats(-2000, 22000), st.floats(-3000, 3000), st.floats(20, 300)),
        min_size=4,
        max_size=40,
    ),
    st.integers(min_value=2),
)
def test_a_points_link_is_the_same_to_the_bit_whatever_points_are_beside_it(
    raw: list[dict[str, Any]], radio: dict[str, Any], points: list[tuple[float, ...]], cut: int
) -> None:
    # the flight log evaluates a batch of samples at once, the stations as rows of one array:
    # its link must not depend on how the samples are batched (one point alone is scalar math)
    s = _drawn_scenario(raw, radio)
    x, y, alt = np.array(points).T
    cut = 2 + cut % (len(points) - 3)  # both parts of at least two points
    whole = link_at(s, x, y, alt)
    parts = [link_at(s, x[part], y[part], alt[part]) for part in (slice(0, cut), slice(cut, None))]
    for name in ("station_index", "distance_m", "pathloss_db", "snr_db", "rate_mbps"):
        joined = np.concatenate([getattr(p, name) for p in parts])
        assert np.array_equal(getattr(whole, name), joined, equal_nan=True), name


def test_grid_shapes_broadcast() -> None:
    s = make_scenario([{"name": "a", "position": [0, 0]}])
    x, y = np.meshgrid(np.linspace(0, 5000, 7), np.linspace(-300, 300, 3))
    link = link_at(s, x, y, 150.0)
    assert link.rate_mbps.shape == (3, 7) and link.station_index.shape == (3, 7)


def test_no_stations_means_no_link() -> None:
    s = make_scenario([])
    link = link_at(s, np.arange(5.0), np.zeros(5), 150)
    assert (link.station_index == NO_STATION).all() and (link.rate_mbps == 0).all()


@pytest.mark.parametrize("model", ["free-space", "log-distance", "3gpp-rma-av"])
def test_coverage_radius_is_where_the_rate_crosses_the_video_bitrate(model: str) -> None:
    s = make_scenario([{"name": "a", "position": [0, 0], "gain_dbi": 5}], radio={"model": model})
    video = s.storage.video_mbps
    r = coverage_radius_m(s, s.base_stations[0], video)
    assert r > 0
    inside = float(link_at(s, r - 1.0, 0.0, s.mission.altitude_m).rate_mbps)
    outside = float(link_at(s, r + 1.0, 0.0, s.mission.altitude_m).rate_mbps)
    assert inside >= video > outside
