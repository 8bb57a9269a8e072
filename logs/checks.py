"""Violation checks over a read flight log (SPEC.md "Check report").

Each check is a pure function of the log's frames and the scenario it is checked against
(``FlightLog.scenario_model``: the log's own ``/scenario``, or one the user gave; positions are
taken into its frame through WGS84), vectorized with numpy and shapely 2's array functions.
A check returns one :class:`Violation` per contiguous run of logged samples in violation:
``t_start_s``/``t_end_s`` are its first and last sample, ``worst`` the most extreme value in it
and ``lon``/``lat`` where that was. What ``worst`` measures, per kind:

- ``row``: the smallest separation (m) from the line; limit ``row_m``.
- ``dof``: the largest separation (m); limit ``dof_m``.
- ``no_fly``: the deepest penetration (m): the largest distance inside the zone's boundary;
  limit 0. A sample on the boundary is inside (a route must not touch a zone either).
  One run per zone; ``detail`` names it. The straight track between two consecutive samples
  outside a zone that enters it is a run too, from the one sample to the other (``detail``:
  "ZONE, crossed between two samples"), worst at the deepest point of the segment.
- ``storage_overflow``: megabytes of video dropped during the run, from the logged cumulative
  ``/link.dropped_mb`` (the checker trusts the logged link state and does not re-simulate the
  buffer); a sample is in violation when ``dropped_mb`` grew since the previous sample.
  Limit ``capacity_mb``; the place (lon/lat, ``chainage_m``) is the sample that lost the most
  (the first of equals), the span (``chainage_from_m``/``_to_m``) the whole run.
- ``loss_of_control``: samples whose state is non-finite (the simulation diverged), at or below
  the ground (the terrain's height, mean sea level without ``[terrain]``), stalled
  (``airspeed_mps`` below ``STALL_FRACTION`` of the mission airspeed) or upset (``|roll|`` more
  than ``UPSET_ROLL_MARGIN_DEG`` past ``aircraft.max_bank_deg``, or ``|pitch|`` over
  ``UPSET_PITCH_DEG``), plus the first sample at or
  after an ``/events`` message that reports a loss of control (FATAL level, or "loss of
  control" in its text). ``detail`` says which; ``worst``/``limit`` are those of the gravest
  cause present (ground: lowest altitude / the ground's height there; stall: lowest airspeed /
  stall airspeed; upset: largest angle / its limit; divergence and events: null / null).
- ``evidence`` (:func:`check_evidence`): the log does not cover the flight. ``worst``/``limit``
  per cause: a gap, a topic with no messages or one: the longest stretch without a message
  (s) / two log periods; a ``t_s`` off its log time: the largest difference (s) / one period;
  a logged ``/link`` that disagrees: the largest difference / 1 m (distance), 0.1 dB (path
  loss, SNR), 1 % of the recomputed rate or 1 MB (null / that bound where every sample of the
  run has a null on one side: no number to subtract; null / null for the station); an
  ``/aircraft/fix`` off ``/aircraft/state``: the largest distance (m) / 1 m (null / null for a
  fix that is not a place on Earth); a
  chunk that cannot be read at all: the seconds of log time it held / 0. Null / null where
  the file does not say what is lost: a file cut short (the rest of the flight is unknown), a
  failed data-section or summary CRC, a broken index or statistics record, a chunk read in
  part.
- ``terrain`` (:func:`logs.terrain_checks.check_terrain`, with ``[terrain]`` only): the height
  above the ground below ``aircraft.min_agl_m``; ``worst`` the least AGL (m). Samples over
  ground the DEM has no data for are runs of their own, ``worst`` null.
- ``incomplete``: the flight never reached the mission goal: no sample came within
  :func:`goal_radius_m` of ``mission.goal`` (a time limit, a crash, a log cut short). Judged from
  the track alone, because a foreign log's ``/events`` are free text. One violation at the last
  sample: ``t_start_s = t_end_s`` its time, ``worst`` its distance to the goal (m; null if no
  position was ever logged), ``limit`` the goal radius, the place the last known position.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from scenarios import Scenario
from scenarios.frame import lonlat_to_local

from .chainage import chainage_m, chainage_span_m
from .columns import Columns
from .evidence_checks import check_evidence
from .flight_checks import (
    check_altitude,
    check_dof,
    check_incomplete,
    check_loss_of_control,
    check_no_fly,
    check_row,
    check_storage_overflow,
)
from .link_recompute import LinkRecomputed, recompute_link
from .plannedroute import planned_route
from .schemas import EVENTS, EventLevel
from .terrain_checks import check_terrain, route_altitude_msl_m
from .track import Track, as_floats, nan_stat
from .violations import METRIC_KEYS, CheckReport, Violation, ViolationKind, json_number

if TYPE_CHECKING:
    from .reader import FlightLog

__all__ = ["METRIC_KEYS", "CheckReport", "Violation", "ViolationKind", "check_log", "metrics"]


def metrics(track: Track, link: LinkRecomputed, scenario: Scenario) -> dict[str, float | None]:
    """SPEC.md's metrics (null where the log has nothing to measure them from); the buffer's
    are the checker's recomputation."""
    sep = track.separation_m(scenario)
    finite = track.known_xy
    x, y = track.x_m[finite], track.y_m[finite]
    t = track.t_s[np.isfinite(track.t_s)]
    buffer, dropped = link.buffer_mb, link.dropped_mb
    crosstrack = as_floats(track.state["crosstrack_m"]) if len(track.t_s) else np.empty(0)
    return {
        "duration_s": float(t.max() - t.min()) if len(t) else 0.0,
        "distance_m": float(np.hypot(np.diff(x), np.diff(y)).sum()),  # horizontal path
        "min_separation_m": nan_stat(np.min, sep),
        "max_separation_m": nan_stat(np.max, sep),
        "max_buffer_mb": nan_stat(np.max, buffer),
        "dropped_mb": nan_stat(np.max, dropped) or 0.0,
        "max_crosstrack_m": nan_stat(np.max, np.abs(crosstrack)),
        "samples": len(track.t_s),
    }


def _with_chainage(found: list[Violation], track: Track, scenario: Scenario) -> list[Violation]:
    """Each violation with its chainage: of its worst point, and the span of the track samples
    from its start to its end (its worst point alone when none of them has a position)."""
    if not found:  # a clean log: the whole track's chainage is a tenth of its check
        return []
    line = scenario.infrastructure.line
    along = chainage_m(line, track.x_m, track.y_m)
    out = []
    for v in found:
        at = None
        if v.lon is not None and math.isfinite(v.lon):
            x, y = lonlat_to_local(v.lon, v.lat, scenario.origin)
            at = float(chainage_m(line, x, y))
        in_run = (track.t_s >= v.t_start_s) & (track.t_s <= v.t_end_s)
        span = chainage_span_m(along[in_run]) or (None if at is None else (at, at))
        lo, hi = span or (None, None)
        out.append(replace(v, chainage_m=at, chainage_from_m=lo, chainage_to_m=hi))
    return out


def _events(events: Columns, track: Track, scenario: Scenario) -> tuple[dict[str, Any], ...]:
    """``/events`` as plain data, each placed on the line: the chainage of the last known
    position at or before it (the first one for an event before any), None without one."""
    if len(events) == 0:
        return ()
    t = as_floats(events["t_s"])
    along = np.full(len(t), np.nan)
    known = np.flatnonzero(track.known_xy)
    if len(known):
        j = np.searchsorted(track.t_s[known], t, side="right") - 1
        i = known[np.clip(j, 0, len(known) - 1)]
        along = chainage_m(scenario.infrastructure.line, track.x_m[i], track.y_m[i])
    levels = {int(lv): lv.name.lower() for lv in EventLevel}
    levels_logged, messages = events["level"].tolist(), events["message"].tolist()
    return tuple(
        {
            "t_s": float(ti),
            "level": levels.get(int(lv), str(lv)),
            "message": str(msg),
            "chainage_m": json_number(a),
        }
        for ti, lv, msg, a in zip(t, levels_logged, messages, along, strict=True)
    )


def check_log(log: FlightLog) -> CheckReport:
    """Run every check on ``log`` (geometry from ``log.scenario_model``: its own ``/scenario``
    unless another replaced it); sorted by start time."""
    scenario = log.scenario_model
    track = Track.from_log(log)
    events = log.table(EVENTS.name)
    link = recompute_link(track, scenario)
    if log.own_scenario is None:
        logged_track, logged_link = track, link
    else:  # the logged /link is evidence of the flight its own /scenario describes
        logged_track = Track.as_logged(log)
        logged_link = recompute_link(logged_track, log.own_scenario)
    route = planned_route(log.route, scenario.origin, str(log.path))
    route_alt = route_altitude_msl_m(route, track, scenario)
    found = [
        *check_row(track, scenario),
        *check_dof(track, scenario),
        *check_no_fly(track, scenario),
        *check_storage_overflow(link, track, scenario),
        *check_loss_of_control(track, events, scenario),
        *check_incomplete(track, scenario),
        *check_altitude(track, route_alt, scenario),
        *check_terrain(track, scenario),
        *check_evidence(log, logged_track, logged_link),
    ]
    found.sort(key=lambda v: (v.t_start_s, v.kind.value))
    found = _with_chainage(found, track, scenario)
    return CheckReport(
        tuple(found),
        metrics(track, link, scenario),
        truncated=log.truncated,
        events=_events(events, track, scenario),
    )
