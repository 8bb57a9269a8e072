"""A scenario as a raster world: cells wholly inside the ROW/DOF band and clear of no-fly zones.

A cell is free only if its whole closed square satisfies the corridor and no-fly rules (its
centre is at least ``row_m + c/sqrt 2`` and at most ``dof_m - c/sqrt 2`` from the line, and the
square does not touch a no-fly polygon), so any leg touching only free cells meets SPEC.md's
corridor and no-fly constraints exactly. The cells holding the mission's start and goal are
free by fiat (the start and goal lie in the corridor by validation, but their cells may poke
out of it); the verifier still checks the legs from and to them exactly.

A cell is a hole if the coverage-hole mask is True at its centre or any corner: the planner
then over-estimates hole stretches, never under-estimates them (``HOLE_MARGIN_CELLS`` more
keeps the route clear of the verifier's sampling of the true mask).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from numba import njit

from scenarios.coverage import hole_mask
from scenarios.model import Scenario
from scenarios.planning import planning_problem

from .errors import PlannerError
from .local import LocalConstraints
from .world import Constraints, ExactZones, RasterWorld

# The planner's hole-stretch budget is d_zero minus this many cells (raster vs true boundary).
HOLE_MARGIN_CELLS = 2.0
# A route first keeps this share of the corridor width (at most FLIGHT_MARGIN_MAX_M) clear of
# each edge, so that the flown track's cross-track error does not breach ROW/DOF; when no such
# route exists the planner falls back to the whole band.
FLIGHT_MARGIN_FRACTION = 0.1
FLIGHT_MARGIN_MAX_M = 50.0
# A vertex at most this far from a zone touches it (floating error errs on "touching").
CENTRE_TOUCH_M = 1e-6


def flight_margin_m(scenario: Scenario) -> float:
    infra = scenario.infrastructure
    return min(FLIGHT_MARGIN_FRACTION * (infra.dof_m - infra.row_m), FLIGHT_MARGIN_MAX_M)


@njit(cache=True)
def _window(ax, ay, bx, by, reach, x0, y0, cell, nx, ny):
    """(i0, i1, j0, j1): the cells within ``reach`` of the segment a-b's bounding box."""
    i0 = max(0, int((min(ax, bx) - reach - x0) / cell))
    i1 = min(nx - 1, int((max(ax, bx) + reach - x0) / cell) + 1)
    j0 = max(0, int((min(ay, by) - reach - y0) / cell))
    j1 = min(ny - 1, int((max(ay, by) + reach - y0) / cell) + 1)
    return i0, i1, j0, j1


@njit(cache=True)
def _polyline_distance(xs, ys, x0, y0, cell, nx, ny, reach):
    """Distance from every cell centre to the polyline (xs, ys); inf beyond ``reach``."""
    d = np.full((ny, nx), np.inf, dtype=np.float32)  # 4 bytes a cell of the bounding box
    for k in range(xs.size - 1):
        ax, ay, bx, by = xs[k], ys[k], xs[k + 1], ys[k + 1]
        ux = bx - ax
        uy = by - ay
        uu = ux * ux + uy * uy
        i0, i1, j0, j1 = _window(ax, ay, bx, by, reach, x0, y0, cell, nx, ny)
        for j in range(j0, j1 + 1):
            py = y0 + (j + 0.5) * cell
            for i in range(i0, i1 + 1):
                px = x0 + (i + 0.5) * cell
                t = ((px - ax) * ux + (py - ay) * uy) / uu
                t = min(1.0, max(0.0, t))
                dist = math.hypot(px - ax - t * ux, py - ay - t * uy)
                if dist < d[j, i]:
                    d[j, i] = dist
    return d


@njit(cache=True)
def _beyond(xs, ys, k, px, py, r):
    """Where every point within r of (px, py) projects on segment k of the polyline: -1 all
    on its start, +1 all on its end, 0 otherwise; 2 where k is no segment (beyond a first or
    last vertex, or zero-length)."""
    if k < 0 or k + 1 >= xs.size:
        return 2
    ux = xs[k + 1] - xs[k]
    uy = ys[k + 1] - ys[k]
    seg = math.hypot(ux, uy)
    if seg == 0.0:
        return 2
    free = ((px - xs[k]) * ux + (py - ys[k]) * uy) / seg
    if free + r < 0.0:
        return -1
    if free - r > seg:
        return 1
    return 0


@njit(cache=True)
def _chainage_spans(xs, ys, x0, y0, cell, dist, mask, reach):
    """(lo, hi): bounds on the chainage (m along the polyline (xs, ys), as
    ``shapely.line_locate_point`` gives it) of every point of each ``mask`` cell's closed
    square (``dist``: :func:`_polyline_distance`, ``reach`` its reach); nan elsewhere.

    A point p of the square (centre c, half diagonal r) has its chainage on its nearest
    segment k, and d_k(c) <= d_k(p) + r <= d(p) + r <= d(c) + 2r: only segments within 2r of
    the centre's nearest distance can be p's, and p's projection on k lies within r of c's
    (projection on the segment's line is 1-Lipschitz, the clamp to the segment monotone). So
    the span holds every point's chainage, at a bend on both of its segments, and at most ~2r
    more."""
    ny, nx = mask.shape
    lo = np.full((ny, nx), np.inf)
    hi = np.full((ny, nx), -np.inf)
    r = cell * math.sqrt(0.5)
    start = 0.0
    for k in range(xs.size - 1):
        ax, ay, bx, by = xs[k], ys[k], xs[k + 1], ys[k + 1]
        ux = bx - ax
        uy = by - ay
        seg = math.hypot(ux, uy)
        if seg == 0.0:
            continue
        i0, i1, j0, j1 = _window(ax, ay, bx, by, reach, x0, y0, cell, nx, ny)
        for j in range(j0, j1 + 1):
            py = y0 + (j + 0.5) * cell
            for i in range(i0, i1 + 1):
                if mask[j, i] == 0:
                    continue
                px = x0 + (i + 0.5) * cell
                # p's projection on k is the clamp of its projection on k's line, which is
                # within r of c's: clamp(c's - r) .. clamp(c's + r), tighter than clamping first
                # where c projects beyond the segment's end
                free = ((px - ax) * ux + (py - ay) * uy) / seg
                if (free + r < 0.0 and _beyond(xs, ys, k - 1, px, py, r) in (-1, 0)) or (
                    free - r > seg and _beyond(xs, ys, k + 1, px, py, r) in (0, 1)
                ):
                    # every point of the square projects on k's end, an inner vertex v, and
                    # not every one on v on the segment beyond it: a point whose nearest is v
                    # has that segment's nearest at v too, and the segment's span holds it
                    continue
                along = min(seg, max(0.0, free))
                d = math.hypot(px - ax - along * ux / seg, py - ay - along * uy / seg)
                if d > dist[j, i] + 2.0 * r + 1e-3:  # 1 mm: dist is float32
                    continue
                lo[j, i] = min(lo[j, i], start + min(seg, max(0.0, free - r)))
                hi[j, i] = max(hi[j, i], start + max(0.0, min(seg, free + r)))
        start += seg
    for j in range(ny):
        for i in range(nx):
            if lo[j, i] == np.inf:
                lo[j, i] = np.nan
                hi[j, i] = np.nan
    return lo, hi


def _in_ranges(lo: np.ndarray, hi: np.ndarray, ranges) -> list[np.ndarray]:
    """Per range (from_m, to_m): the cells some point of which may lie in it (their chainage
    span meets it; a cell without a span, off the band, in none)."""
    with np.errstate(invalid="ignore"):
        return [(lo <= to_m) & (hi >= from_m) for from_m, to_m in ranges]


def _local_limits(
    local: LocalConstraints, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(turn limit deg, hole-run bound m) a cell: the least local one whose range may hold a
    point of the cell (180 / inf where none; None when ``local`` has none of the kind),
    float32 rounded down (never above what was asked)."""

    def least(values, ranges, none: float) -> np.ndarray | None:
        if not values:
            return None
        out = np.full(lo.shape, none)
        for value, inside in zip(values, _in_ranges(lo, hi, ranges), strict=True):
            out[inside] = np.minimum(out[inside], value)
        f32 = out.astype(np.float32)
        return np.where(f32 > out, np.nextafter(f32, np.float32(0.0)), f32).astype(np.float32)

    turns = least(
        [t.max_turn_deg for t in local.turn_limits],
        [(t.from_m, t.to_m) for t in local.turn_limits],
        180.0,
    )
    holes = least(
        [h.max_run_m for h in local.hole_stretches],
        [(h.from_m, h.to_m) for h in local.hole_stretches],
        math.inf,
    )
    return turns, holes


def _zone_edges(polygon: shapely.Polygon) -> np.ndarray:
    """Every ring's edges, (x1, y1, x2, y2) in metres."""
    rings = [polygon.exterior, *polygon.interiors]
    parts = []
    for ring in rings:
        xy = np.asarray(ring.coords)[:, :2]
        parts.append(np.column_stack([xy[:-1], xy[1:]]))
    return np.vstack(parts)


def _cell_chainage_m(
    line: shapely.LineString, x0: float, y0: float, cell: float, jj: np.ndarray, ii: np.ndarray
) -> np.ndarray:
    """Chainage (m along the line, :mod:`logs.chainage`'s) of the cell centres (jj, ii)."""
    centres = shapely.points(x0 + (ii + 0.5) * cell, y0 + (jj + 0.5) * cell)
    return np.asarray(shapely.line_locate_point(line, centres), dtype=float)


def _local_margins(
    local: LocalConstraints, chainage_m: np.ndarray, margin_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(ROW margin, DOF margin) of each cell: ``margin_m`` or a larger local one there."""
    row = np.full(chainage_m.shape, margin_m)
    dof = row.copy()
    for m in local.margins:
        inside = (chainage_m >= m.from_m) & (chainage_m <= m.to_m)
        row[inside] = np.maximum(row[inside], m.row_margin_m)
        dof[inside] = np.maximum(dof[inside], m.dof_margin_m)
    return row, dof


def scenario_world(
    scenario: Scenario,
    margin_m: float = 0.0,
    clearance_m: float = 0.0,
    local: LocalConstraints | None = None,
) -> RasterWorld:
    """The raster a search plans on, at ``scenario.planner.cell_m``, with the no-fly zones
    also kept exact (:class:`planner.world.ExactZones`).

    ``margin_m``: keep cells this much further inside both corridor edges. ``clearance_m``:
    keep route vertices and segments more than this from every no-fly zone (exact searches).
    ``local``: bounds along stretches of the line (:mod:`planner.local`): an edge margin
    there is the larger of it and ``margin_m``; a zone's clearance is a buffer round it; a
    turn limit or a hole-stretch bound is the world's ``turn_limit_deg`` / ``hole_bound_m``
    in every cell some point of which may lie in its range (:func:`_chainage_spans`: a
    route vertex may be anywhere in its cell), the hole bound less the raster's
    ``HOLE_MARGIN_CELLS`` as the scenario's own d_zero is.
    """
    problem = planning_problem(scenario)  # before a grid too large for memory is allocated
    if problem is not None:
        raise PlannerError(f"{scenario.name}: {problem[0]}: {problem[1]}")
    local = local or LocalConstraints()
    infra = scenario.infrastructure
    cell = scenario.planner.cell_m
    line = np.asarray(infra.line.coords)[:, :2]
    pad = infra.dof_m + 2 * cell
    x0 = float(line[:, 0].min() - pad)
    y0 = float(line[:, 1].min() - pad)
    nx = math.ceil((line[:, 0].max() + pad - x0) / cell)
    ny = math.ceil((line[:, 1].max() + pad - y0) / cell)
    xs, ys = np.ascontiguousarray(line[:, 0]), np.ascontiguousarray(line[:, 1])
    dist = _polyline_distance(xs, ys, x0, y0, cell, nx, ny, pad)
    half_diag = cell * math.sqrt(0.5)
    chainage = np.full(dist.shape, np.nan)
    if local.margins:
        jj, ii = np.nonzero(np.isfinite(dist))
        chainage[jj, ii] = _cell_chainage_m(infra.line, x0, y0, cell, jj, ii)
    row_margin, dof_margin = _local_margins(local, chainage, margin_m)
    band = (dist - half_diag >= infra.row_m + row_margin) & (
        dist + half_diag <= infra.dof_m - dof_margin
    )
    free = band.copy()  # also clear of the zones, whole squares
    vertex = band.copy()  # centres clear of the zones by more than the clearance
    near = np.zeros_like(band)  # squares within the clearance of a zone
    edges = [np.zeros((0, 4))]
    for zone in scenario.no_fly:
        extra_m = local.clearance_m(zone.name)
        polygon = zone.polygon.buffer(extra_m) if extra_m > 0 else zone.polygon
        minx, miny, maxx, maxy = polygon.bounds
        reach = clearance_m + cell
        i0 = max(0, int((minx - reach - x0) / cell) - 1)
        i1 = min(nx - 1, int((maxx + reach - x0) / cell) + 1)
        j0 = max(0, int((miny - reach - y0) / cell) - 1)
        j1 = min(ny - 1, int((maxy + reach - y0) / cell) + 1)
        if i0 > i1 or j0 > j1:
            continue  # the zone lies wholly off the planning grid: nothing to block
        edges.append(_zone_edges(polygon))
        jj, ii = np.mgrid[j0 : j1 + 1, i0 : i1 + 1]
        boxes = shapely.box(
            x0 + ii * cell, y0 + jj * cell, x0 + (ii + 1) * cell, y0 + (jj + 1) * cell
        )
        # intersects() includes boundary contact: a square touching the zone is blocked
        hit = shapely.intersects(boxes, polygon)
        free[jj[hit], ii[hit]] = False
        within = shapely.distance(boxes, polygon) <= clearance_m
        near[jj[within], ii[within]] = True
        centres = shapely.points(x0 + (ii + 0.5) * cell, y0 + (jj + 0.5) * cell)
        clear = shapely.distance(centres, polygon) > max(clearance_m, CENTRE_TOUCH_M)
        vertex[jj[~clear], ii[~clear]] = False
    for x, y in (scenario.mission.start, scenario.mission.goal):
        i, j = math.floor((x - x0) / cell), math.floor((y - y0) / cell)
        if 0 <= i < nx and 0 <= j < ny:
            free[j, i] = vertex[j, i] = band[j, i] = True
    grid_edges = (np.vstack(edges) - np.array([x0, y0, x0, y0])) / cell
    exact = ExactZones(
        vertex=vertex,
        passable=band,
        edges=np.ascontiguousarray(grid_edges),
        near=near,
        clearance_cells=clearance_m / cell,
    )

    hole = np.zeros_like(free)
    jj, ii = np.nonzero(band)  # every cell a segment may cross
    if jj.size:
        cx = x0 + (ii + 0.5) * cell
        cy = y0 + (jj + 0.5) * cell
        h = np.zeros(jj.size, dtype=bool)
        for ox, oy in ((0.0, 0.0), (-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)):
            h |= np.asarray(hole_mask(scenario, cx + ox * cell, cy + oy * cell), dtype=bool)
        hole[jj, ii] = h
    turn_limit_deg = hole_bound_m = None
    if local.turn_limits or local.hole_stretches:
        lo, hi = _chainage_spans(xs, ys, x0, y0, cell, dist, band.view(np.uint8), pad)
        turn_limit_deg, hole_bound_m = _local_limits(local, lo, hi)
        if hole_bound_m is not None:  # a bound on the true stretch, as d_zero is
            margin = np.float32(HOLE_MARGIN_CELLS * cell)
            hole_bound_m = np.maximum(hole_bound_m - margin, np.float32(0.0))
    return RasterWorld(
        free=free,
        hole=hole,
        cell_m=cell,
        origin_m=(x0, y0),
        exact=exact,
        turn_limit_deg=turn_limit_deg,
        hole_bound_m=hole_bound_m,
    )


def scenario_constraints(scenario: Scenario) -> Constraints:
    """The turn, leg and storage bounds of SPEC.md "What a route must satisfy"."""
    budget = max(0.0, scenario.d_zero_m - HOLE_MARGIN_CELLS * scenario.planner.cell_m)
    return Constraints(
        max_turn_deg=scenario.aircraft.max_turn_deg,
        min_leg_m=scenario.aircraft.min_leg_m,
        max_hole_run_m=budget,
    )
