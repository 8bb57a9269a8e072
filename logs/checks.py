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
  the ground (``alt_m <= GROUND_ALT_M``; no terrain yet, the ground is mean sea level), stalled
  (``airspeed_mps`` below ``STALL_FRACTION`` of the mission airspeed) or upset (``|roll|`` more
  than ``UPSET_ROLL_MARGIN_DEG`` past ``aircraft.max_bank_deg``, or ``|pitch|`` over
  ``UPSET_PITCH_DEG``), plus the first sample at or
  after an ``/events`` message that reports a loss of control (FATAL level, or "loss of
  control" in its text). ``detail`` says which; ``worst``/``limit`` are those of the gravest
  cause present (ground: lowest altitude / 0; stall: lowest airspeed / stall airspeed; upset:
  largest angle / its limit; divergence and events: null / null).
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
- ``incomplete``: the flight never reached the mission goal: no sample came within
  :func:`goal_radius_m` of ``mission.goal`` (a time limit, a crash, a log cut short). Judged from
  the track alone, because a foreign log's ``/events`` are free text. One violation at the last
  sample: ``t_start_s = t_end_s`` its time, ``worst`` its distance to the goal (m; null if no
  position was ever logged), ``limit`` the goal radius, the place the last known position.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum
from functools import cached_property
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from scenarios import NoFlyZone, Scenario
from scenarios.buffer import integrate
from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.link import NO_STATION, LinkBudget, link_at, rate_mbps, station_name
from scenarios.runs import runs

from . import evidence
from .chainage import chainage_m, chainage_span_m, km_span_text
from .columns import Columns
from .plannedroute import planned_route
from .reader import FlightLog
from .schemas import EVENTS, FIX, LINK, STATE, STATE_FIELDS, EventLevel

GROUND_ALT_M = 0.0
STALL_FRACTION = 0.5
UPSET_ROLL_MARGIN_DEG = 30.0  # past the autopilot bank limit: no autopilot flies that
UPSET_PITCH_DEG = 30.0
# a logged x_m, y_m or alt_m beyond this (m) is not a place: a quarter of the way round the
# Earth from the origin, where the local frame (transverse Mercator) has long stopped meaning
# anything, or as high; the checker takes it as a diverged state
POSITION_LIMIT_M = 1.0e7
DROP_EPS_MB = 1e-9  # float noise in a cumulative counter is not lost video
CROSSING_POINTS = 65  # where the depth of a track segment through a no-fly zone is measured
# SPEC.md "Check report": the goal is reached when a sample comes within
# max(GOAL_RADIUS_S * airspeed_mps, GOAL_RADIUS_MIN_M) of it (fitl's flight loop ends on the
# sample that passes the goal, metres from it)
GOAL_RADIUS_S = 3.0
GOAL_RADIUS_MIN_M = 30.0
STALL_DETAIL = f"airspeed below {STALL_FRACTION:.0%} of the mission airspeed"
LOSS_OF_CONTROL_TEXT = re.compile(r"loss of control|lost control", re.IGNORECASE)

Bools = NDArray[np.bool_]
Floats = NDArray[np.float64]


class ViolationKind(Enum):
    ROW = "row"
    DOF = "dof"
    NO_FLY = "no_fly"
    STORAGE_OVERFLOW = "storage_overflow"
    LOSS_OF_CONTROL = "loss_of_control"
    INCOMPLETE = "incomplete"
    EVIDENCE = "evidence"
    ALTITUDE = "altitude"


@dataclass(frozen=True)
class Violation:
    """One contiguous run of samples in violation (SPEC.md "Check report")."""

    kind: ViolationKind
    t_start_s: float
    t_end_s: float
    worst: float | None
    limit: float | None
    lon: float
    lat: float
    detail: str = ""
    # where along the infrastructure line (m from its first vertex; logs.chainage): of the
    # worst sample, and the span the violating samples cover; None where no position is known
    chainage_m: float | None = None
    chainage_from_m: float | None = None
    chainage_to_m: float | None = None

    def __post_init__(self) -> None:
        if not self.t_start_s <= self.t_end_s:
            raise ValueError(f"violation ends before it starts: {self.t_start_s} > {self.t_end_s}")

    def to_dict(self) -> dict[str, Any]:
        out = {
            "kind": self.kind.value,
            "t_start_s": self.t_start_s,
            "t_end_s": self.t_end_s,
            "worst": _json_number(self.worst),
            "limit": _json_number(self.limit),
            "lon": _json_number(self.lon),
            "lat": _json_number(self.lat),
            "chainage_m": _json_number(self.chainage_m),
            "chainage_from_m": _json_number(self.chainage_from_m),
            "chainage_to_m": _json_number(self.chainage_to_m),
        }
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(frozen=True)
class CheckReport:
    """The verdict on one log: ``ok`` iff no violations. ``truncated`` is carried from the log:
    a cut log is checked as far as it goes, and says so."""

    violations: tuple[Violation, ...]
    metrics: dict[str, float | None]
    truncated: bool = False
    # /events, each {"t_s", "level" (foxglove.LogLevel name), "message", "chainage_m"}
    events: tuple[dict[str, Any], ...] = ()
    ok: bool = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ok", not self.violations)

    def to_dict(self) -> dict[str, Any]:
        """SPEC.md's check report (``fitl check --json``), plus ``truncated``."""
        return {
            "ok": self.ok,
            "violations": [v.to_dict() for v in self.violations],
            "metrics": {k: _json_number(v) for k, v in self.metrics.items()},
            "truncated": self.truncated,
            "events": list(self.events),
        }

    def summary_lines(self) -> list[str]:
        """Human summary for ``fitl check`` without ``--json``."""
        n = len(self.violations)
        head = "OK: no violations" if self.ok else f"FAIL: {n} violation{'s' * (n != 1)}"
        if self.truncated:
            head += " in a truncated log (checked up to its last readable sample)"
        lines = [head]
        for v in self.violations:
            worst = "-" if v.worst is None else f"{v.worst:.1f}"
            limit = "-" if v.limit is None else f"{v.limit:g}"
            detail = f" ({v.detail})" if v.detail else ""
            lines.append(
                f"  {v.kind.value:<16} {km_span_text(v.chainage_from_m, v.chainage_to_m)}"
                f"  t={v.t_start_s:.1f}-{v.t_end_s:.1f} s  worst {worst}"
                f" (limit {limit}) at {v.lon:.6f}, {v.lat:.6f}{detail}"
            )
        m = self.metrics
        lines.append("  ".join(f"{k}={_fmt(m[k])}" for k in METRIC_KEYS if k in m))
        return lines


METRIC_KEYS = (
    "duration_s",
    "distance_m",
    "min_separation_m",
    "max_separation_m",
    "max_buffer_mb",
    "dropped_mb",
    "max_crosstrack_m",
)


def _fmt(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.1f}"


def _number(value: float) -> str:
    """A logged number as the user reads it: 6 digits, "inf", "null" for NaN (a JSON null)."""
    return "null" if math.isnan(value) else f"{value:.6g}"


def _json_number(value: float | None) -> float | None:
    if value is None or isinstance(value, int):
        return value
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class Track:
    """The flown samples as arrays: sim time (s), local position (m), from ``/aircraft/state``
    (which the reader guarantees; ``/aircraft/fix`` is only for Foxglove's map)."""

    t_s: Floats
    x_m: Floats
    y_m: Floats
    alt_m: Floats
    state: Columns  # every /aircraft/state field, for the checks that read more than these
    _separation: dict[int, Floats] = field(default_factory=dict, repr=False, compare=False)

    @cached_property
    def known_xy(self) -> Bools:
        """Where the horizontal position is known (finite; :func:`plausible_m` made an absurd
        one NaN)."""
        return np.isfinite(self.x_m) & np.isfinite(self.y_m)

    @cached_property
    def known_xyz(self) -> Bools:
        """Where the whole position, altitude included, is known: elsewhere the state diverged."""
        return self.known_xy & np.isfinite(self.alt_m)

    @cached_property
    def points(self) -> NDArray[np.object_]:
        """The positions as shapely points (made once: shapely.points is the costly part);
        None where the position is not known, which shapely's functions take as missing (a
        NaN point makes GEOS raise in some of them)."""
        known = self.known_xy
        out = np.full(len(self.x_m), None, dtype=object)
        out[known] = shapely.points(self.x_m[known], self.y_m[known])
        return out

    def separation_m(self, scenario: Scenario) -> Floats:
        """:func:`separation_m` of the track, computed once per infrastructure line."""
        line = scenario.infrastructure.line
        key = id(line)
        if key not in self._separation:
            with np.errstate(invalid="ignore"):
                sep = shapely.distance(line, self.points)
            self._separation[key] = np.where(self.known_xy, sep, np.nan)
        return self._separation[key]

    @staticmethod
    def from_log(log: FlightLog) -> Track:
        """The track in the local frame of ``log.scenario_model``, the scenario it is checked
        against: positions logged in the frame of another (``log.own_scenario``, when
        ``fitl check --scenario`` gave one about another origin) are taken through WGS84."""
        written = Track.as_logged(log)
        own = log.own_scenario
        if own is None or own.origin == log.scenario_model.origin:
            return written
        finite = np.isfinite(written.x_m) & np.isfinite(written.y_m)
        lon, lat = local_to_lonlat(written.x_m, written.y_m, own.origin)
        x, y = lonlat_to_local(lon, lat, log.scenario_model.origin)
        # PROJ maps a NaN (a diverged state) to inf: it stays the NaN it was
        x_m, y_m = np.where(finite, x, np.nan), np.where(finite, y, np.nan)
        return Track(written.t_s, x_m, y_m, written.alt_m, written.state)

    @staticmethod
    def as_logged(log: FlightLog) -> Track:
        """The track as ``/aircraft/state`` logged it: in the local frame of the log's own
        ``/scenario`` (``log.own_scenario`` when another replaced it)."""
        state = log.table(STATE.name)
        return Track(
            t_s=_floats(state["t_s"]),
            x_m=plausible_m(state["x_m"]),
            y_m=plausible_m(state["y_m"]),
            alt_m=plausible_m(state["alt_m"]),
            state=state,
        )

    def lonlat(self, i: int, origin: tuple[float, float]) -> tuple[float, float]:
        if not (math.isfinite(self.x_m[i]) and math.isfinite(self.y_m[i])):
            return math.nan, math.nan
        lon, lat = local_to_lonlat(self.x_m[i], self.y_m[i], origin)
        return float(lon), float(lat)


def _floats(values: Any) -> Floats:
    return np.asarray(values, dtype=float)


def plausible_m(values: Any) -> Floats:
    """A logged coordinate (m), NaN where it is not finite or farther than
    :data:`POSITION_LIMIT_M` from the origin: no aircraft is there, the simulation (or the
    writer) diverged, and geometry on such a number overflows."""
    v = _floats(values)
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(v) <= POSITION_LIMIT_M, v, np.nan)


def separation_m(scenario: Scenario, x_m: Floats, y_m: Floats) -> Floats:
    """Horizontal distance (m) from each point to the nearest point of the infrastructure line
    (SPEC.md "Check report"); NaN where the position is not finite."""
    with np.errstate(invalid="ignore"):  # a NaN position gives NaN, as it should
        sep = shapely.distance(scenario.infrastructure.line, shapely.points(x_m, y_m))
    return np.where(np.isfinite(x_m) & np.isfinite(y_m), sep, np.nan)


def _violations(
    kind: ViolationKind,
    track: Track,
    scenario: Scenario,
    mask: Bools,
    value: Floats,
    pick: Callable[[Floats], int],
    limit: float | None,
    detail: str = "",
) -> list[Violation]:
    out = []
    for a, b in runs(mask):
        i = a + pick(value[a : b + 1])
        lon, lat = track.lonlat(i, scenario.origin)
        out.append(
            Violation(
                kind,
                float(track.t_s[a]),
                float(track.t_s[b]),
                float(value[i]),
                limit,
                lon,
                lat,
                detail,
            )
        )
    return out


# -- the checks ----------------------------------------------------------------------------------


def check_row(track: Track, scenario: Scenario) -> list[Violation]:
    """Separation below ``row_m`` (the right of way); worst = the smallest separation, m."""
    sep = track.separation_m(scenario)
    row = scenario.infrastructure.row_m
    with np.errstate(invalid="ignore"):
        mask = sep < row
    return _violations(ViolationKind.ROW, track, scenario, mask, sep, np.argmin, row)


def check_dof(track: Track, scenario: Scenario) -> list[Violation]:
    """Separation above ``dof_m`` (the camera's depth of field); worst = the largest, m."""
    sep = track.separation_m(scenario)
    dof = scenario.infrastructure.dof_m
    with np.errstate(invalid="ignore"):
        mask = sep > dof
    return _violations(ViolationKind.DOF, track, scenario, mask, sep, np.argmax, dof)


def check_no_fly(track: Track, scenario: Scenario) -> list[Violation]:
    """Samples inside (or on the edge of) a no-fly zone, and the straight segments between two
    consecutive samples outside it that enter it (a narrow zone flown through between two
    fixes); worst = deepest penetration, m."""
    points = track.points
    known = track.known_xy
    segments = np.flatnonzero(known[:-1] & known[1:])  # from sample i to i + 1
    out = []
    for zone in scenario.no_fly:
        inside = shapely.intersects(zone.polygon, points)  # a None point: False
        if inside.any():
            depth = np.where(inside, shapely.distance(zone.polygon.boundary, points), np.nan)
            out += _violations(
                ViolationKind.NO_FLY, track, scenario, inside, depth, np.nanargmax, 0.0, zone.name
            )
        out += _crossings(
            track, scenario, zone, segments[~inside[segments] & ~inside[segments + 1]]
        )
    return out


def _crossings(
    track: Track, scenario: Scenario, zone: NoFlyZone, segments: NDArray[np.int64]
) -> list[Violation]:
    """The ``segments`` (their first samples' indices; both ends outside ``zone``) that enter
    ``zone``: one violation per run of consecutive ones, from the sample before to the sample
    after, at the deepest point of the track inside the zone (measured at
    :data:`CROSSING_POINTS` points along each part inside)."""
    x0, y0 = track.x_m[segments], track.y_m[segments]
    x1, y1 = track.x_m[segments + 1], track.y_m[segments + 1]
    # boxes first: only a segment whose bounding box meets the zone's is made a line
    xmin, ymin, xmax, ymax = zone.polygon.bounds
    near = (np.minimum(x0, x1) <= xmax) & (np.maximum(x0, x1) >= xmin)
    near &= (np.minimum(y0, y1) <= ymax) & (np.maximum(y0, y1) >= ymin)
    if not near.any():
        return []
    ends = np.stack([np.column_stack([x0, y0]), np.column_stack([x1, y1])], axis=1)[near]
    lines = shapely.linestrings(ends)
    entered = shapely.intersects(zone.polygon, lines)
    if not entered.any():
        return []
    first = segments[near][entered]
    pieces = shapely.intersection(zone.polygon, lines[entered])  # lines or, touching, points
    length = shapely.length(pieces)
    step = np.where(length > 0.0, length / (CROSSING_POINTS - 1), 1.0)  # 0: a touch, a point
    coords, which = shapely.get_coordinates(shapely.segmentize(pieces, step), return_index=True)
    depth = shapely.distance(zone.polygon.boundary, shapely.points(coords))
    out = []
    for a, b in runs(np.isin(np.arange(first[0], first[-1] + 1), first)):
        in_run = (first[which] >= first[0] + a) & (first[which] <= first[0] + b)
        k = int(np.flatnonzero(in_run)[np.argmax(depth[in_run])])
        lon, lat = local_to_lonlat(coords[k, 0], coords[k, 1], scenario.origin)
        out.append(
            Violation(
                ViolationKind.NO_FLY,
                float(track.t_s[first[0] + a]),
                float(track.t_s[first[0] + b + 1]),
                float(depth[k]),
                0.0,
                float(lon),
                float(lat),
                f"{zone.name}, crossed between two samples",
            )
        )
    return out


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
    budget = _known(budget, finite)
    rate, snr = budget.rate_mbps, budget.snr_db
    # a log whose t_s steps back (an evidence finding) must not step the buffer backwards
    t = np.maximum.accumulate(np.nan_to_num(track.t_s, nan=0.0)) if len(track.t_s) else track.t_s
    buf = integrate(t, rate, scenario.storage.capacity_mb, scenario.storage.video_mbps)
    known = np.cumprod(finite) > 0
    return LinkRecomputed(snr, rate, buf.buffer_mb, buf.dropped_mb, known, budget)


def _known(budget: LinkBudget, finite: Bools) -> LinkBudget:
    """``budget`` with no station where the position it was computed at is not ``finite``."""
    return LinkBudget(
        station_index=np.where(finite, budget.station_index, NO_STATION),
        distance_m=np.where(finite, budget.distance_m, np.nan),
        pathloss_db=np.where(finite, budget.pathloss_db, np.nan),
        snr_db=np.where(finite, budget.snr_db, np.nan),
        rate_mbps=np.where(finite, budget.rate_mbps, 0.0),
    )


def check_storage_overflow(
    link: LinkRecomputed, track: Track, scenario: Scenario
) -> list[Violation]:
    """Video lost to a full buffer, from the recomputed cumulative ``dropped_mb`` (never the
    logged one); worst = the megabytes lost during the run, placed at the sample that lost
    the most (the first of equals)."""
    dropped = link.dropped_mb
    before = np.concatenate([[0.0], dropped[:-1]])
    mask = dropped - before > DROP_EPS_MB
    lost = dropped - before
    out = []
    for a, b in runs(mask):
        # worst is the run's total, reached at its end; its place is where the most was lost
        # (equal to DROP_EPS_MB: a cumulative counter's differences carry float noise)
        seg = lost[a : b + 1]
        i = a + int(np.flatnonzero(seg >= seg.max() - DROP_EPS_MB)[0])
        lon, lat = track.lonlat(i, scenario.origin)
        out.append(
            Violation(
                ViolationKind.STORAGE_OVERFLOW,
                float(track.t_s[a]),
                float(track.t_s[b]),
                float(dropped[b] - before[a]),
                scenario.storage.capacity_mb,
                lon,
                lat,
            )
        )
    return out


def _where_at(track: Track, scenario: Scenario, t_s: float) -> tuple[float, float]:
    if len(track.t_s) == 0:
        return math.nan, math.nan
    i = int(np.clip(np.searchsorted(track.t_s, t_s), 0, len(track.t_s) - 1))
    return track.lonlat(i, scenario.origin)


def loss_of_control_event_times(events: Columns) -> Floats:
    """Times (s) of ``/events`` messages that report a loss of control."""
    if len(events) == 0:
        return np.empty(0)
    said = [LOSS_OF_CONTROL_TEXT.search(m) is not None for m in events["message"].tolist()]
    hit = (np.asarray(events["level"]) >= int(EventLevel.FATAL)) | np.array(said, dtype=bool)
    return _floats(events["t_s"])[hit]


def check_loss_of_control(track: Track, events: Columns, scenario: Scenario) -> list[Violation]:
    """Diverged, hit the ground, too slow, upset or reported (see the module docstring)."""
    st = track.state
    n = len(track.t_s)
    if n == 0:
        return []
    diverged = ~track.known_xyz
    alt = track.alt_m
    airspeed = _floats(st["airspeed_mps"])
    roll = np.abs(_floats(st["roll_deg"]))
    pitch = np.abs(_floats(st["pitch_deg"]))
    stall_mps = STALL_FRACTION * scenario.mission.airspeed_mps
    roll_limit = scenario.aircraft.max_bank_deg + UPSET_ROLL_MARGIN_DEG
    with np.errstate(invalid="ignore"):
        ground = alt <= GROUND_ALT_M
        stall = airspeed < stall_mps  # NaN (not logged) compares False: no evidence
        rolled = roll > roll_limit
        pitched = pitch > UPSET_PITCH_DEG
    reported = np.zeros(n, dtype=bool)
    times = loss_of_control_event_times(events)
    if len(times):
        idx = np.searchsorted(track.t_s, times)
        reported[np.clip(idx, 0, n - 1)] = True

    mask = diverged | ground | stall | rolled | pitched | reported
    out = []
    for a, b in runs(mask):
        s = slice(a, b + 1)
        causes = [
            name
            for name, m in (
                ("diverged", diverged),
                ("hit the ground", ground),
                ("reported", reported),
                (STALL_DETAIL, stall),
                ("upset", rolled | pitched),
            )
            if m[s].any()
        ]
        worst, limit, i = None, None, a
        if ground[s].any():
            i = a + int(np.nanargmin(np.where(ground[s], alt[s], np.inf)))
            worst, limit = float(alt[i]), GROUND_ALT_M
        elif not diverged[s].any() and stall[s].any():
            i = a + int(np.nanargmin(np.where(stall[s], airspeed[s], np.inf)))
            worst, limit = float(airspeed[i]), stall_mps
        elif not diverged[s].any() and rolled[s].any():
            i = a + int(np.nanargmax(np.where(rolled[s], roll[s], -np.inf)))
            worst, limit = float(roll[i]), roll_limit
        elif not diverged[s].any() and pitched[s].any():
            i = a + int(np.nanargmax(np.where(pitched[s], pitch[s], -np.inf)))
            worst, limit = float(pitch[i]), UPSET_PITCH_DEG
        lon, lat = track.lonlat(i, scenario.origin)
        if math.isnan(lon):  # diverged here: report the last finite place before it
            finite = np.flatnonzero(
                np.isfinite(track.x_m[: b + 1]) & np.isfinite(track.y_m[: b + 1])
            )
            if len(finite):
                lon, lat = track.lonlat(int(finite[-1]), scenario.origin)
        out.append(
            Violation(
                ViolationKind.LOSS_OF_CONTROL,
                float(track.t_s[a]),
                float(track.t_s[b]),
                worst,
                limit,
                lon,
                lat,
                ", ".join(causes),
            )
        )
    return out


def goal_radius_m(scenario: Scenario) -> float:
    """How close (m, horizontal) a sample must come to ``mission.goal`` for the flight to have
    reached it (SPEC.md): ``max(GOAL_RADIUS_S * airspeed_mps, GOAL_RADIUS_MIN_M)``."""
    return max(GOAL_RADIUS_S * scenario.mission.airspeed_mps, GOAL_RADIUS_MIN_M)


def check_incomplete(track: Track, scenario: Scenario) -> list[Violation]:
    """The goal never reached (see the module docstring); an empty track has no last sample to
    report at and yields nothing (the reader refuses a log without ``/aircraft/state``)."""
    n = len(track.t_s)
    if n == 0:
        return []
    gx, gy = scenario.mission.goal
    to_goal = np.hypot(track.x_m - gx, track.y_m - gy)  # NaN where the position is not known
    finite = np.flatnonzero(np.isfinite(to_goal))
    radius = goal_radius_m(scenario)
    if len(finite) and to_goal[finite].min() <= radius:
        return []
    if len(finite):
        last = int(finite[-1])  # a diverged end has no position: the last one known
        closest = int(finite[np.argmin(to_goal[finite])])
        worst: float | None = float(to_goal[last])
        lon, lat = track.lonlat(last, scenario.origin)
        detail = f"ended {to_goal[last]:.0f} m from the goal"
        if closest != last:  # it turned away, or got lost: say how near it came
            detail += f", closest {to_goal[closest]:.0f} m at t={track.t_s[closest]:.1f} s"
    else:
        worst, lon, lat, detail = None, math.nan, math.nan, "no position logged"
    t_end = float(track.t_s[n - 1])
    return [Violation(ViolationKind.INCOMPLETE, t_end, t_end, worst, radius, lon, lat, detail)]


def check_altitude(track: Track, route_alt_m: Floats, scenario: Scenario) -> list[Violation]:
    """More than ``mission.altitude_tol_m`` above or below the route's altitude at the route
    point nearest the aircraft; worst = the largest deviation (m, + above, - below)."""
    dev = track.alt_m - route_alt_m
    tol = scenario.mission.altitude_tol_m
    with np.errstate(invalid="ignore"):  # a diverged (NaN) altitude is a loss of control
        mask = np.abs(dev) > tol
    out = _violations(ViolationKind.ALTITUDE, track, scenario, mask, np.abs(dev), np.nanargmax, tol)
    return [
        Violation(
            v.kind,
            v.t_start_s,
            v.t_end_s,
            float(dev[i]),
            v.limit,
            v.lon,
            v.lat,
            f"{abs(dev[i]):.0f} m {'above' if dev[i] > 0 else 'below'} the route's"
            f" {route_alt_m[i]:.0f} m",
        )
        for v, (a, b) in zip(out, runs(mask), strict=True)
        for i in [a + int(np.nanargmax(np.abs(dev[a : b + 1])))]
    ]


def check_evidence(log: FlightLog, track: Track, link: LinkRecomputed) -> list[Violation]:
    """Whether the log covers the flight (SPEC.md ``evidence``): what the reader found damaged
    (a cut, a failed CRC, a broken summary), required topics with gaps, too few samples or a
    ``t_s`` off its log time, and a logged ``/link`` that disagrees with the recomputation.
    ``track`` and ``link``: as logged, and recomputed for the log's own ``/scenario`` (the one
    its ``/link`` was written for, whichever scenario the flight is checked against)."""
    scenario = log.own_scenario or log.scenario_model
    span = _span(log)
    out = []
    if log.truncated and not log.damage:  # a FlightLog from an adapter that only knows this
        out.append(_evidence(track, scenario, span[1], span[1], None, None, "the log is cut short"))
    for d in log.damage:
        t0 = span[0] if d.t_start_s is None else d.t_start_s
        t1 = span[1] if d.t_end_s is None else max(d.t_end_s, t0)
        limit = None if d.lost_s is None else 0.0  # no second of the log may be lost
        out.append(_evidence(track, scenario, t0, t1, d.lost_s, limit, d.what))
    period = 1.0 / scenario.sim.log_rate_hz
    for topic in log.evidence_topics:
        times = log.table(topic).log_time_s
        if len(times) < 2:
            what = "no messages" if len(times) == 0 else "a single message"
            # worst: the longest stretch of the span the topic leaves without a message
            uncovered = float(np.diff(np.concatenate([[span[0]], times, [span[1]]])).max())
            limit = evidence.GAP_PERIODS * period
            detail = f"{topic}: {what}"
            out.append(_evidence(track, scenario, *span, uncovered, limit, detail))
            continue
        for g in evidence.gaps(times, span, period):
            how = (
                f"a gap of {g.longest_s:.1f} s"
                if g.count == 1
                else (f"{g.count} gaps, the longest {g.longest_s:.1f} s")
            )
            detail = f"{topic}: {how} between t={g.t_start_s:.1f} and {g.t_end_s:.1f} s"
            limit = evidence.GAP_PERIODS * period
            t0, t1 = g.t_start_s, g.t_end_s
            out.append(_evidence(track, scenario, t0, t1, g.longest_s, limit, detail))
    for topic in (STATE.name, LINK.name):
        table = log.table(topic)
        lag = np.abs(_floats(table["t_s"]) - table.log_time_s)
        with np.errstate(invalid="ignore"):
            off = ~(lag <= period + evidence.TIME_TOL_S)
        for a, b in runs(off):
            detail = f"{topic}: t_s differs from its message's log time by over {period:g} s"
            t0, t1 = float(table.log_time_s[a]), float(table.log_time_s[b])
            worst = _nan_stat(np.max, lag[a : b + 1])  # None: t_s null (NaN) all through the run
            out.append(_evidence(track, scenario, t0, t1, worst, period, detail))
    out += _link_disagreement(log, track, link, scenario)
    out += _fix_disagreement(log, track, scenario)
    if STATE.name in log.evidence_topics:  # (a positions-only log's state is made, not logged)
        out += _missing_state_values(log, track, scenario)
    return out


def _missing_state_values(log: FlightLog, track: Track, scenario: Scenario) -> list[Violation]:
    """``/aircraft/state`` values other than the position and ``t_s`` (which have their own
    findings) that are null, not finite or beyond :data:`POSITION_LIMIT_M` in magnitude where
    the position is known: the log does not say what the aircraft did there. A diverged
    sample (no position) is a loss of control instead."""
    state = log.table(STATE.name)
    known = track.known_xyz
    out = []
    for name in STATE_FIELDS:
        if name in ("t_s", "x_m", "y_m", "alt_m"):
            continue
        missing = np.isnan(plausible_m(state[name])) & known
        for a, b in runs(missing):
            detail = (
                f"/aircraft/state: {name} is null or not a number a flight gives"
                f" ({_number(_floats(state[name])[a])}) at t={track.t_s[a]:.1f} s"
            )
            t0, t1 = float(state.log_time_s[a]), float(state.log_time_s[b])
            out.append(_evidence(track, scenario, t0, t1, None, None, detail))
    return out


def _fix_disagreement(log: FlightLog, track: Track, scenario: Scenario) -> list[Violation]:
    """``/aircraft/fix`` that is not a place on Earth (latitude outside [-90, 90], longitude
    outside [-180, 180], null), or, in a log with its own ``/aircraft/state``, more than
    :data:`~logs.evidence.FIX_TOL_M` from the state's position (``scenario``'s frame) at its
    log time: the same sample's, or the track interpolated between the two around it. A log
    made from positions alone (``logs.foreign``) has no other track to hold its fixes to."""
    fix = log.table(FIX.name)
    if len(fix) == 0:
        return []
    t = fix.log_time_s
    lat, lon = _floats(fix["latitude"]), _floats(fix["longitude"])
    alt = _floats(fix["altitude"])
    with np.errstate(invalid="ignore"):
        on_earth = (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)  # NaN: False
        on_earth &= np.abs(alt) <= POSITION_LIMIT_M
    unknown = np.zeros(len(t), dtype=bool)  # where the state has no position either
    off_m = np.full(len(t), np.nan)
    state_t = log.table(STATE.name).log_time_s
    if STATE.name in log.evidence_topics and len(state_t):
        j = np.clip(np.searchsorted(state_t, t), 0, len(state_t) - 1)
        same = state_t[j] == t
        x, y = (np.where(same, v[j], np.interp(t, state_t, v)) for v in (track.x_m, track.y_m))
        unknown = ~(np.isfinite(x) & np.isfinite(y))
        fx, fy = lonlat_to_local(np.where(on_earth, lon, 0.0), np.where(on_earth, lat, 0.0),
                                 scenario.origin)  # fmt: skip
        during = (t >= state_t[0]) & (t <= state_t[-1])
        off_m = np.where(on_earth & during & ~unknown, np.hypot(fx - x, fy - y), np.nan)
    out = []
    for a, b in runs(~on_earth & ~unknown):  # a diverged state logs no fix either: no news
        detail = (
            f"/aircraft/fix: latitude {_number(lat[a])}, longitude {_number(lon[a])},"
            f" altitude {_number(alt[a])} is not a place on Earth at t={t[a]:.1f} s"
        )
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), None, None, detail))
    with np.errstate(invalid="ignore"):
        apart = off_m > evidence.FIX_TOL_M
    for a, b in runs(apart):
        i = a + int(np.nanargmax(off_m[a : b + 1]))
        detail = (
            f"/aircraft/fix is {off_m[i]:.1f} m from /aircraft/state's position at t={t[i]:.1f} s"
        )
        worst, limit = float(off_m[i]), evidence.FIX_TOL_M
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), worst, limit, detail))
    return out


def _span(log: FlightLog) -> tuple[float, float]:
    """The log-time span (s) the required topics cover together."""
    firsts, lasts = [], []
    for topic in log.evidence_topics:
        index = log.table(topic).log_time_s
        if len(index):
            firsts.append(float(index[0]))
            lasts.append(float(index[-1]))
    return (min(firsts), max(lasts)) if firsts else (0.0, 0.0)


def _evidence(
    track: Track,
    scenario: Scenario,
    t_start_s: float,
    t_end_s: float,
    worst: float | None,
    limit: float | None,
    detail: str,
) -> Violation:
    lon, lat = _where_at(track, scenario, t_start_s)
    return Violation(
        ViolationKind.EVIDENCE, t_start_s, max(t_end_s, t_start_s), worst, limit, lon, lat, detail
    )


def _link_disagreement(
    log: FlightLog, track: Track, link: LinkRecomputed, scenario: Scenario
) -> list[Violation]:
    """The logged ``/link`` against the link recomputed from the track for ``scenario`` (the
    track in its frame), at the ``/link`` samples: the station chosen, distance to 1 m, path
    loss and SNR to 0.1 dB, rate to 1 % (of the rates of an SNR within 0.1 dB), buffer and
    lost video to 1 MB (only where the position is known)."""
    logged = log.table(LINK.name)
    if len(logged) == 0 or len(track.t_s) == 0:
        return []
    t = _floats(logged["t_s"])
    same_times = len(t) == len(track.t_s) and np.array_equal(t, track.t_s)
    if same_times and link.budget is not None:
        budget, buf, drop, known = link.budget, link.buffer_mb, link.dropped_mb, link.known
        x, y, alt = track.x_m, track.y_m, track.alt_m
    else:  # another writer's rates: the track interpolated to the /link times
        x, y, alt = (np.interp(t, track.t_s, v) for v in (track.x_m, track.y_m, track.alt_m))
        finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(alt)
        budget = link_at(scenario, np.nan_to_num(x), np.nan_to_num(y), np.nan_to_num(alt))
        budget = _known(budget, finite)
        buf, drop = (np.interp(t, track.t_s, v) for v in (link.buffer_mb, link.dropped_mb))
        first_unknown = track.t_s[~link.known][:1]
        known = finite & (t < first_unknown[0] if len(first_unknown) else True)
        # beyond the track's ends interp holds its end: no position to recompute from (a
        # state that starts late or stops early is a gap)
        known &= (t >= track.t_s[0]) & (t <= track.t_s[-1])
    snr = budget.snr_db
    radio = scenario.radio
    with np.errstate(invalid="ignore"):  # no station: NaN, rate 0
        low = np.where(np.isfinite(snr), rate_mbps(radio, snr - evidence.SNR_TOL_DB), 0.0)
        high = np.where(np.isfinite(snr), rate_mbps(radio, snr + evidence.SNR_TOL_DB), 0.0)
    differ = evidence.disagrees
    checks = (
        ("distance_m", "m", budget.distance_m, differ, evidence.DISTANCE_TOL_M),
        ("pathloss_db", "dB", budget.pathloss_db, differ, evidence.PATHLOSS_TOL_DB),
        ("snr_db", "dB", snr, differ, evidence.SNR_TOL_DB),
        ("rate_mbps", "Mbit/s", budget.rate_mbps, None, evidence.RATE_TOL),
        ("buffer_mb", "MB", buf, differ, evidence.BUFFER_TOL_MB),
        ("dropped_mb", "MB", drop, differ, evidence.BUFFER_TOL_MB),
    )
    out = _station_disagreement(logged, t, (x, y, alt), budget, known, track, scenario)
    for name, unit, expected, disagrees, limit in checks:
        got = _floats(logged[name])
        if disagrees is None:
            bad = evidence.rate_disagrees(got, low, high) & known
        else:
            bad = disagrees(got, expected, limit) & known
        for a, b in runs(bad):
            diff = np.abs(got[a : b + 1] - expected[a : b + 1])
            worst = float(np.nanmax(diff)) if np.isfinite(diff).any() else None
            i = a + (int(np.nanargmax(diff)) if worst is not None else 0)
            detail = (
                f"/link {name} disagrees with the link budget and buffer recomputed from the"
                f" track: logged {_fmt(got[i])}, recomputed {_fmt(expected[i])} {unit}"
                f" at t={t[i]:.1f} s"
            )
            if disagrees is None:  # the rate's tolerance is a fraction of it: in Mbit/s there
                limit = float(evidence.RATE_TOL * expected[i])
            out.append(_evidence(track, scenario, float(t[a]), float(t[b]), worst, limit, detail))
    return out


def _station_disagreement(
    logged: Columns,
    t: Floats,
    xyz_m: tuple[Floats, Floats, Floats],
    budget: LinkBudget,
    known: Bools,
    track: Track,
    scenario: Scenario,
) -> list[Violation]:
    """The logged ``/link`` station against the best one (SPEC.md: the highest rate, ties the
    highest SNR). Another station of the scenario passes where it ties within the tolerances
    (its rate within the best's band, its SNR within 0.1 dB of the best's)."""
    names = np.array(
        [station_name(scenario, k) for k in range(len(scenario.base_stations))] + [None],
        dtype=object,
    )
    expected = names[budget.station_index]  # index -1: the None at the end
    got = np.asarray(logged["station"], dtype=object)
    bad = (got != expected) & known
    for station in scenario.base_stations:
        tie = np.flatnonzero(bad & (got == station.name))
        if not len(tie):
            continue
        alone = replace(scenario, base_stations=(station,))
        its = link_at(alone, *(v[tie] for v in xyz_m))
        best_snr, best_rate = budget.snr_db[tie], budget.rate_mbps[tie]
        with np.errstate(invalid="ignore"):
            ok = (its.station_index == 0) & (its.snr_db >= best_snr - evidence.SNR_TOL_DB)
            ok &= its.rate_mbps >= best_rate * (1.0 - evidence.RATE_TOL) - evidence.RATE_TOL_MBPS
        bad[tie[ok]] = False
    out = []
    for a, b in runs(bad):
        detail = (
            f"/link station is {got[a]!r}, where the link budget recomputed from the track"
            f" chooses {expected[a]!r} at t={t[a]:.1f} s"
        )
        out.append(_evidence(track, scenario, float(t[a]), float(t[b]), None, None, detail))
    return out


# -- metrics and the report ----------------------------------------------------------------------


def _nan_stat(fn: Callable[[Floats], Any], values: Floats) -> float | None:
    finite = values[np.isfinite(values)]
    return float(fn(finite)) if len(finite) else None


def metrics(track: Track, link: LinkRecomputed, scenario: Scenario) -> dict[str, float | None]:
    """SPEC.md's metrics (null where the log has nothing to measure them from); the buffer's
    are the checker's recomputation."""
    sep = track.separation_m(scenario)
    finite = track.known_xy
    x, y = track.x_m[finite], track.y_m[finite]
    t = track.t_s[np.isfinite(track.t_s)]
    buffer, dropped = link.buffer_mb, link.dropped_mb
    crosstrack = _floats(track.state["crosstrack_m"]) if len(track.t_s) else np.empty(0)
    return {
        "duration_s": float(t.max() - t.min()) if len(t) else 0.0,
        "distance_m": float(np.hypot(np.diff(x), np.diff(y)).sum()),  # horizontal path
        "min_separation_m": _nan_stat(np.min, sep),
        "max_separation_m": _nan_stat(np.max, sep),
        "max_buffer_mb": _nan_stat(np.max, buffer),
        "dropped_mb": _nan_stat(np.max, dropped) or 0.0,
        "max_crosstrack_m": _nan_stat(np.max, np.abs(crosstrack)),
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
    t = _floats(events["t_s"])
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
            "chainage_m": _json_number(a),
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
    route_alt = (
        route.altitude_at_m(track.points, scenario.mission.altitude_m)
        if route is not None
        else np.full(len(track.t_s), scenario.mission.altitude_m)
    )
    found = [
        *check_row(track, scenario),
        *check_dof(track, scenario),
        *check_no_fly(track, scenario),
        *check_storage_overflow(link, track, scenario),
        *check_loss_of_control(track, events, scenario),
        *check_incomplete(track, scenario),
        *check_altitude(track, route_alt, scenario),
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
