"""The radio link budget: path loss, SNR, attenuated-Shannon rate and the best ground station.

SPEC.md "Link budget" is the contract (to 0.1 dB). The formulas are pure functions over numpy
arrays; :func:`link_at` applies them to a scenario, vectorized over points and looping over the
(few) stations, and keeps the station with the highest rate (ties: the highest SNR).

Conventions: distances in metres, frequencies in MHz unless a name says ``_ghz``, powers in dBm,
gains and losses in dB. Bearings are compass degrees (0 = true north, clockwise), measured from
the station to the aircraft; :class:`StationReach` turns them onto the local grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .altitudes import antenna_altitude_m, mission_altitude_msl_m
from .frame import meridian_convergence_deg
from .line_of_sight import clear_of_ground
from .model import BaseStation, Radio, RadioModel, Scenario

FloatArray = NDArray[np.float64]

THERMAL_NOISE_DBM_PER_HZ = -174.0  # kT at 290 K
FSPL_CONSTANT_DB = -27.55  # 20 log10(4 pi / c) with d in metres and f in MHz (ITU-R P.525)
MIN_DISTANCE_M = 1.0  # the reference distance d0 of log-distance; the far-field models need d >= d0
MIN_RMA_HEIGHT_M = 1.0  # keeps log10(h) finite if the aircraft sinks to the ground in flight
NO_STATION = -1
RMA_AV_HEIGHT_RANGE_M = (10.0, 300.0)  # TR 36.777 Annex B RMa-AV: 10 m < h <= 300 m

# Points are processed in blocks so the temporaries of a planner-sized grid stay in cache.
_BLOCK_POINTS = 1 << 16


# -- pure formulas -------------------------------------------------------------------------------


def loss_law(radio: Radio, height_m: ArrayLike) -> tuple[float | FloatArray, float]:
    """``radio.model``'s path loss as ``L_dB = slope_db * log10(d_m) + intercept_db``.

    Every model of SPEC.md "Link budget" is a line in log10 of the 3D distance d (metres), f in
    MHz, so this is the one place the laws are written:

    - free-space, ITU-R P.525-4 §2.2 (its ``32.45 + 20 log10 f_MHz + 20 log10 d_km`` with d in
      metres): slope 20, intercept ``20 log10 f - 27.55``;
    - log-distance with d0 = 1 m (Rappaport, *Wireless Communications*, 2nd ed., §4.9.1):
      slope ``10 n``, intercept FSPL(d0) ``= 20 log10 f - 27.55``;
    - 3gpp-rma-av, 3GPP TR 36.777 V15.0.0 Annex B, RMa-AV LOS (10 m < h <= 300 m): slope
      ``max(23.9 - 1.8 log10 h_m, 20)``, intercept ``20 log10(40 pi f_GHz / 3)``.

    ``height_m``: the aircraft's height, used by RMa-AV only (its slope then has the height's
    shape). The loader checks the mission altitude's range; in flight the height is clamped to
    1 m so that log10 stays finite if the aircraft sinks to the ground.
    """
    free_space_at_1m_db = 20.0 * math.log10(radio.frequency_mhz) + FSPL_CONSTANT_DB
    if radio.model is RadioModel.FREE_SPACE:
        return 20.0, free_space_at_1m_db
    if radio.model is RadioModel.LOG_DISTANCE:
        return 10.0 * radio.pathloss_exponent, free_space_at_1m_db
    h = np.maximum(height_m, MIN_RMA_HEIGHT_M)
    slope = np.maximum(23.9 - 1.8 * np.log10(h), 20.0)
    return slope, 20.0 * math.log10(40.0 * math.pi * (radio.frequency_mhz / 1000.0) / 3.0)


def height_range_problem(radio: Radio, heights_m: ArrayLike, what: str = "point") -> str:
    """Why aircraft heights (metres above mean sea level) fall
    outside ``radio.model``'s range, or "" where the model takes them all. An array names the
    first such one (``"point 3 at 350 m is ..."``, ``what`` for "point"); one height is
    ``"350 m is ..."``. Only 3gpp-rma-av has a range (:data:`RMA_AV_HEIGHT_RANGE_M`; SPEC.md
    "Link budget": outside it, bad input)."""
    if radio.model is not RadioModel.RMA_AV:
        return ""
    lo, hi = RMA_AV_HEIGHT_RANGE_M
    given = np.asarray(heights_m, dtype=float)
    h = given.reshape(-1)
    outside = np.flatnonzero(~((h > lo) & (h <= hi)))
    if outside.size == 0:
        return ""
    i = int(outside[0])
    which = f"{h[i]:g} m" if given.ndim == 0 else f"{what} {i} at {h[i]:g} m"
    return f"{which} is outside the 3gpp-rma-av model's range ({lo:g} < h <= {hi:g} m)"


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


def pathloss_db(radio: Radio, distance_3d_m: ArrayLike, aircraft_height_m: ArrayLike) -> FloatArray:
    """Path loss of ``radio.model`` at ``distance_3d_m``, dB (:func:`loss_law`).

    Distances below d0 = 1 m are evaluated at 1 m: the models are far-field laws, and the
    clamp keeps log10 finite when the aircraft passes over an antenna.
    """
    slope, intercept = loss_law(radio, aircraft_height_m)
    d = np.maximum(np.asarray(distance_3d_m, dtype=float), MIN_DISTANCE_M)
    return slope * np.log10(d) + intercept


def rate_mbps(radio: Radio, snr: ArrayLike) -> FloatArray:
    """Attenuated-Shannon rate of ``radio`` at ``snr`` (dB), Mbit/s."""
    return shannon_rate_mbps(
        snr, radio.bandwidth_mhz, radio.shannon_alpha, radio.max_spectral_eff, radio.min_snr_db
    )


def radio_noise_dbm(radio: Radio) -> float:
    return noise_floor_dbm(radio.bandwidth_mhz * 1e6, radio.noise_figure_db)


@dataclass(frozen=True)
class StationReach:
    """Where one station may link at all: within ``max_range_m`` (horizontal) and its sector.

    SPEC.md "Link budget": the sector is ±beamwidth/2 about the azimuth of the bearing from
    the station to the aircraft, compass degrees from true north. The local grid's north lies
    the meridian convergence (:func:`scenarios.frame.meridian_convergence_deg`) clockwise of
    true north at the station, so on the grid the boresight points at ``grid_azimuth_deg =
    azimuth_deg - convergence``. Omni (or 360-degree) antennas have ``grid_azimuth_deg`` None.
    """

    max_range_m: float | None
    grid_azimuth_deg: float | None = None
    beamwidth_deg: float = 360.0
    # derived in __post_init__: the boresight as a grid unit vector, and cos(beamwidth / 2)
    axis_east: float = field(init=False, repr=False)
    axis_north: float = field(init=False, repr=False)
    cos_half_beam: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.max_range_m is not None and not self.max_range_m > 0:
            raise ValueError(f"StationReach: max_range_m must be > 0, got {self.max_range_m}")
        if not 0 < self.beamwidth_deg <= 360:
            raise ValueError(f"StationReach: beamwidth_deg must be in (0, 360], got {self}")
        a = math.radians(self.grid_azimuth_deg or 0.0)
        object.__setattr__(self, "axis_east", math.sin(a))
        object.__setattr__(self, "axis_north", math.cos(a))
        object.__setattr__(self, "cos_half_beam", math.cos(math.radians(self.beamwidth_deg / 2)))

    def contains(
        self, dx_m: float | FloatArray, dy_m: float | FloatArray
    ) -> bool | NDArray[np.bool_]:
        """True where the aircraft, ``(dx_m, dy_m)`` east/north of the station on the grid
        (metres; floats or arrays), is in range and in sector.

        Written with operators only, so that the flight loop's one-point calls stay in Python
        floats: the angle off the boresight is within half the beam iff its cosine is at least
        ``cos(beamwidth / 2)``, i.e. iff ``d . axis >= |d| cos(beamwidth / 2)``.
        """
        h2 = dx_m * dx_m + dy_m * dy_m
        # True in the shape of the input (a float or an array), False where it is NaN
        ok: bool | NDArray[np.bool_] = h2 >= 0
        if self.max_range_m is not None:
            ok = h2 <= self.max_range_m * self.max_range_m
        # a full circle has no edge to test (and cos(180) would reject a rounding error)
        if self.grid_azimuth_deg is not None and self.beamwidth_deg < 360:
            along = dx_m * self.axis_east + dy_m * self.axis_north
            ok = ok & (along >= self.cos_half_beam * h2**0.5)
        return ok


def station_reach(station: BaseStation, origin_lonlat: tuple[float, float]) -> StationReach:
    """The :class:`StationReach` of ``station`` in the local frame about ``origin_lonlat``."""
    if station.azimuth_deg is None or station.beamwidth_deg is None or station.beamwidth_deg >= 360:
        return StationReach(station.max_range_m)
    gamma = meridian_convergence_deg(*station.position, origin_lonlat)
    return StationReach(station.max_range_m, station.azimuth_deg - gamma, station.beamwidth_deg)


@lru_cache(maxsize=64)
def _reaches(
    origin_lonlat: tuple[float, float], stations: tuple[BaseStation, ...]
) -> tuple[StationReach, ...]:
    return tuple(station_reach(st, origin_lonlat) for st in stations)


def station_reaches(scenario: Scenario) -> tuple[StationReach, ...]:
    """Each base station's :class:`StationReach`, in order; memoized per origin and stations
    (the convergence is one PROJ call per sector station)."""
    return _reaches(scenario.origin, scenario.base_stations)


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
    SNR; a station out of its ``max_range_m`` or out of its sector gives no link, and so does
    one the terrain hides (:mod:`scenarios.line_of_sight`).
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
    reaches = station_reaches(scenario)
    terrain = scenario.terrain
    for i, station in enumerate(scenario.base_stations):
        antenna_m = antenna_altitude_m(scenario, station)
        dx = x - station.position[0]
        dy = y - station.position[1]
        d = np.sqrt(dx * dx + dy * dy + (alt - antenna_m) ** 2)
        pl = pathloss_db(radio, d, alt)
        s = snr_db(radio.tx_power_dbm, radio.tx_gain_dbi, station.gain_dbi, pl, noise)
        r = rate_mbps(radio, s)
        # NaN comparisons are False, so the first reachable station always wins an empty slot
        better = (index == NO_STATION) | (r > rate) | ((r == rate) & (s > snr))
        better &= reaches[i].contains(dx, dy)
        if terrain is not None:  # the ground may hide the aircraft: no link from here
            k = np.flatnonzero(better)
            station_xyz = (*station.position, antenna_m)
            better[k] = clear_of_ground(
                terrain, station_xyz, x[k], y[k], alt[k], radio.frequency_mhz, station.max_range_m
            )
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
    slope_np, f_db = loss_law(radio, alt)
    slope = float(slope_np)  # Python floats from here: numpy scalars are slower one by one
    reaches = station_reaches(scenario)
    terrain = scenario.terrain
    best: tuple[int, float, float, float, float] = (NO_STATION, math.nan, math.nan, math.nan, 0.0)
    for i, st in enumerate(scenario.base_stations):
        dx, dy = x - st.position[0], y - st.position[1]
        if not reaches[i].contains(dx, dy):
            continue
        antenna_m = antenna_altitude_m(scenario, st)
        d = math.sqrt(dx * dx + dy * dy + (alt - antenna_m) ** 2)
        pl = slope * math.log10(max(d, MIN_DISTANCE_M)) + f_db
        s = eirp_dbm + st.gain_dbi - pl - noise
        r = 0.0
        if s >= radio.min_snr_db:
            eff = radio.shannon_alpha * math.log2(1.0 + 10.0 ** (s / 10.0))
            r = radio.bandwidth_mhz * min(eff, radio.max_spectral_eff)
        if best[0] == NO_STATION or r > best[4] or (r == best[4] and s > best[3]):
            hidden = terrain is not None and not clear_of_ground(
                terrain, (*st.position, antenna_m), np.array([x]), np.array([y]),
                np.array([alt]), radio.frequency_mhz, st.max_range_m,
            )[0]  # fmt: skip
            if not hidden:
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
    h = float(mission_altitude_msl_m(scenario, *station.position))  # exact on a level ground
    slope_np, intercept = loss_law(radio, h)
    slope = float(slope_np)
    if max_loss_db < intercept:
        return 0.0  # not even at d0 = 1 m, where link_at clamps the distance
    d3_max = 10.0 ** ((max_loss_db - intercept) / slope)
    dz = h - antenna_altitude_m(scenario, station)
    if d3_max <= abs(dz):
        return 0.0
    return math.sqrt(d3_max * d3_max - dz * dz)
