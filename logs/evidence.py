"""Whether a log covers its flight (SPEC.md "Check report": ``evidence``): pure functions of
message times and of the logged link against the link recomputed from the track.

A required topic must have no gap longer than two log periods anywhere in the span the
required topics cover together, so a topic that starts late or stops early has a gap at that
end. Gaps a few samples apart are one stretch of missing evidence, so they merge: a topic
thinned to every third message is one finding, not thousands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Floats = NDArray[np.float64]
Bools = NDArray[np.bool_]

GAP_PERIODS = 2.0  # SPEC.md: a gap is longer than two log periods
# log times are integer nanoseconds, read as float seconds: 45.1 - 44.9 s is 0.2000000000000028 s.
# A microsecond is far above that rounding (~1e-12 s in a day-long log) and far below a period
TIME_TOL_S = 1e-6
MERGE_PERIODS = 10.0  # gaps closer than this many log periods are one stretch
SNR_TOL_DB = 0.1  # SPEC.md: the logged SNR agrees with the link budget to 0.1 dB ...
BUFFER_TOL_MB = 1.0  # ... and the logged buffer with the recomputed one to 1 MB
# the link budget's other numbers, to what any correct writer's float arithmetic meets
DISTANCE_TOL_M = 1.0
PATHLOSS_TOL_DB = 0.1
RATE_TOL = 0.01  # of the rate, beyond the rates of an SNR within SNR_TOL_DB
RATE_TOL_MBPS = 1e-6  # a rate of 0 is 0
FIX_TOL_M = 1.0  # /aircraft/fix against /aircraft/state, horizontal


@dataclass(frozen=True)
class Gap:
    """A stretch ``[t_start_s, t_end_s]`` (log time, s) in which a topic has gaps: ``count``
    of them, the longest ``longest_s``."""

    t_start_s: float
    t_end_s: float
    count: int
    longest_s: float


def gaps(times_s: Floats, span: tuple[float, float], period_s: float) -> list[Gap]:
    """The stretches of ``span`` (s) where the sorted message times ``times_s`` leave more than
    ``GAP_PERIODS * period_s`` (within :data:`TIME_TOL_S`) without a message, the span's ends
    included."""
    t0, t1 = span
    edges = np.concatenate([[t0], np.asarray(times_s, dtype=float), [t1]])
    dt = np.diff(edges)
    hit = np.flatnonzero(dt > GAP_PERIODS * period_s + TIME_TOL_S)
    out: list[Gap] = []
    for i in hit.tolist():
        a, b, d = float(edges[i]), float(edges[i + 1]), float(dt[i])
        if out and a - out[-1].t_end_s <= MERGE_PERIODS * period_s:
            last = out[-1]
            out[-1] = Gap(last.t_start_s, b, last.count + 1, max(last.longest_s, d))
        else:
            out.append(Gap(a, b, 1, d))
    return out


def disagrees(logged: Floats, recomputed: Floats, tol: float) -> Bools:
    """Where a logged value (NaN = null: not known) and the recomputed one differ by more than
    ``tol``, or only one of them is known (an infinite one is known, and wrong)."""
    a, b = np.asarray(logged, dtype=float), np.asarray(recomputed, dtype=float)
    with np.errstate(invalid="ignore"):
        return (np.isnan(a) != np.isnan(b)) | (np.abs(a - b) > tol)


def rate_disagrees(logged_mbps: Floats, low_mbps: Floats, high_mbps: Floats) -> Bools:
    """Where the logged rate is outside [``low_mbps``, ``high_mbps``] (the rates of the SNRs
    within :data:`SNR_TOL_DB` of the recomputed one) widened by :data:`RATE_TOL` and
    :data:`RATE_TOL_MBPS`; a null logged rate disagrees (SPEC.md: 0 without a link)."""
    a = np.asarray(logged_mbps, dtype=float)
    lo = np.asarray(low_mbps, dtype=float) * (1.0 - RATE_TOL) - RATE_TOL_MBPS
    hi = np.asarray(high_mbps, dtype=float) * (1.0 + RATE_TOL) + RATE_TOL_MBPS
    with np.errstate(invalid="ignore"):
        return ~((a >= lo) & (a <= hi))
