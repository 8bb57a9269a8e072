"""Where a flight is out of control: the limits (at least as strict as the log checker's) and
the test of one state against them. Shared by the flight loop and the envelope check."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from logs import flight_checks as loc_check
from scenarios.model import Scenario

from .autopilot import AutopilotGains
from .sim import AircraftState

GROUND_AGL_M = 0.5  # a body this close to the ground has touched it (gear contact is caught too)
STALL_ALPHA_HOLD_S = 1.0  # angle of attack beyond stall this long is a stall, not a gust
_GROUND_ALT_M = loc_check.GROUND_ALT_M


@dataclass(frozen=True)
class ControlLimits:
    """Where a flight is out of control: airspeed below ``min_airspeed_mps``, ``|roll|`` over
    ``max_roll_deg``, ``|pitch|`` over ``max_pitch_deg`` (any time), angle of attack over
    ``alpha_stall_deg`` (sustained); the ground and a non-finite state always are.

    :meth:`for_flight` makes these at least as strict as the log checker's loss-of-control rule
    (:mod:`logs.flight_checks`), so a flight ends wherever its log would be flagged, not fly on.
    """

    min_airspeed_mps: float
    max_roll_deg: float
    max_pitch_deg: float
    alpha_stall_deg: float
    # for the reason text: what falling below min_airspeed_mps is, and what sets that limit
    slow_word: str = "stalled"
    min_airspeed_source: str = ""
    # what limits_code reads: min_airspeed_mps, max_roll_deg, max_pitch_deg, and
    # alpha_stall_deg in radians
    array: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("min_airspeed_mps", "max_roll_deg", "max_pitch_deg", "alpha_stall_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        array = (self.min_airspeed_mps, self.max_roll_deg, self.max_pitch_deg,
                 math.radians(self.alpha_stall_deg))  # fmt: skip
        object.__setattr__(self, "array", array)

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


# what limits_code finds
WITHIN, DIVERGED, GROUND, ROLL, PITCH, SLOW, STALL = range(7)


def limits_code(
    s: tuple[float, ...], t_s: float, limits: tuple[float, ...], stall_since_s: float
) -> tuple[int, float]:
    """(what is out of control, or WITHIN; when the angle of attack went beyond stall, NaN if
    it is not) for the state values ``s`` (AircraftState's, as a plain tuple) at flight time
    ``t_s``, against ``limits`` (:attr:`ControlLimits.array`); ``stall_since_s`` as returned
    at the last update (NaN at first). Angles are compared in degrees, converted as the log
    converts them (x 180 / pi), so that a logged sample the checker flags is flagged here
    too, to the last bit."""
    # one sum instead of a test per field: a NaN or an infinity anywhere makes it non-finite
    # (and so would finite values past 1e307, which only a diverged simulation reaches); the
    # last field, on_ground, is a bool
    total = (s[0] + s[1] + s[2] + s[3] + s[4] + s[5] + s[6] + s[7] + s[8] + s[9] + s[10] + s[11]
             + s[12] + s[13] + s[14] + s[15] + s[16])  # fmt: skip
    if not math.isfinite(total):
        return DIVERGED, stall_since_s
    alt_m, agl_m, airspeed_mps = s[3], s[4], s[5]
    if s[17] or agl_m < GROUND_AGL_M or alt_m - _GROUND_ALT_M < GROUND_AGL_M:
        return GROUND, stall_since_s
    if abs(math.degrees(s[9])) > limits[1]:
        return ROLL, stall_since_s
    if abs(math.degrees(s[10])) > limits[2]:
        return PITCH, stall_since_s
    if airspeed_mps < limits[0]:
        return SLOW, stall_since_s
    if s[15] > limits[3]:
        since = t_s if math.isnan(stall_since_s) else stall_since_s
        if t_s - since >= STALL_ALPHA_HOLD_S:
            return STALL, since
        return WITHIN, since
    return WITHIN, math.nan


def loss_of_control(
    s: AircraftState, t_s: float, limits: ControlLimits, stall_since_s: float | None
) -> tuple[str | None, float | None]:
    """(reason or None, when the angle of attack went beyond stall or None) for state ``s`` at
    flight time ``t_s``, seconds: the loop's exact ``step / rate``, the clock of the log (JSBSim's
    own ``s.t_s`` is a running float sum that drifts from it). The test is :func:`limits_code`.
    """
    since_in = math.nan if stall_since_s is None else stall_since_s
    code, since_s = limits_code(s, t_s, limits.array, since_in)
    since = None if math.isnan(since_s) else since_s
    if code == WITHIN:
        return None, since
    return _reason(code, s, limits), since


def _reason(code: int, s: AircraftState, limits: ControlLimits) -> str:
    """What :func:`limits_code`'s ``code`` means for state ``s``, in words."""
    if code == DIVERGED:
        return "the simulation diverged (non-finite state)"
    if code == GROUND:
        return f"hit the ground (altitude {s.alt_m:.1f} m)"
    if code == ROLL:
        roll_deg = math.degrees(s.roll_rad)
        return f"upset: bank {roll_deg:.0f} deg beyond {limits.max_roll_deg:.0f} deg"
    if code == PITCH:
        pitch_deg = math.degrees(s.pitch_rad)
        return f"upset: pitch {pitch_deg:.0f} deg beyond {limits.max_pitch_deg:.0f} deg"
    if code == SLOW:
        return (
            f"{limits.slow_word}: airspeed {s.airspeed_mps:.2f} m/s below "
            f"{limits.min_airspeed_mps:.2f} m/s ({limits.min_airspeed_source})"
        )
    return (
        f"stalled: angle of attack {math.degrees(s.alpha_rad):.0f} deg beyond "
        f"{limits.alpha_stall_deg:.0f} deg"
    )
