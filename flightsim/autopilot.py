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
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .control import (
    PIDGains,
    PitchController,
    RollController,
    TecsGains,
    TotalEnergyController,
    YawDamper,
    clamp,
)
from .errors import FlightError
from .guidance import G_MPS2, L1Guidance, L1Params, WaypointSequencer, check_waypoints
from .sim import Airframe

if TYPE_CHECKING:
    from .terrain_following import TerrainProfile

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


class Autopilot:
    """Flies ``waypoints_m`` (local, n x 3: x_m, y_m, alt_m) at ``airspeed_mps``; the altitude
    demand is linear along each leg from its start's altitude to its end's, or, given a
    ``profile``, the terrain-following demand along the route.

    ``update(state, dt_s)`` runs sequencing, L1, TECS, the attitude loops and the yaw damper once;
    the getters then give the commands to hold until the next update. The laws are the small
    classes of :mod:`flightsim.guidance` and :mod:`flightsim.control`.
    """

    def __init__(
        self,
        gains: AutopilotGains,
        waypoints_m: ArrayLike,
        airspeed_mps: float,
        max_bank_deg: float,
        trim: Trim,
        profile: TerrainProfile | None = None,
    ) -> None:
        self.gains = gains
        self._profile = profile
        self.max_bank_rad = math.radians(max_bank_deg)
        self.airspeed_mps = airspeed_mps
        try:
            wp = check_waypoints(waypoints_m)
            if wp.shape[1] != 3:
                raise ValueError(f"need n x 3 waypoints (x_m, y_m, alt_m), got {wp.shape}")
            self._route = WaypointSequencer(wp, self.max_bank_rad, gains.turn_lead_s)
        except ValueError as e:
            raise FlightError(f"route: {e}") from None
        # per leg, fixed for the flight: its start, unit direction and extent (as L1Guidance
        # forms a leg's direction), its length, the altitude at its start, its climb over it,
        # and the route's slope, the altitude gained per metre along it
        xy, alt = wp[:, :2].tolist(), wp[:, 2].tolist()
        legs_m = np.hypot(*np.diff(wp[:, :2], axis=0).T).tolist()
        self._legs: list[tuple[float, ...]] = []
        for i, leg_m in enumerate(legs_m):
            (ax, ay), (bx, by) = xy[i], xy[i + 1]
            tx, ty = bx - ax, by - ay
            length = math.hypot(tx, ty)
            climb = alt[i + 1] - alt[i]
            self._legs.append((ax, ay, tx / length, ty / length, tx, ty, leg_m, alt[i], climb,
                               climb / leg_m))  # fmt: skip
        self._l1 = L1Guidance(gains.l1)
        self._tecs = TotalEnergyController(gains.tecs, trim.pitch_rad, trim.throttle)
        self._roll = RollController(gains.roll, trim.aileron)
        self._pitch = PitchController(gains.pitch, trim.elevator)
        self._yaw = YawDamper(gains.yaw_rate_gain_s, gains.sideslip_gain, trim.rudder)
        self._roll_dem_rad = 0.0
        self._alt_dem_m = alt[0]
        self._reached = False
        self._commands = (self._roll.aileron, self._pitch.elevator, self._yaw.rudder,
                          self._tecs.throttle)  # fmt: skip

    def update(self, s: NavState, dt_s: float) -> tuple[float, float, float, float]:
        """One step from ``s``: the commands to hold until the next (as :attr:`commands`)."""
        (
            x,
            y,
            vx,
            vy,
            alt_m,
            climb_mps,
            airspeed_mps,
            roll,
            pitch,
            p_radps,
            q_radps,
            r_radps,
            beta,
        ) = s
        route, l1 = self._route, self._l1
        leg = route.leg
        ax, ay, tx, ty, dx, dy, leg_m, alt0_m, climb_m, slope = self._legs[leg]
        lat_accel_mps2 = l1.update_on_leg(x, y, vx, vy, ax, ay, tx, ty)
        self._reached = reached = route.update(l1.along_track_m, math.hypot(vx, vy))
        if reached and not route.done:  # on to the next leg, and guided along it
            leg = route.leg
            ax, ay, tx, ty, dx, dy, leg_m, alt0_m, climb_m, slope = self._legs[leg]
            lat_accel_mps2 = l1.update_on_leg(x, y, vx, vy, ax, ay, tx, ty)
        along_m = l1.along_track_m
        # coordinated turn: tan(phi) = a_lat / g
        bank = self.max_bank_rad
        roll_dem = math.atan2(lat_accel_mps2, G_MPS2)
        roll_dem = roll_dem if roll_dem < bank else bank
        self._roll_dem_rad = roll_dem = roll_dem if roll_dem > -bank else -bank
        if self._profile is None:
            # the altitude demand: the route's, linear along the active leg, held at its ends
            f = along_m / leg_m
            f = 0.0 if f < 0.0 else f
            alt_dem_m = alt0_m + (1.0 if f > 1.0 else f) * climb_m
            ramping = 0.0 <= along_m <= leg_m
        else:  # over the ground: the terrain-following demand (flightsim.terrain_following)
            alt_dem_m, slope = self._profile.at(leg, along_m, leg_m)
            ramping = True
        self._alt_dem_m = alt_dem_m
        # the demand's own climb rate where it ramps: its slope times the ground speed
        # along the leg (the altitude error loop only trims what this leaves)
        climb_ff_mps = slope * ((vx * dx + vy * dy) / leg_m) if ramping else 0.0
        tecs = self._tecs
        pitch_dem_rad = tecs.update(alt_dem_m, climb_ff_mps, alt_m, climb_mps, self.airspeed_mps,
                                    airspeed_mps, roll, dt_s)  # fmt: skip
        self._commands = commands = (
            self._roll.update(roll_dem, roll, p_radps, dt_s),
            self._pitch.update(pitch_dem_rad, pitch, q_radps, dt_s),
            self._yaw.update(r_radps, beta, roll, airspeed_mps),
            tecs.throttle,
        )
        return commands

    @property
    def altitude_dem_m(self) -> float:
        """The altitude demanded at the last update, metres above mean sea level."""
        return self._alt_dem_m

    @property
    def waypoint_reached(self) -> bool:
        """True if the last update switched legs or finished the route."""
        return self._reached

    @property
    def reached_waypoint(self) -> int | None:
        """Index of the waypoint the last update reached (its leg ended there), else None."""
        if not self._reached:
            return None
        # a switch makes the reached waypoint the new leg's start; the route's end does not
        # switch, so the goal is the active leg's end
        return self.leg + 1 if self.route_done else self.leg

    @property
    def leg(self) -> int:
        """Index of the active leg, from waypoint ``leg`` to ``leg + 1``."""
        return self._route.leg

    @property
    def route_done(self) -> bool:
        """True once the last leg's end is passed."""
        return self._route.done

    @property
    def crosstrack_m(self) -> float:
        return self._l1.crosstrack_m

    @property
    def along_track_m(self) -> float:
        """Distance flown along the active leg, metres."""
        return self._l1.along_track_m

    @property
    def roll_dem_rad(self) -> float:
        return self._roll_dem_rad

    @property
    def pitch_dem_rad(self) -> float:
        return self._tecs.pitch_dem_rad

    @property
    def commands(self) -> tuple[float, float, float, float]:
        """(aileron, elevator, rudder, throttle) to hold until the next update."""
        return self._commands

    @property
    def aileron(self) -> float:
        return self._commands[0]

    @property
    def elevator(self) -> float:
        return self._commands[1]

    @property
    def rudder(self) -> float:
        return self._commands[2]

    @property
    def throttle(self) -> float:
        return self._tecs.throttle
