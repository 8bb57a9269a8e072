"""The world: scenario model and loader, the local frame, geometry, radio link and buffer.

Names are imported on first use (:mod:`scenarios.lazy`), so ``import scenarios.model`` or
``scenarios.errors`` does not pay for the loader's projections and geometry.
"""

from __future__ import annotations

from .lazy import lazy_exports

_EXPORTS = {
    ".catalog": ("DEFAULT_SCENARIO", "bundled_scenarios", "resolve_scenario"),
    ".errors": ("FitlError", "ScenarioError"),
    ".dump": ("scenario_to_dict",),
    ".loader": ("load_scenario", "parse_scenario"),
    ".model": (
        "Aircraft",
        "Algorithm",
        "AltitudeRef",
        "BaseStation",
        "Crs",
        "Infrastructure",
        "Mission",
        "NoFlyZone",
        "PlannerSettings",
        "Radio",
        "RadioModel",
        "Scenario",
        "SimSettings",
        "Storage",
        "Turbulence",
    ),
    ".terrain": ("Terrain", "TerrainError"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
