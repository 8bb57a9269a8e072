"""Inner loops: bank and pitch attitude to surfaces, yaw damping on the rudder; altitude and
airspeed to pitch and throttle by total energy (TECS).

Signs: roll right, pitch nose-up and climb are positive; surface commands are JSBSim's
normalised ones (+aileron rolls right, +elevator pitches nose DOWN, hence the minus in
:class:`PitchController`). Each law is a small class: ``update(..., dt_s)`` then getters; the
caller owns the clock. Plain Python on floats (the ``math`` module): at the guidance rate a
law costs a microsecond or two, against the milliseconds JSBSim spends between updates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .guidance import G_MPS2

SPEED_SLACK_MPS = 1.0  # airspeed error that, with the throttle at a limit, makes pitch hold speed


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
    direction of the error.

    ``u = bias + kp e + integral - kd rate``, clamped to [out_min, out_max]; the integral steps
    by ``ki e dt`` within +-i_limit unless the output saturates in the direction of the error
    (conditional integration, Astrom and Hagglund 2006 sec. 3.5)."""

    def __init__(self, gains: PIDGains, out_min: float, out_max: float, bias: float = 0.0):
        self.gains = gains
        self.out_min = out_min
        self.out_max = out_max
        self.bias = bias  # the trim value the loop works around
        self._kp, self._ki, self._kd, self._limit = gains.kp, gains.ki, gains.kd, gains.i_limit
        self._integral = 0.0
        self._output = clamp(bias, out_min, out_max)

    def update(self, error: float, rate: float, dt_s: float) -> float:
        """One step; the output (as :attr:`output` gives it after)."""
        lo, hi = self.out_min, self.out_max
        pe = self.bias + self._kp * error  # (bias + kp e) + integral - kd rate, in that order
        d = self._kd * rate
        unsat = pe + self._integral - d
        if not ((unsat >= hi and error > 0) or (unsat <= lo and error < 0)):
            i = self._integral + self._ki * error * dt_s
            limit = self._limit
            self._integral = i = -limit if i < -limit else limit if i > limit else i
            unsat = pe + i - d
        self._output = out = lo if unsat < lo else hi if unsat > hi else unsat
        return out

    @property
    def output(self) -> float:
        return self._output

    @property
    def integral(self) -> float:
        """The integrator's contribution, in output units."""
        return self._integral


class RollController:
    """Bank angle (rad) to aileron: PID on the bank error, damped by the roll rate p."""

    def __init__(self, gains: PIDGains, trim: float = 0.0) -> None:
        self._pid = PID(gains, -1.0, 1.0, trim)

    def update(self, roll_dem_rad: float, roll_rad: float, p_radps: float, dt_s: float) -> float:
        """The aileron to hold (as :attr:`aileron` gives it after)."""
        return self._pid.update(roll_dem_rad - roll_rad, p_radps, dt_s)

    @property
    def aileron(self) -> float:
        return self._pid.output


class PitchController:
    """Pitch angle (rad) to elevator: PID on the pitch error, damped by the pitch rate q.

    JSBSim's positive elevator pitches nose down, so the command is the negated law.
    """

    def __init__(self, gains: PIDGains, trim: float = 0.0) -> None:
        self._pid = PID(gains, -1.0, 1.0, -trim)

    def update(self, pitch_dem_rad: float, pitch_rad: float, q_radps: float, dt_s: float) -> float:
        """The elevator to hold (as :attr:`elevator` gives it after)."""
        return -self._pid.update(pitch_dem_rad - pitch_rad, q_radps, dt_s)

    @property
    def elevator(self) -> float:
        return -self._pid.output


class YawDamper:
    """Rudder as a yaw damper and turn coordinator: ``rudder = trim + k_r (r - r_turn) - k_beta
    beta`` with ``r_turn = g tan(phi) / V`` the yaw rate of a coordinated turn at bank phi
    (Stevens, Lewis and Johnson, "Aircraft Control and Simulation", 3rd ed., sec. 4.4 and eq.
    2.4-17). JSBSim's positive rudder yaws the nose LEFT (negative r, positive sideslip), so a
    yaw rate short of the turn's, or sideslip from the right, asks for negative rudder."""

    def __init__(self, k_r_s: float, k_beta: float, trim: float = 0.0) -> None:
        self.k_r_s = k_r_s
        self.k_beta = k_beta
        self.trim = trim
        self._rudder = clamp(trim, -1.0, 1.0)

    def update(
        self, r_radps: float, beta_rad: float, roll_rad: float, airspeed_mps: float
    ) -> float:
        """The rudder to hold (as :attr:`rudder` gives it after): ``trim + k_r (r - g tan(phi)
        / V) - k_beta beta`` in [-1, 1], the bank clipped to 1.2 rad and V to at least 1 m/s."""
        roll = -1.2 if roll_rad < -1.2 else 1.2 if roll_rad > 1.2 else roll_rad
        r_turn = G_MPS2 * math.tan(roll) / (1.0 if airspeed_mps < 1.0 else airspeed_mps)
        u = self.trim + self.k_r_s * (r_radps - r_turn) - self.k_beta * beta_rad
        self._rudder = u = -1.0 if u < -1.0 else 1.0 if u > 1.0 else u
        return u

    @property
    def rudder(self) -> float:
        return self._rudder


@dataclass(frozen=True)
class TecsGains:
    """Total-energy control (:class:`TotalEnergyController`), every figure per aircraft.

    ``h_to_climb_per_s``: climb rate demanded per metre of altitude error (1/s);
    ``v_to_accel_per_s``: acceleration demanded per m/s of airspeed error (1/s); climb, sink and
    acceleration limits in m/s and m/s^2 (from the aircraft's excess thrust at the mission
    airspeed); ``throttle_per_gamma``: throttle per unit of specific total-energy rate (weight
    over the throttle's thrust span, W / (T_max - T_idle)); ``kp_*``, ``ki_*``: the energy-rate
    (throttle) and energy-balance (pitch, rad per rad) loops, ``ki`` in 1/s; pitch limits and
    the bank's pitch compensation in degrees / rad.
    """

    h_to_climb_per_s: float
    v_to_accel_per_s: float
    max_climb_mps: float
    max_sink_mps: float
    max_accel_mps2: float
    throttle_per_gamma: float
    kp_total: float
    ki_total: float
    kp_balance: float
    ki_balance: float
    bank_to_pitch: float
    pitch_min_deg: float
    pitch_max_deg: float
    vdot_filter_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("h_to_climb_per_s", "v_to_accel_per_s", "max_climb_mps", "max_sink_mps",
                     "max_accel_mps2", "throttle_per_gamma", "vdot_filter_s"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("kp_total", "ki_total", "kp_balance", "ki_balance", "bank_to_pitch"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not self.pitch_min_deg < 0 < self.pitch_max_deg:
            raise ValueError("need pitch_min_deg < 0 < pitch_max_deg")


class TotalEnergyController:
    """Altitude and airspeed by total energy (TECS: Lambregts, "Vertical flight path and speed
    control autopilot design using total energy principles", AIAA 83-2239; as ArduPlane's
    AP_TECS and PX4's TECS do it).

    Rates are specific (per unit weight, divided by V): flight path ``gamma = hdot / V`` and
    ``vdot / g``. Throttle drives the total-energy rate ``gamma + vdot/g`` (thrust is what
    changes it); pitch drives the balance ``gamma - vdot/g`` (pitch trades height for speed).
    Demands: ``hdot_dem = clamp(hdot_ff + k_h (h_dem - h), -max_sink, max_climb)``,
    ``vdot_dem = clamp(k_v (V_dem - V), +-max_accel)``. Each loop: feed-forward of the demand
    plus PI on the error. A climb demand therefore comes with its thrust at once (speed does not
    sag), and the sink limit is what idle thrust can hold at the airspeed (no overspeed). When
    the throttle saturates with the airspeed off by SPEED_SLACK_MPS, pitch holds airspeed alone
    (ArduPlane's speed weight 2): energy the engine cannot give is taken from height, never from
    speed.
    """

    def __init__(self, gains: TecsGains, pitch_trim_rad: float, throttle_trim: float) -> None:
        self.gains = gains
        g = gains
        self._pitch_min_rad = lo = math.radians(g.pitch_min_deg)
        self._pitch_max_rad = hi = math.radians(g.pitch_max_deg)
        self._pitch_trim_rad = pitch_trim_rad
        self._throttle_trim = throttle_trim
        self._sink_limit_mps = -g.max_sink_mps
        self._ki_throttle = g.throttle_per_gamma * g.ki_total  # formed once per flight
        self._throttle_i = 0.0  # the throttle and pitch integrators
        self._pitch_i = 0.0
        self._last_airspeed_mps = math.nan  # NaN before the first step
        self._vdot_mps2 = 0.0  # the filtered acceleration
        self._throttle = clamp(throttle_trim, 0.0, 1.0)
        self._pitch_dem_rad = clamp(pitch_trim_rad, lo, hi)
        self._climb_dem_mps = 0.0

    def update(
        self,
        alt_dem_m: float,
        climb_ff_mps: float,
        alt_m: float,
        climb_mps: float,
        speed_dem_mps: float,
        airspeed_mps: float,
        roll_rad: float,
        dt_s: float,
    ) -> float:
        """One step; the pitch demand, rad (as :attr:`pitch_dem_rad` gives it after)."""
        g = self.gains
        v = 1.0 if airspeed_mps < 1.0 else airspeed_mps
        vdot = self._vdot_mps2
        if not math.isnan(self._last_airspeed_mps):
            raw = (airspeed_mps - self._last_airspeed_mps) / dt_s
            k = dt_s / g.vdot_filter_s
            self._vdot_mps2 = vdot = vdot + (raw - vdot) * (k if k < 1.0 else 1.0)
        self._last_airspeed_mps = airspeed_mps
        hdot_dem = climb_ff_mps + g.h_to_climb_per_s * (alt_dem_m - alt_m)
        lo, hi = self._sink_limit_mps, g.max_climb_mps
        hdot_dem = lo if hdot_dem < lo else hi if hdot_dem > hi else hdot_dem
        speed_err = speed_dem_mps - airspeed_mps
        vdot_dem = g.v_to_accel_per_s * speed_err
        hi = g.max_accel_mps2
        vdot_dem = -hi if vdot_dem < -hi else hi if vdot_dem > hi else vdot_dem
        self._climb_dem_mps = hdot_dem
        gamma_dem, gamma = hdot_dem / v, climb_mps / v
        acc_dem, acc = vdot_dem / G_MPS2, vdot / G_MPS2
        total_dem, total_err = gamma_dem + acc_dem, (gamma_dem - gamma) + (acc_dem - acc)
        # throttle: trim + feed-forward of the demanded energy rate + PI on its error
        thr_unsat = (
            self._throttle_trim
            + g.throttle_per_gamma * (total_dem + g.kp_total * total_err)
            + self._throttle_i
        )
        # out of throttle and short of speed, or at idle and over it: the engine cannot
        # close the energy gap, so pitch must not spend speed on height
        saturated = (thr_unsat >= 1.0 and speed_err > SPEED_SLACK_MPS) or (
            thr_unsat <= 0.0 and speed_err < -SPEED_SLACK_MPS
        )
        if not ((thr_unsat >= 1.0 and total_err > 0) or (thr_unsat <= 0.0 and total_err < 0)):
            i = self._throttle_i + self._ki_throttle * total_err * dt_s
            self._throttle_i = -1.0 if i < -1.0 else 1.0 if i > 1.0 else i
        self._throttle = 0.0 if thr_unsat < 0.0 else 1.0 if thr_unsat > 1.0 else thr_unsat
        # pitch: the balance; with the throttle at a limit and the speed off, airspeed alone
        speed_weight = 2.0 if saturated else 1.0
        height_weight = 2.0 - speed_weight
        balance_dem = height_weight * gamma_dem - speed_weight * acc_dem
        balance_err = balance_dem - (height_weight * gamma - speed_weight * acc)
        cos_roll = math.cos(roll_rad)
        bank_comp = g.bank_to_pitch * (1.0 / (0.5 if cos_roll < 0.5 else cos_roll) - 1.0)
        pitch_unsat = (
            self._pitch_trim_rad + balance_dem + g.kp_balance * balance_err + self._pitch_i
            + bank_comp
        )  # fmt: skip
        lo, hi = self._pitch_min_rad, self._pitch_max_rad
        if not ((pitch_unsat >= hi and balance_err > 0) or (pitch_unsat <= lo and balance_err < 0)):
            i = self._pitch_i + g.ki_balance * balance_err * dt_s
            self._pitch_i = -hi if i < -hi else hi if i > hi else i
        dem = lo if pitch_unsat < lo else hi if pitch_unsat > hi else pitch_unsat
        self._pitch_dem_rad = dem
        return dem

    @property
    def pitch_dem_rad(self) -> float:
        return self._pitch_dem_rad

    @property
    def throttle(self) -> float:
        return self._throttle

    @property
    def climb_dem_mps(self) -> float:
        return self._climb_dem_mps
