"""The root exception of the `routes` package.

A route that breaks a rule is not an error: that is a list of violations
(:func:`routes.verify_route`). This is for a route file fitl cannot read.
"""

from scenarios.errors import FitlError


class RouteError(FitlError):
    """A route file is unreadable or malformed: ``FILE[:LINE]: what is wrong``."""
