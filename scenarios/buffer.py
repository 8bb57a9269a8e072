"""The on-board video buffer: fills while the link is slower than the camera, drains otherwise.

SPEC.md "What a route must satisfy": the buffer fills at ``video_mbps - rate`` and drains at
``rate - video_mbps``; above ``capacity_mb`` video is lost. Sizes are megabytes, rates megabits
per second (so a rate difference moves ``diff / 8`` MB each second).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

BITS_PER_BYTE = 8.0


def fill_mb(buffer_mb: float, net_mb: float, capacity_mb: float) -> tuple[float, float]:
    """(level, lost) in MB after ``net_mb`` flows into a buffer at ``buffer_mb`` in one step of
    constant flow (negative: it drains): the level clamped to [0, capacity_mb], and what rose
    above the capacity (0 if nothing). Exact: a constant flow moves the level monotonically,
    so it meets at most one bound."""
    level = buffer_mb + net_mb
    excess = level - capacity_mb
    if excess > 0:
        return capacity_mb, excess
    return max(level, 0.0), 0.0


class VideoBuffer:
    """A buffer stepped by ``step(rate_mbps, dt_s)``, exact for a rate constant over the step.

    The net flow over a step is constant, so the level moves monotonically and can meet at
    most one of its bounds: clamping at the end of the step is then exact, and whatever rises
    above ``capacity_mb`` is the video lost in that step.
    """

    def __init__(self, capacity_mb: float, video_mbps: float) -> None:
        if not (math.isfinite(capacity_mb) and capacity_mb > 0):
            raise ValueError(f"capacity_mb must be > 0, got {capacity_mb}")
        if not (math.isfinite(video_mbps) and video_mbps > 0):
            raise ValueError(f"video_mbps must be > 0, got {video_mbps}")
        self._capacity_mb = float(capacity_mb)
        self._video_mbps = float(video_mbps)
        self._buffer_mb = 0.0
        self._dropped_mb = 0.0
        self._peak_mb = 0.0
        self._overflowing = False

    def step(self, rate_mbps: float, dt_s: float) -> None:
        """Advance ``dt_s`` seconds with the link carrying ``rate_mbps`` (>= 0) throughout."""
        self.steps((rate_mbps,), (dt_s,))

    def steps(self, rate_mbps: ArrayLike, dt_s: ArrayLike) -> BufferSteps:
        """:meth:`step` for each ``(rate_mbps[i], dt_s[i])`` in turn, and the buffer after
        each step; the same floats however the steps are split between calls. Refused
        (ValueError) before any step if one is bad: a rate or a time that is negative or not
        finite, the rate checked first."""
        rate = np.asarray(rate_mbps, dtype=float).reshape(-1)
        dt = np.asarray(dt_s, dtype=float).reshape(-1)
        if rate.shape != dt.shape:
            raise ValueError(f"rate_mbps and dt_s differ in length: {rate.size} != {dt.size}")
        bad_rate, bad_dt = (~(np.isfinite(v) & (v >= 0)) for v in (rate, dt))
        first = np.flatnonzero(bad_rate | bad_dt)[:1]
        if len(first):
            i = int(first[0])
            name, value = ("rate_mbps", rate[i]) if bad_rate[i] else ("dt_s", dt[i])
            raise ValueError(f"{name} must be a finite number >= 0, got {float(value)}")
        # positive: the camera outpaces the link and the buffer fills. The recursion clamps
        # at both bounds every step, so it does not vectorize: a loop on Python floats (a
        # method call and two numpy stores per step were two thirds of its time), which skips
        # what needs no arithmetic: an empty buffer stays exactly 0.0, losing nothing, until
        # a step fills it (most of a covered flight)
        net_mb = (self._video_mbps - rate) / BITS_PER_BYTE * dt
        fills = np.flatnonzero(net_mb > 0).tolist()
        net = net_mb.tolist()
        n, capacity = len(net), self._capacity_mb
        level, dropped = self._buffer_mb, self._dropped_mb
        levels, drops, overflowing = [0.0] * n, [0.0] * n, [False] * n
        i = k = 0
        while i < n:
            if level == 0.0:
                k = bisect.bisect_left(fills, i, k)
                empty_to = fills[k] if k < len(fills) else n
                drops[i:empty_to] = [dropped] * (empty_to - i)
                i = empty_to
                if i == n:
                    break
            level, lost_mb = fill_mb(level, net[i], capacity)
            dropped += lost_mb
            levels[i], drops[i], overflowing[i] = level, dropped, lost_mb > 0
            i += 1
        if net:
            self._buffer_mb, self._dropped_mb, self._overflowing = level, dropped, overflowing[-1]
            self._peak_mb = max(self._peak_mb, *levels)
        return BufferSteps(buffer_mb=levels, dropped_mb=drops, overflowing=overflowing)

    @property
    def capacity_mb(self) -> float:
        return self._capacity_mb

    @property
    def video_mbps(self) -> float:
        return self._video_mbps

    @property
    def buffer_mb(self) -> float:
        """Video waiting on board, megabytes, in [0, capacity_mb]."""
        return self._buffer_mb

    @property
    def dropped_mb(self) -> float:
        """Video lost to overflow since the start, megabytes (cumulative)."""
        return self._dropped_mb

    @property
    def peak_mb(self) -> float:
        """The highest level reached since the start, megabytes."""
        return self._peak_mb

    @property
    def overflowing(self) -> bool:
        """True if video was lost in the last step (the buffer is full and still filling)."""
        return self._overflowing


@dataclass(frozen=True)
class BufferSteps:
    """The buffer after each step of :meth:`VideoBuffer.steps` (lists of the steps' length)."""

    buffer_mb: list[float]
    dropped_mb: list[float]  # cumulative since the buffer's start
    overflowing: list[bool]  # video was lost in that step

    def __post_init__(self) -> None:
        if not len(self.buffer_mb) == len(self.dropped_mb) == len(self.overflowing):
            raise ValueError("BufferSteps: buffer_mb, dropped_mb and overflowing differ in length")


@dataclass(frozen=True)
class BufferTrace:
    """The buffer at each sample of :func:`integrate` (arrays of the samples' length)."""

    buffer_mb: NDArray[np.float64]
    dropped_mb: NDArray[np.float64]  # cumulative since the first sample

    def __post_init__(self) -> None:
        if self.buffer_mb.shape != self.dropped_mb.shape:
            raise ValueError("BufferTrace: buffer_mb and dropped_mb differ in shape")

    @property
    def peak_mb(self) -> float:
        """The highest level at any sample (the level is monotonic between them), megabytes."""
        return float(self.buffer_mb.max(initial=0.0))

    @property
    def final_dropped_mb(self) -> float:
        return float(self.dropped_mb[-1]) if self.dropped_mb.size else 0.0


def integrate(
    t_s: ArrayLike, rate_mbps: ArrayLike, capacity_mb: float, video_mbps: float
) -> BufferTrace:
    """The buffer at each sample time, starting empty at ``t_s[0]``, seconds.

    Sample i's rate holds from ``t_s[i]`` until ``t_s[i + 1]`` (the last one is never used):
    the link is what it was last measured to be, as in the flight loop. Exact for rates that
    are piecewise constant between samples, since :meth:`VideoBuffer.step` is exact for one
    constant rate. ``t_s`` must not decrease.
    """
    t = np.asarray(t_s, dtype=float).reshape(-1)
    rate = np.asarray(rate_mbps, dtype=float).reshape(-1)
    if t.shape != rate.shape:
        raise ValueError(f"t_s and rate_mbps differ in length: {t.size} != {rate.size}")
    steps = VideoBuffer(capacity_mb, video_mbps).steps(rate[:-1], np.diff(t))
    return BufferTrace(
        buffer_mb=np.array([0.0, *steps.buffer_mb][: t.size]),
        dropped_mb=np.array([0.0, *steps.dropped_mb][: t.size]),
    )
