"""An independent check of SPEC.md "What a route must satisfy" (ends, turn, leg, corridor,
no-fly, storage), on exact geometry. It shares no code with the searches: shapely for the
corridor, the no-fly zones and the coverage holes (:func:`scenarios.coverage.hole_polygons`,
the link budget inverted per station; its discs are inscribed polygons, so a hole is never
smaller than the true one). A hole stretch is the exact length of the route inside the hole
polygons, contiguous across waypoints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import LineString, Point

from scenarios.coverage import hole_polygons
from scenarios.model import Scenario

# Slack for floating-point noise, in the constraint's own unit (deg or m).
TOL_DEG = 1e-6
TOL_M = 1e-6
# A heading change at or below this is "going straight on": the leg before it is not a leg
# that ends in a turn.
STRAIGHT_DEG = 1e-6
# Vertices per quarter circle of the DOF buffer: inscribed, so it errs on the strict side by
# dof_m (1 - cos(pi / 256)), 2 cm at 300 m.
_QUAD_SEGS = 64
# A route's first and last waypoints are the scenario's start and goal to this much (a route
# that went through a ground-station file is rounded to about 1 cm).
ENDPOINT_TOL_M = 0.05


class Constraint(Enum):
    ENDPOINT = "endpoint"
    TURN = "turn"
    LEG = "leg"
    CORRIDOR = "corridor"
    NO_FLY = "no_fly"
    STORAGE = "storage"


@dataclass(frozen=True)
class RouteViolation:
    """``index``: the waypoint (turn) or leg (leg i joins waypoints i and i + 1) concerned."""

    constraint: Constraint
    index: int
    message: str


def headings_deg(pts: np.ndarray) -> np.ndarray:
    d = np.diff(pts, axis=0)
    return np.degrees(np.arctan2(d[:, 1], d[:, 0]))


def turn_deg(h_in: float, h_out: float) -> float:
    return abs((h_out - h_in + 180.0) % 360.0 - 180.0)


def verify_route(
    scenario: Scenario, waypoints_m: ArrayLike, rounding_m: float = 0.0
) -> list[RouteViolation]:
    """Every violation of the route constraints (empty = valid), in route order per kind.

    ``rounding_m``: how far each waypoint may lie from the one meant (a route read from a file
    that rounds its coordinates: :mod:`routes.precision`); a limit is broken only if it is
    broken wherever in that reach the waypoints were meant: a leg's length by 2 of it, the
    line's distance by 1, a turn by the headings' change when both ends of a leg move by it.
    Lengths and angles are said rounded the way the limit is broken (a leg a hair short of
    200 m is "199.9 m", never "200.0 m ... min_leg_m is 200")."""
    pts = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    out: list[RouteViolation] = []
    if len(pts) < 2 or not np.all(np.isfinite(pts)):
        return [RouteViolation(Constraint.LEG, 0, "the route needs at least 2 finite waypoints")]
    seg_len = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg_len)])
    heads = headings_deg(pts)
    ac = scenario.aircraft

    for index, which in ((0, "start"), (len(pts) - 1, "goal")):
        want = getattr(scenario.mission, which)
        gap = math.dist(pts[index], want)
        if gap > ENDPOINT_TOL_M:
            out.append(
                RouteViolation(
                    Constraint.ENDPOINT,
                    index,
                    f"waypoint {index} is {gap:.2f} m from the mission's {which} "
                    f"({want[0]:.1f}, {want[1]:.1f})",
                )
            )
    leg_tol_m = TOL_M + 2 * rounding_m
    # a leg's heading turns by at most asin(2 r / length) when its ends move by r
    heading_tol_deg = np.degrees(
        np.arcsin(np.minimum(1.0, 2 * rounding_m / np.maximum(seg_len, TOL_M)))
    )
    for i in np.nonzero(seg_len <= TOL_M)[0]:
        out.append(RouteViolation(Constraint.LEG, int(i), f"leg {i} has zero length"))
    for i in range(1, len(pts) - 1):
        if seg_len[i - 1] <= TOL_M or seg_len[i] <= TOL_M:
            continue
        turn = turn_deg(heads[i - 1], heads[i])
        if turn > ac.max_turn_deg + TOL_DEG + heading_tol_deg[i - 1] + heading_tol_deg[i]:
            out.append(
                RouteViolation(
                    Constraint.TURN,
                    i,
                    f"turn of {_up(turn)} deg at waypoint {i} ({along[i]:.0f} m along the route)"
                    f" exceeds max_turn_deg {ac.max_turn_deg:g}",
                )
            )
        if turn > STRAIGHT_DEG and seg_len[i - 1] < ac.min_leg_m - leg_tol_m:
            out.append(
                RouteViolation(
                    Constraint.LEG,
                    i - 1,
                    f"leg {i - 1} ({along[i - 1]:.0f}-{along[i]:.0f} m along the route) is "
                    f"{_down(seg_len[i - 1])} m long and ends in a turn; min_leg_m is "
                    f"{ac.min_leg_m:g}",
                )
            )

    infra = scenario.infrastructure
    legs = [LineString(pts[i : i + 2]) for i in range(len(pts) - 1)]
    outer = infra.line.buffer(infra.dof_m + rounding_m, quad_segs=_QUAD_SEGS)
    shapely.prepare(outer)
    for i, leg in enumerate(legs):
        span = f"leg {i} ({along[i]:.0f}-{along[i + 1]:.0f} m along the route)"
        near = float(leg.distance(infra.line))
        if near < infra.row_m - TOL_M - rounding_m:
            out.append(
                RouteViolation(
                    Constraint.CORRIDOR,
                    i,
                    f"{span} comes {_down(near)} m from the line; row_m is {infra.row_m:g}",
                )
            )
        if not outer.covers(leg):
            # every metre of the leg at once (a Point each in Python: 0.4 s for a 45 km leg)
            samples = np.linspace(pts[i], pts[i + 1], max(2, int(seg_len[i] / 1.0) + 2))
            far = float(shapely.distance(infra.line, shapely.points(samples)).max())
            out.append(
                RouteViolation(
                    Constraint.CORRIDOR,
                    i,
                    f"{span} goes {_up(far)} m from the line; dof_m is {infra.dof_m:g}",
                )
            )
        for zone in scenario.no_fly:
            if leg.intersects(zone.polygon):
                out.append(
                    RouteViolation(
                        Constraint.NO_FLY, i, f"{span} touches the no-fly zone {zone.name!r}"
                    )
                )

    out.extend(_storage_violations(scenario, pts, along))
    return out


def _down(value: float) -> str:
    """``value`` to 0.1, rounded down: what falls short of a limit never reads as the limit
    (the float noise of ``value * 10`` is dropped first, far below the rules' 1e-6 m slack)."""
    return f"{math.floor(round(value * 10, 6)) / 10:.1f}"


def _up(value: float) -> str:
    """``value`` to 0.1, rounded up: what exceeds a limit never reads as the limit."""
    return f"{math.ceil(round(value * 10, 6)) / 10:.1f}"


def hole_stretches_m(
    scenario: Scenario, pts: np.ndarray, along: np.ndarray
) -> list[tuple[float, float]]:
    """The route's contiguous stretches inside coverage holes: (from, to) metres along it.

    Each leg is cut exactly by the hole polygons; pieces that meet (at a waypoint, or where
    two hole polygons touch) are one stretch.
    """
    holes = hole_polygons(scenario)
    if holes.is_empty:
        return []
    shapely.prepare(holes)
    pieces: list[tuple[float, float]] = []
    for i in range(len(pts) - 1):
        leg = LineString(pts[i : i + 2])
        if leg.length <= 0 or not holes.intersects(leg):
            continue
        cut = leg.intersection(holes)
        for part in getattr(cut, "geoms", [cut]):
            if part.is_empty or part.length <= 0:  # a point where the leg grazes a hole
                continue
            ends = [leg.project(Point(c)) for c in (part.coords[0], part.coords[-1])]
            pieces.append((along[i] + min(ends), along[i] + max(ends)))
    pieces.sort()
    merged: list[tuple[float, float]] = []
    for a, b in pieces:
        if merged and a <= merged[-1][1] + TOL_M:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    return merged


def _storage_violations(
    scenario: Scenario, pts: np.ndarray, along: np.ndarray
) -> list[RouteViolation]:
    """Contiguous in-hole stretches longer than d_zero (exact lengths)."""
    d_zero = scenario.d_zero_m
    out = []
    for a, b in hole_stretches_m(scenario, pts, along):
        if b - a > d_zero + TOL_M:
            leg = int(np.searchsorted(along, a, side="right") - 1)
            leg = min(max(leg, 0), len(pts) - 2)
            out.append(
                RouteViolation(
                    Constraint.STORAGE,
                    leg,
                    f"coverage-hole stretch of {_up(b - a)} m ({a:.0f}-{b:.0f} m along the "
                    f"route, from leg {leg}) exceeds d_zero_m {d_zero:.0f}",
                )
            )
    return out
