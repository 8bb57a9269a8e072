"""An independent check of SPEC.md "What a route must satisfy" (turn, leg, corridor, no-fly,
storage), on exact geometry. It shares no code with the searches: shapely for the corridor
and no-fly zones, the coverage mask sampled along the route for the storage bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import LineString, Point

from scenarios.coverage import hole_mask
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


class Constraint(Enum):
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


def _headings_deg(pts: np.ndarray) -> np.ndarray:
    d = np.diff(pts, axis=0)
    return np.degrees(np.arctan2(d[:, 1], d[:, 0]))


def _turn_deg(h_in: float, h_out: float) -> float:
    return abs((h_out - h_in + 180.0) % 360.0 - 180.0)


def verify_route(scenario: Scenario, waypoints_m: ArrayLike) -> list[RouteViolation]:
    """Every violation of the route constraints (empty = valid), in route order per kind."""
    pts = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    out: list[RouteViolation] = []
    if len(pts) < 2 or not np.all(np.isfinite(pts)):
        return [RouteViolation(Constraint.LEG, 0, "the route needs at least 2 finite waypoints")]
    seg_len = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg_len)])
    heads = _headings_deg(pts)
    ac = scenario.aircraft

    for i in np.nonzero(seg_len <= TOL_M)[0]:
        out.append(RouteViolation(Constraint.LEG, int(i), f"leg {i} has zero length"))
    for i in range(1, len(pts) - 1):
        if seg_len[i - 1] <= TOL_M or seg_len[i] <= TOL_M:
            continue
        turn = _turn_deg(heads[i - 1], heads[i])
        if turn > ac.max_turn_deg + TOL_DEG:
            out.append(
                RouteViolation(
                    Constraint.TURN,
                    i,
                    f"turn of {turn:.1f} deg at waypoint {i} ({along[i]:.0f} m along the route)"
                    f" exceeds max_turn_deg {ac.max_turn_deg:g}",
                )
            )
        if turn > STRAIGHT_DEG and seg_len[i - 1] < ac.min_leg_m - TOL_M:
            out.append(
                RouteViolation(
                    Constraint.LEG,
                    i - 1,
                    f"leg {i - 1} ({along[i - 1]:.0f}-{along[i]:.0f} m along the route) is "
                    f"{seg_len[i - 1]:.1f} m long and ends in a turn; min_leg_m is "
                    f"{ac.min_leg_m:g}",
                )
            )

    infra = scenario.infrastructure
    legs = [LineString(pts[i : i + 2]) for i in range(len(pts) - 1)]
    outer = infra.line.buffer(infra.dof_m, quad_segs=_QUAD_SEGS)
    shapely.prepare(outer)
    for i, leg in enumerate(legs):
        span = f"leg {i} ({along[i]:.0f}-{along[i + 1]:.0f} m along the route)"
        near = float(leg.distance(infra.line))
        if near < infra.row_m - TOL_M:
            out.append(
                RouteViolation(
                    Constraint.CORRIDOR,
                    i,
                    f"{span} comes {near:.1f} m from the line; row_m is {infra.row_m:g}",
                )
            )
        if not outer.covers(leg):
            far = max(
                float(infra.line.distance(Point(p)))
                for p in np.linspace(pts[i], pts[i + 1], max(2, int(seg_len[i] / 1.0) + 2))
            )
            out.append(
                RouteViolation(
                    Constraint.CORRIDOR,
                    i,
                    f"{span} goes {far:.1f} m from the line; dof_m is {infra.dof_m:g}",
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


def _storage_violations(
    scenario: Scenario, pts: np.ndarray, along: np.ndarray
) -> list[RouteViolation]:
    """Contiguous in-hole stretches longer than d_zero, from the mask sampled along the route.

    Samples are at most cell_m / 4 apart; a stretch counts from its first to its last in-hole
    sample plus one spacing, so a stretch is never under-measured by more than the spacing.
    """
    total = float(along[-1])
    step = min(scenario.planner.cell_m / 4.0, 5.0)
    n = max(2, math.ceil(total / step) + 1)
    s = np.linspace(0.0, total, n)
    spacing = total / (n - 1)
    x = np.interp(s, along, pts[:, 0])
    y = np.interp(s, along, pts[:, 1])
    inside = np.asarray(hole_mask(scenario, x, y), dtype=bool)
    d_zero = scenario.d_zero_m
    out = []
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    for a, b in zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0], strict=True):
        length = min(total, s[b - 1] - s[a] + spacing)
        if length > d_zero + TOL_M:
            leg = int(np.searchsorted(along, s[a], side="right") - 1)
            leg = min(max(leg, 0), len(pts) - 2)
            out.append(
                RouteViolation(
                    Constraint.STORAGE,
                    leg,
                    f"coverage-hole stretch of {length:.0f} m ({s[a]:.0f}-{s[b - 1]:.0f} m "
                    f"along the route, from leg {leg}) exceeds d_zero_m {d_zero:.0f}",
                )
            )
    return out


def verify_grid_route(
    free: ArrayLike,
    cell_m: float,
    origin_m: tuple[float, float],
    waypoints_m: ArrayLike,
    max_turn_deg: float,
    min_leg_m: float,
) -> list[RouteViolation]:
    """Check a route on a grid map (MovingAI benchmarks): turn, leg, and no blocked cell touched.

    ``free[iy, ix]`` False marks the closed square [x0 + ix c, x0 + (ix + 1) c] x [...] as an
    obstacle; a leg touching one anywhere, a corner included, is a NO_FLY violation. Built on
    shapely's STRtree, not on the searches' raster walk.
    """
    pts = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    is_free = np.asarray(free, dtype=bool)
    if len(pts) < 2:
        return [RouteViolation(Constraint.LEG, 0, "the route needs at least 2 waypoints")]
    seg_len = np.hypot(*np.diff(pts, axis=0).T)
    heads = _headings_deg(pts)
    out: list[RouteViolation] = []
    for i in range(1, len(pts) - 1):
        turn = _turn_deg(heads[i - 1], heads[i])
        if turn > max_turn_deg + TOL_DEG:
            out.append(
                RouteViolation(Constraint.TURN, i, f"turn of {turn:.1f} deg at waypoint {i}")
            )
        if turn > STRAIGHT_DEG and seg_len[i - 1] < min_leg_m - TOL_M:
            out.append(
                RouteViolation(Constraint.LEG, i - 1, f"leg {i - 1} is {seg_len[i - 1]:.2f} m")
            )
    jj, ii = np.nonzero(~is_free)
    x0, y0 = origin_m
    ny, nx = is_free.shape
    frame = shapely.box(x0, y0, x0 + nx * cell_m, y0 + ny * cell_m)
    boxes = shapely.box(
        x0 + ii * cell_m, y0 + jj * cell_m, x0 + (ii + 1) * cell_m, y0 + (jj + 1) * cell_m
    )
    tree = shapely.STRtree(boxes)
    legs = [LineString(pts[i : i + 2]) for i in range(len(pts) - 1)]
    for i, leg in enumerate(legs):
        if not frame.covers(leg):
            out.append(RouteViolation(Constraint.CORRIDOR, i, f"leg {i} leaves the map"))
        hits = tree.query(leg, predicate="intersects")
        if hits.size:
            out.append(
                RouteViolation(Constraint.NO_FLY, i, f"leg {i} touches {hits.size} blocked cells")
            )
    return out
