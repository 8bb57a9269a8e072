"""A synthetic flight for tests, benchmarks and report previews: no JSBSim.

The aircraft flies a parallel offset of the infrastructure line at the mission airspeed and
altitude, on the side of the mission's start; the link and buffer come from the radio model
(``scenarios.link``, ``scenarios.buffer``). Kinematics only: good enough to exercise the log,
the checks and the report with the geometry and link of a real scenario.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Point

from scenarios import Scenario
from scenarios.altitudes import mission_altitude_msl_m
from scenarios.buffer import integrate
from scenarios.frame import local_to_lonlat
from scenarios.link import link_at, station_name

from .layers import map_layers
from .schemas import FIX, LINK, STATE, EventLevel
from .writer import Compression, FlightLogWriter, Samples

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class SyntheticFlight:
    """Per-sample arrays (length n) of a flight sampled at ``rate_hz``; local frame."""

    t_s: Floats
    x_m: Floats
    y_m: Floats
    alt_m: Floats
    heading_deg: Floats
    lon_deg: Floats
    lat_deg: Floats
    station: list[str | None]
    distance_m: Floats
    pathloss_db: Floats
    snr_db: Floats
    rate_mbps: Floats
    buffer_mb: Floats
    dropped_mb: Floats
    route_m: Floats  # the "planned" waypoints (n x 2)
    rate_hz: float

    def __len__(self) -> int:
        return len(self.t_s)


def synthetic_flight(
    scenario: Scenario,
    *,
    rate_hz: float = 10.0,
    duration_s: float | None = None,
    offset_m: float | None = None,
) -> SyntheticFlight:
    """Fly ``offset_m`` (default: mid-corridor) beside the line; ``duration_s`` (default: to the
    line's end) repeats the path back and forth if it is longer than one pass."""
    infra = scenario.infrastructure
    offset = (infra.row_m + infra.dof_m) / 2 if offset_m is None else offset_m
    start = Point(scenario.mission.start)
    left, right = infra.line.offset_curve(offset), infra.line.offset_curve(-offset)
    path = left if left.distance(start) <= right.distance(start) else right
    speed = scenario.mission.airspeed_mps
    one_pass_s = path.length / speed
    duration = one_pass_s if duration_s is None else duration_s
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate_hz)
    s = (t * speed) % (2 * path.length)
    s = np.where(s > path.length, 2 * path.length - s, s)  # there and back again
    pts = shapely.line_interpolate_point(path, s)
    xy = shapely.get_coordinates(pts)
    x, y = xy[:, 0], xy[:, 1]
    dx, dy = np.gradient(x), np.gradient(y)
    heading = np.degrees(np.arctan2(dx, dy)) % 360.0  # compass: 0 north, clockwise
    alt = np.array(mission_altitude_msl_m(scenario, x, y))  # above the ground with "agl"
    lon, lat = local_to_lonlat(x, y, scenario.origin)

    link = link_at(scenario, x, y, alt)
    storage = scenario.storage
    buf = integrate(t, link.rate_mbps, storage.capacity_mb, storage.video_mbps)
    names = [station_name(scenario, int(k)) for k in range(len(scenario.base_stations))]
    station = [names[k] if k >= 0 else None for k in link.station_index.tolist()]
    return SyntheticFlight(
        t_s=t,
        x_m=x,
        y_m=y,
        alt_m=alt,
        heading_deg=heading,
        lon_deg=lon,
        lat_deg=lat,
        station=station,
        distance_m=link.distance_m,
        pathloss_db=link.pathloss_db,
        snr_db=link.snr_db,
        rate_mbps=link.rate_mbps,
        buffer_mb=buf.buffer_mb,
        dropped_mb=buf.dropped_mb,
        route_m=np.asarray(path.coords),
        rate_hz=rate_hz,
    )


def write_flight(
    path: str | Path,
    scenario: Scenario,
    flight: SyntheticFlight,
    *,
    compression: Compression = Compression.ZSTD,
    layers: dict[str, Any] | None = None,
    keep: Callable[[str, int], bool] | None = None,
) -> None:
    """Log ``flight`` to ``path`` through :class:`FlightLogWriter`, as the flight loop would.

    ``layers``: the ``/route`` to log instead of :func:`map_layers` of the flight's path;
    ``keep(topic, i)``: False leaves sample ``i`` of ``topic`` out (a damaged log, for tests).
    """

    speed = scenario.mission.airspeed_mps
    # for Foxglove's plots only, as the flight's recorder writes it: the checker recomputes it
    separation = shapely.distance(
        scenario.infrastructure.line, shapely.points(flight.x_m, flight.y_m)
    )
    resolved = scenario.to_dict()
    # the log says the rate it was logged at, as the flight loop's does (the evidence check
    # holds every topic to it)
    resolved["sim"] = {**resolved["sim"], "log_rate_hz": flight.rate_hz}
    if flight.rate_hz > resolved["sim"]["rate_hz"]:
        resolved["sim"]["rate_hz"] = flight.rate_hz
    with FlightLogWriter(path, compression=compression) as log:
        log.write_scenario(resolved)
        log.write_route(map_layers(scenario, flight.route_m) if layers is None else layers)
        log.write_event(0.0, EventLevel.INFO, "start of flight")
        samples = _samples(flight, speed, separation)
        if keep is None:  # the whole flight in one batch, as the flight loop hands them over
            log.write_samples(samples)
        else:
            _write_kept(log, samples, keep)
        log.write_event(float(flight.t_s[-1]), EventLevel.INFO, "end of flight")


def _samples(flight: SyntheticFlight, speed: float, separation: Floats) -> Samples:
    """The flight's per-sample messages: level, wings level, on track, at ``speed``."""
    n = len(flight)
    return Samples(
        t_s=flight.t_s, lat_deg=flight.lat_deg, lon_deg=flight.lon_deg, alt_m=flight.alt_m,
        x_m=flight.x_m, y_m=flight.y_m, airspeed_mps=np.full(n, speed),
        groundspeed_mps=np.full(n, speed), roll_deg=np.zeros(n), pitch_deg=np.zeros(n),
        heading_deg=flight.heading_deg, throttle=np.full(n, 0.6),
        waypoint=np.ones(n, dtype=np.int64), crosstrack_m=np.zeros(n), separation_m=separation,
        station=flight.station, distance_m=flight.distance_m, pathloss_db=flight.pathloss_db,
        snr_db=flight.snr_db, rate_mbps=flight.rate_mbps, buffer_mb=flight.buffer_mb,
        dropped_mb=flight.dropped_mb,
    )  # fmt: skip


def _write_kept(log: FlightLogWriter, s: Samples, keep: Callable[[str, int], bool]) -> None:
    """``s`` message by message, those ``keep`` keeps (NaN is written as null, as in bulk)."""
    cols = zip(
        *(c.tolist() for c in (s.t_s, s.lat_deg, s.lon_deg, s.alt_m, s.x_m, s.y_m,
                               s.airspeed_mps, s.groundspeed_mps, s.roll_deg, s.pitch_deg,
                               s.heading_deg, s.throttle, s.waypoint, s.crosstrack_m,
                               s.separation_m)),
        s.station,
        *(c.tolist() for c in (s.distance_m, s.pathloss_db, s.snr_db, s.rate_mbps, s.buffer_mb,
                               s.dropped_mb)),
        strict=True,
    )  # fmt: skip
    for i, (t, lat, lon, alt, *state, station, d, pl, snr, rate, b, drop) in enumerate(cols):
        if keep(FIX.name, i):
            log.write_fix(t, lat, lon, alt)
        if keep(STATE.name, i):
            x, y, air, ground, roll, pitch, hdg, throttle, wp, cross, sep = state
            log.write_state(t, x, y, alt, air, ground, roll, pitch, hdg, throttle, wp, cross, sep)
        if keep(LINK.name, i):
            log.write_link(t, station, d, pl, snr, rate, b, drop)
