"""Position jumps: a fix that moved faster than the aircraft can fly is a glitch, not a flight.

GPS receivers and estimators glitch (multipath, a reset, a spoofed or stale fix): the track
steps hundreds of metres in one sample and, usually, steps back a few samples later. A check
that trusted those samples would report a ROW or no-fly violation the aircraft never flew, or
miss one it did. :func:`find_jumps` finds each step longer than ``max_speed_mps * dt`` plus
:data:`JUMP_TOL_M` (the noise of a fix, so that 50 Hz sampling of a few metres of jitter is no
jump), and the samples after it that the aircraft could not have reached from the last good
one; those are untrusted until the track comes back within reach. A track that does not come
back within :data:`REJOIN_S` moved for real (or the part before was wrong): the jump is still
reported, and both sides are kept, since there is no telling which is the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from scenarios import Scenario

Floats = NDArray[np.float64]
Bools = NDArray[np.bool_]

JUMP_TOL_M = 15.0  # a fix's own noise between two samples (m), beyond the distance flown
SPEED_FACTOR = 2.0  # of the mission airspeed: no survey aircraft flies twice its cruise speed
REJOIN_S = 30.0  # a glitch that lasts longer is taken as a real move (both sides kept)
WIND_MPS = 25.0  # a gale (90 km/h): more than any survey flight is flown in


def max_ground_speed_mps(scenario: Scenario) -> float:
    """The fastest the aircraft can move over the ground (m/s): :data:`SPEED_FACTOR` times the
    mission airspeed, with a tailwind of :data:`WIND_MPS` or the scenario's strongest wind."""
    winds = (WIND_MPS, scenario.sim.wind_mps, *scenario.validation.wind_mps)
    return SPEED_FACTOR * scenario.mission.airspeed_mps + max(winds)


@dataclass(frozen=True)
class Jump:
    """A step into sample ``index`` of ``distance_m`` in ``dt_s`` (so ``speed_mps``).
    ``untrusted``: the samples ``[start, stop)`` not trusted (empty when the track did not come
    back: a real move, both sides kept)."""

    index: int
    distance_m: float
    dt_s: float
    speed_mps: float
    untrusted: tuple[int, int]


def find_jumps(
    t_s: Floats,
    x_m: Floats,
    y_m: Floats,
    max_speed_mps: float,
    tol_m: float = JUMP_TOL_M,
    rejoin_s: float = REJOIN_S,
) -> tuple[Bools, list[Jump]]:
    """(trusted, jumps) of a track (time-sorted, local metres). ``trusted[i]`` is False for a
    sample after a jump that the aircraft, at ``max_speed_mps``, could not have reached from
    the last sample before it."""
    t, x, y = (np.asarray(v, dtype=float) for v in (t_s, x_m, y_m))
    trusted = np.ones(len(t), dtype=bool)
    if len(t) < 2:
        return trusted, []
    step = np.hypot(np.diff(x), np.diff(y))
    dt = np.diff(t)
    candidates = np.flatnonzero(step > max_speed_mps * dt + tol_m) + 1
    jumps: list[Jump] = []
    handled = -1  # the last sample a jump already accounts for (the one the track came back at)
    for j in candidates.tolist():
        if j <= handled:
            continue
        a = j - 1  # the last sample before the jump: trusted
        end = int(np.searchsorted(t, t[a] + rejoin_s, side="right"))
        k = np.arange(j, max(end, j + 1))
        reach = np.hypot(x[k] - x[a], y[k] - y[a]) <= max_speed_mps * (t[k] - t[a]) + tol_m
        back = j + int(np.argmax(reach)) if reach.any() else j
        if back > j:
            trusted[j:back] = False
            handled = back
        speed = float(step[a] / dt[a]) if dt[a] > 0 else float("inf")
        jumps.append(Jump(j, float(step[a]), float(dt[a]), speed, (j, back)))
    return trusted, jumps


def jump_text(jump: Jump, t_s: Floats, max_speed_mps: float) -> str:
    """What a user reads about ``jump``: how far, how fast, and what was not trusted."""
    speed = "at once" if not np.isfinite(jump.speed_mps) else f"{jump.speed_mps:.0f} m/s"
    head = (
        f"the position jumps {jump.distance_m:.0f} m in {jump.dt_s:.2f} s"
        f" at t={t_s[jump.index]:.1f} s ({speed}; the aircraft flies at most"
        f" {max_speed_mps:.0f} m/s)"
    )
    a, b = jump.untrusted
    if b > a:
        n = b - a
        return (
            f"{head}: {n} position{'s' * (n != 1)} until t={t_s[b - 1]:.1f} s not trusted"
            " (not checked)"
        )
    return f"{head}, and does not come back within {REJOIN_S:g} s: both sides are checked"
