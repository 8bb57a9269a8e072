"""The root exception of the `planner` package.

Expected outcomes (no route, a violated constraint) are return values; these are for bad
input and misuse.
"""

from scenarios.errors import FitlError


class PlannerError(FitlError):
    """The planner was given something it cannot work with; the message is one line."""


class RouteError(PlannerError):
    """A route file is unreadable or malformed: ``FILE: what is wrong``."""
