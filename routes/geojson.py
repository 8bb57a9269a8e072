"""SPEC.md "Route file": a GeoJSON FeatureCollection whose first Feature is the LineString of
waypoints, [lon, lat, alt_m] (alt_m above mean sea level, optional for every position or
none), written from and read into local waypoints."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.model import MAX_ALTITUDE_M, Scenario

from .errors import RouteError
from .route import check_waypoint_count, with_altitudes


def waypoints_to_geojson(
    scenario: Scenario, waypoints_m: ArrayLike, properties: dict[str, Any]
) -> dict[str, Any]:
    """Local waypoints ((n x 2) at the mission altitude, or (n x 3)) as a route file: SPEC.md's
    FeatureCollection, [lon, lat, alt_m]; ``properties`` join ``kind``, ``scenario``,
    ``waypoints`` and ``altitude_m`` on the LineString."""
    alt = scenario.mission.altitude_m
    pts = with_altitudes(waypoints_m, alt)
    lon, lat = local_to_lonlat(pts[:, 0], pts[:, 1], scenario.origin)
    coords = [[float(a), float(b), float(h)] for a, b, h in zip(lon, lat, pts[:, 2], strict=True)]
    props = {
        "kind": "route",
        "scenario": scenario.name,
        **properties,
        "waypoints": len(coords),
        "altitude_m": alt,
    }
    feature = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": props,
    }
    return {"type": "FeatureCollection", "features": [feature]}


def geojson_coordinates(doc: Any) -> list[list[float]]:
    """The positions of a route document :func:`geojson_waypoints` has read (so valid)."""
    return _line_coords(doc)  # type: ignore[no-any-return]


def _line_coords(doc: Any) -> Any:
    if not isinstance(doc, dict):
        raise ValueError("not a GeoJSON object")
    kind = doc.get("type")
    if kind == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list) or not feats:
            raise ValueError("the FeatureCollection has no features")
        return _line_coords(feats[0])
    if kind == "Feature":
        return _line_coords(doc.get("geometry"))
    if kind == "LineString":
        return doc.get("coordinates")
    raise ValueError(
        f"expected a FeatureCollection whose first Feature is a LineString, got {kind!r}"
    )


def geojson_waypoints(doc: Any, path: Path, scenario: Scenario) -> NDArray[np.float64]:
    """A parsed route file ``doc`` -> (n x 3) local waypoints (x_m, y_m, alt_m); a 2D route at
    ``mission.altitude_m``. RouteError ``PATH: what is wrong``."""
    try:
        coords = _line_coords(doc)
        if not isinstance(coords, list) or len(coords) < 2:
            raise ValueError("the LineString needs at least 2 positions")
        check_waypoint_count(len(coords), path)  # before any work on them
        lonlat = []
        alts: list[float | None] = []
        for i, c in enumerate(coords):
            if (
                not isinstance(c, list)
                or len(c) < 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in c)
            ):
                raise ValueError(f"position {i} is not [lon, lat] or [lon, lat, alt]")
            try:
                lon, lat = float(c[0]), float(c[1])
            except OverflowError:  # an integer of 400 digits
                raise ValueError(f"position {i} is not a lon/lat pair (out of range)") from None
            if not (math.isfinite(lon) and math.isfinite(lat)) or abs(lat) > 90 or abs(lon) > 180:
                raise ValueError(f"position {i} [{lon}, {lat}] is not a lon/lat pair")
            lonlat.append((lon, lat))
            alts.append(_altitude_m(c, i))
        alt_m = _route_altitudes_m(alts, scenario.mission.altitude_m)
    except ValueError as e:
        raise RouteError(f"{path}: {e}") from None
    arr = np.asarray(lonlat)
    x, y = lonlat_to_local(arr[:, 0], arr[:, 1], scenario.origin)
    return np.column_stack([x, y, alt_m])


def _altitude_m(position: list[float], index: int) -> float | None:
    """The altitude of a GeoJSON position, metres above mean sea level, or None if it has none."""
    if len(position) < 3:
        return None
    try:
        alt = float(position[2])
    except OverflowError:
        alt = math.inf  # refused below
    if not (math.isfinite(alt) and 0 < alt <= MAX_ALTITUDE_M):
        raise ValueError(
            f"position {index}: altitude {alt:g} m is outside (0, {MAX_ALTITUDE_M:g}] m above"
            " mean sea level"
        )
    return alt


def _route_altitudes_m(alts: list[float | None], default_m: float) -> NDArray[np.float64]:
    """Every waypoint's altitude: the file's, or ``default_m`` for a route without any."""
    missing = [i for i, a in enumerate(alts) if a is None]
    if len(missing) == len(alts):
        return np.full(len(alts), float(default_m))
    if missing:
        raise ValueError(
            f"position {missing[0]} has no altitude while others do: give every position"
            " [lon, lat, alt] or none"
        )
    return np.asarray(alts, dtype=float)
