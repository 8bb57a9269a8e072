"""The autopilot: waypoint sequencing, L1 lateral guidance, bank/pitch inner loops, altitude
and airspeed hold, composed at one rate. Per-aircraft gains come from ``flightsim/data/MODEL.toml``
(``default.toml`` for aircraft without their own); there is no per-aircraft code.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .control import (
    AltitudeSpeedController,
    EnergyGains,
    PIDGains,
    PitchController,
    RollController,
)
from .errors import FlightError
from .guidance import G_MPS2, L1Guidance, L1Params, WaypointSequencer, check_waypoints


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
    energy: EnergyGains

    def __post_init__(self) -> None:
        if not (self.guidance_hz > 0 and self.stall_speed_mps > 0 and self.turn_lead_s >= 0):
            raise ValueError("guidance_hz and stall_speed_mps must be > 0, turn_lead_s >= 0")
        if not 0 < self.stall_margin <= 1:
            raise ValueError(f"stall_margin must be in (0, 1], got {self.stall_margin}")

    @classmethod
    def for_aircraft(cls, model: str) -> AutopilotGains:
        """The gains for JSBSim aircraft ``model`` (its own file, else the default one)."""
        data = Path(__file__).parent / "data"  # package data, installed beside this module
        source = data / f"{model}.toml"
        if Path(model).name != model or not source.is_file():  # a plain name, nothing else
            source = data / "default.toml"
        try:
            raw = tomllib.loads(source.read_text(encoding="utf-8"))
            return cls.from_dict(raw)
        except (tomllib.TOMLDecodeError, ValueError, TypeError, KeyError) as e:
            raise FlightError(f"{source.name}: bad autopilot gains: {e}") from None

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> AutopilotGains:
        def build(kind: type, table: dict[str, Any]) -> Any:
            known = {f.name for f in fields(kind)}
            unknown = set(table) - known
            if unknown:
                raise ValueError(f"unknown keys {sorted(unknown)}")
            return kind(**table)

        energy = dict(raw["energy"])
        energy["climb"] = build(PIDGains, energy["climb"])
        energy["speed"] = build(PIDGains, energy["speed"])
        top = {k: v for k, v in raw.items() if k not in ("l1", "roll", "pitch", "energy")}
        return build(
            cls,
            {
                **top,
                "l1": build(L1Params, raw["l1"]),
                "roll": build(PIDGains, raw["roll"]),
                "pitch": build(PIDGains, raw["pitch"]),
                "energy": build(EnergyGains, energy),
            },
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
    demand is linear along each leg from its start's altitude to its end's.

    ``update(state, dt_s)`` runs sequencing, L1, altitude/speed and the attitude loops once;
    the getters then give the commands to hold until the next update.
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
            self._route = WaypointSequencer(wp, self.max_bank_rad, gains.turn_lead_s)
        except ValueError as e:
            raise FlightError(f"route: {e}") from None
        self._alt_m = [float(h) for h in wp[:, 2]]
        self._leg_m = [float(d) for d in np.hypot(*np.diff(wp[:, :2], axis=0).T)]
        self._alt_dem_m = self._alt_m[0]
        self._l1 = L1Guidance(gains.l1)
        self._roll = RollController(gains.roll, trim.aileron)
        self._pitch = PitchController(gains.pitch, trim.elevator)
        self._energy = AltitudeSpeedController(gains.energy, trim.pitch_rad, trim.throttle)
        self._rudder = trim.rudder
        self._roll_dem_rad = 0.0
        self._reached = False

    def update(self, s: NavState, dt_s: float) -> None:
        a, b = self._route.segment()
        self._l1.update(s.x_m, s.y_m, s.vx_mps, s.vy_mps, a, b)
        gs = math.hypot(s.vx_mps, s.vy_mps)
        self._reached = self._route.update(self._l1.along_track_m, gs)
        if self._reached and not self._route.done:
            a, b = self._route.segment()
            self._l1.update(s.x_m, s.y_m, s.vx_mps, s.vy_mps, a, b)
        # coordinated turn: tan(phi) = a_lat / g
        roll_dem = math.atan2(self._l1.lateral_accel_mps2, G_MPS2)
        self._roll_dem_rad = max(-self.max_bank_rad, min(self.max_bank_rad, roll_dem))
        self._alt_dem_m = self._leg_altitude_m(self._l1.along_track_m)
        self._energy.update(
            self._alt_dem_m,
            s.alt_m,
            s.climb_mps,
            self.airspeed_mps,
            s.airspeed_mps,
            s.roll_rad,
            dt_s,
        )
        self._roll.update(self._roll_dem_rad, s.roll_rad, s.p_radps, dt_s)
        self._pitch.update(self._energy.pitch_dem_rad, s.pitch_rad, s.q_radps, dt_s)

    def _leg_altitude_m(self, along_m: float) -> float:
        """The route's altitude at ``along_m`` along the active leg (held at the leg's ends)."""
        i = self._route.leg
        frac = min(max(along_m / self._leg_m[i], 0.0), 1.0)
        return self._alt_m[i] + frac * (self._alt_m[i + 1] - self._alt_m[i])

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
        return self._route.leg + 1 if self._route.done else self._route.leg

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
        return self._energy.pitch_dem_rad

    @property
    def aileron(self) -> float:
        return self._roll.aileron

    @property
    def elevator(self) -> float:
        return self._pitch.elevator

    @property
    def rudder(self) -> float:
        return self._rudder

    @property
    def throttle(self) -> float:
        return self._energy.throttle
