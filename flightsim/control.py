"""Inner loops: bank and pitch attitude to surfaces; altitude and airspeed to pitch and throttle.

Signs: roll right, pitch nose-up and climb are positive; surface commands are JSBSim's
normalised ones (+aileron rolls right, +elevator pitches nose DOWN, hence the minus in
:class:`PitchController`). Each law is a small class: ``update(..., dt_s)`` then getters; the
caller owns the clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def clamp(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


@dataclass(frozen=True)
class PIDGains:
    """``u = kp e + ki integral(e) - kd rate``: the derivative acts on the measured rate (no
    derivative kick on set-point steps); ``i_limit`` bounds the integrator's contribution."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    i_limit: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "i_limit"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PID gain {name} must be finite and >= 0, got {v}")


class PID:
    """A PID with the integrator clamped and frozen while the output saturates in the
    direction of the error (conditional integration anti-windup, Astrom and Hagglund 2006
    sec. 3.5)."""

    def __init__(self, gains: PIDGains, out_min: float, out_max: float, bias: float = 0.0):
        self.gains = gains
        self.out_min = out_min
        self.out_max = out_max
        self.bias = bias  # the trim value the loop works around
        self._integral = 0.0  # in output units (ki already applied)
        self._output = clamp(bias, out_min, out_max)

    def update(self, error: float, rate: float, dt_s: float) -> float:
        g = self.gains
        unsat = self.bias + g.kp * error + self._integral - g.kd * rate
        saturated_up = unsat >= self.out_max and error > 0
        saturated_down = unsat <= self.out_min and error < 0
        if not (saturated_up or saturated_down):
            self._integral = clamp(self._integral + g.ki * error * dt_s, -g.i_limit, g.i_limit)
        self._output = clamp(
            self.bias + g.kp * error + self._integral - g.kd * rate, self.out_min, self.out_max
        )
        return self._output

    @property
    def output(self) -> float:
        return self._output


class RollController:
    """Bank angle (rad) to aileron: PID on the bank error, damped by the roll rate p."""

    def __init__(self, gains: PIDGains, trim: float = 0.0) -> None:
        self._pid = PID(gains, -1.0, 1.0, trim)

    def update(self, roll_dem_rad: float, roll_rad: float, p_radps: float, dt_s: float) -> None:
        self._pid.update(roll_dem_rad - roll_rad, p_radps, dt_s)

    @property
    def aileron(self) -> float:
        return self._pid.output


class PitchController:
    """Pitch angle (rad) to elevator: PID on the pitch error, damped by the pitch rate q.

    JSBSim's positive elevator pitches nose down, so the command is the negated law.
    """

    def __init__(self, gains: PIDGains, trim: float = 0.0) -> None:
        self._pid = PID(gains, -1.0, 1.0, -trim)

    def update(self, pitch_dem_rad: float, pitch_rad: float, q_radps: float, dt_s: float) -> None:
        self._pid.update(pitch_dem_rad - pitch_rad, q_radps, dt_s)

    @property
    def elevator(self) -> float:
        return -self._pid.output


@dataclass(frozen=True)
class EnergyGains:
    """Altitude and airspeed hold.

    ``h_to_climb_per_s``: climb rate demanded per metre of altitude error (1/s), limited to
    ``max_climb_mps``; ``climb``: climb-rate error (m/s) to pitch (rad); ``speed``: airspeed
    error (m/s) to throttle; ``climb_to_throttle``: throttle per m/s of demanded climb (the
    energy a climb costs, so speed does not sag first); pitch limits in degrees.
    """

    h_to_climb_per_s: float
    max_climb_mps: float
    climb: PIDGains
    speed: PIDGains
    climb_to_throttle: float
    bank_to_pitch: float
    pitch_min_deg: float
    pitch_max_deg: float

    def __post_init__(self) -> None:
        if not (self.h_to_climb_per_s > 0 and self.max_climb_mps > 0):
            raise ValueError("h_to_climb_per_s and max_climb_mps must be > 0")
        if not self.pitch_min_deg < 0 < self.pitch_max_deg:
            raise ValueError("need pitch_min_deg < 0 < pitch_max_deg")


class AltitudeSpeedController:
    """Altitude to pitch demand, airspeed to throttle.

    ``hdot_dem = clamp(k_h (h_dem - h), +-max_climb)``; pitch demand ``theta_trim +
    PID(hdot_dem - hdot) + k_bank (1/cos(phi) - 1)`` (the extra lift a bank needs);
    throttle ``thr_trim + PID(V_dem - V) + k_climb * hdot_dem``. A decoupled PID scheme with an
    energy feed-forward (what ArduPlane does without TECS, and a pilot does by hand).
    """

    def __init__(self, gains: EnergyGains, pitch_trim_rad: float, throttle_trim: float) -> None:
        self.gains = gains
        lo, hi = math.radians(gains.pitch_min_deg), math.radians(gains.pitch_max_deg)
        self._pitch = PID(gains.climb, lo, hi, pitch_trim_rad)
        self._throttle = PID(gains.speed, 0.0, 1.0, throttle_trim)
        self._climb_dem_mps = 0.0
        self._pitch_dem_rad = self._pitch.output
        self._thr = self._throttle.output

    def update(
        self,
        alt_dem_m: float,
        alt_m: float,
        climb_mps: float,
        speed_dem_mps: float,
        airspeed_mps: float,
        roll_rad: float,
        dt_s: float,
    ) -> None:
        g = self.gains
        hdot_dem = clamp(
            g.h_to_climb_per_s * (alt_dem_m - alt_m), -g.max_climb_mps, g.max_climb_mps
        )
        self._climb_dem_mps = hdot_dem
        bank_comp = g.bank_to_pitch * (1.0 / max(math.cos(roll_rad), 0.5) - 1.0)
        self._pitch_dem_rad = self._pitch.update(hdot_dem - climb_mps, 0.0, dt_s) + bank_comp
        self._thr = clamp(
            self._throttle.update(speed_dem_mps - airspeed_mps, 0.0, dt_s)
            + g.climb_to_throttle * hdot_dem,
            0.0,
            1.0,
        )

    @property
    def pitch_dem_rad(self) -> float:
        return self._pitch_dem_rad

    @property
    def throttle(self) -> float:
        return self._thr

    @property
    def climb_dem_mps(self) -> float:
        return self._climb_dem_mps
