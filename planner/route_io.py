"""Route files: SPEC.md "Route file" (GeoJSON FeatureCollection, [lon, lat, alt_m])."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.model import Scenario

from .errors import PlannerError, RouteError
from .registry import PlanResult


def route_to_geojson(scenario: Scenario, result: PlanResult) -> dict[str, Any]:
    """The route as a FeatureCollection whose first Feature is the LineString of waypoints."""
    if not result.found:
        raise PlannerError(f"no route to write: {result.reason}")
    pts = np.asarray(result.waypoints_m, dtype=float)
    lon, lat = local_to_lonlat(pts[:, 0], pts[:, 1], scenario.origin)
    alt = scenario.mission.altitude_m
    coords = [[float(a), float(b), float(alt)] for a, b in zip(lon, lat, strict=True)]
    props = {
        "kind": "route",
        "scenario": scenario.name,
        "algorithm": result.algorithm.value,
        "length_m": round(result.length_m, 3),
        "plan_time_s": round(result.plan_time_s, 4),
        "expansions": int(result.expansions),
        "iterations": int(result.iterations),
        "backtracks": int(result.backtracks),
        "waypoints": len(coords),
        "altitude_m": alt,
    }
    feature = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": props,
    }
    return {"type": "FeatureCollection", "features": [feature]}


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


def read_route(path: str | Path, scenario: Scenario) -> NDArray[np.float64]:
    """A route file -> (n x 2) local waypoints; RouteError ``FILE: what is wrong`` if bad."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise RouteError(f"{path}: cannot read ({e.strerror or e})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RouteError(f"{path}: not valid JSON ({e})") from None
    try:
        coords = _line_coords(doc)
        if not isinstance(coords, list) or len(coords) < 2:
            raise ValueError("the LineString needs at least 2 positions")
        lonlat = []
        for i, c in enumerate(coords):
            if (
                not isinstance(c, list)
                or len(c) < 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in c)
            ):
                raise ValueError(f"position {i} is not [lon, lat] or [lon, lat, alt]")
            lon, lat = float(c[0]), float(c[1])
            if not (math.isfinite(lon) and math.isfinite(lat)) or abs(lat) > 90 or abs(lon) > 180:
                raise ValueError(f"position {i} [{lon}, {lat}] is not a lon/lat pair")
            lonlat.append((lon, lat))
    except ValueError as e:
        raise RouteError(f"{path}: {e}") from None
    arr = np.asarray(lonlat)
    x, y = lonlat_to_local(arr[:, 0], arr[:, 1], scenario.origin)
    return np.column_stack([x, y])
