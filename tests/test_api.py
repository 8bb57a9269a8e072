"""The public API (``import fitl``): names, results, one-line errors, the documented examples."""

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
from hypothesis import given, settings
from hypothesis import strategies as st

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
    for root in (
        fitl.ScenarioError,
        fitl.RouteError,
        fitl.PlannerError,
        fitl.LogError,
        fitl.FlightError,
    ):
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


def _bad_calls(unit: Path, out: Path) -> list[tuple[str, object, str]]:
    """(what, a call with one bad argument, the start of its message)."""
    line = [(100.0, -150.0), (3400.0, -150.0)]
    flight = out / "flight.mcap"
    return [
        ("fly wind tuple", lambda: fitl.fly(unit, line, flight, wind=(10,)), "wind: expected"),
        ("fly wind text", lambda: fitl.fly(unit, line, flight, wind=("5", 90)), "wind: expected"),
        ("fly wind nan", lambda: fitl.fly(unit, line, flight, wind=(5, float("nan"))), "wind:"),
        ("fly wind fast", lambda: fitl.fly(unit, line, flight, wind=(500, 90)), "wind: speed"),
        ("fly seed", lambda: fitl.fly(unit, line, flight, seed=1.5), "seed: expected an int"),
        ("fly seed -1", lambda: fitl.fly(unit, line, flight, seed=-1), "seed: expected an int"),
        ("fly seed bool", lambda: fitl.fly(unit, line, flight, seed=True), "seed: expected"),
        ("fly turbulence", lambda: fitl.fly(unit, line, flight, turbulence=3), "turbulence:"),
        ("fly aircraft", lambda: fitl.fly(unit, line, flight, aircraft=7), "aircraft: expected"),
        ("fly progress", lambda: fitl.fly(unit, line, flight, progress=1), "progress: expected"),
        ("fly out", lambda: fitl.fly(unit, line, 42), "out: expected a path"),
        ("fly route", lambda: fitl.fly(unit, 3.0, flight), "route: expected an (n x 2)"),
        ("fly route nan", lambda: fitl.fly(unit, [(0, 0), (1, float("nan"))], flight), "route:"),
        ("fly route junk", lambda: fitl.fly(unit, [(0, "a")], flight), "route: expected"),
        ("fly scenario", lambda: fitl.fly(1.5, line, flight), "scenario: expected a Scenario"),
        ("check int", lambda: fitl.check(123), "log: expected a path"),
        ("check None", lambda: fitl.check(None), "log: expected a path"),
        ("report int", lambda: fitl.report(123), "log: expected a path"),
        ("report out", lambda: fitl.report(flight, out=3), "out: expected a path"),
        ("load int", lambda: fitl.load_scenario(5), "scenario: expected a Scenario"),
        ("plan algorithm", lambda: fitl.plan(unit, 3), "algorithm: unknown 3"),
        ("plan out", lambda: fitl.plan(unit, out=[1]), "out: expected a path"),
        ("sweep engine", lambda: fitl.sweep(unit, out_dir=out / "s", engine="gpu"), "engine:"),
        ("sweep workers", lambda: fitl.sweep(unit, out_dir=out / "s", workers=0), "workers:"),
        ("sweep keep_all", lambda: fitl.sweep(unit, out_dir=out / "s", keep_all=1), "keep_all:"),
        ("sweep out_dir", lambda: fitl.sweep(unit, out_dir=5), "out_dir: expected a path"),
        ("sweep route", lambda: fitl.sweep(unit, [[1, 2, 3, 4]], out_dir=out / "s"), "waypoints_m"),
        ("sweep scenario", lambda: fitl.sweep(None, out_dir=out / "s"), "scenario: expected"),
        # a file into a folder that does not exist is refused, as the command line's -o FILE
        ("fly out nowhere", lambda: fitl.fly(unit, line, out / "no" / "f.mcap"), "out: folder not"),
        ("plan out nowhere", lambda: fitl.plan(unit, out=out / "no" / "r.geojson"), "out: folder"),
        ("report out nowhere", lambda: fitl.report(flight, out=out / "no" / "r.html"), "out: fol"),
    ]


def test_every_bad_argument_of_the_api_is_a_one_line_fitl_error_and_writes_nothing(
    unit: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    for what, call, message in _bad_calls(unit, out):
        with pytest.raises(fitl.FitlError) as caught:
            call()  # type: ignore[operator]
        text = str(caught.value)
        assert text.startswith(message) and "\n" not in text, (what, text)
        assert list(out.iterdir()) == [], what


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(),
        st.floats(),
        st.text(max_size=8),
        st.lists(st.one_of(st.floats(), st.integers(), st.text(max_size=3)), max_size=3),
        st.tuples(st.floats(), st.floats()),
    )
)
def test_any_wind_value_is_taken_in_range_or_refused_as_a_fitl_error(value: object) -> None:
    from fitl.arguments import as_wind

    try:
        speed_mps, from_deg = as_wind(value)
    except fitl.FitlError as e:
        assert str(e).startswith("wind: ") and "\n" not in str(e)
        return
    assert 0 <= speed_mps <= 100 and 0 <= from_deg <= 360


def test_every_function_taking_a_scenario_takes_a_path_or_a_bundled_name(
    monkeypatch, tmp_path: Path
) -> None:
    """One helper (fitl.api.as_scenario) for all: fed a file path, a bundled name and a loaded
    Scenario, each function sees the same scenario."""
    import fitl.api
    import fitl.campaign
    from scenarios import resolve_scenario

    path = ROOT / "examples" / "flyability" / "corridor.toml"
    corridor, powerline = fitl.load_scenario(path), fitl.load_scenario("powerline")
    givens = [
        (str(path), corridor),
        (path, corridor),
        (corridor, corridor),
        ("powerline", powerline),
        (str(resolve_scenario("powerline")), powerline),
    ]
    seen = []
    real = fitl.api.as_scenario

    def spy(scenario):
        seen.append(real(scenario).to_dict())
        raise fitl.UsageError("stop here")

    monkeypatch.setattr(fitl.api, "as_scenario", spy)
    expected = []
    calls = (
        (fitl.plan, (), {}),
        (fitl.fly, ([(0, 0), (1, 1)], tmp_path / "f.mcap"), {}),
        (fitl.sweep, (), {"out_dir": tmp_path / "s"}),
    )
    for arg, scenario in givens:
        for function, rest, options in calls:
            with pytest.raises(fitl.UsageError, match="stop here"):
                function(arg, *rest, **options)
            expected.append(scenario.to_dict())
    assert seen == expected and corridor.name != powerline.name
    assert not (tmp_path / "s").exists() and not (tmp_path / "f.mcap").exists()


def test_a_route_for_another_scenario_is_refused(unit: Path, tmp_path: Path) -> None:
    with pytest.raises(fitl.UsageError, match=r"is it a route for 'unit'\?"):
        fitl.fly(unit, [(5000.0, 5000.0), (9000.0, 5000.0)], tmp_path / "f.mcap")


def test_a_plan_without_a_route_cannot_be_flown(unit: Path, tmp_path: Path) -> None:
    scenario = fitl.load_scenario(unit)
    nothing = fitl.PlanResult(
        fitl.PlanStatus.NOT_FOUND, _empty(), 0.0, 0, 0, 0.0, fitl.Algorithm.ASTAR, "corridor"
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
    from scenarios.aircraft_dirs import jsbsim_root_dir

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


# -- the examples of README and docs/api.md, run as written --------------------------------------


def _python_example(doc: str, heading: str) -> str:
    text = (ROOT / doc).read_text(encoding="utf-8")
    section = re.split(r"\n#{2,3} ", text.split(f"{heading}\n", 1)[1], maxsplit=1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, f"{doc}'s {heading} section has one example"
    return blocks[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("doc", "heading"), [("README.md", "### From Python"), ("docs/api.md", "## Python API")]
)
def test_the_documented_example_runs(tmp_path: Path, doc: str, heading: str) -> None:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    done = subprocess.run(
        [sys.executable, "-c", _python_example(doc, heading)],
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


@pytest.mark.parametrize("call", ["plan", "fly", "report", "sweep"])
def test_no_call_writes_over_a_file_its_scenario_names(tmp_path: Path, call: str) -> None:
    """As the commands: the scenario's line is in route.geojson, the name each call is given."""
    from .conftest import FLYABLE_TOML

    line = {"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]}
    line_file = tmp_path / "route.geojson"
    line_file.write_text(json.dumps(line), encoding="utf-8")
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        FLYABLE_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "route.geojson"'),
        encoding="utf-8",
    )
    route = [[0.0, 0.0], [1.0, 1.0]]
    calls = {
        "plan": lambda: fitl.plan(scenario, out=line_file),
        "fly": lambda: fitl.fly(scenario, route, line_file),
        "report": lambda: fitl.report(tmp_path / "f.mcap", line_file, scenario),
        "sweep": lambda: fitl.sweep(scenario, out_dir=tmp_path),
    }
    before = sorted(tmp_path.iterdir())
    with pytest.raises(fitl.FitlError, match="is the infrastructure file; writing there would"):
        calls[call]()
    assert sorted(tmp_path.iterdir()) == before
    assert json.loads(line_file.read_text(encoding="utf-8")) == line
