"""The pre-flight envelope check: can this JSBSim model fly the mission at all?

Refused, with the reason in one line: a model JSBSim cannot load or start, something that is
not an aircraft (no wing to speak of), an aircraft without an engine (a glider: fitl flies
powered aircraft), an engine that gives no thrust, and an aircraft that cannot hold the
mission airspeed level at the mission altitude with its own autopilot (out of throttle, near
the stall, or unable to climb), nor turn at the bank limit without stalling, nor follow the
route's sharpest turns (off the last leg after them, or banking far past the limit on the way).
JSBSim's own trim fails for many shipped models that fly well, so the check does not trust it
alone: it flies the aircraft straight and level for :data:`HOLD_S` seconds in the scenario's
wind, reads the trim (and how fast each tank drains) off the last :data:`SETTLE_S` of it, then
from there flies the :data:`TURNS` at ``aircraft.max_turn_deg`` and ``min_leg_m`` apart upwind
and measures the engines' thrust at full and at idle throttle (:data:`PROBE_S` each, the
autopilot flying): the two in parallel where the platform forks (:func:`begin_envelope_check`).

The outcome is a value (:class:`Envelope`), never an exception: a sweep asks about every
aircraft before it flies any, and :func:`flightsim.fly` refuses what it says is not flyable.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import signal
from collections.abc import Callable
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from scenarios.model import Scenario

from .autopilot import AircraftFigures, Autopilot, AutopilotGains, Trim
from .errors import FlightError
from .guidance import fly_by_distance_m
from .limits import ControlLimits, loss_of_control
from .navframe import LocalLinearization
from .processes import STOP_SIGNALS, detach_stdio, held_signals, release_signals
from .sim import AircraftState, Airframe, Environment, InitialState, Simulator

SPOOL_S = 1.0  # seconds an engine gets to run up before it is taken to give no thrust
PROBE_S = 4.0  # seconds at full, then at idle throttle, for each to reach its thrust
HOLD_S = 20.0  # seconds of level flight at the mission airspeed and altitude
SETTLE_S = 5.0  # the last seconds of the hold: the trim is their average
# then the route's sharpest turns: aircraft.max_turn_deg each, aircraft.min_leg_m apart (the
# planner's limits), two one way and two back (a bend taken in two turns, and a reversal), flown
# upwind in the scenario's wind (the turns come quickest over the ground there: downwind the
# Short_S23 at 40 m/s in a 10 m/s wind passed them and flown ran 230 m off powerline, and the
# DHC6 at 45 m/s stalled in them but flies powerline clean in that wind) ...
TURNS = (1, 1, -1, -1)
TURN_S = 15.0  # ... after the last of which the aircraft is on the last leg:
TURN_CROSSTRACK_M = 60.0  # this close to it
TURN_HEADING_DEG = 20.0  # and heading along it this well
# nor banking further than this past aircraft.max_bank_deg on the way: an aircraft whose roll
# the autopilot cannot stop there (the Short_S23 at 40 m/s: 45 degrees; every model that flies
# powerline clean stays within 7) swings through the route's turns and ends 300 m off it
BANK_OVERSHOOT_DEG = 10.0
MIN_TURN_LEG_M = 50.0  # the legs between the turns where min_leg_m is shorter (or 0)
# the CL_MAX estimate is crude (it puts the c172x's stall at 27 m/s; its POH says 24): refuse only
# a turn it says must stall, and let the hold and the turn flown below decide the rest (the c172x
# flies SPEC.md's example mission, 30 m/s with a 30-degree bank, clean)
TURN_STALL_MARGIN = 1.0
SPEED_TOL_MPS = 2.5  # airspeed held within this of the mission's at the end of the hold
ALTITUDE_TOL_M = 10.0  # and the altitude within this
FULL_THROTTLE = 0.97  # a trim at or above this leaves nothing for a climb or a turn
MIN_CLIMB_MPS = 0.5  # a climb rate the excess thrust must at least allow
MAX_WING_LOADING_NPM2 = 10_000.0  # heavier per wing area than any fixed-wing (a B747: ~7,500)
MIN_WING_AREA_M2 = 0.1
# the hold's guess at level-flight thrust where JSBSim's trim failed: the drag of a light
# aircraft's cruise, W / (L/D) (Raymer, "Aircraft Design", fig. 3.6: L/D 10-15 for props); the
# thrust of an untrimmed start is a transient (a spooling turboprop's, the pc7's at 45 m/s, is
# a third of its level thrust, and TECS scaled from it climbed at 0.5 m/s)
GUESS_L_OVER_D = 10.0
CL_MAX = 1.5  # a clean wing's maximum lift coefficient (Raymer, "Aircraft Design", sec. 12.4)
ALPHA_MARGIN_DEG = 3.0  # a trim this close to the stall angle of attack is too slow
HOLD_ROUTE_M = 100_000.0  # the last leg of the hold (it never reaches its end)
# a route is refused that would use more than this of the time until a tank the engines draw
# from runs dry (an operator lands with fuel left: the usual UAV planning reserve is 20-30 %;
# the climbs and turns burn more than the level hold the endurance is measured in)
FUEL_USE_FRACTION = 0.8
FUEL_DRAIN_KGPS = 1e-6  # a tank draining slower than this is not feeding an engine
# below this JSBSim rate a refusal says the rate may be the cause (the models are written for
# 120 Hz, JSBSim's default; the c172x at 5 Hz rolled to 61 degrees in the hold)
SOUND_RATE_HZ = 50.0


@dataclass(frozen=True)
class Envelope:
    """The outcome of :func:`check_envelope`: ``flyable``, and if not, ``reason`` (one line,
    without the model's name). The trim figures are those of the level hold (NaN where the check
    stopped before it): throttle, pitch and angle of attack, elevator, the climb and sink rates
    the autopilot may use (a margin inside what the thrust allows), and the estimated clean
    stall speed, ``sqrt(2 W / (rho S CL_max))``. ``endurance_s``: how long until the first
    of the tanks the hold drew fuel from (``endurance_tank``) runs dry at the hold's rate
    (inf where no tank drains)."""

    model: str
    airspeed_mps: float
    altitude_m: float
    flyable: bool
    reason: str = ""
    trim_throttle: float = math.nan
    trim_pitch_deg: float = math.nan
    trim_alpha_deg: float = math.nan
    trim_elevator: float = math.nan
    max_climb_mps: float = math.nan
    max_sink_mps: float = math.nan
    stall_speed_mps: float = math.nan
    figures: AircraftFigures | None = None
    jsbsim_trimmed: bool = False
    endurance_s: float = math.inf
    endurance_tank: int = -1

    def __post_init__(self) -> None:
        if self.flyable == bool(self.reason):
            raise ValueError("an envelope has a reason exactly when it is not flyable")

    def gains(self) -> AutopilotGains:
        """The autopilot's gains for this aircraft at this airspeed (flyable envelopes only)."""
        if self.figures is None:
            raise FlightError(f"aircraft {self.model!r}: {self.reason}")
        return AutopilotGains.for_aircraft(self.figures, self.stall_speed_mps)

    def fuel_shortfall(self, duration_s: float) -> str:
        """Why a flight of about ``duration_s`` seconds is refused for its fuel, or ""."""
        if duration_s <= FUEL_USE_FRACTION * self.endurance_s:
            return ""
        return (
            f"not enough fuel: its tank {self.endurance_tank} runs dry after about"
            f" {self.endurance_s:.0f} s at {self.airspeed_mps:g} m/s, and the route takes about"
            f" {duration_s:.0f} s (at most {FUEL_USE_FRACTION:.0%} of the fuel is planned)"
        )

    def trim(self) -> Trim:
        """The hold's trim, for a start JSBSim could not trim."""
        return Trim(
            elevator=self.trim_elevator,
            throttle=self.trim_throttle,
            pitch_rad=math.radians(self.trim_pitch_deg),
        )


def stall_speed_mps(airframe: Airframe) -> float:
    """Clean stall speed, m/s: lift = weight at CL_max, ``V_s = sqrt(2 W / (rho S CL_max))``."""
    return math.sqrt(2.0 * airframe.weight_n / (airframe.rho_kgm3 * airframe.wing_area_m2 * CL_MAX))


def _not_an_aircraft(a: Airframe) -> str:
    figures = (a.weight_n, a.wing_area_m2, a.span_m, a.chord_m, a.ixx_kgm2, a.iyy_kgm2, a.izz_kgm2)
    if not all(math.isfinite(f) and f > 0 for f in figures):
        return "not an aircraft: its model gives no weight, wing or inertia figures"
    if a.wing_area_m2 < MIN_WING_AREA_M2:
        return f"not an aircraft: no wing (area {a.wing_area_m2:.2g} m²)"
    loading = a.weight_n / a.wing_area_m2
    if loading > MAX_WING_LOADING_NPM2:
        return (
            f"not an aircraft: wing loading {loading:,.0f} N/m² (no fixed-wing carries more than"
            f" {MAX_WING_LOADING_NPM2:,.0f})"
        )
    if a.engines == 0:
        return "has no engine: fitl flies powered aircraft"
    return ""


def check_envelope(
    scenario: Scenario,
    aircraft_model: str | None = None,
    aircraft_dir: Path | None = None,
    *,
    altitude_m: float | None = None,
) -> Envelope:
    """Whether ``aircraft_model`` (default: the scenario's) can fly ``scenario``'s mission: hold
    ``mission.airspeed_mps`` level at ``altitude_m`` (default ``mission.altitude_m``), turn and
    climb. ``aircraft_dir``: the scenario's own aircraft folder, as :func:`flightsim.fly` takes
    it."""
    return begin_envelope_check(scenario, aircraft_model, aircraft_dir, altitude_m).result()


class EnvelopeCheck:
    """An envelope check under way (:func:`begin_envelope_check`): ``envelope`` as far as it is
    known (the turns, where they still fly, taken to pass), :meth:`result` the final one."""

    def __init__(
        self,
        envelope: Envelope,
        settle: Callable[[], Envelope] | None = None,
        turns: _TurnTest | None = None,
    ) -> None:
        self.envelope = envelope
        self._settle = settle
        self._turns = turns
        self._result: Envelope | None = None if settle is not None else envelope

    def done(self) -> bool:
        """True if :meth:`result` would not wait."""
        return self._result is not None or self._turns is None or self._turns.answered()

    def result(self) -> Envelope:
        """The final envelope, once the turns are flown (waiting for them if they still fly)."""
        if self._result is None:
            assert self._settle is not None
            self._result = self._settle()
        return self._result


def begin_envelope_check(
    scenario: Scenario,
    aircraft_model: str | None,
    aircraft_dir: Path | None,
    altitude_m: float | None,
) -> EnvelopeCheck:
    """:func:`check_envelope` begun.

    Where the platform forks, the turns fly in a forked child from the hold's end, while this
    process measures the thrust from there too and :func:`flightsim.fly` starts the flight:
    the turns are refusal-only, and the flight needs the thrust (its gains), not their verdict
    until it writes its log. The child flies the very model the hold left, so its verdict is
    the one flown in this process. Without fork the turns are flown here after the hold, and the
    thrust measured after them."""
    loaded, check = _checked(scenario, aircraft_model, aircraft_dir, altitude_m)
    rate_hz = scenario.sim.rate_hz
    if not loaded or rate_hz >= SOUND_RATE_HZ:
        return check

    def with_rate_hint(envelope: Envelope) -> Envelope:
        if envelope.flyable:
            return envelope
        # the aircraft is blamed, but its model may only be integrated too coarsely
        return replace(
            envelope,
            reason=f"{envelope.reason} (at sim.rate_hz = {rate_hz:g} Hz: JSBSim's aircraft are"
            f" integrated at {SOUND_RATE_HZ:g}-120 Hz, and may not fly below that)",
        )

    return EnvelopeCheck(
        with_rate_hint(check.envelope), lambda: with_rate_hint(check.result()), check._turns
    )


def _checked(
    scenario: Scenario,
    aircraft_model: str | None,
    aircraft_dir: Path | None,
    altitude_m: float | None,
) -> tuple[bool, EnvelopeCheck]:
    """(whether JSBSim loaded the model, the check begun)."""
    model = aircraft_model or scenario.aircraft.model
    v = scenario.mission.airspeed_mps
    h = scenario.mission.altitude_m if altitude_m is None else altitude_m
    refused = Envelope(model, v, h, flyable=False, reason="?")

    def final(envelope: Envelope, sim: Simulator | None) -> tuple[bool, EnvelopeCheck]:
        return sim is not None, EnvelopeCheck(envelope)

    try:
        sim = Simulator(model, scenario.sim.rate_hz, aircraft_dir)
    except FlightError as e:
        return final(replace(refused, reason=_one_line(str(e), model)), None)
    try:
        lon0, lat0 = scenario.origin
        wind = Environment(scenario.sim.wind_mps, scenario.sim.wind_from_deg)
        upwind_deg = wind.wind_from_deg % 360.0 if wind.wind_mps > 0 else 0.0
        start = InitialState(lat0, lon0, h, v, upwind_deg)
        sim.start(start, wind)
        airframe = sim.airframe()
        why = _not_an_aircraft(airframe)
        if why:
            return final(replace(refused, reason=why), sim)
        bank_deg = scenario.aircraft.max_bank_deg
        turn_stall_mps = (
            TURN_STALL_MARGIN
            * stall_speed_mps(airframe)
            / math.sqrt(math.cos(math.radians(bank_deg)))
        )
        if v < turn_stall_mps:
            return final(replace(
                refused,
                reason=f"too slow at {v:g} m/s: a {bank_deg:g}-degree banked turn needs at least"
                f" {turn_stall_mps:.0f} m/s (estimated stall {stall_speed_mps(airframe):.0f} m/s)",
            ), sim)  # fmt: skip
        aileron, elevator, rudder, throttle = sim.controls()
        trim = Trim(aileron, elevator, rudder, throttle, sim.state().pitch_rad)
        thrust_n = sim.thrust_n()
        if thrust_n <= 0.0:  # an untrimmed start: an engine may take a moment to turn
            sim.run(round(SPOOL_S * sim.rate_hz))
            thrust_n = sim.thrust_n()
        if not math.isfinite(thrust_n):
            why = "its engine's thrust is not a number in JSBSim"
            return final(replace(refused, reason=why), sim)
        if thrust_n <= 0.0:
            no_thrust = (
                f"its engine gives no thrust at {v:g} m/s in JSBSim (it does not run, or its"
                " propeller is past its speed)"
            )
            return final(replace(refused, reason=no_thrust), sim)
        check = _Check(sim, scenario, model, airframe, thrust_n, start, trim, wind)
        hold = check.hold()
        if isinstance(hold, str):
            lost = _refuse(model, v, h, f"cannot hold {v:g} m/s level at {h:g} m: {hold}")
            return final(lost, sim)
        turns = _TurnTest(check)  # forked from here, or flown here now
        probes = check.probes()
    except FlightError as e:  # e.g. an aircraft whose systems need FlightGear's properties
        return final(replace(refused, reason=_one_line(str(e), model)), sim)

    def settle() -> Envelope:
        flown = turns.result()
        if isinstance(flown, str):
            return replace(refused, reason=flown)
        return check.judge(hold, flown, probes)

    if not turns.forked:
        return final(settle(), sim)
    return True, EnvelopeCheck(check.judge(hold, None, probes), settle, turns)


def _one_line(message: str, model: str) -> str:
    """A FlightError's message as a reason: JSBSim's own text can run over lines."""
    return " ".join(message.removeprefix(f"aircraft {model!r}: ").split())


@dataclass(frozen=True)
class _Hold:
    """What the level hold measured: the means of its last SETTLE_S (airspeed, altitude,
    throttle, pitch, angle of attack, elevator, thrust) and each tank's fuel and drain rate."""

    means: tuple[float, ...]
    fuel_kg: tuple[float, ...]
    drain_kgps: tuple[float, ...]


@dataclass(frozen=True)
class _Turns:
    """How the turns ended: a loss of control in them (its reason), or the ground track's
    direction (vx, vy), the active leg, the cross-track error and the updates they took;
    and the steepest bank in them, degrees."""

    lost: str | None
    end: tuple[float, float, int, float, int] | None
    peak_bank_deg: float


@dataclass(frozen=True)
class _Probes:
    """The engines' thrust at full and at idle throttle, newtons, or a loss of control."""

    lost: str | None
    full_n: float = math.nan
    idle_n: float = math.nan


class _Check:
    """One envelope check's flight plan: the hold, the turns and the thrust probes, each from a
    known update ``k`` of a JSBSim model flown by the check's own autopilot."""

    def __init__(
        self,
        sim: Simulator,
        scenario: Scenario,
        model: str,
        airframe: Airframe,
        thrust_n: float,
        start: InitialState,
        trim: Trim,
        wind: Environment,
    ) -> None:
        self.sim = sim
        self.scenario = scenario
        self.model = model
        self.start = start
        self.wind = wind
        v = start.airspeed_mps
        self.stall_mps = stall_speed_mps(airframe)
        # the thrust at full and idle is not known yet: in proportion to the throttle, until
        # the probes measure it
        level_n = thrust_n if sim.trimmed else airframe.weight_n / GUESS_L_OVER_D
        full_n = level_n / max(trim.throttle, 0.2)
        self.figures = AircraftFigures(airframe, v, full_n, 0.0, level_n)
        self.gains = gains = AutopilotGains.for_aircraft(self.figures, self.stall_mps)
        turn = math.radians(scenario.aircraft.max_turn_deg)
        bank = math.radians(scenario.aircraft.max_bank_deg)
        # upwind; a wind of half the airspeed or more gets no longer to make the turns (a wind
        # at the airspeed would never reach them)
        gs = max(v - wind.wind_mps, 0.5 * v)
        # the first turn starts HOLD_S into the hold (the sequencer's switch distance before it)
        lead_m = fly_by_distance_m(turn, gs, bank) + gains.turn_lead_s * gs * turn / math.pi
        self.leg_m = leg_m = max(scenario.aircraft.min_leg_m, MIN_TURN_LEG_M)
        self.frame = LocalLinearization(scenario.origin)
        # an untrimmed start may be off its heading already: the hold flies on along its track
        x0, y0, vx, vy = self.frame.nav(sim.state())
        track = math.atan2(vx, vy)  # compass, from north
        legs = (v * HOLD_S + lead_m, *[leg_m] * (len(TURNS) - 1), HOLD_ROUTE_M)
        self.headings = np.cumsum((track, *(side * turn for side in TURNS)))
        points = [(x0, y0)]
        for length, heading in zip(legs, self.headings, strict=True):
            points.append((points[-1][0] + length * math.sin(heading),
                           points[-1][1] + length * math.cos(heading)))  # fmt: skip
        self.route = np.array([[x, y, start.alt_m] for x, y in points])
        self.ap = Autopilot(gains, self.route, v, scenario.aircraft.max_bank_deg, trim)
        self.limits = ControlLimits.for_flight(gains, scenario)
        self.per_update = max(1, round(sim.rate_hz / gains.guidance_hz))
        self.dt_s = dt_s = self.per_update / sim.rate_hz
        self.n_hold = round(HOLD_S / dt_s)
        # the turns are judged TURN_S after the time they take at ``gs``, or, where the wind is
        # so strong that the aircraft is not on the last leg by then (a 25 m/s wind slows a
        # 40 m/s c172x to 15 m/s upwind), TURN_S after it gets there; never later than at a
        # quarter of the airspeed twice over
        self.n_turned = self.n_hold + round(((len(TURNS) - 1) * leg_m / gs + TURN_S) / dt_s)
        slowest_mps = max(v - wind.wind_mps, 0.25 * v)
        self.n_latest = self.n_hold + round(
            (2 * (len(TURNS) - 1) * leg_m / slowest_mps + TURN_S) / dt_s
        )
        self.n_after = round(TURN_S / dt_s)
        self.n_probe = round(PROBE_S / dt_s)
        self.n_settle = round(SETTLE_S / dt_s)
        self.stall_since_s: float | None = None  # of the last update flown

    def _state(self, k: int) -> tuple[AircraftState, str | None]:
        """The state at update ``k``, and why it is out of control (None if it is not)."""
        s = self.sim.state()
        why, self.stall_since_s = loss_of_control(s, k * self.dt_s, self.limits,
                                                  self.stall_since_s)  # fmt: skip
        return s, why

    def _fly(self, s: AircraftState, throttle: float | None = None) -> None:
        """The autopilot's update from ``s`` (its throttle, or ``throttle``), then JSBSim on to
        the next update."""
        aileron, elevator, rudder, ap_throttle = self.ap.update(self.frame.nav_state(s), self.dt_s)
        self.sim.command(aileron, elevator, rudder, ap_throttle if throttle is None else throttle)
        self.sim.run(self.per_update)

    def hold(self) -> _Hold | str:
        """Straight and level for HOLD_S seconds from the start (updates 0 to n_hold - 1): what
        its last SETTLE_S measured, or why it lost control."""
        sim, n_hold, n_settle = self.sim, self.n_hold, self.n_settle
        rows = []
        fuel_kg: tuple[float, ...] = ()
        for k in range(n_hold):
            s, why = self._state(k)
            if why is not None:
                return why
            aileron, elevator, rudder, throttle = self.ap.update(self.frame.nav_state(s),
                                                                 self.dt_s)  # fmt: skip
            sim.command(aileron, elevator, rudder, throttle)
            if k == n_hold - n_settle:
                fuel_kg = sim.fuel_kg()
            if k >= n_hold - n_settle:
                rows.append((s.airspeed_mps, s.alt_m, throttle, s.pitch_rad, s.alpha_rad,
                             elevator, sim.thrust_n()))  # fmt: skip
            sim.run(self.per_update)
        now_kg = sim.fuel_kg()
        drain = tuple((a - b) / (n_settle * self.dt_s) for a, b in zip(fuel_kg, now_kg,
                                                                      strict=True))  # fmt: skip
        return _Hold(tuple(np.mean(np.array(rows), axis=0).tolist()), now_kg, drain)

    def turns(self) -> _Turns:
        """From the hold's end (update n_hold): the TURNS, until n_turned updates (later where
        the wind holds the aircraft back from the last leg)."""
        n_hold, n_turned, n_latest = self.n_hold, self.n_turned, self.n_latest
        last_leg_k: int | None = None
        peak_bank_deg = 0.0
        k = n_hold
        while True:
            s, why = self._state(k)
            if why is not None:
                return _Turns(why, None, peak_bank_deg)
            if k == n_turned and last_leg_k is None and k < n_latest:
                n_turned += 1  # not on the last leg yet: the wind holds it back
            elif k == n_turned:
                _, _, vx, vy = self.frame.nav(s)
                end = (vx, vy, self.ap.leg, self.ap.crosstrack_m, k - n_hold)
                return _Turns(None, end, peak_bank_deg)
            self._fly(s)
            if last_leg_k is None and self.ap.leg >= len(TURNS):
                last_leg_k = k
                n_turned = max(n_turned, k + self.n_after)
            peak_bank_deg = max(peak_bank_deg, abs(math.degrees(s.roll_rad)))
            k += 1

    def probes(self) -> _Probes:
        """From the hold's end (update n_hold): PROBE_S at full throttle, then PROBE_S at idle,
        the autopilot on the surfaces; the thrust at the end of each."""
        n_hold, n_probe = self.n_hold, self.n_probe
        full_n = math.nan
        for j in range(2 * n_probe):
            s, why = self._state(n_hold + j)
            if why is not None:
                return _Probes(why)
            if j == n_probe:
                full_n = self.sim.thrust_n()
            self._fly(s, 1.0 if j < n_probe else 0.0)
        _, why = self._state(n_hold + 2 * n_probe)
        if why is not None:
            return _Probes(why)
        return _Probes(None, full_n, self.sim.thrust_n())

    def judge(self, hold: _Hold, turns: _Turns | None, probes: _Probes) -> Envelope:
        """The envelope from what the hold, the turns (None: not known yet, taken to pass) and
        the probes found, refusals in the order they come in flight."""
        model, v, h = self.model, self.start.airspeed_mps, self.start.alt_m
        if turns is not None and turns.lost is not None:
            return _refuse(model, v, h, f"cannot hold {v:g} m/s in the route's turns: {turns.lost}")
        if probes.lost is not None:
            return _refuse(model, v, h, f"cannot hold {v:g} m/s at full or idle throttle:"
                           f" {probes.lost}")  # fmt: skip
        speed, alt, thr, pitch, alpha, elev, thrust_level_n = hold.means
        held = f"cannot hold {v:g} m/s level at {h:g} m"
        if abs(speed - v) > SPEED_TOL_MPS or abs(alt - h) > ALTITUDE_TOL_M:
            return _refuse(model, v, h, f"{held}: it settles at {speed:.1f} m/s, {alt - h:+.0f} m"
                           f" off the altitude, throttle {thr:.2f}")  # fmt: skip
        if thr >= FULL_THROTTLE:
            return _refuse(model, v, h, f"{held}: it needs full throttle (too slow or too high"
                           " for it)")  # fmt: skip
        alpha_deg = math.degrees(alpha)
        if alpha_deg > self.gains.alpha_stall_deg - ALPHA_MARGIN_DEG:
            return _refuse(model, v, h, f"{held}: angle of attack {alpha_deg:.0f} deg, near the"
                           " stall")  # fmt: skip
        if turns is not None:
            why = self._turns_refused(turns)
            if why:
                return _refuse(model, v, h, why)
        full_n, idle_n = probes.full_n, probes.idle_n
        if not (math.isfinite(full_n) and math.isfinite(idle_n)):
            return _refuse(model, v, h, "its engine's thrust is not a number in JSBSim")
        figures = replace(self.figures, thrust_max_n=full_n, thrust_idle_n=idle_n,
                          thrust_level_n=thrust_level_n)  # fmt: skip
        flown = AutopilotGains.for_aircraft(figures, self.stall_mps).tecs
        if flown.max_climb_mps < MIN_CLIMB_MPS:
            return _refuse(model, v, h, f"cannot climb at {v:g} m/s at {h:g} m (at most"
                           f" {flown.max_climb_mps:.2f} m/s with its thrust)")  # fmt: skip
        # the first feeding tank to run dry stops the engines it feeds
        endurance_s, endurance_tank = min(
            ((kg / rate, i) for i, (kg, rate) in enumerate(zip(hold.fuel_kg, hold.drain_kgps,
                                                               strict=True))
             if rate > FUEL_DRAIN_KGPS),
            default=(math.inf, -1),
        )  # fmt: skip
        return Envelope(
            model,
            v,
            h,
            flyable=True,
            endurance_s=endurance_s,
            endurance_tank=endurance_tank,
            trim_throttle=thr,
            trim_pitch_deg=math.degrees(pitch),
            trim_alpha_deg=alpha_deg,
            trim_elevator=elev,
            max_climb_mps=flown.max_climb_mps,
            max_sink_mps=flown.max_sink_mps,
            stall_speed_mps=self.stall_mps,
            figures=figures,
            jsbsim_trimmed=self.sim.trimmed,
        )

    def _turns_refused(self, turns: _Turns) -> str:
        """Why the turns refuse the aircraft ("" if they do not)."""
        assert turns.end is not None
        vx, vy, leg, crosstrack_m, turning_k = turns.end
        v = self.start.airspeed_mps
        end_track = math.atan2(vx, vy)
        heading_off_deg = abs(
            math.degrees((end_track - self.headings[-1] + math.pi) % (2 * math.pi) - math.pi)
        )
        off_m = abs(crosstrack_m)
        turn_deg = self.scenario.aircraft.max_turn_deg
        named = f"the route's {turn_deg:g}-degree turns {self.leg_m:g} m apart"
        if leg != len(TURNS):
            return (f"cannot turn: {turning_k * self.dt_s:.0f} s into {named} it has not reached"
                    " the last of them")  # fmt: skip
        if off_m > TURN_CROSSTRACK_M or heading_off_deg > TURN_HEADING_DEG:
            return (f"cannot turn: {TURN_S:g} s after {named} it is {off_m:.0f} m off the last"
                    f" leg, heading {heading_off_deg:.0f} deg off it")  # fmt: skip
        bank_limit_deg = self.scenario.aircraft.max_bank_deg
        if turns.peak_bank_deg > bank_limit_deg + BANK_OVERSHOOT_DEG:
            wind = self.wind
            in_wind = f" in a {wind.wind_mps:g} m/s wind" if wind.wind_mps > 0 else ""
            rolls = (
                f"it rolls to {turns.peak_bank_deg:.0f} degrees,"
                f" {turns.peak_bank_deg - bank_limit_deg:.0f} past its {bank_limit_deg:g}-degree"
                f" bank limit (at most {BANK_OVERSHOOT_DEG:g})"
            )
            return f"cannot hold its bank in {named} at {v:g} m/s{in_wind}: {rolls}"
        return ""


def _refuse(model: str, v: float, h: float, reason: str) -> Envelope:
    return Envelope(model, v, h, flyable=False, reason=reason)


CAN_FORK = "fork" in multiprocessing.get_all_start_methods()


class _TurnTest:
    """The check's turns from the hold's end: in a forked child where this process may fork
    one (it has the model as the hold left it), else flown here at once."""

    def __init__(self, check: _Check) -> None:
        self._model = check.model
        self._answer: _Turns | str | None = None
        self.forked = False
        # a daemonic process (a multiprocessing.Pool's worker) may not have children
        if CAN_FORK and not multiprocessing.current_process().daemon:
            ctx = multiprocessing.get_context("fork")
            self._answers, child_end = ctx.Pipe(duplex=False)
            self._process = ctx.Process(
                target=_turns_in_child, args=(child_end, self._answers, check), daemon=True
            )
            try:
                with held_signals():  # the child sets its own dispositions first
                    self._process.start()
                self.forked = True
                # the answer is read as the flight starts; the child's exit is not waited for:
                # multiprocessing reaps it (at its next start of a process, or at exit)
                return
            except Exception:  # no process to be had (a limit, a fork warning made an error)
                self._answers.close()
            finally:
                child_end.close()
        self._answer = _flown_turns(check)

    def answered(self) -> bool:
        """True if :meth:`result` would not wait."""
        return self._answer is not None or self._answers.poll()

    def result(self) -> _Turns | str:
        """How the turns went, or the refusal an error in flying them makes. An interruption
        while waiting leaves the answer to be read by the next call (the child ends by itself)."""
        if self._answer is None:
            try:
                answer = self._answers.recv()
            except EOFError:  # it died without a word: a JSBSim crash, or killed
                self._process.join(timeout=1.0)
                code = self._process.exitcode
                died = f"killed by signal {-code}" if code is not None and code < 0 else "died"
                answer = f"the envelope check's turns could not be flown (their process {died})"
            self._answers.close()
            self._answer = answer
        return self._answer


def _flown_turns(check: _Check) -> _Turns | str:
    """How the turns went, or the refusal an error in them makes (one line): JSBSim's (a
    FlightError) as the rest of the check words it, any other as what it is."""
    try:
        return check.turns()
    except FlightError as e:
        return _one_line(str(e), check.model)
    except Exception as e:  # a bug or a model's surprise: a refusal that says it, not a crash
        return _one_line(f"the envelope check's turns could not be flown: {type(e).__name__}:"
                         f" {e}", check.model)  # fmt: skip


def _turns_in_child(answers: Connection, parent_end: Connection, check: _Check) -> None:
    """The turn test's process: fly them, send how they went, end."""
    # a stop signal to the process group is the flight's to handle: this ends by itself once
    # the turns are flown (so an interrupted flight still gets their verdict, and its log)
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    release_signals()  # forked with them held
    parent_end.close()
    detach_stdio()  # a caller reading the flight's output is not kept waiting by this
    answer = _flown_turns(check)
    with contextlib.suppress(OSError):  # the flight is gone: nobody to tell
        answers.send(answer)
