"""Simulated time against wall time: a paced flight hands its log samples over no sooner than
the wall clock reaches them (``--realtime FACTOR``: FACTOR simulated seconds per wall second).

Pacing changes when the log gets its samples, never what it writes: the batches are smaller
(a live view wants news a few times a second, not every 20 simulated seconds), and the log's
writer gives the same file however the samples are batched but for one thing, which
:func:`hand_over` keeps: a batch of a single sample takes scalar math for its link budget, which
can differ from numpy's in the last bits, so a paced flight hands a single sample over exactly
where an unpaced one does (its last sample, when the samples before it filled whole batches).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

BATCH_WALL_S = 0.2  # a paced flight's batches: about this much wall time each


def hand_over(handed: int, pending: int, batch: int, whole_batch: int) -> int:
    """How many of the ``pending`` samples to hand to the log now (0: none yet), ``handed``
    having gone before, in batches of about ``batch`` (2 or more); ``whole_batch`` is the
    unpaced flight's batch, which hands over every ``whole_batch`` samples. At those counts
    everything goes; elsewhere all but the newest, so that what is left at the flight's end
    (with its last sample) is a single sample only where the unpaced flight's is too."""
    if pending and (handed + pending) % whole_batch == 0:
        return pending
    if pending > batch:
        return pending - 1
    return 0


def paced_batch(log_rate_hz: float, realtime_factor: float, whole_batch: int) -> int:
    """Samples per batch of a flight paced at ``realtime_factor``: about
    :data:`BATCH_WALL_S` of wall time, between 2 and ``whole_batch``."""
    return int(min(whole_batch, max(2, round(log_rate_hz * realtime_factor * BATCH_WALL_S))))


class Pacer:
    """Holds the flight back to ``realtime_factor`` simulated seconds per wall second, from
    the wall time it is made at (simulated time 0)."""

    def __init__(
        self,
        realtime_factor: float,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not (math.isfinite(realtime_factor) and realtime_factor > 0.0):
            raise ValueError(f"realtime factor must be a finite number > 0, got {realtime_factor}")
        self.realtime_factor = realtime_factor
        self._clock = clock
        self._sleep = sleep
        self._start_s = clock()

    def wait_for(self, t_s: float) -> None:
        """Return once the wall clock has reached simulated time ``t_s``."""
        due_s = self._start_s + t_s / self.realtime_factor
        ahead_s = due_s - self._clock()
        if ahead_s > 0.0:
            self._sleep(ahead_s)
