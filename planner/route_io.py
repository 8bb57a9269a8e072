"""Route files: SPEC.md "Route file" (GeoJSON FeatureCollection, [lon, lat, alt_m]), and the
ground-station missions fitl also flies (QGroundControl ``.plan``, ``QGC WPL 110``), told apart
by their content, never by their name."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenarios.frame import local_to_lonlat, lonlat_to_local
from scenarios.limits import MAX_ROUTE_BYTES, MAX_ROUTE_WAYPOINTS, read_bounded
from scenarios.link import height_range_problem
from scenarios.model import MAX_ALTITUDE_M, Scenario

from .errors import PlannerError, RouteError
from .exchange import is_plan_document, is_wpl_text, mission_route, read_plan, read_wpl
from .registry import PlanResult


class RouteFormat(Enum):
    GEOJSON = "GeoJSON route"
    QGC_PLAN = "QGroundControl plan"
    WPL = "QGC WPL 110 mission"


@dataclass(frozen=True)
class LoadedRoute:
    """A route file read for a scenario.

    ``waypoints_m``: (n x 3) local x_m, y_m and alt_m above mean sea level. ``notes``: for a
    ground-station mission, one line per item that is not a plain waypoint, saying what was
    done with it (for the user's terminal, as warnings). ``airspeed_mps``: an airspeed the
    mission sets for the whole route (fly it at that), or None (the scenario's).
    """

    waypoints_m: NDArray[np.float64]
    format: RouteFormat
    notes: tuple[str, ...] = ()
    airspeed_mps: float | None = None


def with_altitudes(waypoints: ArrayLike, altitude_m: float) -> NDArray[np.float64]:
    """Waypoints as (n x 3): x_m, y_m, alt_m. An (n x 2) route is at ``altitude_m`` throughout
    (SPEC.md: a 2D route is flown at the mission altitude); an (n x 3) one keeps its own.
    ValueError for any other shape."""
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim == 2 and wp.shape[1] == 3:
        return wp
    if wp.ndim == 2 and wp.shape[1] == 2:
        return np.column_stack([wp, np.full(len(wp), float(altitude_m))])
    raise ValueError(f"waypoints must be an n x 2 or n x 3 array, got shape {wp.shape}")


def route_to_geojson(scenario: Scenario, result: PlanResult) -> dict[str, Any]:
    """The route as a FeatureCollection whose first Feature is the LineString of waypoints,
    [lon, lat, alt_m]: a plan without altitudes is at the mission altitude."""
    if not result.found:
        raise PlannerError(f"no route to write: {result.reason}")
    return waypoints_to_geojson(
        scenario,
        result.waypoints_m,
        {
            "algorithm": result.algorithm.value,
            "length_m": round(result.length_m, 3),
            "plan_time_s": round(result.plan_time_s, 4),
            "expansions": int(result.expansions),
            "iterations": int(result.iterations),
            "backtracks": int(result.backtracks),
            # the route's exact distance to the nearest no-fly zone (null: no zone)
            "clearance_m": None if result.clearance_m is None else round(result.clearance_m, 2),
        },
    )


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


def load_route(
    path: str | Path, scenario: Scenario, *, skip_unsupported: bool = False
) -> LoadedRoute:
    """Any route file fitl flies, by its content: a ``QGC WPL`` first line is a plain-text
    mission, a JSON object with ``fileType`` a QGroundControl plan, other JSON GeoJSON.

    A mission's items are flown, skipped or refused as :mod:`planner.exchange.mission_route`
    says; ``skip_unsupported`` skips (with a note) what would be refused. RouteError
    ``FILE[:LINE]: what is wrong`` for a bad file or an item fitl cannot fly."""
    path = Path(path)
    try:  # a regular file of bounded size (a route may come from anyone)
        text = read_bounded(path, str(path), MAX_ROUTE_BYTES).decode("utf-8")
    except UnicodeDecodeError:  # the content is not quoted: the file may be anything
        raise RouteError(
            f"{path}: not a route file (not UTF-8 text): give a GeoJSON route, a QGroundControl"
            " .plan or a QGC WPL 110 file"
        ) from None
    if is_wpl_text(text):
        mission, kind = read_wpl(text, str(path)), RouteFormat.WPL
    else:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as e:
            raise RouteError(
                f"{path}: not valid JSON ({e}): give a GeoJSON route, a QGroundControl .plan or"
                " a QGC WPL 110 file"
            ) from None
        except RecursionError:
            raise RouteError(f"{path}: nested too deeply to be a route file") from None
        if not is_plan_document(doc):
            waypoints = _geojson_waypoints(doc, path, scenario)
            _check_radio_heights(waypoints, scenario, path)
            return LoadedRoute(waypoints, RouteFormat.GEOJSON)
        mission, kind = read_plan(doc, str(path)), RouteFormat.QGC_PLAN
    flown = mission_route(mission, scenario, skip_unsupported=skip_unsupported)
    _check_waypoint_count(len(flown.waypoints_m), path)
    _check_radio_heights(flown.waypoints_m, scenario, path)
    return LoadedRoute(flown.waypoints_m, kind, flown.notes, flown.airspeed_mps)


def _check_radio_heights(waypoints_m: NDArray[np.float64], scenario: Scenario, path: Path) -> None:
    """A route the scenario's radio model cannot be evaluated along is bad input, as a mission
    altitude outside its range is (SPEC.md "Link budget")."""
    problem = height_range_problem(scenario.radio, waypoints_m[:, 2], "waypoint")
    if problem:
        raise RouteError(f"{path}: {problem}, which the scenario's radio uses")


def _check_waypoint_count(n: int, path: Path) -> None:
    if n > MAX_ROUTE_WAYPOINTS:
        raise RouteError(f"{path}: {n} waypoints, more than the {MAX_ROUTE_WAYPOINTS} allowed")


def read_route(path: str | Path, scenario: Scenario) -> NDArray[np.float64]:
    """A route file -> (n x 3) waypoints: local x_m, y_m and alt_m above mean sea level.

    A 2D route (no position has an altitude) is flown at ``mission.altitude_m`` (SPEC.md); a
    route where only some positions have one is refused, as is an altitude beyond the
    scenario's sanity bounds. Ground-station missions are read as :func:`load_route` reads
    them (refusing what it refuses), without the notes it keeps for the user: call that to
    show them. RouteError ``FILE: what is wrong`` if bad."""
    return load_route(path, scenario).waypoints_m


def _geojson_waypoints(doc: Any, path: Path, scenario: Scenario) -> NDArray[np.float64]:
    try:
        coords = _line_coords(doc)
        if not isinstance(coords, list) or len(coords) < 2:
            raise ValueError("the LineString needs at least 2 positions")
        _check_waypoint_count(len(coords), path)  # before any work on them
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
