"""The flight loop: JSBSim at ``rate_hz``, the autopilot at its guidance rate, the log at
``log_rate_hz``, the radio link and video buffer along the flown track.

Between guidance updates the loop only calls ``FGFDMExec.run`` (controls held), which keeps
Python's share of the wall time small. Log samples are taken at the log rate and written in
batches: positions are projected, the link budget evaluated and the buffer integrated for a
whole batch at once (vectorized), in time order, so the messages are exactly those of a
sample-by-sample loop. The link rate of a sample holds until the next sample (the buffer is
integrated exactly for that piecewise-constant rate).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString

from logs import EventLevel, FlightLogWriter, map_layers
from scenarios.buffer import VideoBuffer
from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.link import link_at, station_name
from scenarios.model import Scenario

from .autopilot import Autopilot, AutopilotGains, NavState, Trim
from .errors import FlightError
from .sim import AircraftState, Environment, InitialState, Simulator

TIME_LIMIT_FACTOR = 2.0  # the flight is cut at this many times the route's length / airspeed
UPSET_ROLL_DEG = 60.0
GROUND_AGL_M = 0.5  # a body this close to the ground has touched it (gear contact is caught too)
STALL_ALPHA_HOLD_S = 1.0  # angle of attack beyond stall this long is a stall, not a gust
LOG_BATCH = 200  # log samples per vectorized batch (20 s at 10 Hz)
PROGRESS_EVERY_S = 0.25  # wall-clock spacing of progress callbacks
_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3


class FlightEnd(Enum):
    GOAL_REACHED = "goal_reached"
    LOSS_OF_CONTROL = "loss_of_control"
    TIME_LIMIT = "time_limit"


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended (``reason`` says why in words), what it flew (simulated seconds,
    horizontal metres along the logged track), the fullest the buffer got, and wall time."""

    end: FlightEnd
    reason: str
    duration_s: float
    distance_m: float
    max_buffer_mb: float
    wall_time_s: float
    dropped_mb: float = 0.0


def meridian_radii_m(lat_rad: float, alt_m: float) -> tuple[float, float]:
    """(M + h, N + h): WGS84 meridional and prime-vertical radii of curvature at geodetic
    latitude ``lat_rad``, plus the altitude; metres (Torge, Geodesy, eqs. 4.15 and 4.16)."""
    s2 = math.sin(lat_rad) ** 2
    w = math.sqrt(1.0 - _WGS84_E2 * s2)
    return _WGS84_A_M * (1.0 - _WGS84_E2) / w**3 + alt_m, _WGS84_A_M / w + alt_m


class LocalLinearization:
    """The local frame (:mod:`scenarios.frame`) linearized about a reference point that
    follows the aircraft: guidance needs the position every update, and PROJ's exact transform
    per update would be the loop's largest cost. The reference moves when the aircraft is
    ``refresh_deg`` away; the affine error grows with the square of that distance (centimetres
    at 2 km). Logged positions use the exact transform."""

    def __init__(self, origin: tuple[float, float], refresh_deg: float = 0.02) -> None:
        self.origin = origin
        self.refresh_deg = refresh_deg
        self._ref = (math.inf, math.inf)
        self._x0 = self._y0 = 0.0
        self._j = (1.0, 0.0, 0.0, 1.0)  # d(x, y) / d(lon, lat), metres per degree

    def _refresh(self, lon_deg: float, lat_deg: float) -> None:
        h = 1e-3
        x, y = lonlat_to_local(
            [lon_deg, lon_deg + h, lon_deg], [lat_deg, lat_deg, lat_deg + h], self.origin
        )
        self._ref = (lon_deg, lat_deg)
        self._x0, self._y0 = float(x[0]), float(y[0])
        self._j = (
            (x[1] - x[0]) / h,
            (x[2] - x[0]) / h,
            (y[1] - y[0]) / h,
            (y[2] - y[0]) / h,
        )

    def nav(self, s: AircraftState) -> tuple[float, float, float, float]:
        """(x_m, y_m, vx_mps, vy_mps) in the local frame from a JSBSim state."""
        lon = math.degrees(s.lon_rad)
        lat = math.degrees(s.lat_rad)
        if abs(lon - self._ref[0]) > self.refresh_deg or abs(lat - self._ref[1]) > self.refresh_deg:
            self._refresh(lon, lat)
        j00, j01, j10, j11 = self._j
        dlon, dlat = lon - self._ref[0], lat - self._ref[1]
        m, n = meridian_radii_m(s.lat_rad, s.alt_m)
        lon_rate = math.degrees(s.v_east_mps / (n * math.cos(s.lat_rad)))
        lat_rate = math.degrees(s.v_north_mps / m)
        return (
            self._x0 + j00 * dlon + j01 * dlat,
            self._y0 + j10 * dlon + j11 * dlat,
            j00 * lon_rate + j01 * lat_rate,
            j10 * lon_rate + j11 * lat_rate,
        )


def _check_waypoints(waypoints_m: ArrayLike) -> NDArray[np.float64]:
    wp = np.asarray(waypoints_m, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2:
        raise FlightError(f"route: need at least 2 waypoints as an n x 2 array, got {wp.shape}")
    if not np.isfinite(wp).all():
        raise FlightError("route: waypoints must be finite")
    if (np.hypot(*np.diff(wp, axis=0).T) <= 0).any():
        raise FlightError("route: two consecutive waypoints are the same point")
    return wp


def _loss_of_control(
    s: AircraftState, gains: AutopilotGains, stall_since_s: float | None
) -> tuple[str | None, float | None]:
    """(reason or None, when the angle of attack went beyond stall or None)."""
    if not all(map(math.isfinite, s)):
        return "the simulation diverged (non-finite state)", stall_since_s
    if s.on_ground or s.agl_m < GROUND_AGL_M:
        return f"hit the ground (altitude {s.alt_m:.1f} m)", stall_since_s
    if abs(s.roll_rad) > math.radians(UPSET_ROLL_DEG):
        return (
            f"upset: bank {math.degrees(s.roll_rad):.0f} deg beyond {UPSET_ROLL_DEG:.0f}",
            stall_since_s,
        )
    v_min = gains.stall_margin * gains.stall_speed_mps
    if s.airspeed_mps < v_min:
        return (
            f"stalled: airspeed {s.airspeed_mps:.1f} m/s below {v_min:.1f} m/s",
            stall_since_s,
        )
    if s.alpha_rad > math.radians(gains.alpha_stall_deg):
        since = s.t_s if stall_since_s is None else stall_since_s
        if s.t_s - since >= STALL_ALPHA_HOLD_S:
            return (
                f"stalled: angle of attack {math.degrees(s.alpha_rad):.0f} deg beyond "
                f"{gains.alpha_stall_deg:.0f} deg",
                since,
            )
        return None, since
    return None, None


class _Recorder:
    """Log samples and events pending a batch write; owns the buffer and the track sums."""

    def __init__(self, log: FlightLogWriter, scenario: Scenario, wp: NDArray[np.float64]):
        self.log = log
        self.scenario = scenario
        self._a = wp[:-1]
        d = np.diff(wp, axis=0)
        self._t = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        self._route = LineString(wp)
        self.buffer = VideoBuffer(scenario.storage.capacity_mb, scenario.storage.video_mbps)
        self.samples: list[tuple[float, ...]] = []
        self.events: list[tuple[float, EventLevel, str]] = []
        self.distance_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._last_t_s: float | None = None
        self._last_rate = 0.0
        self._covered: bool | None = None
        self._overflowing = False

    def sample(self, t_s: float, s: AircraftState, throttle: float, leg: int) -> None:
        self.samples.append(
            (
                t_s,
                s.lat_rad,
                s.lon_rad,
                s.alt_m,
                s.airspeed_mps,
                math.hypot(s.v_north_mps, s.v_east_mps),
                s.roll_rad,
                s.pitch_rad,
                s.yaw_rad,
                throttle,
                float(leg),
            )
        )

    def event(self, t_s: float, level: EventLevel, message: str) -> None:
        self.events.append((t_s, level, message))

    def flush(self) -> None:
        if not self.samples:
            self._write_events(math.inf)
            return
        a = np.array(self.samples)
        self.samples = []
        t, lat, lon, alt = a[:, 0], np.degrees(a[:, 1]), np.degrees(a[:, 2]), a[:, 3]
        finite = np.isfinite(lat) & np.isfinite(lon)
        x = np.full(len(a), np.nan)
        y = np.full(len(a), np.nan)
        if finite.any():
            x[finite], y[finite] = lonlat_to_local(lon[finite], lat[finite], self.scenario.origin)
        leg = a[:, 10].astype(int)
        rel_x, rel_y = x - self._a[leg, 0], y - self._a[leg, 1]
        side = np.sign(rel_x * self._t[leg, 1] - rel_y * self._t[leg, 0])  # right of track: +
        # the distance to the route polyline, not to the active leg's line: that one jumps at
        # every fly-by switch, while the route itself is what the aircraft should be on
        cross = np.where(side < 0, -1.0, 1.0) * shapely.distance(shapely.points(x, y), self._route)
        link = link_at(self.scenario, np.nan_to_num(x), np.nan_to_num(y), np.nan_to_num(alt))
        video = self.scenario.storage.video_mbps
        log = self.log
        for i in range(len(a)):
            ti = float(t[i])
            self._write_events(ti)
            if self._last_t_s is not None:
                self.buffer.step(self._last_rate, ti - self._last_t_s)
            rate = float(link.rate_mbps[i])
            if finite[i]:
                if self._last_xy is not None:
                    self.distance_m += math.hypot(x[i] - self._last_xy[0], y[i] - self._last_xy[1])
                self._last_xy = (float(x[i]), float(y[i]))
            self._radio_events(ti, rate, video)
            log.write_fix(ti, float(lat[i]), float(lon[i]), float(alt[i]))
            row = a[i]
            log.write_state(
                ti,
                float(x[i]),
                float(y[i]),
                float(alt[i]),
                float(row[4]),
                float(row[5]),
                math.degrees(row[6]),
                math.degrees(row[7]),
                math.degrees(row[8]) % 360.0,
                float(row[9]),
                int(leg[i]) + 1,
                float(cross[i]),
            )
            k = int(link.station_index[i])
            has = k >= 0
            log.write_link(
                ti,
                station_name(self.scenario, k),
                float(link.distance_m[i]) if has else None,
                float(link.pathloss_db[i]) if has else None,
                float(link.snr_db[i]) if has else None,
                rate,
                self.buffer.buffer_mb,
                self.buffer.dropped_mb,
            )
            self._last_t_s = ti
            self._last_rate = rate
        self._write_events(math.inf)

    def _radio_events(self, t_s: float, rate: float, video: float) -> None:
        covered = rate >= video
        if self._covered is not None and covered != self._covered:
            if covered:
                msg = f"coverage regained: link {rate:.1f} Mbit/s carries the video"
                self.log.write_event(t_s, EventLevel.INFO, msg)
            else:
                msg = f"coverage lost: link {rate:.1f} Mbit/s below video {video:g} Mbit/s"
                self.log.write_event(t_s, EventLevel.WARNING, msg)
        self._covered = covered
        if self.buffer.overflowing != self._overflowing:
            self._overflowing = self.buffer.overflowing
            if self._overflowing:
                lost = self.buffer.dropped_mb
                msg = f"buffer overflow start: buffer full, video lost ({lost:.1f} MB so far)"
                self.log.write_event(t_s, EventLevel.ERROR, msg)
            else:
                msg = f"buffer overflow end: {self.buffer.dropped_mb:.1f} MB of video lost"
                self.log.write_event(t_s, EventLevel.WARNING, msg)

    def _write_events(self, until_s: float) -> None:
        keep = []
        for t_s, level, message in self.events:
            if t_s <= until_s:
                self.log.write_event(t_s, level, message)
            else:
                keep.append((t_s, level, message))
        self.events = keep


def fly(
    scenario: Scenario,
    waypoints_m: ArrayLike,
    out_path: str | Path,
    *,
    aircraft_model: str | None = None,
    wind: tuple[float, float] | None = None,
    seed: int | None = None,
    progress: Callable[[float], Any] | None = None,
    aircraft_dir: Path | None = None,
) -> FlightOutcome:
    """Fly ``waypoints_m`` (local, n x 2, start first) in JSBSim and log to ``out_path``.

    ``aircraft_model`` overrides ``scenario.aircraft.model``; ``wind`` = (speed_mps,
    from_deg) overrides the scenario's; ``seed`` its turbulence seed; ``aircraft_dir`` is
    the resolved folder of the scenario's own aircraft. ``progress(fraction)`` is called a few
    times per second of wall time. Loss of control and the time limit are outcomes, not
    errors; bad input (an aircraft JSBSim cannot load, a degenerate route) raises
    :class:`FlightError`.
    """
    wall0 = time.perf_counter()
    wp = _check_waypoints(waypoints_m)
    sim_cfg = scenario.sim
    mission = scenario.mission
    model = aircraft_model or scenario.aircraft.model
    wind_mps, wind_from_deg = (
        wind if wind is not None else (sim_cfg.wind_mps, sim_cfg.wind_from_deg)
    )
    env = Environment(
        wind_mps=float(wind_mps),
        wind_from_deg=float(wind_from_deg),
        turbulence=sim_cfg.turbulence,
        seed=int(sim_cfg.seed if seed is None else seed),
    )
    gains = AutopilotGains.for_aircraft(model)
    sim = Simulator(model, sim_cfg.rate_hz, aircraft_dir)
    lon0, lat0 = (float(v) for v in local_to_lonlat(wp[0, 0], wp[0, 1], scenario.origin))
    dx, dy = wp[1] - wp[0]
    heading_deg = math.degrees(math.atan2(dx, dy)) % 360.0  # local grid ~ true north here
    sim.start(InitialState(lat0, lon0, mission.altitude_m, mission.airspeed_mps, heading_deg), env)
    s = sim.state()
    aileron, elevator, rudder, throttle = sim.controls()
    ap = Autopilot(
        gains,
        wp,
        mission.altitude_m,
        mission.airspeed_mps,
        scenario.aircraft.max_bank_deg,
        Trim(aileron, elevator, rudder, throttle, s.pitch_rad),
    )
    legs = np.hypot(*np.diff(wp, axis=0).T)
    leg_start = np.concatenate([[0.0], np.cumsum(legs)])
    route_m = float(leg_start[-1])
    time_limit_s = TIME_LIMIT_FACTOR * route_m / mission.airspeed_mps
    rate = sim.rate_hz
    steps_per_guidance = max(1, round(rate / gains.guidance_hz))
    dt_guidance_s = steps_per_guidance / rate
    frame = LocalLinearization(scenario.origin)

    end: FlightEnd | None = None
    reason = ""
    with FlightLogWriter(out_path) as log:
        log.write_scenario(scenario.to_dict())
        log.write_route(map_layers(scenario, wp))
        rec = _Recorder(log, scenario, wp)
        if not sim.trimmed:
            rec.event(0.0, EventLevel.WARNING, f"{model}: JSBSim could not trim; flying untrimmed")
        step = 0
        next_guidance = 0
        log_k = 0
        next_log = 0
        stall_since: float | None = None
        next_progress_wall = wall0
        while True:
            if step == next_guidance:
                s = sim.state()
                t_s = step / rate  # exact; JSBSim's own clock is a running float sum
                why, stall_since = _loss_of_control(s, gains, stall_since)
                if why is not None:
                    end, reason = FlightEnd.LOSS_OF_CONTROL, why
                    rec.event(t_s, EventLevel.ERROR, f"loss of control: {why}")
                    break
                x, y, vx, vy = frame.nav(s)
                ap.update(
                    NavState(
                        x,
                        y,
                        vx,
                        vy,
                        s.alt_m,
                        -s.v_down_mps,
                        s.airspeed_mps,
                        s.roll_rad,
                        s.pitch_rad,
                        s.p_radps,
                        s.q_radps,
                    ),
                    dt_guidance_s,
                )
                if ap.waypoint_reached:
                    k = ap.route.leg if not ap.route.done else ap.route.leg + 1
                    rec.event(t_s, EventLevel.INFO, f"waypoint {k} reached")
                if ap.route.done:
                    end, reason = (
                        FlightEnd.GOAL_REACHED,
                        f"passed the goal (waypoint {len(wp) - 1})",
                    )
                    break
                if t_s >= time_limit_s:
                    end = FlightEnd.TIME_LIMIT
                    reason = f"time limit {time_limit_s:.0f} s (twice the route at airspeed)"
                    break
                sim.command(ap.aileron, ap.elevator, ap.rudder, ap.throttle)
                next_guidance += steps_per_guidance
                if progress is not None:
                    now = time.perf_counter()
                    if now >= next_progress_wall:
                        next_progress_wall = now + PROGRESS_EVERY_S
                        done_m = leg_start[ap.route.leg] + max(0.0, ap.along_track_m)
                        progress(min(1.0, float(done_m) / route_m))
            if step == next_log:
                s_log = s if step == next_guidance - steps_per_guidance else sim.state()
                rec.sample(step / rate, s_log, ap.throttle, ap.route.leg)
                log_k += 1
                next_log = round(log_k * rate / sim_cfg.log_rate_hz)
                if len(rec.samples) >= LOG_BATCH:
                    rec.flush()
            n = min(next_guidance, next_log) - step
            sim.run(n)
            step += n
        # the last sample is where the flight ended
        t_end_s = step / rate
        rec.sample(t_end_s, s, ap.throttle, ap.route.leg)
        rec.flush()
        buf = rec.buffer
        summary = (
            f"end of flight: {end.value}: {reason}; {t_end_s:.1f} s, "
            f"{rec.distance_m / 1000:.2f} km, max buffer {buf.peak_mb:.1f} MB"
        )
        log.write_event(t_end_s, EventLevel.INFO, summary)
    if progress is not None:
        progress(1.0)
    return FlightOutcome(
        end=end,
        reason=reason,
        duration_s=float(t_end_s),
        distance_m=rec.distance_m,
        max_buffer_mb=buf.peak_mb,
        wall_time_s=time.perf_counter() - wall0,
        dropped_mb=buf.dropped_mb,
    )
