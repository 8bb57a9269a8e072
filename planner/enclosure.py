"""A proof that no route leaves the start: every straight leg of the min leg from it is blocked.

A route's first piece runs straight from the start to its first turn, and a leg that ends in
a turn is at least the min leg (SPEC.md), so unless the route is the one leg straight to the
goal, its first min leg is a segment from the start in some heading. Such a segment is
unusable when it touches a cell an exact search may not cross (``RasterWorld.passable``,
closed squares, the raster's outside included) or a no-fly zone (the world's exact zone
edges, ``RasterWorld.zone_edges``: a segment that touches one touches the zone). For each
such cell or zone edge near the start, the headings whose min-leg segment touches it form
one closed interval: the directions from the start to the convex set (square or edge ∩ disc
of the min leg), whose extreme directions are the square's corners or the edge's ends inside
the disc and the points where its sides cross the circle. When the intervals cover every
heading and the segment straight to the goal is unusable too, no route exists: a proof, as
exact as the world's segment test (which counts a segment passing within
``_kernels.TOUCH_EPS`` of a blocked cell or a zone as touching it, so two intervals closer
than that, such as two squares that share a corner on one ray, are one). A zone's clearance
(a search keeps that far from it too) is not counted: it would only block more headings, so
the proof holds without it, and claims less.
"""

from __future__ import annotations

import math

from . import _kernels
from ._distance_field import geometry
from .world import XY, RasterWorld


def start_enclosed(world: RasterWorld, start_m: XY, goal_m: XY, min_leg_m: float) -> bool:
    """Is every min-leg segment from ``start_m`` blocked, and the one to ``goal_m`` too?"""
    if min_leg_m <= 0:
        return False
    sx, sy = world.to_grid(*start_m)
    gx, gy = world.to_grid(*goal_m)
    _, passable, passable_clear, far, far_clear, edges, clearance = geometry(world)
    if _kernels.segment_usable(passable, passable_clear, far, far_clear, edges, clearance,
                               sx, sy, gx, gy):  # fmt: skip
        return False
    r = min_leg_m / world.cell_m
    intervals = []
    ny, nx = world.shape
    for j in range(math.floor(sy - r) - 1, math.ceil(sy + r) + 1):
        for i in range(math.floor(sx - r) - 1, math.ceil(sx + r) + 1):
            inside = 0 <= i < nx and 0 <= j < ny
            if inside and world.passable_u8[j, i]:
                continue
            span = _blocked_headings(sx, sy, r, i, j)
            if span is None:
                continue
            if span == "all":
                return False  # the start on a blocked square's edge: claim nothing
            intervals.append(span)
    for ex0, ey0, ex1, ey1 in world.zone_edges:
        points = [(x, y) for x, y in ((ex0, ey0), (ex1, ey1)) if math.hypot(x - sx, y - sy) <= r]
        points.extend(_edge_circle(sx, sy, r, ex0, ey0, ex1, ey1))
        if not points:
            continue
        if _on_segment(sx, sy, ex0, ey0, ex1, ey1):
            return False  # the start on a zone's edge: claim nothing
        intervals.append(_directions(sx, sy, points))
    # a heading this close to an interval's end passes within TOUCH_EPS of its square
    return _covers_circle(intervals, 0.5 * _kernels.TOUCH_EPS / r)


def _blocked_headings(sx, sy, r, i, j):
    """(lo, hi) rad, lo <= hi: the headings whose segment of length r from (sx, sy) touches
    the closed square [i, i + 1] x [j, j + 1]; None if none does; "all" if the start is on it."""
    if i - 1e-12 <= sx <= i + 1 + 1e-12 and j - 1e-12 <= sy <= j + 1 + 1e-12:
        return "all"
    pts = [
        (cx, cy)
        for cx, cy in ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1))
        if math.hypot(cx - sx, cy - sy) <= r
    ]
    for (ax, ay), (bx, by) in (
        ((i, j), (i + 1, j)),
        ((i + 1, j), (i + 1, j + 1)),
        ((i + 1, j + 1), (i, j + 1)),
        ((i, j + 1), (i, j)),
    ):
        pts.extend(_edge_circle(sx, sy, r, ax, ay, bx, by))
    if not pts:
        return None
    return _directions(sx, sy, pts)


def _directions(sx, sy, pts):
    """(lo, hi) rad: the directions from (sx, sy) to the points ``pts`` of a convex set that
    does not hold it (so they span less than pi: measured from the first one)."""
    ref = math.atan2(pts[0][1] - sy, pts[0][0] - sx)
    rel = [
        (math.atan2(py - sy, px - sx) - ref + math.pi) % (2 * math.pi) - math.pi for px, py in pts
    ]
    return ref + min(rel), ref + max(rel)


def _on_segment(px, py, ax, ay, bx, by) -> bool:
    """Does (px, py) lie on the segment a-b (within TOUCH_EPS)?"""
    return _kernels.segment_distance(px, py, px, py, ax, ay, bx, by) <= _kernels.TOUCH_EPS


def _edge_circle(sx, sy, r, ax, ay, bx, by):
    """Where the segment a-b crosses the circle of radius r round (sx, sy)."""
    dx, dy = bx - ax, by - ay
    fx, fy = ax - sx, ay - sy
    a = dx * dx + dy * dy
    b = 2 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - r * r
    disc = b * b - 4 * a * c
    if disc < 0:
        return []
    root = math.sqrt(disc)
    return [
        (ax + t * dx, ay + t * dy)
        for t in ((-b - root) / (2 * a), (-b + root) / (2 * a))
        if 0.0 <= t <= 1.0
    ]


def _covers_circle(intervals, grow_rad: float) -> bool:
    """Do the closed intervals (rad, each grown by ``grow_rad`` at both ends) cover every
    heading?"""
    two_pi = 2 * math.pi
    pieces = []
    for lo, hi in intervals:
        width = hi - lo + 2 * grow_rad
        start = (lo - grow_rad) % two_pi
        pieces.append((start, start + width))
    if not pieces:
        return False
    # unroll: each piece, and the part of it past 2 pi again from 0
    flat = []
    for lo, hi in pieces:
        flat.append((lo, min(hi, two_pi)))
        if hi > two_pi:
            flat.append((0.0, hi - two_pi))
    flat.sort()
    reach = 0.0
    for lo, hi in flat:
        if lo > reach:
            return False
        reach = max(reach, hi)
    return reach >= two_pi
