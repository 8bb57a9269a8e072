"""A route and its scenario as KML for Google Earth and other viewers (written with simplekml).

One folder per layer, each a styled placemark: the route (a line at its waypoints' altitudes
and one point per waypoint), the infrastructure line (on the ground), the ROW/DOF corridor and
the coverage holes (at the mission altitude, where the planner judges them), the no-fly zones
(walls from the ground to the mission altitude) and the base stations (at their antenna
height). Altitudes are absolute: metres above mean sea level, as fitl flies them.
"""

from __future__ import annotations

from collections.abc import Sequence

import shapely
import simplekml
from shapely.geometry import Polygon

from scenarios.coverage import hole_polygons
from scenarios.frame import geometry_local_to_lonlat, local_to_lonlat
from scenarios.model import Scenario

# KML colours are aabbggrr
ROUTE_COLOUR = "ff00d7ff"  # gold
LINE_COLOUR = "ff3c3cff"  # the asset: red-orange
CORRIDOR_COLOUR = "4014b400"  # translucent green
NO_FLY_COLOUR = "a00000ff"  # red
HOLE_COLOUR = "8000a5ff"  # orange
STATION_COLOUR = "ffffff00"  # cyan


def _style(line_colour: str, width: float, fill_colour: str | None = None) -> simplekml.Style:
    style = simplekml.Style()
    style.linestyle.color = line_colour
    style.linestyle.width = width
    if fill_colour is not None:
        style.polystyle.color = fill_colour
    return style


def _polygons(geom: shapely.Geometry) -> list[Polygon]:
    return [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]


def _add_polygons(
    folder: simplekml.Folder,
    name: str,
    geom_local: shapely.Geometry,
    scenario: Scenario,
    alt_m: float,
    style: simplekml.Style,
    *,
    extrude: bool = False,
) -> None:
    for i, part in enumerate(_polygons(geometry_local_to_lonlat(geom_local, scenario.origin))):

        def ring(coords: Sequence[tuple[float, ...]]) -> list[tuple[float, float, float]]:
            return [(float(c[0]), float(c[1]), alt_m) for c in coords]

        poly = folder.newpolygon(
            name=name if i == 0 else f"{name} ({i + 1})",
            outerboundaryis=ring(part.exterior.coords),
            innerboundaryis=[ring(h.coords) for h in part.interiors],
        )
        poly.altitudemode = simplekml.AltitudeMode.absolute
        poly.extrude = int(extrude)
        poly.style = style


def kml_text(
    scenario: Scenario, waypoints_lon_lat_alt: Sequence[tuple[float, float, float]]
) -> str:
    """The KML document for a route (lon, lat in degrees, alt in metres AMSL) in ``scenario``."""
    doc = simplekml.Kml(name=f"fitl: {scenario.name}")
    alt = scenario.mission.altitude_m

    route = doc.newfolder(name="Route")
    line = route.newlinestring(
        name="route",
        description=f"{len(waypoints_lon_lat_alt)} waypoints, altitudes above mean sea level",
        coords=[(float(a), float(b), float(c)) for a, b, c in waypoints_lon_lat_alt],
    )
    line.altitudemode = simplekml.AltitudeMode.absolute
    line.style = _style(ROUTE_COLOUR, 4)
    waypoint_style = simplekml.Style()
    waypoint_style.iconstyle.scale = 0.6
    last = len(waypoints_lon_lat_alt) - 1
    for i, (lon, lat, wp_alt) in enumerate(waypoints_lon_lat_alt):
        name = "start" if i == 0 else "goal" if i == last else f"waypoint {i}"
        point = route.newpoint(name=name, coords=[(float(lon), float(lat), float(wp_alt))])
        point.altitudemode = simplekml.AltitudeMode.absolute
        point.description = f"{wp_alt:.1f} m AMSL"
        point.style = waypoint_style

    infra = scenario.infrastructure
    asset = doc.newfolder(name="Infrastructure")
    lon, lat = local_to_lonlat(*infra.line.xy, scenario.origin)
    coords = [(float(a), float(b)) for a, b in zip(lon, lat, strict=True)]
    ls = asset.newlinestring(name="infrastructure line", coords=coords)
    ls.altitudemode = simplekml.AltitudeMode.clamptoground
    ls.style = _style(LINE_COLOUR, 3)
    corridor = doc.newfolder(name="Corridor")
    corridor.description = f"{infra.row_m:g}-{infra.dof_m:g} m from the line, at {alt:g} m AMSL"
    _add_polygons(
        corridor, "ROW/DOF corridor", infra.corridor, scenario, alt,
        _style(CORRIDOR_COLOUR, 1, CORRIDOR_COLOUR),
    )  # fmt: skip

    zones = doc.newfolder(name="No-fly zones")
    no_fly_style = _style(NO_FLY_COLOUR, 2, NO_FLY_COLOUR)
    for zone in scenario.no_fly:
        _add_polygons(zones, zone.name, zone.polygon, scenario, alt, no_fly_style, extrude=True)

    holes = doc.newfolder(name="Coverage holes")
    holes.description = (
        f"where the link at {alt:g} m AMSL is below {scenario.storage.video_mbps:g} Mbit/s"
    )
    _add_polygons(
        holes, "coverage hole", hole_polygons(scenario), scenario, alt,
        _style(HOLE_COLOUR, 1, HOLE_COLOUR),
    )  # fmt: skip

    stations = doc.newfolder(name="Base stations")
    station_style = simplekml.Style()
    station_style.iconstyle.color = STATION_COLOUR
    for station in scenario.base_stations:
        s_lon, s_lat = local_to_lonlat(*station.position, scenario.origin)
        point = stations.newpoint(
            name=station.name, coords=[(float(s_lon), float(s_lat), station.height_m)]
        )
        point.altitudemode = simplekml.AltitudeMode.absolute
        point.extrude = 1
        sector = (
            f", sector {station.azimuth_deg:g} deg +- {station.beamwidth_deg / 2:g} deg"
            if station.is_sector and station.beamwidth_deg is not None
            else ", omnidirectional"
        )
        point.description = f"antenna {station.height_m:g} m AMSL, {station.gain_dbi:g} dBi{sector}"
        point.style = station_style
    return str(doc.kml())
