"""The checks that need the ground (SPEC.md "Check report", ``terrain``): the height flown
above the terrain against ``aircraft.min_agl_m``, and the ground's height under the track that
the altitude and loss-of-control checks measure from. A pure function of the track and the
scenario's :class:`scenarios.terrain.Terrain`."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from scenarios import AltitudeRef, Scenario
from scenarios.runs import runs
from scenarios.terrain import ground_m

from .flight_checks import violation_runs
from .plannedroute import PlannedRoute
from .track import Floats, Track
from .violations import Violation, ViolationKind

NO_GROUND_DETAIL = "no terrain data under the aircraft: its height above the ground is unknown"


def ground_under_m(track: Track, scenario: Scenario) -> Floats:
    """The ground's height above MSL under each track sample, metres (0 without
    ``[terrain]``; NaN where the position or the DEM's data is missing)."""
    return ground_m(scenario.terrain, track.x_m, track.y_m)


def route_altitude_msl_m(route: PlannedRoute | None, track: Track, scenario: Scenario) -> Floats:
    """The route's altitude above MSL at each sample (at the route point nearest it; the
    mission altitude without a logged route): as the route has it, or, with
    ``mission.altitude_ref = "agl"``, above the ground under the aircraft."""
    default_m = scenario.mission.altitude_m
    if route is None:
        wanted = np.full(len(track.t_s), default_m)
    else:
        wanted = route.altitude_at_m(track.points, default_m)
    if scenario.mission.altitude_ref is AltitudeRef.AGL:
        return wanted + ground_under_m(track, scenario)
    return wanted


def _height_text(agl_m: float | None) -> str:
    """A height above the ground as the check says it: to the metre where that reads true, to
    a decimetre and "below" under it (never "-0 m above")."""
    if agl_m is None:
        return "at an unknown height above the ground"
    if agl_m >= 1.0:
        return f"{agl_m:.0f} m above the ground"
    if agl_m >= 0.0:
        return f"{agl_m:.1f} m above the ground"
    return f"{-agl_m:.1f} m below the ground"


def check_terrain(track: Track, scenario: Scenario) -> list[Violation]:
    """Flown height above the terrain below ``aircraft.min_agl_m``; worst = the least AGL, m.

    Samples whose position is known but whose ground is not (outside the DEM's data) are runs
    of their own, worst null: missing evidence is not clearance. Nothing without ``[terrain]``.
    """
    if scenario.terrain is None or len(track.t_s) == 0:
        return []
    ground = ground_under_m(track, scenario)
    agl = track.alt_m - ground
    limit = scenario.aircraft.min_agl_m
    with np.errstate(invalid="ignore"):
        low = agl < limit  # NaN (no ground, or a diverged state) is not "low"
    found = violation_runs(ViolationKind.TERRAIN, track, scenario, low, agl, np.nanargmin, limit)
    out = []
    for v, (a, b) in zip(found, runs(low), strict=True):
        i = a + int(np.nanargmin(agl[a : b + 1]))
        why = f"{_height_text(v.worst)} ({ground[i]:.0f} m MSL), at least {limit:g} m above it"
        out.append(replace(v, detail=why))
    unknown = track.known_xyz & np.isnan(ground)
    for a, b in runs(unknown):
        lon, lat = track.lonlat(a, scenario.origin)
        t0, t1 = float(track.t_s[a]), float(track.t_s[b])
        out.append(
            Violation(ViolationKind.TERRAIN, t0, t1, None, limit, lon, lat, NO_GROUND_DETAIL)
        )
    return out
