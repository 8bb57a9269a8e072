"""Independent checks of a planned route, on exact geometry (shapely), sharing no code with
the searches: :func:`verify_grid_route` checks a route on a grid map (MovingAI benchmarks) as
:func:`routes.verify_route` checks one in a scenario (turn, leg, no blocked cell touched);
:func:`verify_local` checks the turn limits and hole-stretch bounds of
:mod:`planner.local` at the places they hold. SPEC.md's rules for a scenario's route are
:mod:`routes.rules`."""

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
    hole_stretches_m,
    turn_deg,
    verify_route,
)
from scenarios.model import Scenario

from .local import LocalConstraints

__all__ = ["Constraint", "RouteViolation", "verify_grid_route", "verify_local", "verify_route"]

# A hole stretch's chainage is sampled this often along the route (m) to find the ranges it
# passes through.
STRETCH_SAMPLE_M = 0.5


def verify_local(
    scenario: Scenario, waypoints_m: ArrayLike, local: LocalConstraints
) -> list[RouteViolation]:
    """Every breach of ``local``'s turn limits and hole-stretch bounds (empty: kept).

    A turn at an inner waypoint is held to every :class:`~planner.local.TurnLimit` whose
    chainage range holds the waypoint's chainage (its nearest point on the line,
    :mod:`logs.chainage`); a contiguous stretch inside the coverage holes (exact lengths, as
    :func:`routes.verify_route` measures them) to every :class:`~planner.local.HoleStretch`
    whose range holds the chainage of some point of the stretch (sampled every
    ``STRETCH_SAMPLE_M``). The scenario's own rules are :func:`routes.verify_route`'s.
    """
    pts = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return []
    line = scenario.infrastructure.line
    seg_len = np.hypot(*np.diff(pts, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg_len)])
    out: list[RouteViolation] = []
    if local.turn_limits and len(pts) > 2:
        heads = headings_deg(pts)
        at = shapely.line_locate_point(line, shapely.points(pts[1:-1]))
        for i, chainage in enumerate(np.atleast_1d(at), start=1):
            if seg_len[i - 1] <= TOL_M or seg_len[i] <= TOL_M:
                continue
            limits = [t for t in local.turn_limits if t.from_m <= chainage <= t.to_m]
            if not limits:
                continue
            limit = min(limits, key=lambda t: t.max_turn_deg)
            turn = turn_deg(heads[i - 1], heads[i])
            if turn > limit.max_turn_deg + TOL_DEG:
                out.append(
                    RouteViolation(
                        Constraint.TURN,
                        i,
                        f"turn of {turn:.2f} deg at waypoint {i} (chainage {chainage:.0f} m)"
                        f" exceeds the local limit {limit.max_turn_deg:g} deg of"
                        f" {limit.from_m:g}-{limit.to_m:g} m",
                    )
                )
    if local.hole_stretches:
        for a, b in hole_stretches_m(scenario, pts, along):
            d = np.append(np.arange(a, b, STRETCH_SAMPLE_M), b)
            xy = np.column_stack([np.interp(d, along, pts[:, 0]), np.interp(d, along, pts[:, 1])])
            at = shapely.line_locate_point(line, shapely.points(xy))
            bounds = [h for h in local.hole_stretches if np.any((at >= h.from_m) & (at <= h.to_m))]
            if not bounds:
                continue
            bound = min(bounds, key=lambda h: h.max_run_m)
            if b - a > bound.max_run_m + TOL_M:
                leg = int(np.clip(np.searchsorted(along, a, side="right") - 1, 0, len(pts) - 2))
                out.append(
                    RouteViolation(
                        Constraint.STORAGE,
                        leg,
                        f"coverage-hole stretch of {b - a:.1f} m ({a:.0f}-{b:.0f} m along the"
                        f" route, chainage {at.min():.0f}-{at.max():.0f} m) exceeds the local"
                        f" bound {bound.max_run_m:g} m of {bound.from_m:g}-{bound.to_m:g} m",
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
