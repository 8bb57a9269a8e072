"""Route files: SPEC.md "Route file" (GeoJSON FeatureCollection, [lon, lat, alt_m]), and the
ground-station missions fitl also flies (QGroundControl ``.plan``, ``QGC WPL 110``), told apart
by their content, never by their name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from scenarios.limits import MAX_ROUTE_BYTES, read_bounded
from scenarios.link import height_range_problem
from scenarios.model import Scenario

from .errors import RouteError
from .exchange.mission_route import mission_route
from .exchange.qgc_plan import is_plan_document, read_plan
from .exchange.wpl import is_wpl_text, read_wpl
from .geojson import geojson_coordinates, geojson_waypoints
from .precision import waypoint_rounding_m
from .route import LoadedRoute, RouteFormat, check_waypoint_count


def load_route(
    path: str | Path, scenario: Scenario, *, skip_unsupported: bool = False
) -> LoadedRoute:
    """Any route file fitl flies, by its content: a ``QGC WPL`` first line is a plain-text
    mission, a JSON object with ``fileType`` a QGroundControl plan, other JSON GeoJSON.

    A mission's items are flown, skipped or refused as :mod:`routes.exchange.mission_route`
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
            waypoints = geojson_waypoints(doc, path, scenario)
            _check_radio_heights(waypoints, scenario, path)
            degrees = (v for c in geojson_coordinates(doc) for v in c[:2])
            return LoadedRoute(
                waypoints, RouteFormat.GEOJSON, rounding_m=waypoint_rounding_m(degrees)
            )
        mission, kind = read_plan(doc, str(path)), RouteFormat.QGC_PLAN
    flown = mission_route(mission, scenario, skip_unsupported=skip_unsupported)
    check_waypoint_count(len(flown.waypoints_m), path)
    _check_radio_heights(flown.waypoints_m, scenario, path)
    degrees = (v for item in mission.items for v in (item.lat_deg, item.lon_deg) if v is not None)
    rounding_m = waypoint_rounding_m(degrees)
    return LoadedRoute(flown.waypoints_m, kind, flown.notes, flown.airspeed_mps, rounding_m)


def _check_radio_heights(waypoints_m: NDArray[np.float64], scenario: Scenario, path: Path) -> None:
    """A route the scenario's radio model cannot be evaluated along is bad input, as a mission
    altitude outside its range is (SPEC.md "Link budget")."""
    problem = height_range_problem(scenario.radio, waypoints_m[:, 2], "waypoint")
    if problem:
        raise RouteError(f"{path}: {problem}, which the scenario's radio uses")


def read_route(path: str | Path, scenario: Scenario) -> NDArray[np.float64]:
    """A route file -> (n x 3) waypoints: local x_m, y_m and alt_m above mean sea level.

    A 2D route (no position has an altitude) is flown at ``mission.altitude_m`` (SPEC.md); a
    route where only some positions have one is refused, as is an altitude beyond the
    scenario's sanity bounds. Ground-station missions are read as :func:`load_route` reads
    them (refusing what it refuses), without the notes it keeps for the user: call that to
    show them. RouteError ``FILE: what is wrong`` if bad."""
    return load_route(path, scenario).waypoints_m
