"""The map layers of a flight: the ``/route`` GeoJSON FeatureCollection (WGS84 lon/lat).

One FeatureCollection carries everything a reviewer needs on Foxglove's Map panel: the
planned route, the infrastructure line, the ROW/DOF corridor, the no-fly zones and the
coverage holes. Every feature has a ``kind`` property (:class:`LayerKind`) so a reader can
tell them apart, and a ``style`` the Map panel uses for colour.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike
from shapely.geometry import mapping

from routes.route import with_altitudes
from scenarios import Scenario
from scenarios.coverage import hole_polygons
from scenarios.frame import geometry_local_to_lonlat, local_to_lonlat


class LayerKind(Enum):
    ROUTE = "route"
    INFRASTRUCTURE = "infrastructure"
    CORRIDOR = "corridor"
    NO_FLY = "no_fly"
    COVERAGE_HOLE = "coverage_hole"


# colour per layer; the HTML report uses the same ones, so the two views read alike
LAYER_COLOURS = {
    LayerKind.ROUTE: "#1f77b4",
    LayerKind.INFRASTRUCTURE: "#222222",
    LayerKind.CORRIDOR: "#2ca02c",
    LayerKind.NO_FLY: "#d62728",
    LayerKind.COVERAGE_HOLE: "#ff7f0e",
}


def _feature(
    geom: shapely.Geometry, origin: tuple[float, float], kind: LayerKind, **props: Any
) -> dict[str, Any]:
    # RFC 7946 3.1.6: exterior rings counter-clockwise, holes clockwise (a no-op on lines)
    lonlat = shapely.orient_polygons(geometry_local_to_lonlat(geom, origin), exterior_cw=False)
    # Leaflet path options, which Foxglove's Map panel reads from a feature's "style"
    style = {"color": LAYER_COLOURS[kind], "weight": 2, "opacity": 0.8}
    if lonlat.geom_type in ("Polygon", "MultiPolygon"):
        style |= {"fillColor": LAYER_COLOURS[kind], "fillOpacity": 0.2}
    return {
        "type": "Feature",
        "properties": {"kind": kind.value, **props, "style": style},
        "geometry": mapping(lonlat),
    }


def coverage_holes(scenario: Scenario) -> shapely.Geometry | None:
    """The coverage holes inside the corridor (local), or None where there are none."""
    holes = hole_polygons(scenario)
    return None if holes.is_empty else holes


def map_layers(scenario: Scenario, waypoints_m: ArrayLike) -> dict[str, Any]:
    """The ``/route`` FeatureCollection for ``scenario`` and the planned ``waypoints_m``
    (local metres, start first; n x 3 with alt_m, or n x 2 at the mission altitude; empty
    when no route was found). The route's coordinates are [lon, lat, alt_m], like the route
    file, so a checker can judge the flown altitude against them."""
    origin = scenario.origin
    features = []
    wp = np.asarray(waypoints_m, dtype=float)
    if wp.size and len(wp) >= 2:
        wp = with_altitudes(wp, scenario.mission.altitude_m)
        lon, lat = local_to_lonlat(wp[:, 0], wp[:, 1], origin)
        coords = [
            [float(a), float(b), float(h)] for a, b, h in zip(lon, lat, wp[:, 2], strict=True)
        ]
        features.append(
            {
                "type": "Feature",
                "properties": {
                    "kind": LayerKind.ROUTE.value,
                    "name": "planned route",
                    "style": {"color": LAYER_COLOURS[LayerKind.ROUTE], "weight": 3},
                },
                "geometry": {"type": "LineString", "coordinates": coords},
            }
        )
    infra = scenario.infrastructure
    features.append(_feature(infra.line, origin, LayerKind.INFRASTRUCTURE, name="infrastructure"))
    features.append(
        _feature(
            infra.corridor,
            origin,
            LayerKind.CORRIDOR,
            name="ROW/DOF corridor",
            row_m=infra.row_m,
            dof_m=infra.dof_m,
        )
    )
    for zone in scenario.no_fly:
        features.append(_feature(zone.polygon, origin, LayerKind.NO_FLY, name=zone.name))
    holes = coverage_holes(scenario)
    if holes is not None:
        for i, part in enumerate(getattr(holes, "geoms", [holes])):
            features.append(
                _feature(part, origin, LayerKind.COVERAGE_HOLE, name=f"coverage hole {i + 1}")
            )
    return {"type": "FeatureCollection", "features": features}
