"""Chainage: where along the infrastructure line a point lies, as line inspectors say it.

The chainage of a point is the distance (m), measured along the line from its first vertex,
of the line's nearest point to it: shapely's ``line_locate_point`` (linear referencing, the
"project" operation of GEOS). A point abeam a bend's outside is nearest the bend vertex, so a
stretch of track there maps to one chainage: that is what "where on the line" means.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString

Floats = NDArray[np.float64]


def chainage_m(line: LineString, x_m: ArrayLike, y_m: ArrayLike) -> Floats:
    """Distance (m) along ``line`` (local metres, from its first vertex) of its nearest point
    to each (x_m, y_m); NaN where a position is not finite."""
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    finite = np.isfinite(x) & np.isfinite(y)
    out = np.full(np.broadcast(x, y).shape, np.nan)
    if finite.any():
        points = shapely.points(np.where(finite, x, 0.0), np.where(finite, y, 0.0))
        located = shapely.line_locate_point(line, points)
        out = np.where(finite, located, np.nan)
    return out


def chainage_span_m(chainages_m: ArrayLike) -> tuple[float, float] | None:
    """(lowest, highest) of the finite chainages (m), or None when there is none."""
    c = np.asarray(chainages_m, dtype=float).reshape(-1)
    c = c[np.isfinite(c)]
    if not len(c):
        return None
    return float(c.min()), float(c.max())


def km_text(chainage_m: float | None) -> str:
    """A chainage (m) as inspectors write it: "km 12.4" (one decimal: 100 m steps)."""
    if chainage_m is None or not math.isfinite(chainage_m):
        return "km ?"
    return f"km {chainage_m / 1000:.1f}"


def km_span_text(from_m: float | None, to_m: float | None) -> str:
    """A span as "km 12.4-12.9", or "km 12.4" when both ends round alike."""
    a, b = km_text(from_m), km_text(to_m)
    return a if a == b else f"{a}-{b.removeprefix('km ')}"


def tick_spacing_m(length_m: float, max_ticks: int = 25) -> float:
    """A round spacing (1, 2 or 5 times a power of ten, m; at least 100 m) that puts at most
    ``max_ticks`` ticks along a line ``length_m`` long."""
    raw = max(length_m / max(max_ticks, 1), 100.0)
    decade = 10.0 ** math.floor(math.log10(raw))
    for step in (1.0, 2.0, 5.0, 10.0):
        if step * decade >= raw:
            return step * decade
    return 10.0 * decade
