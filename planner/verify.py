"""A route on a grid map (MovingAI benchmarks) checked as :func:`routes.verify_route` checks one
in a scenario: turn, leg, and no blocked cell touched, on exact geometry (shapely), sharing
no code with the searches. SPEC.md's rules for a scenario's route are :mod:`routes.rules`."""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import LineString

from routes.rules import (
    STRAIGHT_DEG,
    TOL_DEG,
    TOL_M,
    Constraint,
    RouteViolation,
    headings_deg,
    turn_deg,
    verify_route,
)

__all__ = ["Constraint", "RouteViolation", "verify_grid_route", "verify_route"]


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
    heads = headings_deg(pts)
    out: list[RouteViolation] = []
    for i in range(1, len(pts) - 1):
        turn = turn_deg(heads[i - 1], heads[i])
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
