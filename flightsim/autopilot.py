"""The autopilot: waypoint sequencing, L1 lateral guidance, TECS for altitude and airspeed,
bank/pitch inner loops and a yaw damper, composed at one rate.

Gains are not per aircraft files: one reference set (``flightsim/data/reference.toml``, tuned on
the c172x) is scaled to each aircraft from its own figures, read from the JSBSim model and the
pre-flight envelope check (:mod:`flightsim.envelope`): the attitude loops by the control power
of each axis at the mission airspeed, the energy loops by the thrust and weight.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .control import (
    PIDGains,
    TecsGains,
    clamp,
    pid_arrays,
    pid_update,
    tecs_arrays,
    tecs_update,
    yaw_damper_rudder,
)
from .errors import FlightError
from .guidance import (
    G_MPS2,
    L1Params,
    WaypointSequencer,
    check_waypoints,
    l1_update,
    sequencer_update,
)
from .sim import Airframe

REFERENCE_GAINS = Path(__file__).parent / "data" / "reference.toml"  # installed package data
GAIN_SCALE_RANGE = (0.2, 5.0)  # beyond this the reference set says nothing about an aircraft
CLIMB_MARGIN = 0.6  # of the climb and sink the excess thrust allows: reserve for turns, gusts


@dataclass(frozen=True)
class AircraftFigures:
    """What the gains are scaled from (SI): the airframe at the mission altitude, the mission
    airspeed, and the engines' thrust there at full throttle, at idle and in level flight."""

    airframe: Airframe
    airspeed_mps: float
    thrust_max_n: float
    thrust_idle_n: float
    thrust_level_n: float

    def control_time_s2(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) inertia over aerodynamic moment scale, s^2: ``I / (q S L)`` with
        q the dynamic pressure and L the span (roll, yaw) or mean chord (pitch). A surface's
        angular acceleration per unit deflection is the inverse times its moment coefficient,
        so a loop's gain in proportion to this keeps its dynamics (Etkin and Reid, "Dynamics of
        Flight", 3rd ed., sec. 4.4, the nondimensional moment equations)."""
        a = self.airframe
        q_pa = 0.5 * a.rho_kgm3 * self.airspeed_mps**2
        qs = q_pa * a.wing_area_m2
        return (
            a.ixx_kgm2 / (qs * a.span_m),
            a.iyy_kgm2 / (qs * a.chord_m),
            a.izz_kgm2 / (qs * a.span_m),
        )


@dataclass(frozen=True)
class AutopilotGains:
    """Everything aircraft-specific the autopilot and the loss-of-control check need."""

    guidance_hz: float
    stall_speed_mps: float
    stall_margin: float
    alpha_stall_deg: float
    turn_lead_s: float
    l1: L1Params
    roll: PIDGains
    pitch: PIDGains
    yaw_rate_gain_s: float
    sideslip_gain: float
    tecs: TecsGains

    def __post_init__(self) -> None:
        if not (self.guidance_hz > 0 and self.stall_speed_mps > 0 and self.turn_lead_s >= 0):
            raise ValueError("guidance_hz and stall_speed_mps must be > 0, turn_lead_s >= 0")
        if not 0 < self.stall_margin <= 1:
            raise ValueError(f"stall_margin must be in (0, 1], got {self.stall_margin}")

    @classmethod
    def for_aircraft(
        cls, figures: AircraftFigures, stall_speed_mps: float, reference: Path = REFERENCE_GAINS
    ) -> AutopilotGains:
        """The reference gains scaled to an aircraft of ``figures``."""
        try:
            raw = tomllib.loads(reference.read_text(encoding="utf-8"))
            return cls.scaled(raw, figures, stall_speed_mps)
        except (tomllib.TOMLDecodeError, ValueError, TypeError, KeyError) as e:
            raise FlightError(f"{reference.name}: bad autopilot gains: {e}") from None

    @classmethod
    def scaled(
        cls, raw: dict[str, Any], figures: AircraftFigures, stall_speed_mps: float
    ) -> AutopilotGains:
        """Gains from a reference table ``raw`` (see ``reference.toml``) for ``figures``."""

        def build(kind: type, table: dict[str, Any], **extra: Any) -> Any:
            known = {f.name for f in fields(kind)}
            unknown = set(table) - known
            if unknown:
                raise ValueError(f"unknown keys {sorted(unknown)}")
            return kind(**table, **extra)

        ref = raw["reference"]
        roll_s2, pitch_s2, yaw_s2 = figures.control_time_s2()

        def scale(value_s2: float, ref_s2: float) -> float:
            return clamp(value_s2 / ref_s2, *GAIN_SCALE_RANGE)

        def pid(table: dict[str, Any], k: float) -> PIDGains:
            g = build(PIDGains, table)
            return PIDGains(g.kp * k, g.ki * k, g.kd * k, g.i_limit)

        k_yaw = scale(yaw_s2, ref["yaw_s2"])
        tecs = raw["tecs"]
        a = figures.airframe
        v = figures.airspeed_mps
        climb_gamma = (figures.thrust_max_n - figures.thrust_level_n) / a.weight_n
        sink_gamma = (figures.thrust_level_n - figures.thrust_idle_n) / a.weight_n
        span_n = figures.thrust_max_n - figures.thrust_idle_n
        top = {k: v for k, v in raw.items() if k not in ("reference", "l1", "roll", "pitch",
                                                          "yaw", "tecs")}  # fmt: skip
        return build(
            cls,
            top,
            stall_speed_mps=stall_speed_mps,
            l1=build(L1Params, raw["l1"]),
            roll=pid(raw["roll"], scale(roll_s2, ref["roll_s2"])),
            pitch=pid(raw["pitch"], scale(pitch_s2, ref["pitch_s2"])),
            yaw_rate_gain_s=raw["yaw"]["yaw_rate_gain_s"] * k_yaw,
            sideslip_gain=raw["yaw"]["sideslip_gain"] * k_yaw,
            tecs=build(
                TecsGains,
                tecs,
                max_climb_mps=max(CLIMB_MARGIN * climb_gamma * v, 1e-3),
                max_sink_mps=max(CLIMB_MARGIN * sink_gamma * v, 1e-3),
                max_accel_mps2=max(CLIMB_MARGIN * climb_gamma * G_MPS2 / 2, 1e-3),
                throttle_per_gamma=a.weight_n / max(span_n, 1e-6 * a.weight_n),
            ),
        )


class NavState(NamedTuple):
    """What the autopilot sees: local position (m, x east, y north), ground velocity (m/s),
    altitude MSL (m), climb rate (m/s, up), true airspeed (m/s), attitude (rad) and body rates
    (rad/s)."""

    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    alt_m: float
    climb_mps: float
    airspeed_mps: float
    roll_rad: float
    pitch_rad: float
    p_radps: float
    q_radps: float
    r_radps: float = 0.0
    beta_rad: float = 0.0


@dataclass(frozen=True)
class Trim:
    """The trimmed start: surface commands, throttle and pitch attitude (rad)."""

    aileron: float = 0.0
    elevator: float = 0.0
    rudder: float = 0.0
    throttle: float = 0.6
    pitch_rad: float = 0.0


# Autopilot's arrays for its compiled step: what each slot holds. Parameters, fixed per flight:
_P_ROLL = 0  # the roll PID's p (control.pid_arrays), 7 slots
_P_PITCH = 7  # the pitch PID's, 7
_P_TECS = 14  # TECS's (control.tecs_arrays), 16
_P_L1 = 30  # 4 damping^2, damping * period, min L1 distance
_P_YAW = 33  # the yaw damper's trim, yaw-rate and sideslip gains
_P_SEQ = 36  # the sequencer's g tan(max bank) and roll-in lead, s
_P_BANK = 38  # the bank limit, rad
_P_SPEED = 39  # the airspeed demand, m/s
_P_SIZE = 40
# state, changed by each step:
_S_ROLL = 0  # the roll PID's s, 2 slots
_S_PITCH = 2  # the pitch PID's, 2
_S_TECS = 4  # TECS's, 7 (its throttle at _S_TECS + 4, its pitch demand at + 5)
_S_LEG = 11  # the active leg
_S_DONE = 12  # 1 once the route is done
_S_CROSS = 13  # L1's cross-track error, m
_S_ALONG = 14  # and along-track distance, m
_S_ROLL_DEM = 15  # the bank demand, rad
_S_ALT_DEM = 16  # the altitude demand, m
_S_REACHED = 17  # 1 if the last step reached a waypoint
_S_AILERON, _S_ELEVATOR, _S_RUDDER = 18, 19, 20  # the commands (the throttle is TECS's)
_S_SIZE = 21
# the route, one column per leg (rows: each a contiguous array): the sequencer's figures, then
# the leg's start, unit direction and extent, its length and its altitude figures
_R_LENGTH, _R_TAN_HALF, _R_TURN = 0, 1, 2  # as WaypointSequencer holds them
_R_AX, _R_AY, _R_TX, _R_TY, _R_DX, _R_DY = 3, 4, 5, 6, 7, 8
_R_LEG_M, _R_ALT0, _R_CLIMB, _R_SLOPE = 9, 10, 11, 12
_R_SIZE = 13


@njit(cache=True)
def _l1_on_leg(p: np.ndarray, r: np.ndarray, leg: int, x: float, y: float, vx: float,
               vy: float) -> tuple[float, float, float]:  # fmt: skip
    return l1_update(p[_P_L1], p[_P_L1 + 1], p[_P_L1 + 2], x, y, vx, vy, r[_R_AX, leg],
                     r[_R_AY, leg], r[_R_TX, leg], r[_R_TY, leg])  # fmt: skip


@njit(cache=True)
def autopilot_update(
    nav: tuple[float, ...], dt_s: float, p: np.ndarray, s: np.ndarray, r: np.ndarray
) -> tuple[float, float, float, float]:
    """:meth:`Autopilot.update` in one compiled call: (aileron, elevator, rudder, throttle).
    ``nav`` as NavState orders it; ``p``, ``s``, ``r``: the autopilot's arrays (the _P_, _S_
    and _R_ slots above)."""
    x, y, vx, vy, alt_m, climb_mps, airspeed_mps, roll, pitch, p_radps, q_radps, r_radps, beta = nav
    leg = int(s[_S_LEG])
    lat_accel_mps2, cross, along_m = _l1_on_leg(p, r, leg, x, y, vx, vy)
    new_leg, done, reached = sequencer_update(
        r[_R_LENGTH], r[_R_TAN_HALF], r[_R_TURN], p[_P_SEQ], p[_P_SEQ + 1], leg, along_m,
        math.hypot(vx, vy),
    )  # fmt: skip
    done = done or s[_S_DONE] > 0.0
    if reached and not done:
        leg = new_leg
        lat_accel_mps2, cross, along_m = _l1_on_leg(p, r, leg, x, y, vx, vy)
    # coordinated turn: tan(phi) = a_lat / g
    bank = p[_P_BANK]
    roll_dem = math.atan2(lat_accel_mps2, G_MPS2)
    roll_dem = roll_dem if roll_dem < bank else bank
    roll_dem = roll_dem if roll_dem > -bank else -bank
    # the altitude demand: the route's, linear along the active leg, held at its ends
    leg_m = r[_R_LEG_M, leg]
    f = along_m / leg_m
    f = 0.0 if f < 0.0 else f
    alt_dem_m = r[_R_ALT0, leg] + (1.0 if f > 1.0 else f) * r[_R_CLIMB, leg]
    # the route's own climb rate where the demand ramps: its slope times the ground speed
    # along the leg (the altitude error loop only trims what this leaves)
    if 0.0 <= along_m <= leg_m:
        climb_ff_mps = r[_R_SLOPE, leg] * ((vx * r[_R_DX, leg] + vy * r[_R_DY, leg]) / leg_m)
    else:
        climb_ff_mps = 0.0
    tecs_s = s[_S_TECS : _S_TECS + 7]
    pitch_dem_rad = tecs_update(
        p[_P_TECS : _P_TECS + 16], tecs_s, alt_dem_m, climb_ff_mps, alt_m, climb_mps,
        p[_P_SPEED], airspeed_mps, roll, dt_s,
    )  # fmt: skip
    aileron = pid_update(p[_P_ROLL : _P_ROLL + 7], s[_S_ROLL : _S_ROLL + 2], roll_dem - roll,
                         p_radps, dt_s)  # fmt: skip
    # JSBSim's positive elevator pitches nose down: the pitch loop's output negated
    elevator = -pid_update(p[_P_PITCH : _P_PITCH + 7], s[_S_PITCH : _S_PITCH + 2],
                           pitch_dem_rad - pitch, q_radps, dt_s)  # fmt: skip
    rudder = yaw_damper_rudder(p[_P_YAW], p[_P_YAW + 1], p[_P_YAW + 2], r_radps, beta, roll,
                               airspeed_mps)  # fmt: skip
    s[_S_LEG] = leg
    s[_S_DONE] = 1.0 if done else 0.0
    s[_S_CROSS] = cross
    s[_S_ALONG] = along_m
    s[_S_ROLL_DEM] = roll_dem
    s[_S_ALT_DEM] = alt_dem_m
    s[_S_REACHED] = 1.0 if reached else 0.0
    s[_S_AILERON], s[_S_ELEVATOR], s[_S_RUDDER] = aileron, elevator, rudder
    return aileron, elevator, rudder, tecs_s[4]


class Autopilot:
    """Flies ``waypoints_m`` (local, n x 3: x_m, y_m, alt_m) at ``airspeed_mps``; the altitude
    demand is linear along each leg from its start's altitude to its end's.

    ``update(state, dt_s)`` runs sequencing, L1, TECS, the attitude loops and the yaw damper once;
    the getters then give the commands to hold until the next update. The laws are those of
    :mod:`flightsim.guidance` and :mod:`flightsim.control`, composed in one compiled step: at
    the guidance rate, a Python call per law cost more than their arithmetic (bench/flight.py).
    """

    def __init__(
        self,
        gains: AutopilotGains,
        waypoints_m: ArrayLike,
        airspeed_mps: float,
        max_bank_deg: float,
        trim: Trim,
    ) -> None:
        self.gains = gains
        self.max_bank_rad = math.radians(max_bank_deg)
        self.airspeed_mps = airspeed_mps
        try:
            wp = check_waypoints(waypoints_m)
            if wp.shape[1] != 3:
                raise ValueError(f"need n x 3 waypoints (x_m, y_m, alt_m), got {wp.shape}")
            route = WaypointSequencer(wp, self.max_bank_rad, gains.turn_lead_s)
        except ValueError as e:
            raise FlightError(f"route: {e}") from None
        n = len(wp) - 1
        r = np.empty((_R_SIZE, n))
        r[_R_LENGTH], r[_R_TAN_HALF], r[_R_TURN] = (
            route.length_m, route.tan_half_turn, route.turn_rad
        )  # fmt: skip
        for i in range(n):  # as L1Guidance forms a leg's direction
            (ax, ay), (bx, by) = wp[i, :2].tolist(), wp[i + 1, :2].tolist()
            tx, ty = bx - ax, by - ay
            length = math.hypot(tx, ty)
            r[[_R_AX, _R_AY, _R_TX, _R_TY, _R_DX, _R_DY], i] = (ax, ay, tx / length,
                                                                 ty / length, tx, ty)  # fmt: skip
        # per leg, fixed for the flight: its length, the altitude at its start, its climb over
        # it, and the route's slope, the altitude gained per metre along it
        r[_R_LEG_M] = np.hypot(*np.diff(wp[:, :2], axis=0).T)
        r[_R_ALT0] = wp[:-1, 2]
        r[_R_CLIMB] = np.diff(wp[:, 2])
        r[_R_SLOPE] = r[_R_CLIMB] / r[_R_LEG_M]
        self._r = r
        p = np.empty(_P_SIZE)
        s = np.zeros(_S_SIZE)
        roll_p, s[_S_ROLL : _S_ROLL + 2] = pid_arrays(gains.roll, -1.0, 1.0, trim.aileron)
        pitch_p, s[_S_PITCH : _S_PITCH + 2] = pid_arrays(gains.pitch, -1.0, 1.0, -trim.elevator)
        tecs_p, s[_S_TECS : _S_TECS + 7] = tecs_arrays(gains.tecs, trim.pitch_rad, trim.throttle)
        p[_P_ROLL : _P_ROLL + 7], p[_P_PITCH : _P_PITCH + 7] = roll_p, pitch_p
        p[_P_TECS : _P_TECS + 16] = tecs_p
        l1 = gains.l1
        p[_P_L1 : _P_L1 + 3] = (4.0 * l1.damping**2, l1.damping * l1.period_s, l1.min_l1_m)
        p[_P_YAW : _P_YAW + 3] = (trim.rudder, gains.yaw_rate_gain_s, gains.sideslip_gain)
        p[_P_SEQ : _P_SEQ + 2] = (route.g_tan_bank_mps2, route.lead_s)
        p[_P_BANK], p[_P_SPEED] = self.max_bank_rad, airspeed_mps
        s[_S_ALT_DEM] = wp[0, 2]
        s[_S_AILERON], s[_S_ELEVATOR] = s[_S_ROLL + 1], -s[_S_PITCH + 1]
        s[_S_RUDDER] = clamp(trim.rudder, -1.0, 1.0)
        self._p, self._s = p, s

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(parameters, state, route): what the compiled step works on, for a caller that
        composes it into a compiled step of its own (the flight loop's)."""
        return self._p, self._s, self._r

    def update(self, s: NavState, dt_s: float) -> tuple[float, float, float, float]:
        """One step from ``s``: the commands to hold until the next (as :attr:`commands`)."""
        # a plain tuple: numba types a NamedTuple argument slowly, and as another signature
        return autopilot_update(tuple(s), dt_s, self._p, self._s, self._r)

    @property
    def altitude_dem_m(self) -> float:
        """The altitude demanded at the last update, metres above mean sea level."""
        return float(self._s[_S_ALT_DEM])

    @property
    def waypoint_reached(self) -> bool:
        """True if the last update switched legs or finished the route."""
        return self._s[_S_REACHED] > 0.0

    @property
    def reached_waypoint(self) -> int | None:
        """Index of the waypoint the last update reached (its leg ended there), else None."""
        if not self.waypoint_reached:
            return None
        # a switch makes the reached waypoint the new leg's start; the route's end does not
        # switch, so the goal is the active leg's end
        return self.leg + 1 if self.route_done else self.leg

    @property
    def leg(self) -> int:
        """Index of the active leg, from waypoint ``leg`` to ``leg + 1``."""
        return int(self._s[_S_LEG])

    @property
    def route_done(self) -> bool:
        """True once the last leg's end is passed."""
        return self._s[_S_DONE] > 0.0

    @property
    def crosstrack_m(self) -> float:
        return float(self._s[_S_CROSS])

    @property
    def along_track_m(self) -> float:
        """Distance flown along the active leg, metres."""
        return float(self._s[_S_ALONG])

    @property
    def roll_dem_rad(self) -> float:
        return float(self._s[_S_ROLL_DEM])

    @property
    def pitch_dem_rad(self) -> float:
        return float(self._s[_S_TECS + 5])

    @property
    def commands(self) -> tuple[float, float, float, float]:
        """(aileron, elevator, rudder, throttle) to hold until the next update."""
        return self.aileron, self.elevator, self.rudder, self.throttle

    @property
    def aileron(self) -> float:
        return float(self._s[_S_AILERON])

    @property
    def elevator(self) -> float:
        return float(self._s[_S_ELEVATOR])

    @property
    def rudder(self) -> float:
        return float(self._s[_S_RUDDER])

    @property
    def throttle(self) -> float:
        return float(self._s[_S_TECS + 4])
