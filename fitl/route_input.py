"""A route given on the command line (``--route``), made ready to fly in a scenario.

Used by every command that flies a route it did not plan (``fitl fly``, ``fitl sweep``): the
file is read by content (GeoJSON, QGroundControl ``.plan``, ``QGC WPL 110``), what was done with
each mission item is told as a warning, the route must start and end where the scenario does,
and SPEC.md's route rules (:func:`routes.verify_route`) run on it, their findings warnings too
(a route from another planner may break the turn limit; the flight then shows what that costs).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .api import check_route_endpoints
from .terminal import warn

if TYPE_CHECKING:
    from scenarios import Scenario

# route-check findings shown one per line; past this they are counted (a loiter's circles
# break min_leg_m at every vertex)
MAX_FINDINGS_SHOWN = 8


def route_for_flight(
    scenario: Scenario, route_arg: str, *, skip_unsupported: bool = False
) -> tuple[Scenario, np.ndarray]:
    """Read ``route_arg`` for ``scenario``: (the scenario to fly it in, (n x 3) waypoints).

    The scenario comes back with the mission's airspeed where the route sets one for its whole
    length. Bad input (a bad file, an item fitl cannot fly without ``skip_unsupported``, a
    route for another scenario) raises the stage's error; everything else is a warning."""
    from routes import load_route, verify_route

    loaded = load_route(Path(route_arg), scenario, skip_unsupported=skip_unsupported)
    for note in loaded.notes:
        warn(note)
    flown = scenario
    if loaded.airspeed_mps is not None:
        mission = dataclasses.replace(scenario.mission, airspeed_mps=loaded.airspeed_mps)
        flown = dataclasses.replace(scenario, mission=mission)
    check_route_endpoints(flown, loaded.waypoints_m, route_arg)
    findings = verify_route(flown, loaded.waypoints_m[:, :2], loaded.rounding_m)
    for finding in findings[:MAX_FINDINGS_SHOWN]:
        warn(f"{route_arg}: route check: {finding.message}")
    if len(findings) > MAX_FINDINGS_SHOWN:
        rest = Counter(f.constraint.value for f in findings[MAX_FINDINGS_SHOWN:])
        kinds = ", ".join(f"{n} {kind}" for kind, n in sorted(rest.items()))
        warn(f"{route_arg}: route check: and {len(findings) - MAX_FINDINGS_SHOWN} more ({kinds})")
    return flown, loaded.waypoints_m
