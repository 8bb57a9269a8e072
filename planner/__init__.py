"""planner: routes in the ROW/DOF corridor (the seed's angle-constrained Theta*, baselines)."""

from .errors import PlannerError, RouteError
from .registry import ALGORITHMS, PlanResult, PlanStatus, plan
from .route_io import read_route, route_to_geojson
from .verify import Constraint, RouteViolation, verify_route

__all__ = [
    "ALGORITHMS",
    "Constraint",
    "PlanResult",
    "PlanStatus",
    "PlannerError",
    "RouteError",
    "RouteViolation",
    "plan",
    "read_route",
    "route_to_geojson",
    "verify_route",
]
