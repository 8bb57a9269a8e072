"""Start fast: each command imports only what it needs (issue 12). ``fitl --help``, ``fitl
check`` and a refusal of bad input must not load numba (the planner), plotly (the report) or
JSBSim (the simulator); each is measured in a fresh interpreter, as a user's shell runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("numba", "plotly", "jsbsim")

# runs argv through the command line, then reports which heavy packages got imported
PROBE = """
import json, sys
from fitl.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as e:
    code = e.code
heavy = sorted({m.split(".")[0] for m in sys.modules} & set(HEAVY))
print(json.dumps({"code": code, "heavy": heavy}), file=sys.__stderr__)
"""


def _imports_of(*argv: str, watch: tuple[str, ...] = HEAVY) -> tuple[int, list[str]]:
    probe = f"HEAVY = {watch!r}\n{PROBE}"
    done = subprocess.run(
        [sys.executable, "-c", probe, *argv], capture_output=True, text=True, timeout=60
    )
    result = json.loads(done.stderr.strip().splitlines()[-1])
    return result["code"], result["heavy"]


@pytest.fixture(scope="module")
def short_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-minute synthetic flight of a bundled scenario (no JSBSim needed to write it)."""
    from logs.synthetic import synthetic_flight, write_flight
    from scenarios import bundled_scenarios, load_scenario

    scenario = load_scenario(bundled_scenarios()["powerline"])
    path = tmp_path_factory.mktemp("startup") / "flight.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, duration_s=60.0))
    return path


def test_help_imports_no_stage_dependency() -> None:
    assert _imports_of("--help") == (0, [])


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["plan", "--help"]])
def test_help_and_version_load_not_even_numpy(argv: list[str]) -> None:
    geometry = ("numpy", "shapely", "pyproj", "pandas", "mcap")
    assert _imports_of(*argv, watch=HEAVY + geometry) == (0, [])


def test_check_reads_and_checks_without_planner_report_or_simulator(short_log: Path) -> None:
    code, heavy = _imports_of("check", str(short_log))
    assert code in (0, 1)  # a verdict was reached (the synthetic flight need not be clean)
    assert heavy == []


def test_check_json_too(short_log: Path) -> None:
    code, heavy = _imports_of("check", "--json", str(short_log))
    assert code in (0, 1)
    assert heavy == []


@pytest.mark.parametrize("command", ["run", "plan", "fly", "validate"])
def test_a_bad_scenario_is_refused_before_the_heavy_stages_load(
    command: str, write_scenario
) -> None:
    bad = write_scenario('name = "x"\n')  # no [infrastructure]
    argv = [command, str(bad)] + (["--route", str(bad)] if command == "fly" else [])
    assert _imports_of(*argv) == (2, [])


def test_listing_scenarios_imports_nothing_heavy() -> None:
    assert _imports_of("scenarios") == (0, [])


@pytest.mark.parametrize("package", ["scenarios", "logs", "flightsim"])
def test_every_lazily_exported_name_resolves_to_its_submodules_object(package: str) -> None:
    import importlib

    pkg = importlib.import_module(package)
    assert pkg.__all__, f"{package} exports nothing"
    for module, names in pkg._EXPORTS.items():
        sub = importlib.import_module(module, package)
        for name in names:
            assert getattr(pkg, name) is getattr(sub, name), f"{package}.{name}"
    assert set(pkg.__all__) <= set(dir(pkg))
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = pkg.no_such_name


def test_every_stage_root_is_a_fitl_error() -> None:
    from flightsim.errors import FlightError
    from logs.errors import LogError
    from planner.errors import PlannerError, RouteError
    from scenarios.errors import FitlError, ScenarioError

    for root in (ScenarioError, PlannerError, RouteError, LogError, FlightError):
        assert issubclass(root, FitlError), root
