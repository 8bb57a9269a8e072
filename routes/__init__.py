"""routes: the route, below every stage that plans, flies or checks one.

The route type (:class:`LoadedRoute`: local waypoints x_m, y_m, alt_m), route files by their
content (SPEC.md's GeoJSON, QGroundControl ``.plan``, ``QGC WPL 110``; :mod:`routes.files`),
the ground-station formats (:mod:`routes.exchange`: also KML for review) and SPEC.md's rules
for a route ("What a route must satisfy"; :mod:`routes.rules`, on exact geometry). It imports
only :mod:`scenarios`, so a flight of a given route never loads the planner.

Names are imported on first use (:mod:`scenarios.lazy`).
"""

from __future__ import annotations

from scenarios.lazy import lazy_exports

_EXPORTS = {
    ".errors": ("RouteError",),
    ".files": ("load_route", "read_route"),
    ".geojson": ("waypoints_to_geojson",),
    ".route": ("LoadedRoute", "RouteFormat", "with_altitudes"),
    ".rules": ("Constraint", "RouteViolation", "verify_route"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
