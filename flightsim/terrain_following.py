"""Terrain following: the altitude demand of a route flown above the ground
(``mission.altitude_ref = "agl"``).

The route asks for a height above the ground, ``h(s) = ground(s) + agl(s)`` along its length
``s``. An aircraft that can climb at most at the gradient ``gamma = climb_mps / ground speed``
must, to be at ``h(s')`` when it gets to ``s'``, be at least at ``h(s') - gamma (s' - s)`` at
``s``. The demand is the least altitude that meets this for every point ahead:

    demand(s) = max over s' >= s of ( h(s') - gamma (s' - s) )

(a reverse running maximum, so the look-ahead is as long as it needs to be: at most the
ground's relief over ``gamma``); and, likewise forwards, no steeper descent than its sink
gradient, after a top. Where the ground climbs no faster than ``gamma`` the demand
is ``h`` itself; before a steeper slope it climbs early, at ``gamma``, and meets ``h`` at the
top. Where it stays above ``h`` by more than the check's tolerance, the route asks more than
the aircraft can: :meth:`TerrainProfile.too_steep` says where, and how steep, before flying.
A route flown above MSL is not followed; where it passes closer than ``aircraft.min_agl_m`` to
the ground, :func:`terrain_in_the_way` says where, how high the ground is and how steeply it
rises there, before flying.

The ground is sampled along the route at the terrain's post spacing, taking the highest of
three points across it (the route, and :data:`BAND_M` to either side: the cut of a fly-by
turn and the cross-track error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from scenarios.altitudes import above_msl_m
from scenarios.frame import local_to_lonlat
from scenarios.model import Scenario
from scenarios.options import AltitudeRef
from scenarios.terrain import Terrain

FloatArray = NDArray[np.float64]
BAND_M = 50.0  # either side of the route, where the aircraft may be
GRADIENT_MARGIN = 0.8  # of the climb gradient the autopilot's limit allows: the loop's lag
CONSTANT_GROUND_STEP_M = 30.0


@dataclass(frozen=True)
class TerrainWarning:
    """A warning of the ground before flying: its ``text`` and the line's chainage (m) of
    the place it names (what a repair matches a violation's chainage against)."""

    text: str
    chainage_m: float


@dataclass(frozen=True)
class SteepStretch:
    """A stretch of the route where the demand stays above the route's height by more than the
    tolerance: from ``from_m`` to ``to_m`` along the route, worst ``excess_m``; and the slope
    that makes it: the ground's steepest climb (or fall) ``slope`` (rise over run, < 0 a fall)
    at ``at_m`` along the route, (x_m, y_m) there, steeper than the aircraft climbs (or sinks)
    from ``steep_from_m`` to ``steep_to_m``. The ground is the one the demand follows (the
    highest of the route and :data:`BAND_M` either side), its slope between neighbouring
    samples a post before and after."""

    from_m: float
    to_m: float
    excess_m: float
    at_m: float
    x_m: float
    y_m: float
    slope: float
    steep_from_m: float
    steep_to_m: float


@dataclass(frozen=True)
class TerrainProfile:
    """The demand along a route: samples ``step_m`` apart from its start (``s_m``), the
    ground under it (``ground_m``), the route's own altitude above MSL (``asked_m``) and the
    demand (``demand_m``), for the climb ``gradient`` and the ``sink_gradient``.
    ``leg_start_m``: where each leg begins (and, last, where the route ends)."""

    step_m: float
    gradient: float
    sink_gradient: float
    s_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    ground_m: FloatArray
    asked_m: FloatArray
    demand_m: FloatArray
    leg_start_m: tuple[float, ...]

    def __post_init__(self) -> None:
        # Python lists for the per-update lookup (numpy's call cost is the work there)
        object.__setattr__(self, "_demand", self.demand_m.tolist())

    def at(self, leg: int, along_m: float, leg_m: float) -> tuple[float, float]:
        """(demand above MSL, m; its slope, m per m) at ``along_m`` along leg ``leg`` (clamped
        to the leg, as the autopilot holds a leg's ends)."""
        along = 0.0 if along_m < 0.0 else (leg_m if along_m > leg_m else along_m)
        f = (self.leg_start_m[leg] + along) / self.step_m
        demand: list[float] = self._demand  # type: ignore[attr-defined]
        last = len(demand) - 1
        i = int(f)
        if i >= last:
            return demand[last], 0.0
        u = f - i
        a, b = demand[i], demand[i + 1]
        return a + (b - a) * u, (b - a) / self.step_m

    def waypoint_demands_m(self) -> FloatArray:
        """The demand at each waypoint (the start's is where the flight begins)."""
        return np.interp(np.asarray(self.leg_start_m), self.s_m, self.demand_m)

    def too_steep(self, tolerance_m: float) -> list[SteepStretch]:
        """The stretches where the demand exceeds the route's height by more than
        ``tolerance_m``: the ground climbs there faster than the aircraft can (or, after a
        top, falls faster than it sinks); each with the place where it is steepest."""
        excess = self.demand_m - self.asked_m
        over = excess > tolerance_m
        slope = _slope(self.ground_m, self.step_m)
        # the demand lifted off the route's height at all: the steep slope is inside that
        lifted = excess > 1e-6
        last = len(self.s_m) - 1
        out = []
        for a, b in _runs(over):
            k = a + int(np.argmax(excess[a : b + 1]))
            # still climbing to a top ahead, or sinking from one behind
            climbs = bool(self.demand_m[min(k + 1, last)] > self.demand_m[k])
            c, d = _run_around(lifted, a, b)
            lo, hi = (c, min(d + 1, last)) if climbs else (max(c - 1, 0), d)
            sign = 1.0 if climbs else -1.0
            j = lo + int(np.argmax(sign * slope[lo : hi + 1]))
            limit = self.gradient if climbs else self.sink_gradient
            e, f = _run_around(sign * slope > limit, j, j)
            s = self.s_m
            at = (float(v[j]) for v in (s, self.x_m, self.y_m))
            found = SteepStretch(
                float(s[a]), float(s[b]), float(excess[k]), *at, float(slope[j]),
                float(s[e]), float(s[f]),
            )  # fmt: skip
            out.append(found)
        return out


def _slope(ground_m: FloatArray, step_m: float) -> FloatArray:
    """The ground's slope (rise over run) at each sample: central differences, one-sided at
    the ends (0 for a single sample)."""
    return np.gradient(ground_m, step_m) if len(ground_m) > 1 else np.zeros_like(ground_m)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """The (first, last) index of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2] - 1, strict=True)]


def _run_around(mask: NDArray[np.bool_], a: int, b: int) -> tuple[int, int]:
    """(first, last) index of the run of True in ``mask`` holding ``a..b`` (``a, b`` where it
    is False there)."""
    before = np.flatnonzero(~mask[:a])
    after = np.flatnonzero(~mask[b + 1 :])
    return (int(before[-1]) + 1 if len(before) else 0), (
        b + int(after[0]) if len(after) else len(mask) - 1
    )


def terrain_profile(
    terrain: Terrain, waypoints_m: NDArray[np.float64], gradient: float, sink_gradient: float
) -> TerrainProfile:
    """The :class:`TerrainProfile` of ``waypoints_m`` (n x 3: local x, y and the height above
    the ground) over ``terrain`` for the climb ``gradient`` and the ``sink_gradient`` (rise, or
    fall, over run)."""
    if not (gradient > 0 and sink_gradient > 0):
        raise ValueError(f"terrain_profile: gradients must be > 0, got {gradient}, {sink_gradient}")
    samples = _along_route(terrain, waypoints_m)
    s, ground, agl = samples.s_m, samples.ground_m, samples.z_m
    asked = ground + agl
    ahead = np.maximum.accumulate((asked - gradient * s)[::-1])[::-1] + gradient * s
    # and no steeper descent than it can sink at, after a top: max over s' <= s
    demand = np.maximum.accumulate(ahead + sink_gradient * s) - sink_gradient * s
    return TerrainProfile(
        samples.step_m, gradient, sink_gradient, s, samples.x_m, samples.y_m, ground, asked, demand,
        samples.leg_start_m,
    )  # fmt: skip


@dataclass(frozen=True)
class _RouteSamples:
    """A route sampled ``step_m`` apart from its start: ``s_m`` along it, ``x_m, y_m``, the
    waypoints' third column ``z_m`` interpolated along each leg, and the ground under it."""

    step_m: float
    s_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    z_m: FloatArray
    ground_m: FloatArray
    leg_start_m: tuple[float, ...]


def _along_route(terrain: Terrain, waypoints_m: NDArray[np.float64]) -> _RouteSamples:
    """``waypoints_m`` (n x 3) sampled at the terrain's post spacing; the ground is the highest
    of the route and :data:`BAND_M` either side of it (a gap in the data: the route's, or 0)."""
    wp = np.asarray(waypoints_m, dtype=float)
    step = terrain.post_m or CONSTANT_GROUND_STEP_M
    legs = np.diff(wp[:, :2], axis=0)
    leg_m = np.hypot(legs[:, 0], legs[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(leg_m)])
    n = max(2, math.ceil(starts[-1] / step) + 1)
    s = np.arange(n) * step
    leg = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(leg_m) - 1)
    along = np.clip(s - starts[leg], 0.0, leg_m[leg])
    u = legs[leg] / leg_m[leg, None]
    x = wp[leg, 0] + u[:, 0] * along
    y = wp[leg, 1] + u[:, 1] * along
    z = wp[leg, 2] + (wp[leg + 1, 2] - wp[leg, 2]) * (along / leg_m[leg])
    ground = terrain.height_m(x, y)
    for side in (-BAND_M, BAND_M):
        beside = terrain.height_m(x - u[:, 1] * side, y + u[:, 0] * side)
        ground = np.fmax(ground, beside)
    ground = np.nan_to_num(ground, nan=0.0)
    return _RouteSamples(step, s, x, y, z, ground, tuple(starts.tolist()))


def terrain_in_the_way(
    scenario: Scenario, waypoints_msl_m: NDArray[np.float64]
) -> list[TerrainWarning]:
    """A route flown above MSL (n x 3, altitudes above MSL) over ``scenario``'s terrain: one
    message per stretch where it passes closer than ``aircraft.min_agl_m`` above the ground
    (the highest within :data:`BAND_M` of it), naming the place (km along the route, lon/lat)
    where the ground is highest above the route, how high, and the steepest climb (rise over
    run; the ground's slope along the route) of the rise up to it, and where."""
    terrain = scenario.terrain
    if terrain is None:
        return []
    r = _along_route(terrain, waypoints_msl_m)
    min_agl_m = scenario.aircraft.min_agl_m
    short = min_agl_m - (r.z_m - r.ground_m)  # > 0: closer to the ground than min_agl_m
    slope = _slope(r.ground_m, r.step_m)
    out = []
    for a, b in _runs(short > 0.0):
        k = a + int(np.argmax(short[a : b + 1]))
        # the climb up to it: the last run of samples up to it where the ground rises
        rising = np.flatnonzero(slope[: k + 1] > 0.0)
        m = int(rising[-1]) if len(rising) else k
        c, _ = _run_around(slope > 0.0, m, m) if len(rising) else (k, k)
        j = c + int(np.argmax(slope[c : m + 1]))
        hits = r.ground_m[k] >= r.z_m[k]
        where = (
            "above the route's"
            if hits
            else f"less than aircraft.min_agl_m {min_agl_m:g} m below the route's"
        )
        place, chainage = _place(scenario, r.s_m[k], r.x_m[k], r.y_m[k])
        text = (
            f"terrain in the way: the ground rises to {r.ground_m[k]:.0f} m MSL near"
            f" {place}, {where} {r.z_m[k]:.0f} m MSL"
            f" from km {r.s_m[a] / 1000:.2f} to {r.s_m[b] / 1000:.2f}, climbing"
            f" {max(float(slope[j]), 0.0):.0%} at its steepest, near km {r.s_m[j] / 1000:.2f}:"
            f" {'the flight would hit it' if hits else 'it would fly too low over it'} (fly"
            f' higher, or above the ground: mission.altitude_ref = "agl")'
        )
        out.append(TerrainWarning(text, chainage))
    return out


def _place(scenario: Scenario, along_route_m: float, x_m: float, y_m: float) -> tuple[str, float]:
    """How a warning names a place (km along the route, the line's chainage there, lon/lat),
    and that chainage (m)."""
    from logs.chainage import chainage_m  # (shapely's projection, as the checks' chainage)

    at_m = float(chainage_m(scenario.infrastructure.line, x_m, y_m))
    lon, lat = (float(v) for v in local_to_lonlat(x_m, y_m, scenario.origin))
    return (
        f"km {along_route_m / 1000:.2f} of the route (chainage km {at_m / 1000:.2f} of the line;"
        f" lon {lon:.5f}, lat {lat:.5f})"
    ), at_m


def climb_gradient(max_climb_mps: float, airspeed_mps: float, wind_mps: float) -> float:
    """The gradient (rise over run) the aircraft holds over the ground: ``GRADIENT_MARGIN`` of
    its climb (or sink) limit over its fastest ground speed (a tailwind of the full wind)."""
    return GRADIENT_MARGIN * max_climb_mps / (airspeed_mps + wind_mps)


def waypoints_msl(scenario: Scenario, waypoints_m: NDArray[np.float64]) -> FloatArray:
    """``waypoints_m`` (n x 3, altitudes of the scenario's ``altitude_ref``) with their
    altitudes above MSL: the ground under each plus its height with "agl"."""
    wp = np.array(waypoints_m, dtype=float)
    wp[:, 2] = above_msl_m(scenario, wp[:, 2], wp[:, 0], wp[:, 1])
    return wp


def follow_terrain(
    scenario: Scenario,
    waypoints_m: NDArray[np.float64],
    max_climb_mps: float,
    max_sink_mps: float,
) -> tuple[FloatArray, TerrainProfile | None, list[TerrainWarning]]:
    """What the autopilot flies for ``waypoints_m`` (n x 3 in the scenario's altitude
    reference): (the waypoints above MSL at the demand, the profile to fly between them or
    None where the route is flown as it stands, the warnings of :meth:`TerrainProfile.
    too_steep`). Only a route above a ``[terrain]`` ground is followed."""
    if scenario.terrain is None:
        return waypoints_msl(scenario, waypoints_m), None, []
    if scenario.mission.altitude_ref is not AltitudeRef.AGL:
        flown_msl = waypoints_msl(scenario, waypoints_m)
        return flown_msl, None, terrain_in_the_way(scenario, flown_msl)
    mission = scenario.mission
    gradient = climb_gradient(max_climb_mps, mission.airspeed_mps, scenario.sim.wind_mps)
    sink = climb_gradient(max_sink_mps, mission.airspeed_mps, scenario.sim.wind_mps)
    profile = terrain_profile(scenario.terrain, waypoints_m, gradient, sink)
    flown = np.array(waypoints_m, dtype=float)
    flown[:, 2] = profile.waypoint_demands_m()
    warnings = []
    for stretch in profile.too_steep(mission.altitude_tol_m):
        climbs = stretch.slope > 0
        place, chainage = _place(scenario, stretch.at_m, stretch.x_m, stretch.y_m)
        text = (
            f"terrain too steep: the ground {'climbs' if climbs else 'falls'}"
            f" {abs(stretch.slope):.0%} at its steepest, near {place}: steeper than the"
            f" {gradient if climbs else sink:.0%} the aircraft"
            f" {'climbs' if climbs else 'descends'} over the ground from km"
            f" {stretch.steep_from_m / 1000:.2f} to {stretch.steep_to_m / 1000:.2f}; it flies"
            f" up to {stretch.excess_m:.0f} m above the route's {mission.altitude_m:g} m above"
            f" the ground from km {stretch.from_m / 1000:.2f} to {stretch.to_m / 1000:.2f}"
            f" (the altitude band is +-{mission.altitude_tol_m:g} m)"
        )
        warnings.append(TerrainWarning(text, chainage))
    return flown, profile, warnings


def terrain_warnings(
    scenario: Scenario, waypoints_m: NDArray[np.float64], aircraft_dir: Path | None = None
) -> list[TerrainWarning]:
    """:func:`follow_terrain`'s warnings for ``waypoints_m`` (n x 2 at the mission altitude,
    or n x 3) before any flight: above the ground, the aircraft's climb and sink from the
    envelope check (a few seconds of JSBSim); above MSL, :func:`terrain_in_the_way`. Nothing
    without a ``[terrain]`` ground."""
    if scenario.terrain is None:
        return []
    from routes.route import with_altitudes

    wp = with_altitudes(np.asarray(waypoints_m, dtype=float), scenario.mission.altitude_m)
    if scenario.mission.altitude_ref is not AltitudeRef.AGL:
        return terrain_in_the_way(scenario, waypoints_msl(scenario, wp))
    from .envelope import check_envelope

    start_msl_m = float(waypoints_msl(scenario, wp[:1])[0, 2])
    envelope = check_envelope(scenario, None, aircraft_dir, altitude_m=start_msl_m)
    if not envelope.flyable:
        return []  # the flight says why; here there is no climb to size the profile by
    tecs = envelope.gains().tecs
    return follow_terrain(scenario, wp, tecs.max_climb_mps, tecs.max_sink_mps)[2]
