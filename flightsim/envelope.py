"""The pre-flight envelope check: can this JSBSim model fly the mission at all?

Refused, with the reason in one line: a model JSBSim cannot load or start, something that is
not an aircraft (no wing to speak of), an aircraft without an engine (a glider: fitl flies
powered aircraft), an engine that gives no thrust, and an aircraft that cannot hold the
mission airspeed level at the mission altitude with its own autopilot (out of throttle, near
the stall, or unable to climb), nor turn at the bank limit without stalling, nor follow the
route's sharpest turns (off the last leg after them, or banking far past the limit on the way).
JSBSim's own trim fails for many shipped models that fly well, so the check does not trust it
alone: it flies the aircraft straight and level for :data:`HOLD_S` seconds in the scenario's
wind, reads the trim (and how fast each tank drains) off the last :data:`SETTLE_S` of it, flies
the :data:`TURNS` at ``aircraft.max_turn_deg`` and ``min_leg_m`` apart upwind, then measures
the engines' thrust at full and at idle throttle (:data:`PROBE_S` each, the autopilot flying).

The outcome is a value (:class:`Envelope`), never an exception: a sweep asks about every
aircraft before it flies any, and :func:`flightsim.fly` refuses what it says is not flyable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from scenarios.model import Scenario

from .autopilot import AircraftFigures, Autopilot, AutopilotGains, Trim
from .errors import FlightError
from .guidance import fly_by_distance_m
from .limits import ControlLimits, loss_of_control
from .navframe import LocalLinearization
from .sim import Airframe, Environment, InitialState, Simulator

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
    return envelope_and_simulator(scenario, aircraft_model, aircraft_dir, altitude_m)[0]


def envelope_and_simulator(
    scenario: Scenario,
    aircraft_model: str | None,
    aircraft_dir: Path | None,
    altitude_m: float | None,
) -> tuple[Envelope, Simulator | None]:
    """:func:`check_envelope`, and the JSBSim model it loaded (None where it could not): the
    flight starts that one again rather than load the model twice."""
    envelope, sim = _checked(scenario, aircraft_model, aircraft_dir, altitude_m)
    rate_hz = scenario.sim.rate_hz
    if not envelope.flyable and sim is not None and rate_hz < SOUND_RATE_HZ:
        # the aircraft is blamed, but its model may only be integrated too coarsely
        envelope = replace(
            envelope,
            reason=f"{envelope.reason} (at sim.rate_hz = {rate_hz:g} Hz: JSBSim's aircraft are"
            f" integrated at {SOUND_RATE_HZ:g}-120 Hz, and may not fly below that)",
        )
    return envelope, sim


def _checked(
    scenario: Scenario,
    aircraft_model: str | None,
    aircraft_dir: Path | None,
    altitude_m: float | None,
) -> tuple[Envelope, Simulator | None]:
    model = aircraft_model or scenario.aircraft.model
    v = scenario.mission.airspeed_mps
    h = scenario.mission.altitude_m if altitude_m is None else altitude_m
    refused = Envelope(model, v, h, flyable=False, reason="?")
    try:
        sim = Simulator(model, scenario.sim.rate_hz, aircraft_dir)
    except FlightError as e:
        return replace(refused, reason=_one_line(str(e), model)), None
    try:
        lon0, lat0 = scenario.origin
        wind = Environment(scenario.sim.wind_mps, scenario.sim.wind_from_deg)
        upwind_deg = wind.wind_from_deg % 360.0 if wind.wind_mps > 0 else 0.0
        start = InitialState(lat0, lon0, h, v, upwind_deg)
        sim.start(start, wind)
        airframe = sim.airframe()
        why = _not_an_aircraft(airframe)
        if why:
            return replace(refused, reason=why), sim
        bank_deg = scenario.aircraft.max_bank_deg
        turn_stall_mps = (
            TURN_STALL_MARGIN
            * stall_speed_mps(airframe)
            / math.sqrt(math.cos(math.radians(bank_deg)))
        )
        if v < turn_stall_mps:
            return replace(
                refused,
                reason=f"too slow at {v:g} m/s: a {bank_deg:g}-degree banked turn needs at least"
                f" {turn_stall_mps:.0f} m/s (estimated stall {stall_speed_mps(airframe):.0f} m/s)",
            ), sim
        aileron, elevator, rudder, throttle = sim.controls()
        trim = Trim(aileron, elevator, rudder, throttle, sim.state().pitch_rad)
        thrust_n = sim.thrust_n()
        if thrust_n <= 0.0:  # an untrimmed start: an engine may take a moment to turn
            sim.run(round(SPOOL_S * sim.rate_hz))
            thrust_n = sim.thrust_n()
        if not math.isfinite(thrust_n):
            return replace(refused, reason="its engine's thrust is not a number in JSBSim"), sim
        if thrust_n <= 0.0:
            no_thrust = (
                f"its engine gives no thrust at {v:g} m/s in JSBSim (it does not run, or its"
                " propeller is past its speed)"
            )
            return replace(refused, reason=no_thrust), sim
        return _hold(sim, scenario, model, airframe, thrust_n, start, trim, wind), sim
    except FlightError as e:  # e.g. an aircraft whose systems need FlightGear's properties
        return replace(refused, reason=_one_line(str(e), model)), sim


def _one_line(message: str, model: str) -> str:
    """A FlightError's message as a reason: JSBSim's own text can run over lines."""
    return " ".join(message.removeprefix(f"aircraft {model!r}: ").split())


def _hold(
    sim: Simulator,
    scenario: Scenario,
    model: str,
    airframe: Airframe,
    thrust_n: float,
    start: InitialState,
    trim: Trim,
    wind: Environment,
) -> Envelope:
    """Fly straight and level for HOLD_S seconds from ``trim`` (thrust ``thrust_n`` there),
    turn, then hold on at full and at idle throttle for PROBE_S each (the autopilot on the
    surfaces) to measure the thrust; judge the last SETTLE_S of the hold and where the turn
    ends."""
    v, h = start.airspeed_mps, start.alt_m
    stall_mps = stall_speed_mps(airframe)
    # the thrust at full and idle is not known yet: in proportion to the throttle, until
    # the probes measure it
    level_n = thrust_n if sim.trimmed else airframe.weight_n / GUESS_L_OVER_D
    full_n = level_n / max(trim.throttle, 0.2)
    figures = AircraftFigures(airframe, v, full_n, 0.0, level_n)
    gains = AutopilotGains.for_aircraft(figures, stall_mps)
    turn_deg = scenario.aircraft.max_turn_deg
    turn = math.radians(turn_deg)
    bank = math.radians(scenario.aircraft.max_bank_deg)
    # upwind; a wind of half the airspeed or more gets no longer to make the turns (a wind at
    # the airspeed would never reach them)
    gs = max(v - wind.wind_mps, 0.5 * v)
    # the first turn starts HOLD_S into the hold (the sequencer's switch distance before it)
    lead_m = fly_by_distance_m(turn, gs, bank) + gains.turn_lead_s * gs * turn / math.pi
    leg_m = max(scenario.aircraft.min_leg_m, MIN_TURN_LEG_M)
    frame = LocalLinearization(scenario.origin)
    # an untrimmed start may be off its heading already: the hold flies on along its track
    x0, y0, vx, vy = frame.nav(sim.state())
    track = math.atan2(vx, vy)  # compass, from north
    legs = (v * HOLD_S + lead_m, *[leg_m] * (len(TURNS) - 1), HOLD_ROUTE_M)
    headings = np.cumsum((track, *(side * turn for side in TURNS)))
    points = [(x0, y0)]
    for length, heading in zip(legs, headings, strict=True):
        points.append((points[-1][0] + length * math.sin(heading),
                       points[-1][1] + length * math.cos(heading)))  # fmt: skip
    route = np.array([[x, y, h] for x, y in points])
    ap = Autopilot(gains, route, v, scenario.aircraft.max_bank_deg, trim)
    limits = ControlLimits.for_flight(gains, scenario)
    per_update = max(1, round(sim.rate_hz / gains.guidance_hz))
    dt_s = per_update / sim.rate_hz
    n_hold = round(HOLD_S / dt_s)
    # the turns are judged TURN_S after the time they take at ``gs``, or, where the wind is
    # so strong that the aircraft is not on the last leg by then (a 25 m/s wind slows a
    # 40 m/s c172x to 15 m/s upwind), TURN_S after it gets there; never later than at a
    # quarter of the airspeed twice over
    n_turned = n_hold + round(((len(TURNS) - 1) * leg_m / gs + TURN_S) / dt_s)
    slowest_mps = max(v - wind.wind_mps, 0.25 * v)
    n_latest = n_hold + round((2 * (len(TURNS) - 1) * leg_m / slowest_mps + TURN_S) / dt_s)
    n_after = round(TURN_S / dt_s)
    last_leg_k: int | None = None
    n_probe = round(PROBE_S / dt_s)
    n_settle = round(SETTLE_S / dt_s)
    rows = []
    fuel_kg: tuple[float, ...] = ()
    drain_kgps: list[float] = []
    since: float | None = None
    end = None
    peak_bank_deg = 0.0  # the steepest bank in the turns
    for k in range(max(n_turned, n_latest) + n_after + 2 * n_probe + 1):
        s = sim.state()
        why, since = loss_of_control(s, k * dt_s, limits, since)
        if why is not None:
            where = (
                f"level at {h:g} m"
                if k < n_hold
                else "in the route's turns"
                if k < n_turned
                else "at full or idle throttle"
            )
            return _refuse(model, v, h, f"cannot hold {v:g} m/s {where}: {why}")
        if k == n_turned and last_leg_k is None and k < n_latest:
            n_turned += 1  # not on the last leg yet: the wind holds it back
        elif k == n_turned:
            end = (frame.nav_state(s), ap.leg, ap.crosstrack_m, k - n_hold)
        elif k == n_turned + n_probe:
            full_n = sim.thrust_n()
        elif k == n_turned + 2 * n_probe:
            idle_n = sim.thrust_n()
            break
        aileron, elevator, rudder, ap_throttle = ap.update(frame.nav_state(s), dt_s)
        if last_leg_k is None and ap.leg >= len(TURNS):
            last_leg_k = k
            n_turned = max(n_turned, k + n_after)
        if n_hold <= k < n_turned:
            peak_bank_deg = max(peak_bank_deg, abs(math.degrees(s.roll_rad)))
        throttle = ap_throttle if k < n_turned else 1.0 if k < n_turned + n_probe else 0.0
        sim.command(aileron, elevator, rudder, throttle)
        if k == n_hold - n_settle:
            fuel_kg = sim.fuel_kg()
        elif k == n_hold:
            drain_kgps = [(a - b) / (n_settle * dt_s) for a, b in zip(fuel_kg, sim.fuel_kg(),
                                                                      strict=True)]  # fmt: skip
            fuel_kg = sim.fuel_kg()
        if n_hold - n_settle <= k < n_hold:
            rows.append((s.airspeed_mps, s.alt_m, ap_throttle, s.pitch_rad, s.alpha_rad,
                         elevator, sim.thrust_n()))  # fmt: skip
        sim.run(per_update)
    assert end is not None
    speed, alt, thr, pitch, alpha, elev, thrust_level_n = np.mean(np.array(rows), axis=0)
    hold = f"cannot hold {v:g} m/s level at {h:g} m"
    if abs(speed - v) > SPEED_TOL_MPS or abs(alt - h) > ALTITUDE_TOL_M:
        return _refuse(model, v, h, f"{hold}: it settles at {speed:.1f} m/s, {alt - h:+.0f} m"
                       f" off the altitude, throttle {thr:.2f}")  # fmt: skip
    if thr >= FULL_THROTTLE:
        return _refuse(model, v, h, f"{hold}: it needs full throttle (too slow or too high for it)")
    alpha_deg = math.degrees(alpha)
    if alpha_deg > gains.alpha_stall_deg - ALPHA_MARGIN_DEG:
        return _refuse(model, v, h, f"{hold}: angle of attack {alpha_deg:.0f} deg, near the stall")
    turned, leg, crosstrack_m, turning_k = end
    end_track = math.atan2(turned.vx_mps, turned.vy_mps)
    heading_off_deg = abs(
        math.degrees((end_track - headings[-1] + math.pi) % (2 * math.pi) - math.pi)
    )
    off_m = abs(crosstrack_m)
    turns = f"the route's {turn_deg:g}-degree turns {leg_m:g} m apart"
    if leg != len(TURNS):
        return _refuse(model, v, h, f"cannot turn: {turning_k * dt_s:.0f} s into {turns} it"
                       f" has not reached the last of them")  # fmt: skip
    if off_m > TURN_CROSSTRACK_M or heading_off_deg > TURN_HEADING_DEG:
        return _refuse(model, v, h, f"cannot turn: {TURN_S:g} s after {turns} it is {off_m:.0f} m"
                       f" off the last leg, heading {heading_off_deg:.0f} deg off it")  # fmt: skip
    bank_limit_deg = scenario.aircraft.max_bank_deg
    if peak_bank_deg > bank_limit_deg + BANK_OVERSHOOT_DEG:
        in_wind = f" in a {wind.wind_mps:g} m/s wind" if wind.wind_mps > 0 else ""
        rolls = (
            f"it rolls to {peak_bank_deg:.0f} degrees, {peak_bank_deg - bank_limit_deg:.0f} past"
            f" its {bank_limit_deg:g}-degree bank limit (at most {BANK_OVERSHOOT_DEG:g})"
        )
        return _refuse(
            model, v, h, f"cannot hold its bank in {turns} at {v:g} m/s{in_wind}: {rolls}"
        )
    if not (math.isfinite(full_n) and math.isfinite(idle_n)):
        return _refuse(model, v, h, "its engine's thrust is not a number in JSBSim")
    figures = replace(
        figures, thrust_max_n=full_n, thrust_idle_n=idle_n, thrust_level_n=float(thrust_level_n)
    )
    flown = AutopilotGains.for_aircraft(figures, stall_mps).tecs
    if flown.max_climb_mps < MIN_CLIMB_MPS:
        return _refuse(model, v, h, f"cannot climb at {v:g} m/s at {h:g} m (at most"
                       f" {flown.max_climb_mps:.2f} m/s with its thrust)")  # fmt: skip
    # the first feeding tank to run dry stops the engines it feeds
    endurance_s, endurance_tank = min(
        ((kg / rate, i) for i, (kg, rate) in enumerate(zip(fuel_kg, drain_kgps, strict=True))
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
        trim_throttle=float(thr),
        trim_pitch_deg=math.degrees(pitch),
        trim_alpha_deg=alpha_deg,
        trim_elevator=float(elev),
        max_climb_mps=flown.max_climb_mps,
        max_sink_mps=flown.max_sink_mps,
        stall_speed_mps=stall_mps,
        figures=figures,
        jsbsim_trimmed=sim.trimmed,
    )


def _refuse(model: str, v: float, h: float, reason: str) -> Envelope:
    return Envelope(model, v, h, flyable=False, reason=reason)
