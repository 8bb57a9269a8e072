"""The pytest plugin (entry point ``pytest11: fitl``): scenario files become flyability tests.

``pytest --fitl PATH...`` or ``fitl_scenarios = GLOB...`` in the ini file: one test item per
scenario and condition of its ``[validation]`` table (:func:`fitl.conditions.conditions`, the
cases ``fitl sweep`` flies, under the same ids): ``corridor.toml::wind=10@45,seed=0``. An item
flies the scenario's committed route (``NAME.route.geojson`` beside ``NAME.toml``, or
``--fitl-route``), else the route it plans (once per scenario and process), checks the log and
passes iff the check is clean. A failing item reports the violation table and keeps its
artifacts (flight.mcap, report.html) under ``--fitl-artifacts`` (default: ``fitl/`` under
pytest's basetemp); a passing one records its metrics (JUnit XML properties) and deletes them.
Bad input is an error, not a failure: a broken scenario fails its file's collection, a broken
or mismatched route its items' setup, each with fitl's one-line message.

For tests written in Python: the fixtures ``fitl_scenario``, ``fitl_flight`` and
``fitl_repair`` (a route repairable within N rounds: ``assert fitl_repair("x.toml", 4).ok``).

This module is imported by every pytest run in an environment where fitl is installed, so it
imports fitl's stages only when a scenario is collected or a fixture is used.
"""

from __future__ import annotations

import itertools
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from fitl.api import FlightResult
    from fitl.conditions import Condition
    from fitl.repair_loop import RepairResult
    from planner.registry import PlanResult
    from scenarios.model import Scenario

ROUTE_SUFFIX = ".route.geojson"  # corridor.toml flies corridor.route.geojson if it is there
SCENARIOS = pytest.StashKey[frozenset[Path]]()
ARTIFACTS = pytest.StashKey[Path]()


# -- options -------------------------------------------------------------------------------------


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("fitl", "fitl flyability tests")
    group.addoption(
        "--fitl",
        action="extend",
        nargs="+",
        default=[],
        metavar="PATH",
        dest="fitl_paths",
        help="scenario files (or folders: every *.toml in them) to fly as test items",
    )
    group.addoption(
        "--fitl-route",
        metavar="ROUTE",
        help="fly this route file (any format `fitl fly --route` takes) for every scenario, "
        f"instead of NAME{ROUTE_SUFFIX} beside it or a planned one",
    )
    group.addoption(
        "--fitl-artifacts",
        metavar="DIR",
        help="where failing items keep flight.mcap and report.html "
        "(default: fitl/ under pytest's basetemp)",
    )
    parser.addini(
        "fitl_scenarios",
        type="args",
        default=[],
        help="scenario files to fly as test items: globs relative to the ini file's folder",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "fitl(scenario, aircraft, wind, wind_mps, wind_from_deg, turbulence, seed): a fitl "
        'flyability item; select with -m "fitl(scenario=\'corridor\')" or -m "fitl(wind_mps=0)"',
    )
    here = config.invocation_params.dir
    asked = [p for arg in config.getoption("fitl_paths") for p in _scenario_files(here / arg)]
    ini_base = config.inipath.parent if config.inipath else config.rootpath
    listed = [p for pattern in config.getini("fitl_scenarios") for p in _glob(ini_base, pattern)]
    config.stash[SCENARIOS] = frozenset(p.resolve() for p in (*asked, *listed))
    # --fitl paths are collected even when nothing else names them; ini scenarios too, unless
    # the command line names what to collect (`pytest tests/test_x.py` runs only that)
    wanted = asked if config.args_source is pytest.Config.ArgsSource.ARGS else asked + listed
    for path in wanted:
        if not any(_covers(arg, path, here) for arg in config.args):
            config.args.append(str(path))


def _scenario_files(path: Path) -> list[Path]:
    if path.is_dir():
        found = sorted(path.glob("*.toml"))
        if not found:
            raise pytest.UsageError(f"--fitl: {path}: no scenario (*.toml) in this folder")
        return found
    if not path.is_file():
        raise pytest.UsageError(f"--fitl: {path}: no such file or folder")
    return [path]


def _glob(base: Path, pattern: str) -> list[Path]:
    found = sorted(p for p in base.glob(pattern) if p.is_file())
    if not found:
        raise pytest.UsageError(f"fitl_scenarios: {pattern!r} matches no file in {base}")
    return found


def _covers(arg: str, path: Path, here: Path) -> bool:
    """Does collecting the command-line argument ``arg`` reach ``path``?"""
    target = (here / arg.split("::")[0]).resolve()
    return target == path.resolve() or (target.is_dir() and path.resolve().is_relative_to(target))


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.suffix == ".toml" and file_path.resolve() in parent.config.stash[SCENARIOS]:
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


# -- collection and items ------------------------------------------------------------------------


class FlyabilityFailure(Exception):
    """A flight that is not clean, or a plan that found no route: the item's failure text."""


class ScenarioFile(pytest.File):
    """A scenario file: one :class:`FlightItem` per condition of its ``[validation]`` table."""

    def collect(self) -> Iterator[FlightItem]:
        from fitl import api
        from fitl.conditions import case_ids, conditions
        from scenarios.errors import FitlError

        try:
            self.scenario = api.load_scenario(self.path)
        except FitlError as e:
            raise self.CollectError(f"fitl: {e}") from None
        self._planned: PlanResult | None = None
        cases = conditions(self.scenario)
        for case, name in zip(cases, case_ids(cases), strict=True):
            item = FlightItem.from_parent(self, name=name, condition=case)
            item.add_marker(
                pytest.mark.fitl(scenario=self.scenario.name, wind=case.wind, **case.fields())
            )
            yield item

    def route_path(self) -> Path | None:
        """The committed route this scenario flies, if any (``--fitl-route`` wins)."""
        given = self.config.getoption("fitl_route")
        if given:
            return self.config.invocation_params.dir / given
        sibling = self.path.with_name(self.path.stem + ROUTE_SUFFIX)
        return sibling if sibling.is_file() else None

    def planned(self) -> PlanResult:
        """The scenario's route, planned once per process (each xdist worker plans its own)."""
        from fitl import api

        if self._planned is None:
            self._planned = api.plan(self.scenario)
        return self._planned


class FlightItem(pytest.Item):
    """One flight of a scenario in one condition; passes iff the check of its log is clean."""

    def __init__(self, *, condition: Condition, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.condition = condition
        self.route: Any = None

    @property
    def scenario_file(self) -> ScenarioFile:
        assert isinstance(self.parent, ScenarioFile)
        return self.parent

    def setup(self) -> None:
        """Bad input (a route for another scenario, an aircraft JSBSim lacks) is an error."""
        from fitl import api
        from scenarios.errors import FitlError

        scenario = self.scenario_file.scenario
        problem = ""
        try:
            api.check_aircraft(self.condition.aircraft, scenario.aircraft.aircraft_dir)
            route = self.scenario_file.route_path()
            if route is not None:
                self.route = api.route_waypoints(scenario, route)
        except FitlError as e:
            problem = str(e)
        if problem:  # outside the except: pytest would show the FitlError again, chained
            pytest.fail(f"fitl: {problem}", pytrace=False)

    def runtest(self) -> None:
        from fitl import api

        from .outputs import write_json

        scenario = self.scenario_file.scenario
        folder = self._artifacts()
        if self.route is None:
            from planner import route_to_geojson

            planned = self.scenario_file.planned()
            if not planned.found:
                raise FlyabilityFailure(f"{scenario.name}: {planned.headline}: {planned.reason}")
            write_json(folder / "route.geojson", route_to_geojson(scenario, planned))
            self.route = planned
        waypoints = api.route_waypoints(scenario, self.route)
        why = _not_flyable(scenario, self.condition, waypoints)
        if why:
            raise FlyabilityFailure(f"{scenario.name}: not flyable, not flown: {why}")
        flight = api.fly(self.condition.apply(scenario), waypoints, folder / "flight.mcap")
        self.user_properties.extend(_properties(flight))
        if flight.ok:
            shutil.rmtree(folder, ignore_errors=True)
            return
        html = api.report(flight.log_path, folder / "report.html")
        c = self.condition
        self.user_properties.append(("artifacts", str(folder)))
        raise FlyabilityFailure(
            "\n".join(
                [
                    flight.summary(),
                    f"flown: {flight.outcome.end.value}: {flight.outcome.reason}"
                    f" ({c.aircraft}, wind {c.wind_mps:g} m/s from {c.wind_from_deg:g} deg,"
                    f" turbulence {c.turbulence.value}, seed {c.seed})",
                    f"artifacts: {flight.log_path}",
                    f"           {html}",
                ]
            )
        )

    def _artifacts(self) -> Path:
        """This item's own folder (no two items, nor two xdist workers, share a file)."""
        config = self.config
        if ARTIFACTS not in config.stash:
            given = config.getoption("fitl_artifacts")
            if given:
                root = config.invocation_params.dir / given
            elif factory := getattr(config, "_tmp_path_factory", None):
                root = factory.getbasetemp() / "fitl"
            else:  # pytest's tmp_path plugin is disabled (-p no:tmpdir)
                root = Path(tempfile.mkdtemp(prefix="fitl-"))
            config.stash[ARTIFACTS] = root
        parts = [p for p in self.nodeid.replace("::", "/").split("/") if p not in ("", ".", "..")]
        folder = config.stash[ARTIFACTS].joinpath(*parts)
        shutil.rmtree(folder, ignore_errors=True)  # a rerun does not mix two flights' files
        folder.mkdir(parents=True)
        return folder

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> Any:
        from scenarios.errors import FitlError

        if isinstance(excinfo.value, FlyabilityFailure):
            return str(excinfo.value)
        if isinstance(excinfo.value, FitlError):  # bad input found only in flight: one line
            return f"fitl: {excinfo.value}"
        return super().repr_failure(excinfo, style=style)

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return self.path, None, f"{self.path.name}::{self.name}"


def _not_flyable(scenario: Scenario, condition: Condition, waypoints: Any) -> str:
    """Why ``condition`` cannot succeed before it flies ("" if it may), by ``fitl sweep``'s
    pre-flight rules (a wind at or above the airspeed, an aircraft that cannot hold the
    mission's airspeed in a banked turn): a failure of the route in those conditions."""
    from fitl.campaign_cases import CaseJob, aircraft_reason, wind_reason

    aircraft_dir = scenario.aircraft.aircraft_dir
    job = CaseJob(scenario, waypoints, Path(aircraft_dir) if aircraft_dir else None)
    return wind_reason(scenario, condition) or aircraft_reason(job, condition.aircraft)


def _properties(flight: FlightResult) -> list[tuple[str, object]]:
    """What the JUnit XML carries for a CI dashboard: verdict, how the flight ended, metrics."""
    props: list[tuple[str, object]] = [
        ("ok", flight.ok),
        ("end", flight.outcome.end.value),
        ("violations", len(flight.violations)),
    ]
    return props + [(k, v) for k, v in flight.metrics.items() if v is not None]


# -- fixtures ------------------------------------------------------------------------------------


@pytest.fixture
def fitl_scenario(request: pytest.FixtureRequest) -> Callable[[str | os.PathLike[str]], Scenario]:
    """``fitl_scenario(path_or_name) -> Scenario``: a scenario file (relative to the test
    file's folder, else to the current directory) or a bundled scenario's name."""
    from fitl import api

    base = request.path.parent

    def load(path_or_name: str | os.PathLike[str]) -> Scenario:
        beside = base / path_or_name
        return api.load_scenario(beside if beside.exists() else path_or_name)

    return load


@pytest.fixture(scope="session")
def _fitl_plans() -> dict[object, tuple[Scenario, PlanResult]]:
    return {}


@pytest.fixture
def fitl_flight(
    request: pytest.FixtureRequest,
    tmp_path: Path,
    fitl_scenario: Callable[[str | os.PathLike[str]], Scenario],
    _fitl_plans: dict[object, tuple[Scenario, PlanResult]],
) -> Callable[..., FlightResult]:
    """``fitl_flight(scenario, route=None, *, wind=None, aircraft=None, turbulence=None,
    seed=None) -> fitl.FlightResult`` (``.ok``, ``.violations``, ``.metrics``, ``.log_path``).

    ``scenario``: a :class:`fitl.Scenario` or what ``fitl_scenario`` takes. ``route``: a route
    file (relative to the test file's folder), waypoints or a plan; None plans one (once per
    scenario per session; no route found fails the test with the planner's reason). The log
    is written under the test's ``tmp_path``; the metrics go to the JUnit XML.
    """
    from fitl import api
    from scenarios.model import Scenario

    flights = itertools.count(1)

    def fly(
        scenario: Scenario | str | os.PathLike[str],
        route: Any = None,
        *,
        wind: str | tuple[float, float] | None = None,
        aircraft: str | None = None,
        turbulence: str | None = None,
        seed: int | None = None,
    ) -> FlightResult:
        key: object = id(scenario) if isinstance(scenario, Scenario) else str(scenario)
        sc = scenario if isinstance(scenario, Scenario) else fitl_scenario(scenario)
        if route is None:
            if key not in _fitl_plans:
                _fitl_plans[key] = (sc, api.plan(sc))  # the scenario is kept alive with its id
            route = _fitl_plans[key][1]
            if not route.found:
                pytest.fail(
                    f"{sc.name}: {route.headline}: {route.reason}",
                    pytrace=False,
                )
        elif isinstance(route, str | os.PathLike) and (request.path.parent / route).exists():
            route = request.path.parent / route
        out = tmp_path / f"flight-{next(flights)}.mcap"
        flight = api.fly(
            sc, route, out, wind=wind, aircraft=aircraft, turbulence=turbulence, seed=seed
        )
        request.node.user_properties.extend(_properties(flight))
        return flight

    return fly


@pytest.fixture
def fitl_repair(
    request: pytest.FixtureRequest,
    tmp_path: Path,
    fitl_scenario: Callable[[str | os.PathLike[str]], Scenario],
) -> Callable[..., RepairResult]:
    """``fitl_repair(scenario, rounds=8, *, workers=None) -> fitl.RepairResult``: plan, fly
    every case of ``[validation]`` and re-plan under what fails (:func:`fitl.repair`), at most
    ``rounds`` times, into the test's ``tmp_path``. ``assert result.ok, result`` requires the
    scenario repairable within ``rounds``; the failure shows the reason per remaining failure.
    The rounds and the worst margin go to the JUnit XML."""
    from fitl.repair_loop import repair
    from scenarios.model import Scenario

    runs = itertools.count(1)

    def run(
        scenario: Scenario | str | os.PathLike[str], rounds: int = 8, *, workers: int | None = None
    ) -> RepairResult:
        sc = scenario if isinstance(scenario, Scenario) else fitl_scenario(scenario)
        result = repair(sc, out_dir=tmp_path / f"repair-{next(runs)}", rounds=rounds,
                        workers=workers)  # fmt: skip
        request.node.user_properties.extend(
            [("repaired", result.ok), ("rounds", len(result.rounds))]
        )
        if result.rounds:
            worst = result.best.worst_margin_m
            request.node.user_properties.append(("worst_margin_m", worst))
        return result

    return run
