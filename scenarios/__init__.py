"""The world: scenario model and loader, the local frame, geometry, radio link and buffer."""

from .catalog import DEFAULT_SCENARIO, bundled_scenarios, resolve_scenario
from .errors import ScenarioError
from .loader import load_scenario, parse_scenario, scenario_to_dict
from .model import (
    Aircraft,
    Algorithm,
    BaseStation,
    Crs,
    Infrastructure,
    Mission,
    NoFlyZone,
    PlannerSettings,
    Radio,
    RadioModel,
    Scenario,
    SimSettings,
    Storage,
    Turbulence,
)

__all__ = [
    "DEFAULT_SCENARIO",
    "Aircraft",
    "Algorithm",
    "BaseStation",
    "Crs",
    "Infrastructure",
    "Mission",
    "NoFlyZone",
    "PlannerSettings",
    "Radio",
    "RadioModel",
    "Scenario",
    "ScenarioError",
    "SimSettings",
    "Storage",
    "Turbulence",
    "bundled_scenarios",
    "load_scenario",
    "parse_scenario",
    "resolve_scenario",
    "scenario_to_dict",
]
