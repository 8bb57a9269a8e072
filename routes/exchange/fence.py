"""The scenario as a vehicle geofence: the corridor's outer (DOF) boundary as the inclusion
polygon, every no-fly zone as an exclusion polygon, in WGS84.

The inclusion polygon is the DOF buffer drawn with FENCE_QUAD_SEGS vertices per quarter circle:
its chords lie inside the true offset curve (by at most ``dof_m (1 - cos(pi / (4 n)))``, 6 m at
300 m), so a vehicle held inside the fence is inside the corridor's outer edge. A buffer with
holes (a line that loops back near itself) adds each hole as an exclusion polygon. The ROW band
is not fenced: the check reports it, a fence breach would end the mission.
"""

from __future__ import annotations

import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from scenarios.frame import geometry_local_to_lonlat
from scenarios.model import Scenario

from .qgc_plan import Geofence

FENCE_QUAD_SEGS = 4  # few vertices: ground stations and autopilots store a fence in kilobytes


def _parts(geom: shapely.Geometry) -> list[Polygon]:
    return [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]


def _lat_lon_ring(ring: Polygon, scenario: Scenario) -> tuple[tuple[float, float], ...]:
    """The polygon's exterior as (lat, lon), clockwise on the map, without the closing vertex."""
    clockwise = orient(Polygon(ring.exterior), sign=-1.0)
    lonlat = geometry_local_to_lonlat(clockwise, scenario.origin)
    return tuple((float(lat), float(lon)) for lon, lat in lonlat.exterior.coords[:-1])


def scenario_geofence(scenario: Scenario) -> Geofence:
    infra = scenario.infrastructure
    outer = infra.line.buffer(infra.dof_m, quad_segs=FENCE_QUAD_SEGS)
    inclusion = [_lat_lon_ring(p, scenario) for p in _parts(outer)]
    exclusion = [
        _lat_lon_ring(Polygon(hole), scenario) for p in _parts(outer) for hole in p.interiors
    ]
    for zone in scenario.no_fly:
        exclusion += [_lat_lon_ring(p, scenario) for p in _parts(zone.polygon)]
    return Geofence(inclusion=tuple(inclusion), exclusion=tuple(exclusion))
