"""The on-board video buffer: fills while the link is slower than the camera, drains otherwise.

SPEC.md "What a route must satisfy": the buffer fills at ``video_mbps - rate`` and drains at
``rate - video_mbps``; above ``capacity_mb`` video is lost. Sizes are megabytes, rates megabits
per second (so a rate difference moves ``diff / 8`` MB each second).
"""

from __future__ import annotations

import math

BITS_PER_BYTE = 8.0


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
        if not (math.isfinite(rate_mbps) and rate_mbps >= 0):
            raise ValueError(f"rate_mbps must be a finite number >= 0, got {rate_mbps}")
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"dt_s must be a finite number >= 0, got {dt_s}")
        # positive: the camera outpaces the link and the buffer fills
        net_mb = (self._video_mbps - rate_mbps) / BITS_PER_BYTE * dt_s
        level = self._buffer_mb + net_mb
        excess = level - self._capacity_mb
        if excess > 0:
            self._dropped_mb += excess
            level = self._capacity_mb
        self._overflowing = excess > 0
        self._buffer_mb = max(level, 0.0)
        self._peak_mb = max(self._peak_mb, self._buffer_mb)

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
