"""The flight loop: JSBSim at ``rate_hz``, the autopilot at its guidance rate, the log at
``log_rate_hz``, the radio link and video buffer along the flown track.

Between guidance updates the loop only calls ``FGFDMExec.run`` (controls held), which keeps
Python's share of the wall time small. Log samples are taken at the log rate and handed to the
log (:mod:`flightsim.logsession`) in batches, which it writes vectorized.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from logs import EventLevel
from logs import flight_checks as loc_check
from routes.route import with_altitudes
from scenarios.errors import ScenarioError
from scenarios.frame import local_to_lonlat
from scenarios.link import height_range_problem
from scenarios.model import Scenario

from .autopilot import Autopilot, AutopilotGains, Trim
from .envelope import Envelope, EnvelopeCheck, begin_envelope_check
from .errors import EnvelopeError, FlightError
from .guidance import check_waypoints
from .limits import ControlLimits, loss_of_control
from .logsession import ChildLog, Event, LogSession, open_log, sample_row
from .navframe import LocalLinearization
from .pacing import Pacer, hand_over, paced_batch
from .sim import AircraftState, Environment, InitialState, Simulator, _new_tuple
from .terrain_following import TerrainProfile, follow_terrain, waypoints_msl

if TYPE_CHECKING:
    from .live import LiveAddress
    from .live_hub import HubLink

TIME_LIMIT_FACTOR = 2.0  # the flight is cut at this many times its expected duration
MIN_PROGRESS_FRACTION = 0.1  # a leg into a wind at or above airspeed is still given an end
LOG_BATCH = 200  # log samples per vectorized batch (20 s at 10 Hz)
PROGRESS_EVERY_S = 0.25  # wall-clock spacing of progress callbacks
# write the log in a forked process where there is fork and a second core to run it on
# (logsession.ChildLog): encoding and chunking cost about a tenth of the JSBSim time they
# record (bench/logs.py). On one core (taskset -c 0) the child would only compete with the flight.
CAN_FORK = "fork" in multiprocessing.get_all_start_methods()
LOG_IN_CHILD = (
    CAN_FORK
    and (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )
    > 1
)


def headway_problem(airspeed_mps: float, wind_mps: float) -> str:
    """Why a wind of ``wind_mps`` cannot be flown at ``airspeed_mps`` ("" when it can), as the
    clause after the word "wind": at or above the airspeed a leg into it has no ground speed."""
    if wind_mps >= airspeed_mps:
        return (
            f"{wind_mps:g} m/s is at or above the mission airspeed {airspeed_mps:g} m/s:"
            " no headway into it"
        )
    return ""


def expected_duration_s(
    waypoints_m: NDArray[np.float64], airspeed_mps: float, wind_mps: float, wind_from_deg: float
) -> float:
    """Time to fly the route's legs at ``airspeed_mps`` in a steady wind, seconds.

    Per leg of unit direction u, the ground speed g along u solves |g u - w| = V (the wind
    triangle): ``g = u.w + sqrt(V^2 - |w|^2 + (u.w)^2)``, with w the wind velocity (it blows
    *from* ``wind_from_deg``, compass, so it points to from + 180). A leg the wind makes
    unflyable (g below MIN_PROGRESS_FRACTION of V, or no solution) counts at that fraction.
    """
    to_rad = math.radians(wind_from_deg + 180.0)
    wind = np.array([math.sin(to_rad), math.cos(to_rad)]) * wind_mps  # x east, y north
    legs = np.diff(np.asarray(waypoints_m, dtype=float), axis=0)
    length = np.hypot(legs[:, 0], legs[:, 1])
    along = (legs @ wind) / np.where(length > 0, length, 1.0)
    disc = airspeed_mps**2 - wind_mps**2 + along**2
    ground = along + np.sqrt(np.maximum(disc, 0.0))
    ground = np.maximum(np.where(disc >= 0, ground, 0.0), MIN_PROGRESS_FRACTION * airspeed_mps)
    return float(np.sum(length / ground))


class FlightEnd(Enum):
    GOAL_REACHED = "goal_reached"  # past the route's end, within the checker's goal radius
    GOAL_MISSED = "goal_missed"  # past the route's end, but outside that radius
    LOSS_OF_CONTROL = "loss_of_control"
    TIME_LIMIT = "time_limit"


# the closing /events message: a flight that did not reach its goal is not routine
END_LEVEL = {
    FlightEnd.GOAL_REACHED: EventLevel.INFO,
    FlightEnd.GOAL_MISSED: EventLevel.WARNING,
    FlightEnd.TIME_LIMIT: EventLevel.WARNING,
    FlightEnd.LOSS_OF_CONTROL: EventLevel.ERROR,
}


@dataclass(frozen=True)
class FlightOutcome:
    """How a flight ended (``reason`` says why in words), what it flew (simulated seconds,
    horizontal metres along the logged track), the fullest the buffer got, and wall time.

    ``warnings``: what a user should hear about even when the flight ends (the time
    limit), one sentence each, in flight order. ``scenario``: the scenario actually flown
    (the overrides of :func:`fly` applied), as logged on ``/scenario``.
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


def _start(
    flown: Scenario,
    wp: NDArray[np.float64],
    envelope: Envelope,
    gains: AutopilotGains,
    sim: Simulator,
    profile: TerrainProfile | None = None,
) -> tuple[Simulator, Autopilot]:
    """JSBSim (``sim``, the model loaded for the flight) at the route's start, heading down its
    first leg, at the start's altitude and the mission airspeed; the autopilot flying ``wp``
    (n x 3) from JSBSim's trim, or where that fails, the check's."""
    sim_cfg, mission = flown.sim, flown.mission
    env = Environment(
        wind_mps=sim_cfg.wind_mps,
        wind_from_deg=sim_cfg.wind_from_deg,
        turbulence=sim_cfg.turbulence,
        seed=sim_cfg.seed,
    )
    lon0, lat0 = (float(v) for v in local_to_lonlat(wp[0, 0], wp[0, 1], flown.origin))
    dx, dy = wp[1, :2] - wp[0, :2]
    heading_deg = math.degrees(math.atan2(dx, dy)) % 360.0  # local grid ~ true north here
    # nose up at the check's level-flight pitch: where JSBSim cannot trim, the start is that
    # attitude rather than level, which had the pogo-jsbsim sink 90 m and stall from it
    pitch_deg = envelope.trim_pitch_deg
    start = InitialState(lat0, lon0, wp[0, 2], mission.airspeed_mps, heading_deg, pitch_deg)
    sim.start(start, env)
    aileron, elevator, rudder, throttle = sim.controls()
    if sim.trimmed:
        trim = Trim(aileron, elevator, rudder, throttle, sim.state().pitch_rad)
    else:
        trim = envelope.trim()
        sim.command(trim.aileron, trim.elevator, trim.rudder, trim.throttle)
    ap = Autopilot(gains, wp, mission.airspeed_mps, flown.aircraft.max_bank_deg, trim, profile)
    return sim, ap


class _Flight:
    """One flight in progress: guidance updates, the end checks, and the samples and events
    waiting for the next batch write. Time is ``step / rate``, exact (JSBSim's own clock is a
    running float sum); a step is one JSBSim frame."""

    def __init__(
        self,
        flown: Scenario,
        wp: NDArray[np.float64],
        sim: Simulator,
        ap: Autopilot,
        limits: ControlLimits,
        progress: Callable[[float], Any] | None,
        wall0_s: float,
        realtime_factor: float = math.inf,
    ) -> None:
        self.sim = sim
        self.ap = ap
        self.limits = limits
        self.rate_hz = sim.rate_hz
        self.log_rate_hz = flown.sim.log_rate_hz
        self.steps_per_guidance = max(1, round(sim.rate_hz / ap.gains.guidance_hz))
        self.guidance_dt_s = self.steps_per_guidance / self.rate_hz
        self.frame = LocalLinearization(flown.origin)
        self.goal = len(wp) - 1
        # the checker's test of a complete flight (its `incomplete` rule), horizontal metres
        self.goal_xy = flown.mission.goal
        self.terrain = flown.terrain  # the ground it must stay above (None: the sea level)
        # above the highest ground there is nothing to hit: most updates look no further
        self.terrain_top_m = -math.inf if flown.terrain is None else flown.terrain.top_m
        self.goal_radius_m = loc_check.goal_radius_m(flown)
        legs_m = np.hypot(*np.diff(wp[:, :2], axis=0).T)
        self.leg_start_m = np.concatenate([[0.0], np.cumsum(legs_m)])
        self.route_m = float(self.leg_start_m[-1])
        self.time_limit_s = TIME_LIMIT_FACTOR * expected_duration_s(
            wp[:, :2], flown.mission.airspeed_mps, flown.sim.wind_mps, flown.sim.wind_from_deg
        )
        self.progress = progress
        self.next_progress_wall_s = wall0_s
        self.end: FlightEnd | None = None
        self.reason = ""
        self.warnings: list[str] = []
        self.samples: list[tuple[float, ...]] = []
        self.events: list[Event] = []
        self.handed = 0  # samples handed to the log so far
        self.pacer = None if math.isinf(realtime_factor) else Pacer(realtime_factor)
        self.batch = (
            LOG_BATCH
            if self.pacer is None
            else paced_batch(self.log_rate_hz, realtime_factor, LOG_BATCH)
        )
        self.stall_since_s: float | None = None
        self.s = sim.state()  # the state of the last guidance update (or of the end)

    def run(self, log: _LogOnceChecked) -> float:
        """Fly until the flight ends, handing ``log`` full batches; the end time, seconds.
        The last batch is left in ``samples`` and ``events``."""
        # bound once: the loop turns at the guidance rate
        sim_run, guide, ap = self.sim.run, self._guide, self.ap
        per_guidance, rate_hz, log_rate_hz = self.steps_per_guidance, self.rate_hz, self.log_rate_hz
        step = next_guidance = next_log = log_k = 0
        guided_step = -1  # the step of the last guidance update, whose state ``self.s`` holds
        while True:
            if step == next_guidance:
                guided_step = step
                if guide(step):
                    break
                next_guidance += per_guidance
            if step == next_log:
                if step == guided_step:  # the update has just read the state (and judged it)
                    self.samples.append(sample_row(step / rate_hz, self.s, ap.throttle, ap.leg))
                elif self._sample_between(step):
                    break
                log_k += 1
                next_log = round(log_k * rate_hz / log_rate_hz)
                ready = hand_over(self.handed, len(self.samples), self.batch, LOG_BATCH)
                if ready:
                    self._hand_over(log, ready)
            n = (next_guidance if next_guidance < next_log else next_log) - step
            sim_run(n)
            step += n
        # the last sample is where the flight ended
        t_end_s = step / self.rate_hz
        self.samples.append(sample_row(t_end_s, self.s, self.ap.throttle, self.ap.leg))
        return t_end_s

    def _hand_over(self, log: _LogOnceChecked, n: int) -> None:
        """The first ``n`` samples (and the events so far) to ``log``, once they are due."""
        if self.pacer is not None:
            self.pacer.wait_for(self.samples[n - 1][0])
        batch, self.samples = self.samples[:n], self.samples[n:]
        log.write(batch, self.events)
        self.events = []
        self.handed += n

    def _lost_control(self, s: AircraftState, t_s: float) -> bool:
        why, self.stall_since_s = loss_of_control(s, t_s, self.limits, self.stall_since_s)
        if why is None:
            return False
        self.end, self.reason = FlightEnd.LOSS_OF_CONTROL, why
        self.events.append((t_s, EventLevel.ERROR, f"loss of control: {why}"))
        return True

    def _hit_terrain(self, s: AircraftState, x_m: float, y_m: float, t_s: float) -> bool:
        """At or under the terrain (JSBSim's own ground is the sea level): the flight ends."""
        ground_m = self.terrain.height_at_m(x_m, y_m)  # type: ignore[union-attr]
        if not s.alt_m <= ground_m:  # also where the DEM has no data
            return False
        why = f"hit the terrain (altitude {s.alt_m:.1f} m, ground {ground_m:.1f} m)"
        self.end, self.reason = FlightEnd.LOSS_OF_CONTROL, why
        self.events.append((t_s, EventLevel.ERROR, f"loss of control: {why}"))
        return True

    def _along_route_m(self) -> float:
        done_m = self.leg_start_m[self.ap.leg] + max(0.0, self.ap.along_track_m)
        return min(float(done_m), self.route_m)

    def _guide(self, step: int) -> bool:
        """One guidance update at ``step``: True if the flight ends there."""
        s = self.s = _new_tuple(AircraftState, self.sim.state_values())
        t_s = step / self.rate_hz
        if self._lost_control(s, t_s):
            return True
        ap = self.ap
        nav = self.frame.nav_state(s)
        commands = ap.update(nav, self.guidance_dt_s)
        if s.alt_m <= self.terrain_top_m and self._hit_terrain(s, nav.x_m, nav.y_m, t_s):
            return True
        if ap.waypoint_reached and self._reached(ap, nav.x_m, nav.y_m, t_s):
            return True
        if t_s >= self.time_limit_s:
            self.end = FlightEnd.TIME_LIMIT
            self.reason = (
                f"time limit {self.time_limit_s:.0f} s ({TIME_LIMIT_FACTOR:g} times the expected "
                f"duration in this wind): the goal was not reached "
                f"({self._along_route_m() / 1000:.2f} of {self.route_m / 1000:.2f} km along "
                "the route)"
            )
            self.warnings.append(f"flight unfinished: {self.reason}")
            return True
        self.sim.command(*commands)
        if self.progress is not None:
            now = time.perf_counter()
            if now >= self.next_progress_wall_s:
                self.next_progress_wall_s = now + PROGRESS_EVERY_S
                self.progress(self._along_route_m() / self.route_m)
        return False

    def _reached(self, ap: Autopilot, x_m: float, y_m: float, t_s: float) -> bool:
        """The update at ``t_s``, at (x_m, y_m), reached a waypoint: its event; True if the
        route ends there (the route is only ever done on such an update)."""
        self.events.append((t_s, EventLevel.INFO, f"waypoint {ap.reached_waypoint} reached"))
        if ap.route_done:
            gap_m = math.hypot(x_m - self.goal_xy[0], y_m - self.goal_xy[1])
            if gap_m <= self.goal_radius_m:
                self.end = FlightEnd.GOAL_REACHED
                self.reason = f"passed the goal (waypoint {self.goal})"
            else:
                self.end = FlightEnd.GOAL_MISSED
                self.reason = (
                    f"passed the end of the route {gap_m:,.0f} m from the goal (the goal radius"
                    f" is {self.goal_radius_m:,.0f} m)"
                )
                self.warnings.append(f"goal missed: {self.reason}")
            return True
        return False

    def _sample_between(self, step: int) -> bool:
        """A log sample at ``step``, between guidance updates: True if the flight ends there.
        The checker will see it, so it is held to the same limits (else a log rate above the
        guidance rate could log an upset the flight never noticed)."""
        t_s = step / self.rate_hz
        s = self.sim.state()
        if self._lost_control(s, t_s):
            self.s = s
            return True
        self.samples.append(sample_row(t_s, s, self.ap.throttle, self.ap.leg))
        return False


class _LogOnceChecked:
    """The flight's log, opened once the envelope check's verdict is in (:class:`EnvelopeCheck`:
    its turns fly beside the flight's start): an aircraft they refuse is refused with nothing
    written. Batches handed over before then wait here; the end of the flight, or its
    interruption, waits for the verdict."""

    def __init__(self, check: EnvelopeCheck, open_checked: Callable[[], LogSession | ChildLog]):
        self._check = check
        self._open_checked = open_checked
        self._log: LogSession | ChildLog | None = None
        self._refused: Exception | None = None  # why the log could not be opened, once known
        self._samples: list[tuple[float, ...]] = []
        self._events: list[Event] = []

    def _opened(self) -> LogSession | ChildLog:
        if self._refused is not None:  # tried once: a second try could open (a freed port)
            raise self._refused  # a log for a flight that has failed
        if self._log is None:
            try:
                self._log = self._open_checked()
            except Exception as e:
                self._refused = e
                raise
            self._log.write(self._samples, self._events)
        return self._log

    def write(self, samples: list[tuple[float, ...]], events: list[Event]) -> None:
        """Log a batch (the lists are emptied once it is taken), or keep it until the verdict."""
        if self._log is None and not self._check.done():
            self._samples.extend(samples)
            self._events.extend(events)
            samples.clear()
            events.clear()
            return
        self._opened().write(samples, events)

    def finish(self, t_end_s: float, level: EventLevel, outcome: str) -> tuple[float, float, float]:
        return self._opened().finish(t_end_s, level, outcome)

    def abort(self, exc: BaseException) -> None:
        """Close the log early, what was flown in it; none if the check refused the aircraft."""
        try:
            log = self._opened()
        except Exception:  # refused, or the log could not be opened: nothing to close
            return
        log.abort(exc)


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
    log_in_child: bool = LOG_IN_CHILD,
    live: LiveAddress | HubLink | None = None,
    on_live: Callable[[str], Any] | None = None,
    realtime_factor: float | None = None,
) -> FlightOutcome:
    """Fly ``waypoints_m`` (local, start first: n x 3 as x_m, y_m, alt_m above mean sea level,
    or n x 2 at ``mission.altitude_m``) in JSBSim and log to ``out_path``. The altitude is
    flown linear between waypoints.

    ``aircraft_model`` overrides ``scenario.aircraft.model``; ``wind`` = (speed_mps,
    from_deg) overrides the scenario's; ``seed`` its turbulence seed; ``aircraft_dir`` is
    the resolved folder of the scenario's own aircraft. ``progress(fraction)`` is called a few
    times per second of wall time. Loss of control and the time limit are outcomes, not
    errors; bad input (an aircraft JSBSim cannot load, a degenerate route, a bad override)
    raises :class:`FlightError`. The log's ``/scenario`` and ``FlightOutcome.scenario`` are the
    scenario flown, overrides applied (:func:`effective_scenario`).

    ``log_in_child``: write the log in a forked process beside the flight (the default where
    that gives a second core); a campaign running one flight per core passes False.

    ``live``: serve the flight there as it is flown (:mod:`flightsim.live`), or feed it to a
    sweep's live view (:class:`flightsim.live_hub.HubLink`); ``on_live(url)`` is called once
    it is served. ``realtime_factor``: simulated seconds per wall second
    (:mod:`flightsim.pacing`; ``math.inf``: as fast as it flies); by default 1 with ``live``,
    unpaced without. The log is the same at any pace, live or not.
    """
    wall0 = time.perf_counter()
    try:
        # before JSBSim loads: a bad route fails at once
        wp = check_waypoints(with_altitudes(waypoints_m, scenario.mission.altitude_m))
    except ValueError as e:
        raise FlightError(f"route: {e}") from None
    wp_msl = waypoints_msl(scenario, wp)  # wp as the route file has it ("agl": above the ground)
    out_of_range = height_range_problem(scenario.radio, wp_msl[:, 2], "waypoint")
    if out_of_range:  # the link budget along it would be a formula outside its validity
        raise FlightError(f"route: {out_of_range}, which the scenario's radio uses")
    flown = effective_scenario(scenario, aircraft_model=aircraft_model, wind=wind, seed=seed)
    # before the envelope check, which would blame the aircraft
    no_headway = headway_problem(flown.mission.airspeed_mps, flown.sim.wind_mps)
    if no_headway:
        raise FlightError(f"wind: {no_headway}")
    check = begin_envelope_check(flown, None, aircraft_dir, float(wp_msl[0, 2]))
    envelope = check.envelope
    if not envelope.flyable:
        raise EnvelopeError(f"aircraft {flown.aircraft.model!r}: {check.result().reason}")
    sim_cfg = flown.sim
    duration_s = expected_duration_s(
        wp[:, :2], flown.mission.airspeed_mps, sim_cfg.wind_mps, sim_cfg.wind_from_deg
    )
    short_of_fuel = envelope.fuel_shortfall(duration_s)
    if short_of_fuel:  # a route longer than the fuel is refused, not flown into the ground
        # but the turns, if they refuse it too, say so first (as check_envelope does)
        turns = check.result()
        why = short_of_fuel if turns.flyable else turns.reason
        raise EnvelopeError(f"aircraft {flown.aircraft.model!r}: {why}")
    gains = envelope.gains()
    limits = ControlLimits.for_flight(gains, flown)
    # above MSL, and over the ground with "agl" the terrain-following demand between them
    wp_flown, profile, steep = follow_terrain(
        flown, wp, gains.tecs.max_climb_mps, gains.tecs.max_sink_mps
    )
    # a model of its own: JSBSim's restart does not reset everything (a turboprop's spool), and
    # a flight must not depend on what the check flew before it (the pogo-jsbsim, started
    # again after the check's idle probe, sank 97 m below the route at once)
    sim, ap = _start(
        flown, wp_flown, envelope, gains,
        Simulator(flown.aircraft.model, flown.sim.rate_hz, aircraft_dir), profile,
    )  # fmt: skip
    if realtime_factor is None:
        realtime_factor = 1.0 if live is not None else math.inf
    if not realtime_factor > 0.0:  # also NaN
        raise FlightError(f"realtime factor must be a number > 0, got {realtime_factor}")
    flight = _Flight(flown, wp_flown, sim, ap, limits, progress, wall0, realtime_factor)
    flight.warnings.extend(w.text for w in steep)

    def open_checked() -> LogSession | ChildLog:
        checked = check.result()  # the turns' verdict (flown beside the flight's start)
        if not checked.flyable:
            raise EnvelopeError(f"aircraft {flown.aircraft.model!r}: {checked.reason}")
        in_child = log_in_child
        if live is not None and live.starts_server:
            from .live import runtime_here

            # the server (and the SDK's threads, which outlive it) in a child that ends with
            # the flight, wherever there is fork and they do not run here already: a paced
            # flight has the time to share a core
            in_child = CAN_FORK and not runtime_here()
        opened = open_log(out_path, flown, wp, in_child=in_child, live=live)
        if on_live is not None and opened.live_url is not None:
            on_live(opened.live_url)
        return opened

    log = _LogOnceChecked(check, open_checked)
    try:
        t_end_s = flight.run(log)
        log.write(flight.samples, flight.events)
        end = flight.end
        assert end is not None  # run() returns only once the flight has ended
        distance_m, max_buffer_mb, dropped_mb = log.finish(
            t_end_s, END_LEVEL[end], f"{end.value}: {flight.reason}"
        )
    except BaseException as e:
        # keep what was flown: the pending samples go in before the log is closed early
        with contextlib.suppress(Exception):
            log.write(flight.samples, flight.events)
        log.abort(e)
        raise
    if progress is not None:
        progress(1.0)
    return FlightOutcome(
        end=end,
        reason=flight.reason,
        duration_s=float(t_end_s),
        distance_m=distance_m,
        max_buffer_mb=max_buffer_mb,
        wall_time_s=time.perf_counter() - wall0,
        dropped_mb=dropped_mb,
        warnings=tuple(flight.warnings),
        scenario=flown,
    )
