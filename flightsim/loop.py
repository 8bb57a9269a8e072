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

import contextlib
import dataclasses
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString

from logs import EventLevel, FlightLogWriter, map_layers
from logs import checks as loc_check
from scenarios.buffer import VideoBuffer
from scenarios.errors import ScenarioError
from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.link import link_at, station_name
from scenarios.model import Scenario

from .autopilot import Autopilot, AutopilotGains, NavState, Trim
from .errors import FlightError
from .guidance import check_waypoints
from .sim import AircraftState, Environment, InitialState, Simulator

TIME_LIMIT_FACTOR = 2.0  # the flight is cut at this many times the route's length / airspeed
GROUND_AGL_M = 0.5  # a body this close to the ground has touched it (gear contact is caught too)
STALL_ALPHA_HOLD_S = 1.0  # angle of attack beyond stall this long is a stall, not a gust
LOG_BATCH = 200  # log samples per vectorized batch (20 s at 10 Hz)
PROGRESS_EVERY_S = 0.25  # wall-clock spacing of progress callbacks
# write the log in a forked process where there is fork (see _ChildLog): encoding and chunking
# cost about a third of the JSBSim time they record, and a second core takes that off the loop
LOG_IN_CHILD = "fork" in multiprocessing.get_all_start_methods() and (os.cpu_count() or 1) > 1
_WGS84_A_M = 6378137.0
_WGS84_E2 = 6.69437999014e-3


class FlightEnd(Enum):
    GOAL_REACHED = "goal_reached"
    LOSS_OF_CONTROL = "loss_of_control"
    TIME_LIMIT = "time_limit"


# the closing /events message: a flight that did not reach its goal is not routine
END_LEVEL = {
    FlightEnd.GOAL_REACHED: EventLevel.INFO,
    FlightEnd.TIME_LIMIT: EventLevel.WARNING,
    FlightEnd.LOSS_OF_CONTROL: EventLevel.ERROR,
}


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended (``reason`` says why in words), what it flew (simulated seconds,
    horizontal metres along the logged track), the fullest the buffer got, and wall time.

    ``warnings``: what a user should hear about even when the flight ends (an untrimmed start,
    the time limit), one sentence each, in flight order. ``scenario``: the scenario actually
    flown (the overrides of :func:`fly` applied), as logged on ``/scenario``.
    """

    end: FlightEnd
    reason: str
    duration_s: float
    distance_m: float
    max_buffer_mb: float
    wall_time_s: float
    dropped_mb: float = 0.0
    warnings: tuple[str, ...] = ()
    scenario: Scenario | None = None


@dataclass(frozen=True)
class ControlLimits:
    """Where a flight is out of control: airspeed below ``min_airspeed_mps``, ``|roll|`` over
    ``max_roll_deg``, ``|pitch|`` over ``max_pitch_deg`` (any time), angle of attack over
    ``alpha_stall_deg`` (sustained); the ground and a non-finite state always are.

    :meth:`for_flight` makes these at least as strict as the log checker's loss-of-control rule
    (:mod:`logs.checks`), so a flight ends wherever its log would be flagged, not fly on.
    """

    min_airspeed_mps: float
    max_roll_deg: float
    max_pitch_deg: float
    alpha_stall_deg: float
    # for the reason text: what falling below min_airspeed_mps is, and what sets that limit
    slow_word: str = "stalled"
    min_airspeed_source: str = ""

    def __post_init__(self) -> None:
        for name in ("min_airspeed_mps", "max_roll_deg", "max_pitch_deg", "alpha_stall_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")

    @classmethod
    def for_flight(cls, gains: AutopilotGains, scenario: Scenario) -> ControlLimits:
        """The aircraft's own stall limit or the checker's (a fraction of the mission
        airspeed), whichever is higher; the checker's upset limits."""
        stall_mps = gains.stall_margin * gains.stall_speed_mps
        v = scenario.mission.airspeed_mps
        floor_mps = loc_check.STALL_FRACTION * v
        return cls(
            min_airspeed_mps=max(stall_mps, floor_mps),
            max_roll_deg=scenario.aircraft.max_bank_deg + loc_check.UPSET_ROLL_MARGIN_DEG,
            max_pitch_deg=loc_check.UPSET_PITCH_DEG,
            alpha_stall_deg=gains.alpha_stall_deg,
            # above the stall: the aircraft cannot hold its mission airspeed, which the
            # checker counts as loss of control all the same
            slow_word="too slow" if floor_mps > stall_mps else "stalled",
            min_airspeed_source=(
                f"{loc_check.STALL_FRACTION:g} of the mission airspeed {v:g} m/s"
                if floor_mps > stall_mps
                else f"{gains.stall_margin:g} of the stall speed {gains.stall_speed_mps:g} m/s"
            ),
        )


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
        self._deg_per_m = (0.0, 0.0)  # (east, north) degrees of lon/lat per metre

    def _refresh(self, lon_deg: float, lat_deg: float) -> None:
        h = 1e-3
        x, y = lonlat_to_local(
            [lon_deg, lon_deg + h, lon_deg], [lat_deg, lat_deg, lat_deg + h], self.origin
        )
        self._ref = (lon_deg, lat_deg)
        self._x0, self._y0 = float(x[0]), float(y[0])
        # radii of curvature at the reference: over refresh_deg they change by ~1e-6
        lat = math.radians(lat_deg)
        m, n = meridian_radii_m(lat, 0.0)
        self._deg_per_m = (math.degrees(1.0 / (n * math.cos(lat))), math.degrees(1.0 / m))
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
        lon_rate = s.v_east_mps * self._deg_per_m[0]
        lat_rate = s.v_north_mps * self._deg_per_m[1]
        return (
            self._x0 + j00 * dlon + j01 * dlat,
            self._y0 + j10 * dlon + j11 * dlat,
            j00 * lon_rate + j01 * lat_rate,
            j10 * lon_rate + j11 * lat_rate,
        )


def _loss_of_control(
    s: AircraftState, t_s: float, limits: ControlLimits, stall_since_s: float | None
) -> tuple[str | None, float | None]:
    """(reason or None, when the angle of attack went beyond stall or None) for state ``s`` at
    flight time ``t_s``, seconds: the loop's exact ``step / rate``, the clock of the log (JSBSim's
    own ``s.t_s`` is a running float sum that drifts from it).

    Angles are compared in degrees, converted as the log converts them, so that a logged
    sample the checker flags is flagged here too, to the last bit."""
    if not all(map(math.isfinite, s)):
        return "the simulation diverged (non-finite state)", stall_since_s
    if s.on_ground or min(s.agl_m, s.alt_m - loc_check.GROUND_ALT_M) < GROUND_AGL_M:
        return f"hit the ground (altitude {s.alt_m:.1f} m)", stall_since_s
    roll_deg = math.degrees(s.roll_rad)
    if abs(roll_deg) > limits.max_roll_deg:
        why = f"upset: bank {roll_deg:.0f} deg beyond {limits.max_roll_deg:.0f} deg"
        return why, stall_since_s
    pitch_deg = math.degrees(s.pitch_rad)
    if abs(pitch_deg) > limits.max_pitch_deg:
        why = f"upset: pitch {pitch_deg:.0f} deg beyond {limits.max_pitch_deg:.0f} deg"
        return why, stall_since_s
    if s.airspeed_mps < limits.min_airspeed_mps:
        why = (
            f"{limits.slow_word}: airspeed {s.airspeed_mps:.2f} m/s below "
            f"{limits.min_airspeed_mps:.2f} m/s ({limits.min_airspeed_source})"
        )
        return why, stall_since_s
    if s.alpha_rad > math.radians(limits.alpha_stall_deg):
        since = t_s if stall_since_s is None else stall_since_s
        if t_s - since >= STALL_ALPHA_HOLD_S:
            return (
                f"stalled: angle of attack {math.degrees(s.alpha_rad):.0f} deg beyond "
                f"{limits.alpha_stall_deg:.0f} deg",
                since,
            )
        return None, since
    return None, None


def _sample_row(t_s: float, s: AircraftState, throttle: float, leg: int) -> tuple[float, ...]:
    """What a log sample keeps of the state (cheap: the loop builds one per log tick)."""
    return (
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


Event = tuple[float, EventLevel, str]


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
        self.events: list[Event] = []
        self.distance_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._last_t_s: float | None = None
        self._last_rate = 0.0
        self._covered: bool | None = None
        self._overflowing = False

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


class _LogSession:
    """The writing side of a flight: the MCAP writer and the recorder, fed batches."""

    def __init__(self, out_path: str | Path, scenario: Scenario, wp: NDArray[np.float64]):
        self._writer = FlightLogWriter(out_path)
        self._scenario = scenario
        self._wp = wp
        self._rec: _Recorder | None = None

    def open(self) -> None:
        log = self._writer.open()
        log.write_scenario(self._scenario.to_dict())
        log.write_route(map_layers(self._scenario, self._wp))
        self._rec = _Recorder(log, self._scenario, self._wp)

    def write(self, samples: list[tuple[float, ...]], events: list[Event]) -> None:
        assert self._rec is not None
        self._rec.samples.extend(samples)
        self._rec.events.extend(events)
        self._rec.flush()

    def finish(self, t_end_s: float, end: FlightEnd, reason: str) -> tuple[float, float, float]:
        """Write the closing event and close the log: (distance_m, max_buffer_mb, dropped_mb)."""
        rec = self._rec
        assert rec is not None
        rec.flush()
        buf = rec.buffer
        rec.log.write_event(
            t_end_s,
            END_LEVEL[end],
            f"end of flight: {end.value}: {reason}; {t_end_s:.1f} s, "
            f"{rec.distance_m / 1000:.2f} km, max buffer {buf.peak_mb:.1f} MB",
        )
        self._writer.close()
        return rec.distance_m, buf.peak_mb, buf.dropped_mb

    def abort(self, exc: BaseException) -> None:
        """Finalize the log after a failure (the writer records why)."""
        self._writer.__exit__(type(exc), exc, None)


def _serve(conn: Connection, session: _LogSession) -> None:
    """The log-writer process: runs ``session`` on what the flight sends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the flight handles Ctrl-C and says so
    try:
        session.open()
    except BaseException as e:
        conn.send(("error", e))
        return
    conn.send(("ok", None))
    try:
        while True:
            msg = conn.recv()
            if msg[0] == "write":
                session.write(msg[1], msg[2])
            elif msg[0] == "finish":
                conn.send(("ok", session.finish(*msg[1:])))
                return
            else:
                session.abort(msg[1])
                return
    except EOFError:
        session.abort(RuntimeError("the flight process went away"))
    except BaseException as e:
        session.abort(e)
        conn.send(("error", e))


class _ChildLog:
    """A :class:`_LogSession` in a forked process, so that encoding and compressing the log
    (about as costly as the JSBSim steps it records) runs beside the flight on a second core.
    The messages are the same as written in-process: the child only ever sees the batches."""

    def __init__(self, session: _LogSession) -> None:
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, session), daemon=True)
        self._proc.start()
        child.close()
        self._broken = False
        status, value = self._recv()
        if status == "error":
            self._proc.join()
            raise value

    def _recv(self) -> tuple[str, Any]:
        try:
            return self._conn.recv()
        except EOFError:
            return "error", FlightError("the log writer process died")

    def open(self) -> None:
        pass  # opened by the child before the constructor returns

    def write(self, samples: list[tuple[float, ...]], events: list[Event]) -> None:
        if not self._broken:
            try:
                self._conn.send(("write", samples, events))
            except OSError:
                self._broken = True  # the child failed; finish() will say why

    def finish(self, t_end_s: float, end: FlightEnd, reason: str) -> tuple[float, float, float]:
        if not self._broken:
            with contextlib.suppress(OSError):
                self._conn.send(("finish", t_end_s, end, reason))
        status, value = self._recv()
        self._proc.join()
        if status == "error":
            raise value
        return value

    def abort(self, exc: BaseException) -> None:
        try:
            self._conn.send(("abort", exc))
        except Exception:  # unpicklable or a closed pipe: still finalize the log
            with contextlib.suppress(OSError):
                self._conn.send(("abort", RuntimeError(f"{type(exc).__name__}: {exc}")))
        self._proc.join(timeout=60)


def _open_log(
    out_path: str | Path, scenario: Scenario, wp: NDArray[np.float64]
) -> _LogSession | _ChildLog:
    session = _LogSession(out_path, scenario, wp)
    if LOG_IN_CHILD:
        return _ChildLog(session)
    session.open()
    return session


def effective_scenario(
    scenario: Scenario,
    *,
    aircraft_model: str | None = None,
    wind: tuple[float, float] | None = None,
    seed: int | None = None,
) -> Scenario:
    """``scenario`` with :func:`fly`'s overrides applied: what is flown, and so what the log's
    ``/scenario`` records and the checker reads. A wind direction is taken modulo 360 deg."""
    sim = scenario.sim
    wind_mps, wind_from_deg = wind if wind is not None else (sim.wind_mps, sim.wind_from_deg)
    try:
        return dataclasses.replace(
            scenario,
            aircraft=dataclasses.replace(
                scenario.aircraft, model=aircraft_model or scenario.aircraft.model
            ),
            sim=dataclasses.replace(
                sim,
                wind_mps=float(wind_mps),
                wind_from_deg=float(wind_from_deg) % 360.0,
                seed=int(sim.seed if seed is None else seed),
            ),
        )
    except ScenarioError as e:
        raise FlightError(f"flight overrides: {e}") from None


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
    errors; bad input (an aircraft JSBSim cannot load, a degenerate route, a bad override)
    raises :class:`FlightError`. The log's ``/scenario`` and ``FlightOutcome.scenario`` are the
    scenario flown, overrides applied (:func:`effective_scenario`).
    """
    wall0 = time.perf_counter()
    try:
        wp = check_waypoints(waypoints_m)  # before JSBSim loads: a bad route fails at once
    except ValueError as e:
        raise FlightError(f"route: {e}") from None
    flown = effective_scenario(scenario, aircraft_model=aircraft_model, wind=wind, seed=seed)
    sim_cfg = flown.sim
    mission = flown.mission
    model = flown.aircraft.model
    env = Environment(
        wind_mps=sim_cfg.wind_mps,
        wind_from_deg=sim_cfg.wind_from_deg,
        turbulence=sim_cfg.turbulence,
        seed=sim_cfg.seed,
    )
    gains = AutopilotGains.for_aircraft(model)
    limits = ControlLimits.for_flight(gains, flown)
    sim = Simulator(model, sim_cfg.rate_hz, aircraft_dir)
    lon0, lat0 = (float(v) for v in local_to_lonlat(wp[0, 0], wp[0, 1], flown.origin))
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
        flown.aircraft.max_bank_deg,
        Trim(aileron, elevator, rudder, throttle, s.pitch_rad),
    )
    legs = np.hypot(*np.diff(wp, axis=0).T)
    leg_start = np.concatenate([[0.0], np.cumsum(legs)])
    route_m = float(leg_start[-1])
    time_limit_s = TIME_LIMIT_FACTOR * route_m / mission.airspeed_mps
    rate = sim.rate_hz
    steps_per_guidance = max(1, round(rate / gains.guidance_hz))
    dt_guidance_s = steps_per_guidance / rate
    frame = LocalLinearization(flown.origin)

    end: FlightEnd | None = None
    reason = ""
    warnings: list[str] = []
    log = _open_log(out_path, flown, wp)
    samples: list[tuple[float, ...]] = []
    events: list[Event] = []
    if not sim.trimmed:
        warnings.append(f"JSBSim could not trim {model}; flying untrimmed")
        events.append((0.0, EventLevel.WARNING, warnings[-1]))
    step = 0
    next_guidance = 0
    guided_step = -1  # the step of the last guidance update, whose state ``s`` holds
    log_k = 0
    next_log = 0
    stall_since: float | None = None
    next_progress_wall = wall0
    try:
        while True:
            if step == next_guidance:
                s = sim.state()
                guided_step = step
                t_s = step / rate  # exact; JSBSim's own clock is a running float sum
                why, stall_since = _loss_of_control(s, t_s, limits, stall_since)
                if why is not None:
                    end, reason = FlightEnd.LOSS_OF_CONTROL, why
                    events.append((t_s, EventLevel.ERROR, f"loss of control: {why}"))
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
                    events.append((t_s, EventLevel.INFO, f"waypoint {k} reached"))
                if ap.route.done:
                    end = FlightEnd.GOAL_REACHED
                    reason = f"passed the goal (waypoint {len(wp) - 1})"
                    break
                if t_s >= time_limit_s:
                    end = FlightEnd.TIME_LIMIT
                    done_m = leg_start[ap.route.leg] + max(0.0, ap.along_track_m)
                    reason = (
                        f"time limit {time_limit_s:.0f} s (twice the route at airspeed): the goal "
                        f"was not reached ({min(done_m, route_m) / 1000:.2f} of "
                        f"{route_m / 1000:.2f} km along the route)"
                    )
                    warnings.append(f"flight unfinished: {reason}")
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
                if step != guided_step:
                    # a sample between guidance updates: the checker will see it, so it is
                    # held to the same limits (else a log rate above the guidance rate could
                    # log an upset the flight never noticed)
                    s_log = sim.state()
                    t_log_s = step / rate
                    why, stall_since = _loss_of_control(s_log, t_log_s, limits, stall_since)
                    if why is not None:
                        s = s_log
                        end, reason = FlightEnd.LOSS_OF_CONTROL, why
                        events.append((t_log_s, EventLevel.ERROR, f"loss of control: {why}"))
                        break
                else:
                    s_log = s
                samples.append(_sample_row(step / rate, s_log, ap.throttle, ap.route.leg))
                log_k += 1
                next_log = round(log_k * rate / sim_cfg.log_rate_hz)
                if len(samples) >= LOG_BATCH:
                    log.write(samples, events)
                    samples, events = [], []
            n = min(next_guidance, next_log) - step
            sim.run(n)
            step += n
        # the last sample is where the flight ended
        t_end_s = step / rate
        samples.append(_sample_row(t_end_s, s, ap.throttle, ap.route.leg))
        log.write(samples, events)
        distance_m, max_buffer_mb, dropped_mb = log.finish(t_end_s, end, reason)
    except BaseException as e:
        # keep what was flown: the pending samples go in before the log is closed early
        with contextlib.suppress(Exception):
            log.write(samples, events)
        log.abort(e)
        raise
    if progress is not None:
        progress(1.0)
    return FlightOutcome(
        end=end,
        reason=reason,
        duration_s=float(t_end_s),
        distance_m=distance_m,
        max_buffer_mb=max_buffer_mb,
        wall_time_s=time.perf_counter() - wall0,
        dropped_mb=dropped_mb,
        warnings=tuple(warnings),
        scenario=flown,
    )
