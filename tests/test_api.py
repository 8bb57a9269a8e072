"""The public API (``import fitl``): names, results, one-line errors, and README's example."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import fitl
from fitl.api import Metrics

ROOT = Path(__file__).resolve().parent.parent


# -- the namespace -------------------------------------------------------------------------------


def test_import_fitl_loads_no_stage() -> None:
    probe = (
        "import sys, fitl; fitl.FitlError; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & "
        "{'numpy', 'shapely', 'pandas', 'numba', 'plotly', 'jsbsim', 'planner', 'logs'}))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.stdout.strip() == "[]", done.stderr


def test_what_type_checkers_see_is_what_runs() -> None:
    """fitl/__init__'s TYPE_CHECKING imports name the same objects as its lazy table."""
    tree = ast.parse((ROOT / "fitl" / "__init__.py").read_text(encoding="utf-8"))
    block = next(n for n in tree.body if isinstance(n, ast.If))
    seen = {}
    for node in block.body:
        assert isinstance(node, ast.ImportFrom)
        module = "." * node.level + (node.module or "")
        for alias in node.names:
            assert alias.asname == alias.name, "re-export as `X as X`"
            seen[alias.name] = module
    lazy = {name: module for module, names in fitl._EXPORTS.items() for name in names}
    assert seen == lazy
    assert sorted(fitl.__all__) == sorted(lazy)


def test_every_name_resolves() -> None:
    import fitl.campaign

    for name in fitl.__all__:
        assert getattr(fitl, name) is not None
    assert fitl.sweep is fitl.campaign.sweep and fitl.SweepResult is fitl.campaign.SweepResult
    for root in (fitl.ScenarioError, fitl.PlannerError, fitl.LogError, fitl.FlightError):
        assert issubclass(root, fitl.FitlError)
    assert issubclass(fitl.UsageError, fitl.FitlError)


def test_metrics_read_by_name_and_attribute_and_say_which_exist() -> None:
    m = Metrics({"max_crosstrack_m": 4.5, "dropped_mb": None})
    assert m.max_crosstrack_m == m["max_crosstrack_m"] == 4.5
    assert m.dropped_mb is None and dict(m) == {"max_crosstrack_m": 4.5, "dropped_mb": None}
    with pytest.raises(AttributeError, match="no metric 'crosstrack'; the metrics are: max_"):
        _ = m.crosstrack
    with pytest.raises(AttributeError, match="read only"):
        m.max_crosstrack_m = 0.0  # type: ignore[misc]


# -- bad input: one line, before any flight ------------------------------------------------------


@pytest.fixture
def unit(write_scenario) -> Path:
    return write_scenario()


def _straight(scenario: fitl.Scenario) -> list[tuple[float, float]]:
    return [scenario.mission.start, scenario.mission.goal]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"wind": "ten"}, "wind: expected SPEED@FROM_DEG"),
        ({"turbulence": "gusty"}, "turbulence: unknown 'gusty'; one of: none, light"),
        ({"aircraft": "concorde"}, "aircraft: unknown JSBSim aircraft 'concorde'; available: "),
    ],
)
def test_a_bad_option_is_a_one_line_fitl_error_and_writes_nothing(
    unit: Path, tmp_path: Path, options: dict, message: str
) -> None:
    scenario = fitl.load_scenario(unit)
    out = tmp_path / "flight.mcap"
    with pytest.raises(fitl.FitlError, match=re.escape(message)) as caught:
        fitl.fly(scenario, _straight(scenario), out, **options)
    assert "\n" not in str(caught.value)
    assert list(tmp_path.glob("flight*")) == []


def test_a_route_for_another_scenario_is_refused(unit: Path, tmp_path: Path) -> None:
    with pytest.raises(fitl.UsageError, match=r"is it a route for 'unit'\?"):
        fitl.fly(unit, [(5000.0, 5000.0), (9000.0, 5000.0)], tmp_path / "f.mcap")


def test_a_plan_without_a_route_cannot_be_flown(unit: Path, tmp_path: Path) -> None:
    scenario = fitl.load_scenario(unit)
    nothing = fitl.PlanResult(
        fitl.PlanStatus.NO_ROUTE, _empty(), 0.0, 0, 0, 0.0, fitl.Algorithm.ASTAR, "corridor"
    )
    with pytest.raises(fitl.UsageError, match=r"the plan found no route \(corridor\)"):
        fitl.fly(scenario, nothing, tmp_path / "f.mcap")


def _empty():
    import numpy as np

    return np.empty((0, 2))


def test_a_missing_scenario_and_an_unknown_algorithm_are_fitl_errors(unit: Path) -> None:
    with pytest.raises(fitl.ScenarioError, match="file not found"):
        fitl.load_scenario("no/such/scenario.toml")
    with pytest.raises(fitl.UsageError, match="algorithm: unknown 'dijkstra'; one of: "):
        fitl.plan(unit, "dijkstra")


def test_check_reads_any_log_and_refuses_garbage(tmp_path: Path) -> None:
    from logs.synthetic import synthetic_flight, write_flight

    scenario = fitl.load_scenario("powerline")
    path = tmp_path / "flight.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, duration_s=30.0))
    result = fitl.check(path)
    assert result.log_path == path
    assert result.metrics.duration_s == pytest.approx(30.0, abs=0.2)
    assert result.ok == (result.violations == ())
    assert result.summary().splitlines()[0] == result.report.summary_lines()[0]
    assert json.loads(json.dumps(result.report.to_dict()))["ok"] is result.ok
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a log")
    with pytest.raises(fitl.LogError):
        fitl.check(garbage)


def test_load_scenario_makes_the_aircraft_folder_absolute(
    write_scenario, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from scenarios.loader import jsbsim_root_dir

    shutil.copytree(jsbsim_root_dir() / "aircraft" / "c172x", tmp_path / "planes" / "mine")
    (tmp_path / "planes" / "mine" / "c172x.xml").rename(tmp_path / "planes" / "mine" / "mine.xml")
    text = re.sub(r'model = "c172x"', 'model = "mine"\naircraft_dir = "planes"', _base())
    path = write_scenario(text)
    monkeypatch.chdir(ROOT)  # elsewhere than the scenario's folder
    scenario = fitl.load_scenario(path)
    assert Path(scenario.aircraft.aircraft_dir) == tmp_path / "planes"
    assert Path(scenario.aircraft.aircraft_dir).is_absolute()


def _base() -> str:
    from tests.conftest import BASE_TOML

    return BASE_TOML


# -- README's example, run as written ------------------------------------------------------------


def _readme_python_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "README's Python API section has one example"
    return blocks[0]


@pytest.mark.slow
def test_the_readme_example_runs(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    done = subprocess.run(
        [sys.executable, "-c", _readme_python_example()],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0].startswith("True goal_reached ")
    for name in ("route.geojson", "flight.mcap", "report.html"):
        assert (tmp_path / name).is_file(), name
