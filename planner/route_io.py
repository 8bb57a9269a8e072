"""A plan written as a route file (SPEC.md "Route file"): the GeoJSON and the formats are
:mod:`routes`', this adds what the planner knows about how the route was found."""

from __future__ import annotations

from typing import Any

from routes.geojson import waypoints_to_geojson
from scenarios.model import Scenario

from .errors import PlannerError
from .registry import PlanResult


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
