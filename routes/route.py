"""The route as the stages pass it: local waypoints, metres (x_m east, y_m north, alt_m above
mean sea level)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenarios.limits import MAX_ROUTE_WAYPOINTS

from .errors import RouteError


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
    ``rounding_m``: how far a waypoint may lie from the one meant, by the file's rounding of
    its coordinates (:mod:`routes.precision`; the route rules allow it).
    """

    waypoints_m: NDArray[np.float64]
    format: RouteFormat
    notes: tuple[str, ...] = ()
    airspeed_mps: float | None = None
    rounding_m: float = 0.0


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


def check_waypoint_count(n: int, path: object) -> None:
    """RouteError where a route file of ``n`` waypoints is longer than any fitl flies (checked
    before any work on them: a route may come from anyone)."""
    if n > MAX_ROUTE_WAYPOINTS:
        raise RouteError(f"{path}: {n} waypoints, more than the {MAX_ROUTE_WAYPOINTS} allowed")
