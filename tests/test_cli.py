"""The `fitl` command line: listing, validating, and bad input as exit 2 with one clean line."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from fitl.cli import main
from fitl.commands import RUN_OUTPUTS
from fitl.outputs import default_run_dir
from fitl.wind import parse_wind
from logs import read_log
from scenarios import bundled_scenarios

from .conftest import BASE_TOML, FLYABLE_TOML


def fitl(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run the real command in a subprocess (console entry point's module)."""
    return subprocess.run(
        [sys.executable, "-m", "fitl.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_scenarios_lists_every_bundled_scenario_with_a_description(capsys) -> None:
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = [line.split()[0] for line in lines]
    assert names == list(bundled_scenarios())
    assert len(names) >= 4
    assert all(len(line.split(None, 1)) == 2 for line in lines)  # a description after the name


# one besides the default (validated below) in the quick subset: test_bundled_scenarios loads
# and checks each of them without the command line
@pytest.mark.parametrize(
    "name",
    [n if n == "holes" else pytest.param(n, marks=pytest.mark.slow) for n in bundled_scenarios()],
)
def test_validate_accepts_every_bundled_scenario_by_name(capsys, name: str) -> None:
    assert main(["validate", name]) == 0
    out = capsys.readouterr().out
    assert "valid" in out and "d_zero" in out and "no-fly" in out


def test_validate_prints_coverage_and_holes_for_the_default(capsys) -> None:
    assert main(["validate", "powerline"]) == 0
    out = capsys.readouterr().out.lower()
    assert "hole" in out and "covered" in out


# in-process (main() is where an error becomes its exit code and one line: an exception past it
# fails the test); test_unknown_subcommand_is_exit_2 runs the real command's entry point


def test_bad_scenario_is_exit_2_one_line_no_traceback(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE_TOML.replace("row_m = 50", "row_m = 400"), encoding="utf-8")
    assert main(["validate", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert str(bad) in lines[0] and "infrastructure.row_m" in lines[0]
    assert out == ""


def test_unknown_scenario_name_is_bad_input(capsys) -> None:
    assert main(["validate", "no-such-scenario"]) == 2
    err = capsys.readouterr().err
    assert "no-such-scenario" in err and "powerline" in err


def test_bad_wind_is_exit_2_one_line(tmp_path: Path, capsys) -> None:
    route = str(tmp_path / "r.geojson")
    with pytest.raises(SystemExit) as stop:  # the parser's refusal, as the command exits
        main(["fly", "powerline", "--route", route, "--wind", "fast"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--wind" in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_unknown_subcommand_is_exit_2() -> None:
    result = fitl("levitate")
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_wind_parsing() -> None:
    wind = parse_wind("10@270")
    assert (wind.speed_mps, wind.from_deg) == (10.0, 270.0)
    for text in ("10", "@270", "x@1", "-3@10", "nan@0", "10@400", "500@90"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_wind(text)


def test_default_run_dir_is_under_runs() -> None:
    path = default_run_dir("powerline")
    assert path.parts[0] == "runs" and path.name.startswith("powerline-")
    assert not path.is_absolute()
    for hostile in ("../../etc", "/abs/path", "a b/c", ".."):
        path = default_run_dir(hostile)
        assert len(path.parts) == 2 and path.parts[0] == "runs", path
        assert ".." not in path.parts and "/" not in path.name


@pytest.mark.slow
def test_outputs_are_refused_before_any_work(tmp_path: Path) -> None:
    afile = tmp_path / "afile"
    afile.write_text("", encoding="utf-8")
    result = fitl("run", "powerline", "-o", str(afile))
    assert result.returncode == 2 and "not a folder" in result.stderr
    assert "Traceback" not in result.stderr
    result = fitl("plan", "powerline", "-o", str(tmp_path))
    assert result.returncode == 2 and "is a directory" in result.stderr
    assert afile.read_text(encoding="utf-8") == ""


def test_a_route_for_another_scenario_is_refused(tmp_path: Path, capsys) -> None:
    route = tmp_path / "r.geojson"
    line = {"type": "LineString", "coordinates": [[10.0, 50.0, 150.0], [10.1, 50.0, 150.0]]}
    feature = {"type": "Feature", "properties": {}, "geometry": line}
    route.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    out = tmp_path / "f.mcap"
    assert main(["fly", "powerline", "--route", str(route), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "scenario's start" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize(
    "command",
    [
        ["plan", "s.toml", "-o", "route.geojson"],
        ["fly", "s.toml", "--route", "r.geojson", "-o", "route.geojson"],
        ["report", "f.mcap", "--scenario", "s.toml", "-o", "route.geojson"],
        [
            "export",
            "r.geojson",
            "--scenario",
            "s.toml",
            "--format",
            "geojson",
            "-o",
            "route.geojson",
        ],
        ["run", "s.toml", "-o", "."],
        ["run", "s.toml", "--repair", "-o", "."],
        ["sweep", "s.toml", "-o", "."],
    ],
    ids=["plan", "fly", "report", "export", "run", "repair", "sweep"],
)
def test_no_command_writes_over_a_file_its_scenario_names(
    tmp_path: Path, capsys, monkeypatch, command: list[str]
) -> None:
    """The scenario's line is in route.geojson: the name plan, run and sweep write."""
    monkeypatch.chdir(tmp_path)
    line = {"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]}
    (tmp_path / "route.geojson").write_text(json.dumps(line), encoding="utf-8")
    (tmp_path / "r.geojson").write_text(json.dumps(line), encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        FLYABLE_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "route.geojson"'),
        encoding="utf-8",
    )
    before = {f.name: f.read_bytes() for f in tmp_path.iterdir()}
    assert main(command) == 2
    err = capsys.readouterr().err
    assert err == (
        f"fitl {command[0]}: -o: route.geojson is the"
        " infrastructure file; writing there would overwrite it\n"
    )
    assert {f.name: f.read_bytes() for f in tmp_path.iterdir()} == before


@pytest.mark.parametrize("folder", ["sweep", "rounds"])
def test_a_repair_never_writes_in_a_folder_that_holds_an_input(
    tmp_path: Path, capsys, monkeypatch, folder: str
) -> None:
    """A repair writes sweep/ and rounds/ whole: a file the scenario names there is refused."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / folder).mkdir()
    line = {"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]}
    (tmp_path / folder / "line.geojson").write_text(json.dumps(line), encoding="utf-8")
    (tmp_path / "s.toml").write_text(
        FLYABLE_TOML.replace(
            "line = [[10.0, 50.0], [10.05, 50.0]]", f'file = "{folder}/line.geojson"'
        ),
        encoding="utf-8",
    )
    assert main(["run", "s.toml", "--repair", "-o", "."]) == 2
    assert capsys.readouterr().err == (
        f"fitl run: -o: {folder}/ holds the infrastructure file ({folder}/line.geojson); writing"
        " there could overwrite it\n"
    )
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(["line.geojson", "s.toml", folder])


def test_an_argument_a_command_does_not_take_is_said_by_that_command(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["check", "f.mcap", "-o", "x"])
    assert info.value.code == 2
    assert capsys.readouterr().err == (
        "fitl check: unrecognized arguments: -o x (see fitl check --help)\n"
    )


def test_a_default_output_that_is_an_input_asks_for_o(tmp_path: Path, capsys) -> None:
    route = tmp_path / "r.geojson"
    route.write_text("{}", encoding="utf-8")
    args = ["export", str(route), "--scenario", "powerline", "--format", "geojson"]
    assert main(args) == 2
    assert capsys.readouterr().err == (
        f"fitl export: -o is needed here: the default output {route} is the route being"
        " exported; writing there would overwrite it\n"
    )
    assert route.read_text(encoding="utf-8") == "{}"


def test_convert_says_file_not_found_as_every_command_does(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "missing.ulg"
    assert main(["convert", str(missing)]) == 2
    assert main(["check", str(missing)]) == 2
    convert, check = capsys.readouterr().err.splitlines()
    assert convert == f"fitl convert: {missing}: file not found"
    assert check.startswith(f"fitl check: {missing}: file not found")


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.startswith("fitl ")


def test_a_file_output_in_a_missing_folder_is_refused_and_no_folder_made(
    write_scenario, tmp_path: Path, capsys
) -> None:
    """-o FILE (plan, fly, report, export) wants its folder to exist, as cp and curl -o do;
    -o DIR (run, sweep) is made with its parents."""
    scenario = write_scenario()
    route = tmp_path / "r.geojson"
    assert main(["plan", str(scenario), "-o", str(route)]) == 0
    log = tmp_path / "f.mcap"
    log.write_bytes(b"")
    missing = tmp_path / "no" / "such"
    commands = {
        "plan": ["plan", str(scenario)],
        "fly": ["fly", str(scenario), "--route", str(route)],
        "report": ["report", str(log)],
        "export": ["export", str(route), "--scenario", str(scenario), "--format", "plan"],
    }
    capsys.readouterr()
    for name, args in commands.items():
        assert main([*args, "-o", str(missing / "out.x")]) == 2, name
        captured = capsys.readouterr()
        assert captured.err == f"fitl {name}: -o: folder not found: {missing}\n", name
        assert captured.out == "" and not (tmp_path / "no").exists(), name


def test_run_plans_flies_checks_and_reports(write_scenario, tmp_path: Path, capsys) -> None:
    """The whole pipeline once in the quick subset: `fitl run` (plan, fly, check, report) of
    conftest's 3.3 km scenario at 40 m/s, in-process (a flight of about 85 s: a second of JSBSim
    and plotly)."""
    out = tmp_path / "run"
    assert main(["run", str(write_scenario(FLYABLE_TOML)), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(RUN_OUTPUTS)
    assert f"outputs: {out}/" in capsys.readouterr().out
    (planned,) = json.loads((out / "route.geojson").read_text(encoding="utf-8"))["features"]
    log = read_log(out / "flight.mcap")
    assert log.events.message.iloc[-1].startswith("end of flight: goal_reached")
    flown = next(f for f in log.route["features"] if f["properties"]["kind"] == "route")
    assert flown["geometry"]["coordinates"] == planned["geometry"]["coordinates"]
    check = json.loads((out / "check.json").read_text(encoding="utf-8"))
    assert check["ok"] is True and check["violations"] == []
    assert check["metrics"]["distance_m"] > 3000.0
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "OK: no violations" in page and "flown track" in page


def test_a_folder_output_is_made_with_its_parents(tmp_path: Path) -> None:
    from fitl.outputs import run_dir

    with run_dir(tmp_path / "a" / "b", "unit") as folder:
        assert folder == tmp_path / "a" / "b" and folder.is_dir()
        (folder / "route.geojson").write_text("{}")
    assert (tmp_path / "a" / "b" / "route.geojson").is_file()
