"""`fitl sweep` as a user runs it: bad input, exit codes, Ctrl-C and resuming."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from fitl.cli import main

from .test_sweep import SWEEP_TOML

REPO = Path(__file__).resolve().parents[1]


def run_main(args: list[str]) -> int:
    """``fitl ARGS`` in this process: the exit code (argparse's usage errors exit)."""
    try:
        return main(args)
    except SystemExit as e:
        return int(e.code or 0)


def fitl(*args: str, cwd: Path, **kwargs) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "fitl", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--wind", "10"], r"argument --wind: expected SPEEDS@DIRECTIONS"),
        (["--wind", "0:10:0@0"], r"argument --wind: wind speeds: the step must be > 0"),
        (["--samples", "-3"], r"argument --samples: expected an integer"),
        (["--turbulence", "gusty"], r"argument --turbulence: expected one of none, light"),
        (["--workers", "0"], r"argument --workers: expected an integer >= 1"),
        (["--aircraft", "c172x,nosuchplane"], r"--aircraft: unknown JSBSim aircraft 'nosuchplane'"),
        (["--address", "auto"], r"--address: only with --engine ray"),
    ],
)
def test_bad_sweep_input_is_one_line_and_exit_2(
    write_scenario, tmp_path: Path, capsys, args: list[str], message: str
) -> None:
    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    assert run_main(["sweep", str(path), "-o", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert re.search(message, err), err
    assert not out.exists()


LINE_GEOJSON = json.dumps({"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]})
LINE_TOML = SWEEP_TOML.replace("line = [[10.0, 50.0], [10.05, 50.0]]", 'file = "%s"')


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(f.relative_to(folder)): f.read_bytes() for f in folder.rglob("*") if f.is_file()}


@pytest.mark.parametrize(
    ("line_file", "what"),
    [
        ("summary.json", "is the infrastructure file"),
        ("cases/line.geojson", "holds the infrastructure file"),  # where cases are kept
    ],
)
def test_a_sweep_never_writes_over_a_file_its_scenario_names(
    tmp_path: Path, capsys, line_file: str, what: str
) -> None:
    (tmp_path / line_file).parent.mkdir(exist_ok=True)
    (tmp_path / line_file).write_text(LINE_GEOJSON, encoding="utf-8")
    path = tmp_path / "s.toml"
    path.write_text(LINE_TOML % line_file, encoding="utf-8")
    before = _snapshot(tmp_path)
    assert run_main(["sweep", str(path), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"fitl sweep: -o: {tmp_path / line_file.split('/')[0]}"), err
    assert what in err and len(err.strip().splitlines()) == 1, err
    assert _snapshot(tmp_path) == before


def test_a_sweep_never_writes_over_the_route_it_flies(tmp_path: Path, capsys) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SWEEP_TOML, encoding="utf-8")
    route = tmp_path / "results.csv"  # any name: a route is told by its content
    route.write_text(LINE_GEOJSON, encoding="utf-8")
    before = _snapshot(tmp_path)
    assert run_main(["sweep", str(path), "--route", str(route), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == f"fitl sweep: -o: {route} is the route; writing there would overwrite it\n"
    assert _snapshot(tmp_path) == before


def test_engine_ray_without_ray_is_one_line_and_exit_2(
    write_scenario, tmp_path: Path, capsys, monkeypatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # what an uninstalled package looks like
    path = write_scenario(SWEEP_TOML)
    assert run_main(["sweep", str(path), "-o", str(tmp_path / "o"), "--engine", "ray"]) == 2
    err = capsys.readouterr().err
    assert err == "fitl sweep: --engine ray: Ray is not installed; pip install 'fitl[ray]'\n"


def _journal_lines(out: Path) -> int:
    journal = out / "journal.jsonl"
    return len(journal.read_text().splitlines()) if journal.exists() else 0


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_keeps_the_finished_cases_and_a_rerun_resumes(
    write_scenario, tmp_path, signum: int, code: int
) -> None:
    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    args = ["sweep", str(path), "-o", str(out), "--wind", "0:7@90", "--workers", "1"]
    proc = fitl(*args, cwd=tmp_path, start_new_session=True)
    deadline = time.monotonic() + 120
    while _journal_lines(out) < 2 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signum)  # what Ctrl-C at a terminal does: the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    said = "interrupted" if signum == signal.SIGINT else "stopped by SIGTERM"
    assert err.splitlines() == [
        f"fitl sweep: {said}; the finished cases are in {out}/ (rerun the same command to fly"
        " the rest)"
    ], err
    time.sleep(0.5)
    assert not _group_alive(proc.pid), "a worker outlived the interrupted sweep"
    summary = json.loads((out / "summary.json").read_text())
    done = summary["done"]
    assert summary["interrupted"] and 2 <= done < 8 and summary["cases"] == 8
    first = pd.read_csv(out / "results.csv")
    assert len(first) == done == _journal_lines(out)
    assert not list(out.glob("**/*.tmp")) and not list(out.glob("cases/.*"))

    proc = fitl(*args, cwd=tmp_path)
    output, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "OK: 8 of 8 cases passed" in output
    assert _journal_lines(out) == 8  # the finished cases were not flown again
    second = pd.read_csv(out / "results.csv").set_index("case")
    for _, row in first.iterrows():
        assert second.at[row["case"], "wall_time_s"] == row["wall_time_s"]


@pytest.mark.slow
def test_a_sweep_plans_once_and_names_what_cannot_fly(write_scenario, tmp_path) -> None:
    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    proc = fitl("sweep", str(path), "-o", str(out), "--wind", "0,45@270", cwd=tmp_path)
    output, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err  # a case that cannot fly is not a clean campaign
    assert "FAIL: 1 of 2 cases passed, 0 failed, 1 not flyable, 0 errors" in output
    assert (out / "route.geojson").exists()
    rows = pd.read_csv(out / "results.csv", keep_default_na=False).set_index("wind_mps")
    assert rows.at[45.0, "verdict"] == "not_flyable"
    assert rows.at[45.0, "duration_s"] == ""  # not flown: no metric
    assert rows.at[0.0, "verdict"] == "pass"
    assert not (out / "cases").exists()
    assert "report.html)" in output and "cases/" not in output  # no folder listed that is not there

    # the same route again, from the file, every case kept
    out2 = tmp_path / "out2"
    route = str(out / "route.geojson")
    proc = fitl("sweep", str(path), "--route", route, "-o", str(out2), "--wind", "0@270",
                "--keep-all", cwd=tmp_path)  # fmt: skip
    output, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "report.html, cases/)" in output
    (case,) = (out2 / "cases").iterdir()
    assert case.name == "wind=0@270,seed=0"
    assert {p.name for p in case.iterdir()} == {"flight.mcap", "check.json", "report.html"}


@pytest.mark.slow
def test_fly_takes_turbulence_and_run_every_condition(write_scenario, tmp_path) -> None:
    from logs import read_log

    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "run"
    proc = fitl("run", str(path), "-o", str(out), "--wind", "5@90", "--turbulence", "light",
                "--seed", "7", "--aircraft", "c172x", cwd=tmp_path)  # fmt: skip
    _, err = proc.communicate(timeout=300)
    assert proc.returncode in (0, 1), err
    sim = read_log(out / "flight.mcap").scenario["sim"]  # what was flown, as logged
    assert (sim["wind_mps"], sim["wind_from_deg"], sim["turbulence"], sim["seed"]) == (
        5.0, 90.0, "light", 7,
    )  # fmt: skip
    proc = fitl("fly", str(path), "--route", str(out / "route.geojson"), "-o",
                str(tmp_path / "f.mcap"), "--turbulence", "moderate", cwd=tmp_path)  # fmt: skip
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert read_log(tmp_path / "f.mcap").scenario["sim"]["turbulence"] == "moderate"


def test_a_sweep_into_a_folder_another_run_holds_refuses_before_any_work(
    write_scenario, tmp_path: Path, capsys
) -> None:
    from fitl.campaign import sweep
    from fitl.errors import UsageError
    from fitl.outputs import locked_dir
    from scenarios import load_scenario

    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    out.mkdir()
    with locked_dir(out):  # another sweep writing its journal there
        assert run_main(["sweep", str(path), "-o", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and f"-o: {out} is in use by another fitl run" in err
        with pytest.raises(UsageError, match=r"out_dir: .* is in use by another fitl run"):
            sweep(load_scenario(path), out_dir=out)
    assert sorted(p.name for p in out.iterdir()) == []  # nothing planned, nothing flown


def _folder_of_another_sweep(out: Path) -> str:
    """A results folder whose journal holds a case of another campaign, and its route."""
    out.mkdir()
    row = {"case": "w00-d000", "verdict": "pass"}
    (out / "journal.jsonl").write_text(json.dumps({"campaign": "0" * 64, "row": row}) + "\n")
    route = '{"type": "FeatureCollection", "features": []}\n'
    (out / "route.geojson").write_text(route)
    return route


def test_a_sweep_refused_for_another_sweeps_folder_writes_nothing_there(
    write_scenario, tmp_path: Path, capsys
) -> None:
    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    route = _folder_of_another_sweep(out)
    assert run_main(["sweep", str(path), "-o", str(out), "--wind", "0@0"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "", "nothing said written (no `route: ...` line)"
    assert captured.err.strip().splitlines() == [
        f"fitl sweep: -o: {out} holds a sweep of another scenario or route; give another"
        " folder (or delete it)"
    ]
    assert (out / "route.geojson").read_text() == route
    assert sorted(p.name for p in out.iterdir()) == ["journal.jsonl", "route.geojson"]


def test_the_api_sweep_refused_for_another_sweeps_folder_writes_nothing_there(
    write_scenario, tmp_path: Path
) -> None:
    import fitl

    path = write_scenario(SWEEP_TOML)
    out = tmp_path / "out"
    route = _folder_of_another_sweep(out)
    with pytest.raises(fitl.UsageError, match="holds a sweep of another scenario or route"):
        fitl.sweep(path, out_dir=out)
    assert (out / "route.geojson").read_text() == route
    assert sorted(p.name for p in out.iterdir()) == ["journal.jsonl", "route.geojson"]
