"""The pytest plugin, tested with pytest's own ``pytester`` (a pytest run inside a test).

Scenario: tests/conftest.py's BASE_TOML (a 3.6 km line, a flight of a few seconds) with two
conditions. Routes are written by hand so that an item's verdict is known: a straight line
from start to goal inside the corridor (clean), and one with a waypoint 550 m off the line
(beyond dof_m = 300: a `dof` violation).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import fitl
import flightsim
import logs
import planner
import scenarios
from tests.conftest import BASE_TOML

# pytester's in-process runs drop the modules a run imported; numpy and JSBSim cannot be
# imported twice in one process (and a package's cached names would go stale), so every
# stage's public names are imported here, once, before any run
for _package in (scenarios, planner, logs, flightsim, fitl):
    for _name in _package.__all__:
        getattr(_package, _name)


@pytest.fixture(scope="module", autouse=True)
def _planned_once() -> None:
    """A plan before any run: numba imports modules of its own as it first compiles or loads
    the planner's kernels, and a second import of those (after an in-process run that planned
    dropped them) fails on a duplicate type registration, in whatever test plans next."""
    import tomllib

    from scenarios.loader import parse_scenario

    assert planner.plan(parse_scenario(tomllib.loads(BASE_TOML), "warm-up.toml")).found


# 40 m/s: shorter flights, well inside the c172x's envelope
FAST = BASE_TOML.replace("[mission]\n", "[mission]\nairspeed_mps = 40\n")
TWO_WINDS = FAST + "\n[validation]\nwind_mps = [0.0, 4.0]\nwind_from_deg = [270.0]\n"
START, GOAL = (10.002, 49.9985), (10.048, 49.9985)
OFF_CORRIDOR = (10.025, 49.995)  # ~556 m south of the line


def _route(*points: tuple[float, float]) -> str:
    line = {"type": "LineString", "coordinates": [list(p) for p in points]}
    feature = {"type": "Feature", "geometry": line, "properties": {"scenario": "unit"}}
    return json.dumps({"type": "FeatureCollection", "features": [feature]})


@pytest.fixture
def flyability(pytester: pytest.Pytester) -> pytest.Pytester:
    """clean.toml (a committed clean route) and astray.toml (a committed route that leaves
    the corridor), two conditions each."""
    pytester.makefile(".toml", clean=TWO_WINDS, astray=TWO_WINDS)
    (pytester.path / "clean.route.geojson").write_text(_route(START, GOAL))
    (pytester.path / "astray.route.geojson").write_text(_route(START, OFF_CORRIDOR, GOAL))
    return pytester


def _ids(result: pytest.RunResult) -> list[str]:
    return [line for line in result.outlines if "::" in line]


# -- collection (no flight) ----------------------------------------------------------------------


def test_each_condition_is_an_item_with_a_readable_id(flyability: pytest.Pytester) -> None:
    result = flyability.runpytest("--co", "-q", "--fitl", "clean.toml", "astray.toml")
    assert _ids(result) == [  # files in collection order, cases in [validation] order
        "astray.toml::wind=0@270,seed=0",
        "astray.toml::wind=4@270,seed=0",
        "clean.toml::wind=0@270,seed=0",
        "clean.toml::wind=4@270,seed=0",
    ]


def test_the_ini_option_collects_by_glob_and_a_folder_collects_its_scenarios(
    flyability: pytest.Pytester,
) -> None:
    flyability.makefile(".ini", pytest="[pytest]\nfitl_scenarios = c*.toml\n")
    assert _ids(flyability.runpytest("--co", "-q")) == [
        "clean.toml::wind=0@270,seed=0",
        "clean.toml::wind=4@270,seed=0",
    ]
    (flyability.path / "pytest.ini").unlink()
    assert len(_ids(flyability.runpytest("--co", "-q", "--fitl", "."))) == 4


def test_other_toml_files_are_left_alone(flyability: pytest.Pytester) -> None:
    flyability.makefile(".toml", notes="not = 'a scenario'\n")
    flyability.makepyfile("def test_plain():\n    pass\n")
    result = flyability.runpytest("--co", "-q")
    assert _ids(result) == ["test_other_toml_files_are_left_alone.py::test_plain"]


def test_markers_select_by_scenario_aircraft_and_wind(flyability: pytest.Pytester) -> None:
    def selected(expression: str) -> list[str]:
        return _ids(flyability.runpytest("--co", "-q", "--fitl", ".", "-m", expression))

    assert selected("fitl(wind_mps=4)") == [
        "astray.toml::wind=4@270,seed=0",
        "clean.toml::wind=4@270,seed=0",
    ]
    assert selected("fitl(wind='0@270') and not slow") == [
        "astray.toml::wind=0@270,seed=0",
        "clean.toml::wind=0@270,seed=0",
    ]
    assert selected("fitl(aircraft='c172x')") == selected("fitl")
    assert len(selected("fitl(scenario='unit')")) == 4
    assert selected("fitl(aircraft='J3Cub')") == []


def test_more_aircraft_put_the_aircraft_in_the_id(pytester: pytest.Pytester) -> None:
    pytester.makefile(".toml", two=FAST + '\n[validation]\naircraft = ["J3Cub"]\n')
    assert _ids(pytester.runpytest("--co", "-q", "--fitl", "two.toml")) == [
        "two.toml::wind=0@270,seed=0,aircraft=c172x",
        "two.toml::wind=0@270,seed=0,aircraft=J3Cub",
    ]


def test_a_bad_scenario_is_a_collection_error_with_the_one_line_message(
    flyability: pytest.Pytester,
) -> None:
    flyability.makefile(".toml", broken=FAST.replace("row_m = 50", "row_m = -5"))
    result = flyability.runpytest("--fitl", "broken.toml")
    result.assert_outcomes(errors=1)
    errors = [line for line in result.outlines if line.startswith("fitl: ")]
    assert len(errors) == 1 and "broken.toml" in errors[0] and "row_m" in errors[0], errors
    assert "Traceback" not in result.stdout.str()


def test_a_route_for_another_scenario_is_an_error_not_a_failure(
    flyability: pytest.Pytester,
) -> None:
    (flyability.path / "elsewhere.geojson").write_text(_route((11.0, 51.0), (11.05, 51.0)))
    result = flyability.runpytest("--fitl", "clean.toml", "--fitl-route", "elsewhere.geojson")
    result.assert_outcomes(errors=2)
    text = result.stdout.str()
    assert "is it a route for 'unit'?" in text and "Traceback" not in text
    assert "During handling of the above exception" not in text  # said once, not chained


def test_a_condition_that_cannot_succeed_fails_unflown_with_the_reason(
    flyability: pytest.Pytester,
) -> None:
    storm = TWO_WINDS.replace("wind_mps = [0.0, 4.0]", "wind_mps = [45.0]")
    flyability.makefile(".toml", stormy=storm)
    (flyability.path / "stormy.route.geojson").write_text(_route(START, GOAL))
    result = flyability.runpytest("--fitl", "stormy.toml")
    result.assert_outcomes(failed=1)
    assert "unit: not flyable, not flown: wind 45 m/s is at or above the mission airspeed" in (
        result.stdout.str()
    )


def test_a_missing_path_is_a_usage_error(pytester: pytest.Pytester) -> None:
    result = pytester.runpytest("--fitl", "nowhere.toml")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    assert "--fitl: " in result.stderr.str() and "no such file" in result.stderr.str()


# -- flights -------------------------------------------------------------------------------------


def _properties(junit: Path) -> dict[str, dict[str, str]]:
    """``classname::name`` -> the JUnit properties of that test case."""
    cases = ET.parse(junit).getroot().iter("testcase")
    return {
        f"{c.get('classname')}::{c.get('name')}": {
            p.get("name", ""): p.get("value", "") for p in c.iter("property")
        }
        for c in cases
    }


@pytest.mark.slow
def test_a_clean_and_a_failing_item_their_report_artifacts_junit_and_lf(
    flyability: pytest.Pytester,
) -> None:
    artifacts = flyability.path / "artifacts"
    args = ["--fitl", "clean.toml", "astray.toml", "-m", "fitl(wind_mps=0)"]
    result = flyability.runpytest(*args, "--fitl-artifacts", str(artifacts), "--junitxml=j.xml")
    result.assert_outcomes(passed=1, failed=1)
    text = result.stdout.str()
    assert "FAIL: " in text and "dof" in text and "limit 300" in text, text
    failing = artifacts / "astray.toml" / "wind=0@270,seed=0"
    assert f"artifacts: {failing / 'flight.mcap'}" in text
    assert (failing / "flight.mcap").is_file() and (failing / "report.html").is_file()
    assert not (artifacts / "clean.toml").joinpath("wind=0@270,seed=0").exists()  # passed

    props = _properties(flyability.path / "j.xml")
    clean, astray = props["clean.toml::wind=0@270,seed=0"], props["astray.toml::wind=0@270,seed=0"]
    for case in (clean, astray):
        assert float(case["max_crosstrack_m"]) >= 0 and float(case["duration_s"]) > 60
    assert (clean["ok"], clean["violations"]) == ("True", "0")
    assert (astray["ok"], astray["violations"]) == ("False", "1")
    assert float(astray["max_separation_m"]) > 300 > float(clean["max_separation_m"])
    assert astray["artifacts"] == str(failing)

    rerun = flyability.runpytest(*args, "--lf", "--fitl-artifacts", str(artifacts))
    rerun.assert_outcomes(failed=1)  # the clean item's file is not even collected
    assert "rerun previous 1 failure" in rerun.stdout.str()
    assert "astray.toml::wind=0@270,seed=0" in rerun.stdout.str()


@pytest.mark.slow
def test_without_a_route_the_item_plans_first(pytester: pytest.Pytester) -> None:
    pytester.makefile(".toml", planned=FAST)
    result = pytester.runpytest("--fitl", "planned.toml", "--junitxml=j.xml")
    result.assert_outcomes(passed=1)
    assert _properties(pytester.path / "j.xml")["planned.toml::wind=0@270,seed=0"]["ok"] == "True"


@pytest.mark.slow
def test_no_feasible_route_fails_with_the_planners_reason(pytester: pytest.Pytester) -> None:
    wall = (
        '\n[[no_fly]]\nname = "wall"\n'
        "polygon = [[10.02, 49.99], [10.03, 49.99], [10.03, 50.01], [10.02, 50.01]]\n"
    )
    pytester.makefile(".toml", walled=FAST + wall)
    result = pytester.runpytest("--fitl", "walled.toml")
    result.assert_outcomes(failed=1)
    assert "unit: no feasible route (constrained-theta): " in result.stdout.str()


@pytest.mark.slow
def test_xdist_workers_fly_their_own_items(flyability: pytest.Pytester) -> None:
    artifacts = flyability.path / "artifacts"
    result = flyability.runpytest_subprocess(
        "-n", "2", "--fitl", "clean.toml", "astray.toml", "--fitl-artifacts", str(artifacts)
    )
    result.assert_outcomes(passed=2, failed=2)
    kept = sorted(p.parent.name for p in artifacts.rglob("flight.mcap"))
    assert kept == ["wind=0@270,seed=0", "wind=4@270,seed=0"]
    assert {p.parent.parent.name for p in artifacts.rglob("flight.mcap")} == {"astray.toml"}


@pytest.mark.slow
def test_the_fixtures_fly_from_a_python_test(flyability: pytest.Pytester) -> None:
    flyability.makepyfile(
        test_mine="""
        import fitl

        def test_crosswind(fitl_flight, fitl_scenario):
            scenario = fitl_scenario("clean.toml")
            assert isinstance(scenario, fitl.Scenario)
            flight = fitl_flight(scenario, "clean.route.geojson", wind="4@0", seed=1)
            assert flight.ok, flight
            assert flight.metrics.max_crosstrack_m < 25
            assert flight.log_path.is_file()

        def test_astray(fitl_flight):
            flight = fitl_flight("astray.toml", "astray.route.geojson")
            assert [v.kind.value for v in flight.violations] == ["dof"]
            assert not flight.ok
        """
    )
    result = flyability.runpytest("test_mine.py", "--junitxml=j.xml")
    result.assert_outcomes(passed=2)
    props = _properties(flyability.path / "j.xml")["test_mine::test_crosswind"]
    assert float(props["duration_s"]) > 60 and props["ok"] == "True"


@pytest.mark.slow
def test_the_example_folder_runs_as_the_readme_says(pytester: pytest.Pytester) -> None:
    example = Path(__file__).resolve().parent.parent / "examples" / "flyability"
    for path in example.iterdir():
        if path.is_file():
            (pytester.path / path.name).write_bytes(path.read_bytes())
    result = pytester.runpytest("--junitxml=report.xml")
    result.assert_outcomes(passed=3)
    assert "max_crosstrack_m" in (pytester.path / "report.xml").read_text()


@pytest.mark.slow  # three rounds of 12 flights of 4 km
def test_a_test_can_require_a_route_repairable_within_n_rounds(pytester: pytest.Pytester) -> None:
    example = Path(__file__).resolve().parent.parent / "examples" / "repair" / "bend70.toml"
    pytester.makepyfile(
        f"""
        def test_repairable_in_two(fitl_repair):
            result = fitl_repair({str(example)!r}, 2, workers=2)
            assert result.ok, result

        def test_not_in_one(fitl_repair):
            result = fitl_repair({str(example)!r}, 1, workers=2)
            assert result.ok, result
        """
    )
    # in a process of its own: an in-process run drops the modules it imported (pandas'
    # parquet engine, which the sweeps load), and pyarrow refuses their second import after it
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-vv")  # the whole reason
    result.assert_outcomes(passed=1, failed=1)
    text = result.stdout.str()
    assert "not repaired in 1 round (round 1's route kept)" in text
    assert "row at km 2.0 in 20 m/s from 270 deg" in text and "not repaired within 1 round" in text
