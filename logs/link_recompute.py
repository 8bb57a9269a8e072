"""The link budget and buffer recomputed along a flown track with SPEC.md's formulas: what the
checker judges storage by, and what it holds a logged ``/link`` to."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios import Scenario
from scenarios.buffer import integrate
from scenarios.link import NO_STATION, LinkBudget, link_at

from .track import Bools, Floats, Track


@dataclass(frozen=True)
class LinkRecomputed:
    """The link budget and buffer at each track sample, recomputed from the track and the
    scenario with SPEC.md's formulas (``scenarios.link``, ``scenarios.buffer``): what the
    checker judges storage by. Where the position is unknown (a diverged state) there is no
    link (rate 0, SNR NaN); ``known`` marks the samples before the first such one.
    ``budget``: the whole link budget (station, distance, path loss), which the evidence check
    holds the logged ``/link`` to; None when made without it."""

    snr_db: Floats
    rate_mbps: Floats
    buffer_mb: Floats
    dropped_mb: Floats
    known: Bools
    budget: LinkBudget | None = None


def recompute_link(track: Track, scenario: Scenario) -> LinkRecomputed:
    """:class:`LinkRecomputed` of ``track``: the link at each sample, held until the next one
    (as the flight loop logs it), the buffer integrated from empty at the first sample."""
    finite = track.known_xyz
    budget = link_at(
        scenario,
        np.where(finite, track.x_m, 0.0),
        np.where(finite, track.y_m, 0.0),
        np.where(finite, track.alt_m, scenario.mission.altitude_m),
    )
    budget = known_only(budget, finite)
    rate, snr = budget.rate_mbps, budget.snr_db
    # a log whose t_s steps back (an evidence finding) must not step the buffer backwards
    t = np.maximum.accumulate(np.nan_to_num(track.t_s, nan=0.0)) if len(track.t_s) else track.t_s
    buf = integrate(t, rate, scenario.storage.capacity_mb, scenario.storage.video_mbps)
    known = np.cumprod(finite) > 0
    return LinkRecomputed(snr, rate, buf.buffer_mb, buf.dropped_mb, known, budget)


def known_only(budget: LinkBudget, finite: Bools) -> LinkBudget:
    """``budget`` with no station where the position it was computed at is not ``finite``."""
    return LinkBudget(
        station_index=np.where(finite, budget.station_index, NO_STATION),
        distance_m=np.where(finite, budget.distance_m, np.nan),
        pathloss_db=np.where(finite, budget.pathloss_db, np.nan),
        snr_db=np.where(finite, budget.snr_db, np.nan),
        rate_mbps=np.where(finite, budget.rate_mbps, 0.0),
    )
