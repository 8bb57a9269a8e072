"""The root exception of the `planner` package.

Expected outcomes (no route, a violated constraint) are return values; these are for bad
input and misuse.
"""

from routes.errors import RouteError
from scenarios.errors import FitlError

__all__ = ["PlannerError", "RouteError"]  # RouteError: routes' own, re-exported


class PlannerError(FitlError):
    """The planner was given something it cannot work with; the message is one line."""
