"""`fitl fly` and `fitl run` end to end, as a user runs them (a real process; a refusal in
this one)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fitl.cli import main
from logs import ViolationKind, check_log, read_log
from scenarios.frame import local_to_lonlat

SCENARIO_TOML = """\
name = "fly-cli"
crs = "local"
origin = [10.0, 50.0]

[infrastructure]
line = [[-500.0, 0.0], [4000.0, 0.0]]
row_m = 60
dof_m = 300

[mission]
start = [0.0, -150.0]
goal = [1500.0, -150.0]
altitude_m = 150
airspeed_mps = {airspeed}

[aircraft]
model = "c172x"
"""


REPO = Path(__file__).resolve().parents[1]


def fitl(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    # the repository on the path, whatever the install does (outside the tree the editable
    # install can resolve the packages as namespaces)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "fitl.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def write_case(
    tmp_path: Path, airspeed: float, alt_m: tuple[float, float] = (150.0, 150.0)
) -> tuple[Path, Path]:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO_TOML.format(airspeed=airspeed), encoding="utf-8")
    lon, lat = local_to_lonlat([0.0, 1500.0], [-150.0, -150.0], (10.0, 50.0))
    route = tmp_path / "route.geojson"
    feature = {
        "type": "Feature",
        "properties": {"scenario": "fly-cli", "algorithm": "hand", "length_m": 1500.0,
                       "plan_time_s": 0.0, "expansions": 0},
        "geometry": {"type": "LineString",
                     "coordinates": [[float(a), float(b), h] for a, b, h in zip(lon, lat, alt_m,
                                                                                strict=True)]},
    }  # fmt: skip
    route.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    return scenario, route


@pytest.mark.slow
def test_fitl_fly_flies_a_route_file(tmp_path: Path) -> None:
    scenario, route = write_case(tmp_path, 40.0)
    out = tmp_path / "f.mcap"
    done = fitl("fly", str(scenario), "--route", str(route), "-o", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "goal_reached" in done.stdout
    log = read_log(out)
    assert check_log(log).ok


@pytest.mark.slow
def test_the_log_records_the_overrides_flown(tmp_path: Path) -> None:
    scenario, route = write_case(tmp_path, 40.0)
    out = tmp_path / "f.mcap"
    done = fitl(
        "fly", str(scenario), "--route", str(route), "-o", str(out),
        "--wind", "8@90", "--aircraft", "c172p", "--seed", "7", cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    flown = read_log(out).scenario_model  # what the checker judges the flight by
    assert flown.aircraft.model == "c172p"
    assert (flown.sim.wind_mps, flown.sim.wind_from_deg, flown.sim.seed) == (8.0, 90.0, 7)


def test_fitl_fly_refuses_an_aircraft_that_cannot_fly_the_mission(tmp_path: Path, capsys) -> None:
    # in this process: the refusal's message is the point (tests/hostile.py runs refusals in a
    # real one, for the traceback and leftovers)
    scenario, route = write_case(tmp_path, 12.0)  # far below the c172x's stall speed
    out = tmp_path / "f.mcap"
    assert main(["fly", str(scenario), "--route", str(route), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    # the file and the field that chose the aircraft, then the check's reason
    assert err.startswith(
        f"fitl fly: {scenario}: aircraft.model: aircraft 'c172x': too slow at 12 m/s"
    )
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    argv = ["fly", str(scenario), "--route", str(route), "-o", str(out), "--aircraft", "ball"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"fitl fly: {scenario}: --aircraft: aircraft 'ball': not an aircraft")
    assert not out.exists()


@pytest.mark.slow
def test_fitl_fly_exits_0_on_loss_of_control(tmp_path: Path) -> None:
    # 5 m above the sea in severe turbulence: the gusts put it into the ground
    scenario, route = write_case(tmp_path, 40.0, alt_m=(5.0, 5.0))
    text = scenario.read_text(encoding="utf-8")
    scenario.write_text(text + '\n[sim]\nturbulence = "severe"\n', encoding="utf-8")
    out = tmp_path / "f.mcap"
    done = fitl("fly", str(scenario), "--route", str(route), "-o", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "loss_of_control" in done.stdout
    assert "Traceback" not in done.stderr
    kinds = {v.kind for v in check_log(read_log(out)).violations}
    assert ViolationKind.LOSS_OF_CONTROL in kinds


@pytest.mark.slow
def test_fitl_run_flies_the_default_scenario(tmp_path: Path) -> None:
    done = fitl("run", "-o", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    run = tmp_path / "run"
    for name in ("route.geojson", "flight.mcap", "check.json", "report.html"):
        assert (run / name).is_file(), name
    check = json.loads((run / "check.json").read_text())
    assert check["ok"] is True and check["violations"] == []
    metrics = check["metrics"]
    assert metrics["distance_m"] > 39_000
    assert metrics["max_crosstrack_m"] < 25.0
    log = read_log(run / "flight.mcap")
    assert log.events.message.iloc[-1].startswith("end of flight: goal_reached")
