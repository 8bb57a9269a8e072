"""The link budget (SPEC.md "Link budget"): path-loss models, SNR, rate, the best station."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenarios import Scenario, parse_scenario
from scenarios.link import (
    NO_STATION,
    coverage_radius_m,
    free_space_pathloss_db,
    in_sector,
    link_at,
    log_distance_pathloss_db,
    noise_floor_dbm,
    rma_av_los_pathloss_db,
    shannon_rate_mbps,
    station_name,
)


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


def reference_link(s: Scenario, x: float, y: float, alt: float) -> tuple[int, float, float]:
    """SPEC.md "Link budget" written out with scalar math: (station index, snr_db, rate)."""
    r = s.radio
    noise = -174 + 10 * math.log10(r.bandwidth_mhz * 1e6) + r.noise_figure_db
    best = (-1, math.nan, 0.0)
    for i, b in enumerate(s.base_stations):
        dx, dy = x - b.position[0], y - b.position[1]
        if b.max_range_m is not None and math.hypot(dx, dy) > b.max_range_m:
            continue
        if b.azimuth_deg is not None and b.beamwidth_deg is not None:
            bearing = math.degrees(math.atan2(dx, dy)) % 360
            off = (bearing - b.azimuth_deg + 180) % 360 - 180
            if abs(off) > b.beamwidth_deg / 2:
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
    return best


# -- known values --------------------------------------------------------------------------------


def test_free_space_2400_mhz_1_km() -> None:
    assert float(free_space_pathloss_db(1000.0, 2400.0)) == pytest.approx(100.05, abs=0.005)


def test_rma_av_los_known_value() -> None:
    pl = float(rma_av_los_pathloss_db(1000.0, 0.7, 100.0))
    assert pl == pytest.approx(90.24, abs=0.005)


def test_rma_av_exponent_floors_at_20_high_up() -> None:
    # above h = 10^(3.9/1.8) ~ 147 m the distance factor is the free-space 20
    d = np.array([100.0, 1000.0, 10000.0])
    pl = rma_av_los_pathloss_db(d, 2.4, 250.0)
    assert np.allclose(np.diff(pl), 20.0)


def test_noise_floor_10_mhz_nf_5() -> None:
    assert noise_floor_dbm(10e6, 5.0) == pytest.approx(-99.0, abs=1e-9)


def test_log_distance_meets_free_space_at_d0_and_with_exponent_2() -> None:
    d = np.array([1.0, 10.0, 1234.5, 1e5])
    assert float(log_distance_pathloss_db(1.0, 2400, 3.5)) == pytest.approx(
        float(free_space_pathloss_db(1.0, 2400))
    )
    assert np.allclose(log_distance_pathloss_db(d, 900, 2.0), free_space_pathloss_db(d, 900))
    # 10 n dB per decade
    assert np.allclose(np.diff(log_distance_pathloss_db(d[1:3], 900, 3.0)), 30 * np.log10(123.45))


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


@given(st.floats(-720, 720), st.floats(1, 360), st.floats(0, 360))
def test_in_sector_matches_the_angular_distance(az: float, bw: float, bearing: float) -> None:
    off = abs((bearing - az + 180) % 360 - 180)
    inside = bool(in_sector(bearing, az, bw))
    if off < bw / 2 - 1e-9:
        assert inside
    elif off > bw / 2 + 1e-9:
        assert not inside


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


@settings(max_examples=60, deadline=None)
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
    entries = []
    for i, e in enumerate(raw):
        entry = {k: v for k, v in e.items() if k != "sector"}
        if "sector" in e:
            entry["azimuth_deg"], entry["beamwidth_deg"] = e["sector"]
        entries.append({"name": f"s{i}", **entry})
    s = make_scenario(entries, radio)
    xs, ys = np.array(points).T
    vec = link_at(s, xs, ys, alt)
    for k, (x, y) in enumerate(points):
        one = link_at(s, x, y, alt)
        assert one.station_index.shape == ()
        assert int(one.station_index) == vec.station_index[k]
        for name in ("distance_m", "pathloss_db", "snr_db", "rate_mbps"):
            a, b = float(getattr(one, name)), float(getattr(vec, name)[k])
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9, nan_ok=True), name
        index, snr, rate = reference_link(s, x, y, alt)
        if index == NO_STATION:
            assert vec.station_index[k] == NO_STATION and np.isnan(vec.snr_db[k])
            continue
        assert float(vec.rate_mbps[k]) == pytest.approx(rate, abs=1e-6)
        # a different station only on an exact tie (same rate and SNR)
        assert vec.snr_db[k] == pytest.approx(snr, abs=1e-6)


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
