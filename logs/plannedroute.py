"""The planned route carried in a log's ``/route`` (SPEC.md "Flight log"), and its altitude.

``/route`` is a foxglove.GeoJSON FeatureCollection whose features carry a ``kind``; the planned
route is the LineString of kind ``route`` (:mod:`logs.layers`), coordinates [lon, lat] or
[lon, lat, alt_m] (SPEC.md "Route file": altitude above mean sea level, flown linearly between
waypoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString

from scenarios.frame import lonlat_to_local

from .errors import LogError

# logs.layers.LayerKind.ROUTE's value (layers imports the planner, which `fitl check` must not
# load: tests/test_startup.py)
ROUTE_KIND = "route"

Floats = NDArray[np.float64]


@dataclass(frozen=True)
class PlannedRoute:
    """Waypoints in the local frame (n x 2, metres) and their altitudes (n, m MSL; None for a
    2D route, which is flown at ``mission.altitude_m``)."""

    xy_m: Floats
    alt_m: Floats | None

    def altitude_at_m(self, points: NDArray[np.object_], default_m: float) -> Floats:
        """The route's altitude (m MSL) at the route point nearest each of the shapely
        ``points`` (local frame): linear in the distance along the route between waypoints;
        ``default_m`` for a 2D route."""
        if self.alt_m is None or len(self.xy_m) < 2:
            value = default_m if self.alt_m is None else float(self.alt_m[0])
            return np.full(np.shape(points), value)
        line = LineString(self.xy_m)
        with np.errstate(invalid="ignore"):
            along = shapely.line_locate_point(line, points)
        legs = np.hypot(*np.diff(self.xy_m, axis=0).T)
        return np.interp(along, np.concatenate([[0.0], np.cumsum(legs)]), self.alt_m)


def planned_route(
    route: dict[str, Any] | None, origin: tuple[float, float], label: str
) -> PlannedRoute | None:
    """The planned route in ``route`` (the ``/route`` FeatureCollection), or None if it has
    none; a planned route that is not a LineString of 2 or 3 finite numbers per point is a
    LogError (the altitude check would stand on it)."""
    features = route.get("features") if isinstance(route, dict) else None
    if not isinstance(features, list):
        return None
    for feature in features:
        if not isinstance(feature, dict):
            continue
        props = feature.get("properties")
        if not isinstance(props, dict) or props.get("kind") != ROUTE_KIND:
            continue
        return _parse(feature.get("geometry"), origin, label)
    return None


def _parse(geometry: Any, origin: tuple[float, float], label: str) -> PlannedRoute:
    where = f"{label}: /route: the planned route"
    if not isinstance(geometry, dict) or geometry.get("type") != "LineString":
        raise LogError(f"{where} is not a LineString")
    coords = geometry.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise LogError(f"{where} has no coordinates")
    widths = {len(c) if isinstance(c, list) else 0 for c in coords}
    if len(widths) != 1 or widths.pop() not in (2, 3):
        raise LogError(f"{where}: every point must be [lon, lat] or [lon, lat, alt_m]")
    if not all(_is_number(v) for c in coords for v in c):
        raise LogError(f"{where}: coordinates must be finite numbers")
    a = np.asarray(coords, dtype=float)
    x, y = lonlat_to_local(a[:, 0], a[:, 1], origin)
    xy = np.column_stack([x, y])
    if not np.isfinite(xy).all():
        raise LogError(f"{where}: a point is outside the scenario's map projection")
    return PlannedRoute(xy, a[:, 2].copy() if a.shape[1] == 3 else None)


def _is_number(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, int) and not isinstance(value, bool)
