"""planner: routes in the ROW/DOF corridor (the seed's angle-constrained Theta*, baselines).

``plan(scenario, algorithm)`` rasterizes the scenario (:mod:`planner.scenario_world`) and runs
one registered search (:data:`ALGORITHMS`) on the raster through the narrow world interface
of :mod:`planner.world`; :func:`routes.verify_route` checks the result on exact geometry and
shares no code with the searches. Modules: ``astar``, ``theta``, ``constrained_theta`` (the seed's
algorithm; its docstring lists where the seed is ambiguous and what was chosen),
``bruteforce``; ``_kernels`` (line of sight, hole stretches), ``movingai`` (benchmark maps).
"""

# the route's own names, re-exported from `routes` for code that found them here
from routes.errors import RouteError
from routes.files import load_route, read_route
from routes.geojson import waypoints_to_geojson
from routes.route import LoadedRoute, RouteFormat, with_altitudes
from routes.rules import Constraint, RouteViolation, verify_route

from .errors import PlannerError
from .local import EdgeMargin, HoleStretch, LocalConstraints, TurnLimit, ZoneClearance
from .registry import ALGORITHMS, PlanResult, PlanStatus, plan
from .route_io import route_to_geojson

__all__ = [
    "ALGORITHMS",
    "Constraint",
    "EdgeMargin",
    "HoleStretch",
    "LoadedRoute",
    "LocalConstraints",
    "PlanResult",
    "PlanStatus",
    "PlannerError",
    "RouteError",
    "RouteFormat",
    "RouteViolation",
    "TurnLimit",
    "ZoneClearance",
    "load_route",
    "plan",
    "read_route",
    "route_to_geojson",
    "verify_route",
    "waypoints_to_geojson",
    "with_altitudes",
]
