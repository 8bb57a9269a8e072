"""Route exchange with ground stations: QGroundControl ``.plan`` and ``QGC WPL 110`` missions
read into the neutral :class:`Mission` model and flown as a route (:func:`mission_route`), and a
route written back as either, or as KML for review (:mod:`.kml`). Modules: ``mission`` (the
model, MAVLink numbers), ``qgc_plan``, ``wpl``, ``kml``, ``fence`` (the scenario as a geofence),
``mission_route`` (how each mission item is flown, skipped or refused). Names are imported on
first use: flying a ``.plan`` does not load the KML writer.
"""

from __future__ import annotations

from scenarios.lazy import lazy_exports

# eager: a submodule named as its function (mission_route) would shadow a lazy name
from .mission import HomePosition, MavCmd, MavFrame, Mission, MissionItem
from .mission_route import ImportedRoute, mission_route
from .qgc_plan import Firmware, Geofence, is_plan_document, plan_document, read_plan
from .wpl import is_wpl_text, read_wpl, wpl_text

_LAZY = {".fence": ("scenario_geofence",), ".kml": ("kml_text",)}  # shapely, simplekml
__getattr__, __dir__, _lazy_all = lazy_exports(__name__, _LAZY)

__all__ = [
    "Firmware",
    "Geofence",
    "HomePosition",
    "ImportedRoute",
    "MavCmd",
    "MavFrame",
    "Mission",
    "MissionItem",
    "is_plan_document",
    "is_wpl_text",
    "kml_text",
    "mission_route",
    "plan_document",
    "read_plan",
    "read_wpl",
    "scenario_geofence",
    "wpl_text",
]
