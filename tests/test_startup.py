"""Start fast: each command imports only what it needs. ``fitl --help``, ``fitl check`` and a
refusal of bad input must not load numba (the planner), plotly (the report) or JSBSim (the
simulator), and ``--help`` not even numpy; ``fitl fly``, ``check``, ``report`` and ``export``
never load the planner or numba.

The commands run one after another in one fresh interpreter, as a user's shell starts them:
if none of the watched packages is loaded after all of them, none of them loads one (and if
one is, the command that loaded it first is named)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("numba", "plotly", "jsbsim")
GEOMETRY = ("numpy", "shapely", "pyproj", "pandas", "mcap")

# runs each argv through the command line; reports exit codes and who loaded what first
PROBE = """
import json, sys
from fitl.cli import main
argvs, watch = json.loads(sys.argv[1]), set(json.loads(sys.argv[2]))
codes, loaded_by = [], {}
for argv in argvs:
    try:
        codes.append(main(argv))
    except SystemExit as e:
        codes.append(e.code)
    for name in sorted({m.split(".")[0] for m in sys.modules} & watch - set(loaded_by)):
        loaded_by[name] = " ".join(argv)
print(json.dumps({"codes": codes, "loaded_by": loaded_by}), file=sys.__stderr__)
"""


def _run(argvs: list[list[str]], watch: tuple[str, ...]) -> tuple[list[int], dict[str, str]]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argvs), json.dumps(watch)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    result = json.loads(done.stderr.strip().splitlines()[-1])
    return result["codes"], result["loaded_by"]


@pytest.fixture(scope="module")
def short_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-minute synthetic flight of a bundled scenario (no JSBSim needed to write it)."""
    from logs.synthetic import synthetic_flight, write_flight
    from scenarios import bundled_scenarios, load_scenario

    scenario = load_scenario(bundled_scenarios()["powerline"])
    path = tmp_path_factory.mktemp("startup") / "flight.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, duration_s=60.0))
    return path


def test_help_and_version_load_not_even_numpy() -> None:
    codes, loaded_by = _run([["--help"], ["--version"], ["plan", "--help"]], HEAVY + GEOMETRY)
    assert (codes, loaded_by) == ([0, 0, 0], {})


def test_a_log_that_is_not_mcap_is_refused_before_numpy(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an MCAP file\n")
    argvs = [["check", str(garbage)], ["check", str(tmp_path / "missing.mcap")]]
    argvs += [["report", str(garbage), "-o", str(tmp_path / "r.html")]]
    codes, loaded_by = _run(argvs, HEAVY + GEOMETRY)
    assert (codes, loaded_by) == ([2, 2, 2], {})


@pytest.mark.slow
def test_check_refusals_and_listing_load_no_planner_report_or_simulator(
    short_log: Path, write_scenario
) -> None:
    bad = str(write_scenario('name = "x"\n'))  # no [infrastructure]
    argvs = [
        ["check", "--json", str(short_log)],
        ["check", str(short_log)],
        ["run", bad],
        ["fly", bad, "--route", bad],
        ["plan", bad],
        ["validate", bad],
        ["scenarios"],
    ]
    codes, loaded_by = _run(argvs, HEAVY)
    assert loaded_by == {}
    assert codes[0] in (0, 1) and codes[1] == codes[0]  # a verdict (need not be clean)
    assert codes[2:] == [2, 2, 2, 2, 0]


@pytest.mark.slow
def test_flying_checking_reporting_and_exporting_a_route_load_no_planner(
    clean_flight: Path, tmp_path: Path
) -> None:
    """The commands that take a route or a log, not make a route, never load the planner or
    numba: a route is `routes`', a flight `flightsim`'s (plain Python laws). A real flight."""
    scenario, route = str(clean_flight / "scenario.toml"), str(clean_flight / "route.geojson")
    log, out = str(tmp_path / "flight.mcap"), tmp_path
    argvs = [
        ["fly", scenario, "--route", route, "-o", log],
        ["check", log],
        ["report", log, "-o", str(out / "report.html")],
        ["export", route, "--scenario", scenario, "--format", "plan", "-o", str(out / "m.plan")],
        ["export", route, "--scenario", scenario, "--format", "kml", "-o", str(out / "r.kml")],
    ]
    codes, loaded_by = _run(argvs, ("numba", "planner"))
    assert (codes, loaded_by) == ([0, 0, 0, 0, 0], {})
    assert (out / "report.html").stat().st_size > 0 and (out / "m.plan").stat().st_size > 0


@pytest.mark.slow
def test_check_of_a_flight_log_does_not_load_pandas(short_log: Path) -> None:
    """The checks read numpy columns; pandas (a third of a second to import) is only for
    ``FlightLog.frames``. The log has /events, so their path is covered too."""
    from logs import read_log

    log = read_log(short_log)
    assert len(log.table("/events")) == 2 and len(log.table("/aircraft/state")) > 500
    argvs = [["check", "--json", str(short_log)], ["check", str(short_log)]]
    codes, loaded_by = _run(argvs, ("pandas",))
    assert (codes, loaded_by) == ([1, 1], {})  # a minute of flight: incomplete


def test_a_log_reads_into_pandas_frames_on_first_use(short_log: Path) -> None:
    from logs import read_log

    log = read_log(short_log)
    state = log.frames["/aircraft/state"]
    assert state.index.name == "log_time_s" and list(state.index) == list(
        log.table("/aircraft/state").log_time_s
    )
    assert (
        state["waypoint"].dtype == "Int64"
        and log.events["message"].tolist()[0] == "start of flight"
    )


def test_the_local_frame_is_the_pipeline_proj_builds_from_the_crs() -> None:
    """scenarios.frame gives PROJ the pipeline itself (no CRS database lookup): the same
    steps and, to the bit, the same coordinates both ways as ``from_crs``."""
    import numpy as np
    from pyproj import Transformer

    from scenarios.frame import _transformer, lonlat_to_local, tmerc_proj_string

    rng = np.random.default_rng(12)
    for origin in ((77.45, 12.8), (10.0, 50.0), (-70.6, -33.4), (179.9, 64.1)):
        slow = Transformer.from_crs("EPSG:4326", tmerc_proj_string(origin), always_xy=True)
        steps = [step.split()[0] for step in slow.definition.split("step ")[1:]]
        assert steps == ["proj=unitconvert", "proj=tmerc"]  # what the pipeline spells out
        lon = origin[0] + rng.uniform(-1.0, 1.0, 1000)
        lat = np.clip(origin[1] + rng.uniform(-1.0, 1.0, 1000), -89.0, 89.0)
        x, y = lonlat_to_local(lon, lat, origin)
        assert (np.array(slow.transform(lon, lat)) == np.array([x, y])).all()
        back = np.array(slow.transform(x, y, direction="INVERSE"))
        assert (back == np.array(_transformer(origin).transform(x, y, direction="INVERSE"))).all()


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
    from planner.errors import PlannerError
    from routes.errors import RouteError
    from scenarios.errors import FitlError, ScenarioError

    for root in (ScenarioError, RouteError, PlannerError, LogError, FlightError):
        assert issubclass(root, FitlError), root
