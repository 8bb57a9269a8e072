"""fitl: flight-in-the-loop validation of UAV surveillance routes along linear infrastructure.

The face users touch: the public Python API, the ``fitl`` command line (:mod:`fitl.cli`), the
pytest plugin (:mod:`fitl.pytest_plugin`) and sweeps. The only package that imports every
pipeline stage (``scenarios`` -> ``planner`` -> ``logs`` -> ``flightsim``).

The stable surface (README "Python API")::

    import fitl

    scenario = fitl.load_scenario("powerline")  # a file, or a bundled scenario's name
    route = fitl.plan(scenario, out="route.geojson")  # route.found, route.reason
    flight = fitl.fly(scenario, route, "flight.mcap", wind="10@270")
    flight.ok, flight.violations, flight.metrics.max_crosstrack_m
    fitl.report(flight.log_path)  # flight.html beside the log

Every name is imported on first use (PEP 562), so ``import fitl`` costs nothing until then.
Every bad-input error is a :class:`FitlError` with a one-line message.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from scenarios.lazy import lazy_exports

_EXPORTS = {
    ".api": (
        "CheckResult",
        "FlightResult",
        "Metrics",
        "check",
        "fly",
        "load_scenario",
        "plan",
        "report",
    ),
    ".campaign": ("SweepResult", "sweep"),
    ".conditions": ("Condition",),
    ".repair_loop": ("RepairResult", "repair"),
    ".errors": ("UsageError",),
    "flightsim.errors": ("FlightError",),
    "flightsim.loop": ("FlightEnd", "FlightOutcome"),
    "logs.violations": ("CheckReport", "Violation", "ViolationKind"),
    "logs.errors": ("LogError",),
    "planner.errors": ("PlannerError",),
    "routes.errors": ("RouteError",),
    "planner.registry": ("PlanResult", "PlanStatus"),
    "scenarios.errors": ("FitlError", "ScenarioError"),
    "scenarios.model": ("Algorithm", "Scenario", "Turbulence"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:  # what type checkers and editors see; tests/test_api.py keeps it in step
    from flightsim.errors import FlightError as FlightError
    from flightsim.loop import FlightEnd as FlightEnd
    from flightsim.loop import FlightOutcome as FlightOutcome
    from logs.errors import LogError as LogError
    from logs.violations import CheckReport as CheckReport
    from logs.violations import Violation as Violation
    from logs.violations import ViolationKind as ViolationKind
    from planner.errors import PlannerError as PlannerError
    from planner.registry import PlanResult as PlanResult
    from planner.registry import PlanStatus as PlanStatus
    from routes.errors import RouteError as RouteError
    from scenarios.errors import FitlError as FitlError
    from scenarios.errors import ScenarioError as ScenarioError
    from scenarios.model import Algorithm as Algorithm
    from scenarios.model import Scenario as Scenario
    from scenarios.model import Turbulence as Turbulence

    from .api import CheckResult as CheckResult
    from .api import FlightResult as FlightResult
    from .api import Metrics as Metrics
    from .api import check as check
    from .api import fly as fly
    from .api import load_scenario as load_scenario
    from .api import plan as plan
    from .api import report as report
    from .campaign import SweepResult as SweepResult
    from .campaign import sweep as sweep
    from .conditions import Condition as Condition
    from .errors import UsageError as UsageError
    from .repair_loop import RepairResult as RepairResult
    from .repair_loop import repair as repair
