"""``fitl export``: a route for a ground station (SPEC.md "Command line").

The route (any file ``fitl fly`` takes) is read and checked for the scenario as ``fitl fly``
reads it, then written as a QGroundControl ``.plan`` (mission and geofence), a ``QGC WPL 110``
mission, KML (route and scenario layers) or fitl's GeoJSON. Every waypoint is written above
mean sea level (MAV_FRAME_GLOBAL); home is the route's start at 0 m AMSL, fitl's simulated
ground (it has no terrain).
"""

from __future__ import annotations

import argparse
import json
from enum import Enum
from pathlib import Path

import numpy as np

from .errors import UsageError
from .exits import EXIT_OK
from .outputs import atomic_output, output_file, refuse_inputs
from .route_input import route_for_flight
from .terminal import say

# the simulated ground is at mean sea level (no terrain yet): home stands on it
HOME_ALT_M = 0.0


class ExportFormat(Enum):
    """``--format``, and the suffix of its default output file."""

    PLAN = ".plan"
    WPL = ".waypoints"
    KML = ".kml"
    GEOJSON = ".geojson"


def default_output(route: Path, fmt: ExportFormat) -> Path:
    """Beside the route, its name with the format's suffix (route.geojson -> route.plan)."""
    return route.with_suffix(fmt.value)


def cmd_export(args: argparse.Namespace) -> int:
    fmt = ExportFormat[args.format.upper()]
    if args.firmware is not None and fmt is not ExportFormat.PLAN:
        raise UsageError(f"--firmware: only --format plan names a firmware, not {args.format}")
    route = Path(args.route)
    out = output_file(args.output, default_output(route, fmt))
    from scenarios import load_scenario, resolve_scenario
    from scenarios.loader import scenario_inputs

    scenario_path = resolve_scenario(args.scenario)
    inputs = {"route being exported": route, **scenario_inputs(scenario_path)}
    refuse_inputs([out], inputs, given=args.output is not None)
    allow = args.allow_outside_paths
    scenario = load_scenario(scenario_path, allow_outside_paths=allow)  # before the routes load
    # the routes only now: a bad flag or scenario is refused without loading numpy's geometry
    from routes import waypoints_to_geojson
    from routes.exchange.fence import scenario_geofence
    from routes.exchange.kml import kml_text
    from routes.exchange.mission import HomePosition
    from routes.exchange.qgc_plan import Firmware, plan_document
    from routes.exchange.wpl import wpl_text
    from scenarios.altitudes import above_msl_m
    from scenarios.frame import local_to_lonlat

    firmware = Firmware[(args.firmware or "ardupilot").upper()]
    flown, waypoints = route_for_flight(
        scenario, args.route, skip_unsupported=args.skip_unsupported
    )
    lon, lat = local_to_lonlat(waypoints[:, 0], waypoints[:, 1], flown.origin)
    # a ground station's altitudes are above MSL: "agl" routes gain the ground under each
    alt = above_msl_m(flown, waypoints[:, 2], waypoints[:, 0], waypoints[:, 1])
    lat_lon_alt = [(float(a), float(b), float(h)) for a, b, h in zip(lat, lon, alt, strict=True)]
    home = HomePosition(lat_lon_alt[0][0], lat_lon_alt[0][1], HOME_ALT_M)
    what = f"{len(lat_lon_alt)} waypoints above mean sea level"
    if flown.mission.altitude_ref.value == "agl":
        what += " (each the ground under it plus its height above it)"
    if fmt is ExportFormat.PLAN:
        fence = scenario_geofence(flown)
        doc = plan_document(
            lat_lon_alt,
            home=home,
            cruise_speed_mps=flown.mission.airspeed_mps,
            firmware=firmware,
            fence=fence,
        )
        text = json.dumps(doc, indent=4) + "\n"
        what += (
            f", {firmware.name.lower()}, geofence: {len(fence.inclusion)} inclusion and"
            f" {len(fence.exclusion)} exclusion polygon(s)"
        )
    elif fmt is ExportFormat.WPL:
        text = wpl_text(lat_lon_alt, home)
    elif fmt is ExportFormat.KML:
        text = kml_text(flown, [(b, a, h) for a, b, h in lat_lon_alt])
    else:
        xy = np.asarray(waypoints)[:, :2]
        doc = waypoints_to_geojson(
            flown,
            np.asarray(waypoints),
            {
                # SPEC.md's route properties: no search made this route, it was read
                "algorithm": "imported",
                "length_m": round(float(np.hypot(*np.diff(xy, axis=0).T).sum()), 3),
                "plan_time_s": 0.0,
                "expansions": 0,
                "source": str(route),
                "airspeed_mps": flown.mission.airspeed_mps,
            },
        )
        text = json.dumps(doc, indent=2) + "\n"
    with atomic_output(out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    say(f"{fmt.name.lower()}: {out} ({what})")
    return EXIT_OK
