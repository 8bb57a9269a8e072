"""Where a flight is out of control: the limits (at least as strict as the log checker's) and
the test of one state against them. Shared by the flight loop and the envelope check."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from logs import checks as loc_check
from scenarios.model import Scenario

from .autopilot import AutopilotGains
from .sim import AircraftState

GROUND_AGL_M = 0.5  # a body this close to the ground has touched it (gear contact is caught too)
STALL_ALPHA_HOLD_S = 1.0  # angle of attack beyond stall this long is a stall, not a gust
_GROUND_ALT_M = loc_check.GROUND_ALT_M  # (a module lookup fewer: loss_of_control runs at 10 Hz)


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
    # alpha_stall_deg in radians, converted once (a field: loss_of_control reads it at 10 Hz,
    # and a property or cached_property is a slow attribute there)
    alpha_stall_rad: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("min_airspeed_mps", "max_roll_deg", "max_pitch_deg", "alpha_stall_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        object.__setattr__(self, "alpha_stall_rad", math.radians(self.alpha_stall_deg))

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


def loss_of_control(
    s: AircraftState, t_s: float, limits: ControlLimits, stall_since_s: float | None
) -> tuple[str | None, float | None]:
    """(reason or None, when the angle of attack went beyond stall or None) for state ``s`` at
    flight time ``t_s``, seconds: the loop's exact ``step / rate``, the clock of the log (JSBSim's
    own ``s.t_s`` is a running float sum that drifts from it).

    Angles are compared in degrees, converted as the log converts them, so that a logged
    sample the checker flags is flagged here too, to the last bit."""
    # one sum instead of a test per field: a NaN or an infinity anywhere makes it non-finite
    # (and so would finite values past 1e307, which only a diverged simulation reaches)
    if not math.isfinite(sum(s)):
        return "the simulation diverged (non-finite state)", stall_since_s
    # unpacked at once: a NamedTuple's field is a descriptor lookup each time it is read
    (_, _, _, alt_m, agl_m, airspeed_mps, _, _, _, roll_rad, pitch_rad, _, _, _, _, alpha_rad, _,
     on_ground) = s  # fmt: skip
    if on_ground or agl_m < GROUND_AGL_M or alt_m - _GROUND_ALT_M < GROUND_AGL_M:
        return f"hit the ground (altitude {alt_m:.1f} m)", stall_since_s
    roll_deg = math.degrees(roll_rad)
    if abs(roll_deg) > limits.max_roll_deg:
        why = f"upset: bank {roll_deg:.0f} deg beyond {limits.max_roll_deg:.0f} deg"
        return why, stall_since_s
    pitch_deg = math.degrees(pitch_rad)
    if abs(pitch_deg) > limits.max_pitch_deg:
        why = f"upset: pitch {pitch_deg:.0f} deg beyond {limits.max_pitch_deg:.0f} deg"
        return why, stall_since_s
    if airspeed_mps < limits.min_airspeed_mps:
        why = (
            f"{limits.slow_word}: airspeed {airspeed_mps:.2f} m/s below "
            f"{limits.min_airspeed_mps:.2f} m/s ({limits.min_airspeed_source})"
        )
        return why, stall_since_s
    if alpha_rad > limits.alpha_stall_rad:
        since = t_s if stall_since_s is None else stall_since_s
        if t_s - since >= STALL_ALPHA_HOLD_S:
            return (
                f"stalled: angle of attack {math.degrees(alpha_rad):.0f} deg beyond "
                f"{limits.alpha_stall_deg:.0f} deg",
                since,
            )
        return None, since
    return None, None
