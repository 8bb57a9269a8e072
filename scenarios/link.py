"""The radio link budget: path loss, SNR, attenuated-Shannon rate and the best ground station.

SPEC.md "Link budget" is the contract (to 0.1 dB). The formulas are pure functions over numpy
arrays; :func:`link_at` applies them to a scenario, vectorized over points and looping over the
(few) stations, and keeps the station with the highest rate (ties: the highest SNR).

Conventions: distances in metres, frequencies in MHz unless a name says ``_ghz``, powers in dBm,
gains and losses in dB. Bearings are compass degrees (0 = north, clockwise), measured from the
station to the aircraft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .model import BaseStation, Radio, RadioModel, Scenario

FloatArray = NDArray[np.float64]

THERMAL_NOISE_DBM_PER_HZ = -174.0  # kT at 290 K
FSPL_CONSTANT_DB = -27.55  # 20 log10(4 pi / c) with d in metres and f in MHz (ITU-R P.525)
MIN_DISTANCE_M = 1.0  # the reference distance d0 of log-distance; the far-field models need d >= d0
MIN_RMA_HEIGHT_M = 1.0  # keeps log10(h) finite if the aircraft sinks to the ground in flight
NO_STATION = -1

# Points are processed in blocks so the temporaries of a planner-sized grid stay in cache.
_BLOCK_POINTS = 1 << 16


# -- pure formulas -------------------------------------------------------------------------------


def free_space_pathloss_db(distance_m: ArrayLike, frequency_mhz: float) -> FloatArray:
    """Free-space basic transmission loss, dB (ITU-R P.525-4 §2.2).

    ``L = 20 log10(d_m) + 20 log10(f_MHz) - 27.55``: P.525's ``32.45 + 20 log10(f_MHz) +
    20 log10(d_km)`` with the distance in metres.
    """
    d = np.asarray(distance_m, dtype=float)
    return 20.0 * np.log10(d) + (20.0 * math.log10(frequency_mhz) + FSPL_CONSTANT_DB)


def log_distance_pathloss_db(
    distance_m: ArrayLike, frequency_mhz: float, exponent: float
) -> FloatArray:
    """Log-distance path loss, dB, with reference distance d0 = 1 m.

    ``L = FSPL(d0) + 10 n log10(d / d0) = 20 log10(f_MHz) - 27.55 + 10 n log10(d_m)``
    (Rappaport, *Wireless Communications*, 2nd ed., §4.9.1; FSPL(d0) from ITU-R P.525).
    """
    d = np.asarray(distance_m, dtype=float)
    return (10.0 * exponent) * np.log10(d) + (20.0 * math.log10(frequency_mhz) + FSPL_CONSTANT_DB)


def rma_av_los_exponent(height_m: ArrayLike) -> FloatArray:
    """The distance factor of the RMa-AV LOS model: ``max(23.9 - 1.8 log10(h_m), 20)``.

    3GPP TR 36.777 V15.0.0, Annex B (RMa-AV, LOS, 10 m < h_UT <= 300 m).
    """
    h = np.asarray(height_m, dtype=float)
    return np.maximum(23.9 - 1.8 * np.log10(h), 20.0)


def rma_av_los_pathloss_db(
    distance_3d_m: ArrayLike, frequency_ghz: float, height_m: ArrayLike
) -> FloatArray:
    """3GPP TR 36.777 V15.0.0 Annex B RMa-AV LOS path loss, dB (10 m < h_UT <= 300 m).

    ``PL = max(23.9 - 1.8 log10(h_UT), 20) log10(d_3D) + 20 log10(40 pi f_c / 3)``, d_3D in
    metres, f_c in GHz, h_UT the aircraft height in metres. The caller checks the height range
    (the loader rejects a mission altitude outside it).
    """
    d = np.asarray(distance_3d_m, dtype=float)
    return rma_av_los_exponent(height_m) * np.log10(d) + 20.0 * math.log10(
        40.0 * math.pi * frequency_ghz / 3.0
    )


def noise_floor_dbm(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Receiver noise power, dBm: thermal noise ``-174 dBm/Hz + 10 log10(B_Hz) + NF_dB``."""
    return THERMAL_NOISE_DBM_PER_HZ + 10.0 * math.log10(bandwidth_hz) + noise_figure_db


def snr_db(
    tx_power_dbm: float,
    tx_gain_dbi: float,
    rx_gain_dbi: ArrayLike,
    pathloss_db: ArrayLike,
    noise_dbm: float,
) -> FloatArray:
    """Signal-to-noise ratio, dB: ``P_tx + G_tx + G_rx - L - N`` (SPEC.md "Link budget")."""
    return (
        tx_power_dbm
        + tx_gain_dbi
        + np.asarray(rx_gain_dbi, dtype=float)
        - np.asarray(pathloss_db, dtype=float)
        - noise_dbm
    )


def shannon_rate_mbps(
    snr_db: ArrayLike,
    bandwidth_mhz: float,
    alpha: float,
    max_spectral_eff: float,
    min_snr_db: float,
) -> FloatArray:
    """Attenuated-Shannon throughput, Mbit/s (3GPP TR 36.942 Annex A.2).

    ``B_MHz * min(alpha * log2(1 + 10^(snr_dB / 10)), max_spectral_eff)``, and 0 where
    ``snr_dB < min_snr_db`` (no link) or the SNR is NaN (no station).
    """
    snr = np.asarray(snr_db, dtype=float)
    eff = np.minimum(alpha * np.log2(1.0 + np.power(10.0, snr / 10.0)), max_spectral_eff)
    # NaN >= x is False, so "no station" falls to 0 with the rest of the no-link cases
    return np.where(snr >= min_snr_db, bandwidth_mhz * eff, 0.0)


def bearing_deg(dx_m: ArrayLike, dy_m: ArrayLike) -> FloatArray:
    """Compass bearing of the vector (dx east, dy north), degrees in [0, 360)."""
    return np.mod(np.degrees(np.arctan2(dx_m, dy_m)), 360.0)


def in_sector(bearing: ArrayLike, azimuth_deg: float, beamwidth_deg: float) -> NDArray[np.bool_]:
    """True where ``bearing`` (compass degrees) lies within ±beamwidth/2 of ``azimuth_deg``."""
    off = np.mod(np.asarray(bearing, dtype=float) - azimuth_deg + 180.0, 360.0) - 180.0
    return np.abs(off) <= beamwidth_deg / 2.0


def pathloss_db(radio: Radio, distance_3d_m: ArrayLike, aircraft_height_m: ArrayLike) -> FloatArray:
    """Path loss of ``radio.model`` at ``distance_3d_m``; the height matters for RMa-AV only.

    Distances below d0 = 1 m are evaluated at 1 m: the models are far-field laws, and the
    clamp keeps log10 finite when the aircraft passes over an antenna.
    """
    d = np.maximum(np.asarray(distance_3d_m, dtype=float), MIN_DISTANCE_M)
    if radio.model is RadioModel.FREE_SPACE:
        return free_space_pathloss_db(d, radio.frequency_mhz)
    if radio.model is RadioModel.LOG_DISTANCE:
        return log_distance_pathloss_db(d, radio.frequency_mhz, radio.pathloss_exponent)
    h = np.maximum(np.asarray(aircraft_height_m, dtype=float), MIN_RMA_HEIGHT_M)
    return rma_av_los_pathloss_db(d, radio.frequency_mhz / 1000.0, h)


def rate_mbps(radio: Radio, snr: ArrayLike) -> FloatArray:
    """Attenuated-Shannon rate of ``radio`` at ``snr`` (dB), Mbit/s."""
    return shannon_rate_mbps(
        snr, radio.bandwidth_mhz, radio.shannon_alpha, radio.max_spectral_eff, radio.min_snr_db
    )


def radio_noise_dbm(radio: Radio) -> float:
    return noise_floor_dbm(radio.bandwidth_mhz * 1e6, radio.noise_figure_db)


def station_reaches(
    station: BaseStation, dx_m: ArrayLike, dy_m: ArrayLike
) -> NDArray[np.bool_] | None:
    """Where ``station`` may link at all: within ``max_range_m`` (horizontal) and its sector.

    ``dx_m, dy_m``: aircraft minus station, metres. None means everywhere (omni, no range).
    """
    ok: NDArray[np.bool_] | None = None
    if station.max_range_m is not None:
        ok = np.hypot(dx_m, dy_m) <= station.max_range_m
    if station.is_sector and station.beamwidth_deg is not None and station.beamwidth_deg < 360:
        assert station.azimuth_deg is not None
        sector = in_sector(bearing_deg(dx_m, dy_m), station.azimuth_deg, station.beamwidth_deg)
        ok = sector if ok is None else ok & sector
    return ok


# -- the scenario's link -------------------------------------------------------------------------


@dataclass(frozen=True)
class LinkBudget:
    """The link of the best station at each point; arrays of the points' broadcast shape.

    ``station_index``: index into ``scenario.base_stations``, -1 where no station is in range
    and in sector (there ``distance_m``, ``pathloss_db`` and ``snr_db`` are NaN and
    ``rate_mbps`` is 0). ``distance_m`` is the 3D distance to the station's antenna.
    """

    station_index: NDArray[np.int64]
    distance_m: FloatArray
    pathloss_db: FloatArray
    snr_db: FloatArray
    rate_mbps: FloatArray

    def __post_init__(self) -> None:
        shape = self.station_index.shape
        for name in ("distance_m", "pathloss_db", "snr_db", "rate_mbps"):
            if getattr(self, name).shape != shape:
                raise ValueError(f"LinkBudget.{name}: shape differs from station_index {shape}")


def link_at(scenario: Scenario, x_m: ArrayLike, y_m: ArrayLike, alt_m: ArrayLike) -> LinkBudget:
    """The best station's link budget at local points (x_m, y_m) and altitude alt_m (MSL).

    Inputs broadcast together (scalars give 0-d arrays). Best = highest rate, ties the highest
    SNR; a station out of its ``max_range_m`` or out of its sector gives no link.
    """
    x, y, alt = np.broadcast_arrays(
        np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float), np.asarray(alt_m, dtype=float)
    )
    shape = x.shape
    if x.size == 1:
        # the flight loop asks one point per step: scalar math is ~20x cheaper than numpy there
        i, d, pl, s, r = _best_link_scalar(scenario, float(x.flat[0]), float(y.flat[0]),
                                           float(alt.flat[0]))  # fmt: skip
        return LinkBudget(
            station_index=np.full(shape, i, dtype=np.int64),
            distance_m=np.full(shape, d),
            pathloss_db=np.full(shape, pl),
            snr_db=np.full(shape, s),
            rate_mbps=np.full(shape, r),
        )
    xf, yf, af = (a.reshape(-1) for a in (x, y, alt))
    n = xf.size
    index = np.full(n, NO_STATION, dtype=np.int64)
    dist = np.full(n, np.nan)
    loss = np.full(n, np.nan)
    snr = np.full(n, np.nan)
    rate = np.zeros(n)
    for lo in range(0, n, _BLOCK_POINTS):
        hi = min(lo + _BLOCK_POINTS, n)
        _best_link(scenario, xf[lo:hi], yf[lo:hi], af[lo:hi], (index, dist, loss, snr, rate), lo)
    return LinkBudget(
        station_index=index.reshape(shape),
        distance_m=dist.reshape(shape),
        pathloss_db=loss.reshape(shape),
        snr_db=snr.reshape(shape),
        rate_mbps=rate.reshape(shape),
    )


def _best_link(
    scenario: Scenario,
    x: FloatArray,
    y: FloatArray,
    alt: FloatArray,
    out: tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray],
    offset: int,
) -> None:
    """Fill ``out[...][offset:offset+len(x)]`` with the best station's link (in place)."""
    radio = scenario.radio
    noise = radio_noise_dbm(radio)
    sl = slice(offset, offset + x.size)
    index, dist, loss, snr, rate = (a[sl] for a in out)
    for i, station in enumerate(scenario.base_stations):
        dx = x - station.position[0]
        dy = y - station.position[1]
        d = np.sqrt(dx * dx + dy * dy + (alt - station.height_m) ** 2)
        pl = pathloss_db(radio, d, alt)
        s = snr_db(radio.tx_power_dbm, radio.tx_gain_dbi, station.gain_dbi, pl, noise)
        r = rate_mbps(radio, s)
        # NaN comparisons are False, so the first reachable station always wins an empty slot
        better = (index == NO_STATION) | (r > rate) | ((r == rate) & (s > snr))
        reach = station_reaches(station, dx, dy)
        if reach is not None:
            better &= reach
        index[better] = i
        dist[better] = d[better]
        loss[better] = pl[better]
        snr[better] = s[better]
        rate[better] = r[better]


def _best_link_scalar(
    scenario: Scenario, x: float, y: float, alt: float
) -> tuple[int, float, float, float, float]:
    """:func:`_best_link` for one point with :mod:`math`: (index, distance, loss, snr, rate)."""
    radio = scenario.radio
    eirp_dbm = radio.tx_power_dbm + radio.tx_gain_dbi
    noise = radio_noise_dbm(radio)
    f_db = 20.0 * math.log10(radio.frequency_mhz) + FSPL_CONSTANT_DB
    if radio.model is RadioModel.FREE_SPACE:
        slope = 20.0
    elif radio.model is RadioModel.LOG_DISTANCE:
        slope = 10.0 * radio.pathloss_exponent
    else:
        slope = max(23.9 - 1.8 * math.log10(max(alt, MIN_RMA_HEIGHT_M)), 20.0)
        f_db = 20.0 * math.log10(40.0 * math.pi * (radio.frequency_mhz / 1000.0) / 3.0)
    best: tuple[int, float, float, float, float] = (NO_STATION, math.nan, math.nan, math.nan, 0.0)
    for i, st in enumerate(scenario.base_stations):
        dx, dy = x - st.position[0], y - st.position[1]
        if st.max_range_m is not None and math.hypot(dx, dy) > st.max_range_m:
            continue
        if st.azimuth_deg is not None and st.beamwidth_deg is not None and st.beamwidth_deg < 360:
            bearing = math.degrees(math.atan2(dx, dy)) % 360.0
            if abs((bearing - st.azimuth_deg + 180.0) % 360.0 - 180.0) > st.beamwidth_deg / 2.0:
                continue
        d = math.sqrt(dx * dx + dy * dy + (alt - st.height_m) ** 2)
        pl = slope * math.log10(max(d, MIN_DISTANCE_M)) + f_db
        s = eirp_dbm + st.gain_dbi - pl - noise
        r = 0.0
        if s >= radio.min_snr_db:
            eff = radio.shannon_alpha * math.log2(1.0 + 10.0 ** (s / 10.0))
            r = radio.bandwidth_mhz * min(eff, radio.max_spectral_eff)
        if best[0] == NO_STATION or r > best[4] or (r == best[4] and s > best[3]):
            best = (i, d, pl, s, r)
    return best


def station_name(scenario: Scenario, index: int) -> str | None:
    """The name of ``scenario.base_stations[index]``; None for -1 (no station)."""
    i = int(index)
    if i == NO_STATION:
        return None
    if not 0 <= i < len(scenario.base_stations):
        raise IndexError(f"station index {i} out of range ({len(scenario.base_stations)})")
    return scenario.base_stations[i].name


def coverage_radius_m(scenario: Scenario, station: BaseStation, min_rate_mbps: float) -> float:
    """Largest horizontal distance from ``station`` at which, at the mission altitude, it
    still delivers at least ``min_rate_mbps`` (before its range and sector limits); 0 if
    nowhere.

    Inverts the path-loss law: every model's loss grows with distance at a fixed height, so
    the covered set of one omni station is a disc. Used to draw holes exactly.
    """
    radio = scenario.radio
    peak_mbps = radio.bandwidth_mhz * radio.max_spectral_eff
    if min_rate_mbps > peak_mbps:
        return 0.0
    # the SNR at which alpha * log2(1 + snr) reaches rate / B, and at least min_snr
    eff = max(min_rate_mbps, 0.0) / (radio.bandwidth_mhz * radio.shannon_alpha)
    need_snr_db = radio.min_snr_db
    if eff > 0:
        need_snr_db = max(need_snr_db, 10.0 * math.log10(math.expm1(eff * math.log(2.0))))
    max_loss_db = (
        radio.tx_power_dbm + radio.tx_gain_dbi + station.gain_dbi - radio_noise_dbm(radio)
    ) - need_snr_db
    h = scenario.mission.altitude_m
    if radio.model is RadioModel.FREE_SPACE:
        slope, intercept = 20.0, 20.0 * math.log10(radio.frequency_mhz) + FSPL_CONSTANT_DB
    elif radio.model is RadioModel.LOG_DISTANCE:
        slope = 10.0 * radio.pathloss_exponent
        intercept = 20.0 * math.log10(radio.frequency_mhz) + FSPL_CONSTANT_DB
    else:
        slope = float(rma_av_los_exponent(max(h, MIN_RMA_HEIGHT_M)))
        intercept = 20.0 * math.log10(40.0 * math.pi * (radio.frequency_mhz / 1000.0) / 3.0)
    if max_loss_db < intercept:
        return 0.0  # not even at d0 = 1 m, where link_at clamps the distance
    d3_max = 10.0 ** ((max_loss_db - intercept) / slope)
    dz = h - station.height_m
    if d3_max <= abs(dz):
        return 0.0
    return math.sqrt(d3_max * d3_max - dz * dz)
