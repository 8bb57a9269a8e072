"""Coverage holes at the mission altitude: a mask for the planner, polygons for display.

SPEC.md "What a route must satisfy", storage: a coverage hole is where the achievable rate at
the mission altitude is below ``storage.video_mbps``. The mask evaluates the link budget itself
(:func:`scenarios.link.link_at`); the polygons use the same budget inverted per station into a
disc (a sector of a disc for sector antennas, cut by ``max_range_m``), which is exact up to the
polygonal approximation of circles.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Point, Polygon

from .link import coverage_radius_m, link_at
from .model import BaseStation, Scenario

# Vertices per quarter circle of a coverage disc: the chord error is r (1 - cos(pi / 4q)),
# 0.45 m on a 6 km disc with 64.
_QUAD_SEGS = 64


def hole_mask(scenario: Scenario, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.bool_]:
    """True where the best rate at the mission altitude is below ``storage.video_mbps``.

    ``x_m, y_m``: local points (any broadcastable shapes). The planner calls this on its cell
    centres; the result has the points' broadcast shape.
    """
    link = link_at(scenario, x_m, y_m, scenario.mission.altitude_m)
    return link.rate_mbps < scenario.storage.video_mbps


def station_coverage(scenario: Scenario, station: BaseStation) -> shapely.Geometry:
    """Where ``station`` alone delivers at least the video bitrate at the mission altitude."""
    r = coverage_radius_m(scenario, station, scenario.storage.video_mbps)
    if station.max_range_m is not None:
        r = min(r, station.max_range_m)
    if r <= 0:
        return Polygon()
    cx, cy = station.position
    disc = Point(cx, cy).buffer(r, quad_segs=_QUAD_SEGS)
    if station.azimuth_deg is None or station.beamwidth_deg is None or station.beamwidth_deg >= 360:
        return disc
    # the wedge reaches past the disc so that the intersection leaves the arc of the disc
    half = station.beamwidth_deg / 2.0
    n = max(2, int(np.ceil(station.beamwidth_deg / 2.0)))
    bearings = np.radians(np.linspace(station.azimuth_deg - half, station.azimuth_deg + half, n))
    reach = 2.0 * r
    arc = np.column_stack([cx + reach * np.sin(bearings), cy + reach * np.cos(bearings)])
    wedge = Polygon(np.vstack([[cx, cy], arc]))
    return disc.intersection(wedge)


def covered_area(scenario: Scenario) -> shapely.Geometry:
    """The union of every station's coverage at the mission altitude (local frame)."""
    parts = [station_coverage(scenario, s) for s in scenario.base_stations]
    return shapely.union_all([p for p in parts if not p.is_empty])


def hole_polygons(scenario: Scenario) -> Polygon | shapely.MultiPolygon:
    """The coverage holes inside the corridor, as a (Multi)Polygon in the local frame."""
    corridor = scenario.infrastructure.corridor
    holes = corridor.difference(covered_area(scenario))
    # drop slivers left where a coverage arc grazes the corridor's polygonal edge
    parts = [g for g in getattr(holes, "geoms", [holes]) if g.area > 1.0]
    polys = [p for g in parts for p in getattr(g, "geoms", [g]) if isinstance(p, Polygon)]
    if not polys:
        return Polygon()
    return polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)
