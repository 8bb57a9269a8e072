"""The checks of what the aircraft did (SPEC.md "Check report"): ROW, DOF, no-fly, storage
overflow, loss of control, the goal not reached, altitude. What each measures is in
:mod:`logs.checks`; each is a pure function of the track and the scenario."""

from __future__ import annotations

import math
import re
from collections.abc import Callable

import numpy as np
import shapely
from numpy.typing import NDArray

from scenarios import NoFlyZone, Scenario
from scenarios.frame import local_to_lonlat
from scenarios.runs import runs
from scenarios.terrain import ground_m

from .columns import Columns
from .link_recompute import LinkRecomputed
from .schemas import EventLevel
from .track import Bools, Floats, Track, as_floats
from .violations import Violation, ViolationKind

GROUND_ALT_M = 0.0
STALL_FRACTION = 0.5
UPSET_ROLL_MARGIN_DEG = 30.0  # past the autopilot bank limit: no autopilot flies that
UPSET_PITCH_DEG = 30.0
DROP_EPS_MB = 1e-9  # float noise in a cumulative counter is not lost video
CROSSING_POINTS = 65  # where the depth of a track segment through a no-fly zone is measured
# SPEC.md "Check report": the goal is reached when a sample comes within
# max(GOAL_RADIUS_S * airspeed_mps, GOAL_RADIUS_MIN_M) of it (fitl's flight loop ends on the
# sample that passes the goal, metres from it)
GOAL_RADIUS_S = 3.0
GOAL_RADIUS_MIN_M = 30.0
STALL_DETAIL = f"airspeed below {STALL_FRACTION:.0%} of the mission airspeed"
LOSS_OF_CONTROL_TEXT = re.compile(r"loss of control|lost control", re.IGNORECASE)


def violation_runs(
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
    return violation_runs(ViolationKind.ROW, track, scenario, mask, sep, np.argmin, row)


def check_dof(track: Track, scenario: Scenario) -> list[Violation]:
    """Separation above ``dof_m`` (the camera's depth of field); worst = the largest, m."""
    sep = track.separation_m(scenario)
    dof = scenario.infrastructure.dof_m
    with np.errstate(invalid="ignore"):
        mask = sep > dof
    return violation_runs(ViolationKind.DOF, track, scenario, mask, sep, np.argmax, dof)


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
            out += violation_runs(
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


def loss_of_control_event_times(events: Columns) -> Floats:
    """Times (s) of ``/events`` messages that report a loss of control."""
    if len(events) == 0:
        return np.empty(0)
    said = [LOSS_OF_CONTROL_TEXT.search(m) is not None for m in events["message"].tolist()]
    hit = (np.asarray(events["level"]) >= int(EventLevel.FATAL)) | np.array(said, dtype=bool)
    return as_floats(events["t_s"])[hit]


def check_loss_of_control(track: Track, events: Columns, scenario: Scenario) -> list[Violation]:
    """Diverged, hit the ground, too slow, upset or reported (see the module docstring)."""
    st = track.state
    n = len(track.t_s)
    if n == 0:
        return []
    diverged = ~track.known_xyz
    alt = track.alt_m
    airspeed = as_floats(st["airspeed_mps"])
    roll = np.abs(as_floats(st["roll_deg"]))
    pitch = np.abs(as_floats(st["pitch_deg"]))
    stall_mps = STALL_FRACTION * scenario.mission.airspeed_mps
    roll_limit = scenario.aircraft.max_bank_deg + UPSET_ROLL_MARGIN_DEG
    # the ground under each sample: the terrain's where it is known (the flat sea level else)
    ground_alt = np.nan_to_num(ground_m(scenario.terrain, track.x_m, track.y_m), nan=GROUND_ALT_M)
    with np.errstate(invalid="ignore"):
        ground = alt <= ground_alt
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
            worst, limit = float(alt[i]), float(ground_alt[i])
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
    out = violation_runs(
        ViolationKind.ALTITUDE, track, scenario, mask, np.abs(dev), np.nanargmax, tol
    )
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
