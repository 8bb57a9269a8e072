"""Hostile inputs (issue "trustworthy verdicts"): scenarios from strangers, damaged routes,
outputs that are inputs, and the processes a flight leaves behind.

``CASES`` (in tests/hostile.py's format, tallied by bench/hostile.py) are run as a user runs
them, in a child process: each must end with its exit code and its one-line message, no
traceback, within its time limit, and leave the folder as it was (nothing written, no input
changed). The process tests below kill, stop and race real `fitl` processes.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scenarios.limits import MAX_GEOJSON_BYTES, MAX_ROUTE_BYTES, MAX_SCENARIO_BYTES

from .conftest import BASE_TOML, FLYABLE_TOML
from .hostile import HostileCase, assert_clean

# -- helpers: a case is its inputs, and the folder must be as they left it -------------------------

_SNAPSHOTS: dict[str, dict[str, str]] = {}  # work folder -> its files after setup, hashed


def _snapshot(work: Path) -> dict[str, str]:
    files = {}
    for p in sorted(work.rglob("*")):
        rel = str(p.relative_to(work))
        if p.is_symlink():
            files[rel] = "-> " + os.readlink(p)
        elif p.is_fifo():
            files[rel] = "fifo"
        elif p.is_file():
            if p.stat().st_size > 4 * 1024 * 1024:  # sparse giants: size and time are enough
                files[rel] = f"{p.stat().st_size} {p.stat().st_mtime_ns}"
            else:
                files[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            files[rel] = "dir"
    return files


def _unchanged(work: Path) -> str | None:
    before, after = _SNAPSHOTS.get(str(work), {}), _snapshot(work)
    added = sorted(set(after) - set(before))
    changed = sorted(k for k in before if after.get(k) != before[k])
    if added or changed:
        return f"written: {added}, changed or removed: {changed}"
    return None


def case(name: str, exit_code: int, message: str, setup, timeout_s: float = 30.0) -> HostileCase:
    """A case whose folder must be left exactly as ``setup`` made it."""

    def prepared(work: Path, base: Path) -> list[str]:
        argv = setup(work, base)
        _SNAPSHOTS[str(work)] = _snapshot(work)
        return argv

    return HostileCase(name, prepared, exit_code, message, _unchanged, timeout_s)


def _scenario(work: Path, text: str = BASE_TOML, name: str = "s.toml") -> Path:
    path = work / name
    path.write_text(text, encoding="utf-8")
    return path


def _edit(old: str, new: str, command: str = "validate"):
    """``command`` (validate) a copy of BASE_TOML with ``old`` replaced by ``new``."""
    assert old in BASE_TOML, old

    def setup(work: Path, base: Path) -> list[str]:
        _scenario(work, BASE_TOML.replace(old, new))
        return [command, "s.toml"]

    return setup


def _add(section: str, line: str, command: str = "validate"):
    """``command`` (validate) a copy of BASE_TOML with ``line`` added to ``[section]`` (made if
    missing)."""

    def setup(work: Path, base: Path) -> list[str]:
        header = f"[{section}]"
        text = BASE_TOML
        if header in text:
            text = text.replace(header, f"{header}\n{line}")
        else:
            text += f"\n{header}\n{line}\n"
        _scenario(work, text)
        return [command, "s.toml"]

    return setup


LINE = "line = [[10.0, 50.0], [10.05, 50.0]]"
LINE_GEOJSON = json.dumps({"type": "LineString", "coordinates": [[10.0, 50.0], [10.05, 50.0]]})
SECRET = "SECRET-TOKEN-7f3a"
NO_SECRET = rf"^(?!(?s:.*){SECRET})"  # stderr must not quote the file's content


def _line_file(ref: str, make=None):
    """validate BASE_TOML with its line read from ``file = ref``; ``make(work)`` makes files."""

    def setup(work: Path, base: Path) -> list[str]:
        if make is not None:
            make(work)
        _scenario(work, BASE_TOML.replace(LINE, f'file = "{ref}"'))
        return ["validate", "s.toml"]

    return setup


def _write(name: str, content: str | bytes):
    def make(work: Path) -> None:
        path = work / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")

    return make


def _fifo(name: str):
    return lambda work: os.mkfifo(work / name)


def _sparse(name: str, size: int):
    def make(work: Path) -> None:
        with open(work / name, "wb") as f:
            f.truncate(size)

    return make


def _outside_file(work: Path) -> None:
    """A valid GeoJSON line beside the case folder, i.e. outside the scenario's folder."""
    (work.parent / f"{work.name}-outside.geojson").write_text(LINE_GEOJSON, encoding="utf-8")


def _symlink_out(work: Path) -> None:
    _outside_file(work)
    (work / "line.geojson").symlink_to(work.parent / f"{work.name}-outside.geojson")


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


# -- scenarios from strangers ---------------------------------------------------------------------


def _scenario_file(make, name: str = "s.toml"):
    def setup(work: Path, base: Path) -> list[str]:
        make(work)
        return ["validate", name]

    return setup


SCENARIO_CASES = [
    case("scenario-missing", 2, r"s\.toml: file not found", lambda w, b: ["validate", "s.toml"]),
    case(
        "scenario-is-folder", 2, r"is a directory", _scenario_file(lambda w: (w / "d").mkdir(), "d")
    ),
    case("scenario-fifo", 2, r"s\.toml: is not a regular file", _scenario_file(_fifo("s.toml"))),
    case(
        "scenario-too-large",
        2,
        r"more than the 10\.0 MiB allowed",
        _scenario_file(_sparse("s.toml", MAX_SCENARIO_BYTES + 1)),
    ),
    case(
        "scenario-binary",
        2,
        r"not a UTF-8 text file",
        _scenario_file(_write("s.toml", b"\xff\xfe" + SECRET.encode())),
    ),
    case(
        "scenario-deep-nesting",
        2,
        r"nested too deeply",
        _scenario_file(_write("s.toml", f"x = {_nested(100_000)}\n")),
    ),
    case(
        "dof-1e308",
        2,
        r"infrastructure\.dof_m: number out of range",
        _edit("dof_m = 300", "dof_m = 1e308"),
    ),
    case(
        "row-huge-int",
        2,
        r"infrastructure\.row_m: number out of range",
        _edit("row_m = 50", "row_m = " + "9" * 40),
    ),
    case(
        "altitude-1e308",
        2,
        r"mission\.altitude_m: number out of range",
        _add("mission", "altitude_m = 1e308"),
    ),
    case(
        "origin-1e308",
        2,
        r"origin: number out of range",
        _edit('crs = "EPSG:4326"', 'crs = "EPSG:4326"\norigin = [1e308, 50.0]'),
    ),
    case("rate-1e308", 2, r"sim\.rate_hz: number out of range", _add("sim", "rate_hz = 1e308")),
    case(
        "rate-too-high",
        2,
        r"sim\.rate_hz: must be at most 1000 Hz",
        _add("sim", "rate_hz = 100000"),
    ),
    case(
        "log-rate-too-high",
        2,
        r"sim\.log_rate_hz: must be at most 100 Hz",
        _add("sim", "rate_hz = 1000\nlog_rate_hz = 1000"),
    ),
    case(
        "seed-past-c-int",
        2,
        r"sim\.seed: must be in \[0, 2147483647\]",
        _add("sim", "seed = 4294967296"),
    ),
    case(
        "integer-past-64-bit",
        2,
        r"sim\.seed: integer out of range",
        _add("sim", "seed = " + "9" * 30),
    ),
    case(
        "capacity-1e300",
        2,
        r"storage\.capacity_mb: number out of range",
        _add("storage", "capacity_mb = 1e300"),
    ),
    case("validation-samples-huge", 2, r"validation\.", _add("validation", "samples = 1000000000")),
    case(
        "grid-dof-200km",
        2,
        r"planner\.cell_m: .*planning grid of about .* GiB",
        _edit("dof_m = 300", "dof_m = 200000\n[planner]\ncell_m = 100", "plan"),
        timeout_s=20,
    ),
    case(
        "grid-tiny-cells",
        2,
        r"planner\.cell_m: .*more than the 4\.0 GiB allowed",
        _add("planner", "cell_m = 0.01", "plan"),
        timeout_s=20,
    ),
    case(
        "file-absolute-outside",
        2,
        r"infrastructure\.file: /etc/passwd is outside the scenario's folder \(--allow-outside",
        _line_file("/etc/passwd"),
    ),
    case(
        "file-dotdot-outside",
        2,
        r"\.\./[^ ]+-outside\.geojson is outside the scenario's folder",
        lambda w, b: _line_file(f"../{w.name}-outside.geojson", _outside_file)(w, b),
    ),
    case(
        "file-symlink-outside",
        2,
        r"line\.geojson is outside the scenario's folder",
        _line_file("line.geojson", _symlink_out),
    ),
    case(
        "file-is-folder",
        2,
        r"infrastructure\.file: sub: is a directory",
        _line_file("sub", lambda w: (w / "sub").mkdir()),
    ),
    case(
        "file-fifo",
        2,
        r"infrastructure\.file: line\.geojson: is not a regular file",
        _line_file("line.geojson", _fifo("line.geojson")),
    ),
    case(
        "file-too-large",
        2,
        r"line\.geojson: is 100\.0 MiB, more than the 100\.0 MiB",
        _line_file("line.geojson", _sparse("line.geojson", MAX_GEOJSON_BYTES + 1)),
    ),
    case(
        "file-missing",
        2,
        r"infrastructure\.file: nope\.geojson: file not found",
        _line_file("nope.geojson"),
    ),
    case(
        "file-binary-secret",
        2,
        NO_SECRET + r".*line\.geojson is not UTF-8 text",
        _line_file("line.geojson", _write("line.geojson", b"\xff" + SECRET.encode())),
    ),
    case(
        "file-text-secret",
        2,
        NO_SECRET + r".*line\.geojson is not valid JSON",
        _line_file("line.geojson", _write("line.geojson", f"password={SECRET}\n")),
    ),
    case(
        "file-json-secret-type",
        2,
        NO_SECRET + r".*line\.geojson is not a GeoJSON object",
        _line_file("line.geojson", _write("line.geojson", json.dumps({"type": SECRET}))),
    ),
    case(
        "file-secret-geometry-type",
        2,
        NO_SECRET + r".*feature 0: no GeoJSON geometry type",
        _line_file(
            "line.geojson",
            _write(
                "line.geojson",
                json.dumps({"type": "Feature", "properties": {}, "geometry": {"type": SECRET}}),
            ),
        ),
    ),
    case(
        "file-deep-nesting",
        2,
        r"line\.geojson is nested too deeply",
        _line_file("line.geojson", _write("line.geojson", _nested(200_000))),
    ),
    case(
        "no-fly-file-outside",
        2,
        r"no_fly\[0\]\.file: /etc/hostname is outside",
        _edit("[aircraft]", '[[no_fly]]\nname = "z"\nfile = "/etc/hostname"\n\n[aircraft]'),
    ),
    case(
        "aircraft-dir-root",
        2,
        r"aircraft\.aircraft_dir: / is outside the scenario's folder",
        _add("aircraft", 'aircraft_dir = "/"'),
    ),
    case(
        "aircraft-dir-dotdot",
        2,
        r"aircraft\.aircraft_dir: \.\. is outside",
        _add("aircraft", 'aircraft_dir = ".."'),
    ),
    case(
        "aircraft-dir-missing",
        2,
        r"aircraft\.aircraft_dir: folder not found: planes$",
        _add("aircraft", 'aircraft_dir = "planes"'),
    ),
]


def _own_aircraft(
    extra: str = "", files: dict[str, str | bytes] | None = None, link=None, fifo: str = ""
):
    """validate BASE_TOML flying ``mine``: the shipped c172x copied into ``planes/mine/``,
    with ``extra`` XML added to it, ``files`` (relative to planes/mine/) beside it and
    ``link`` = (name, target) a symlink there, ``fifo`` a named pipe there."""

    def setup(work: Path, base: Path) -> list[str]:
        from scenarios.aircraft_dirs import jsbsim_root_dir

        root = jsbsim_root_dir()
        assert root is not None
        text = (root / "aircraft" / "c172x" / "c172x.xml").read_text(encoding="utf-8")
        folder = work / "planes" / "mine"
        folder.mkdir(parents=True)
        (folder / "mine.xml").write_text(
            text.replace("</fdm_config>", f"{extra}\n</fdm_config>"), encoding="utf-8"
        )
        for name, content in (files or {}).items():
            _write(f"planes/mine/{name}", content)(work)
        if link is not None:
            (folder / link[0]).parent.mkdir(parents=True, exist_ok=True)
            (folder / link[0]).symlink_to(link[1])
        if fifo:
            (folder / fifo).parent.mkdir(parents=True, exist_ok=True)
            os.mkfifo(folder / fifo)
        (work.parent / f"{work.name}-outside.xml").write_text("<system/>", encoding="utf-8")
        _scenario(
            work, BASE_TOML.replace('model = "c172x"', 'model = "mine"\naircraft_dir = "planes"')
        )
        return ["validate", "s.toml"]

    return setup


SCENARIO_CASES += [
    case(
        "aircraft-xml-absolute",
        2,
        r'planes/mine/mine\.xml: <system file="/dev/zero">: an absolute path',
        _own_aircraft('<system file="/dev/zero"/>'),
    ),
    case(
        "aircraft-xml-dotdot",
        2,
        r'planes/mine/mine\.xml: <system file="\.\./\.\./\.\./.*-outside">: outside the',
        lambda w, b: _own_aircraft(f'<system file="../../../{w.name}-outside"/>')(w, b),
    ),
    case(
        "aircraft-xml-symlink-out",
        2,
        r'planes/mine/mine\.xml: <system file="evil">: outside the aircraft\'s folder',
        _own_aircraft('<system file="evil"/>', link=("Systems/evil.xml", "/etc/hostname")),
    ),
    case(
        "aircraft-xml-nested",
        2,
        r'planes/mine/Systems/a\.xml: <channel file="/etc/passwd">: an absolute path',
        _own_aircraft(
            '<system file="a"/>',
            {"Systems/a.xml": '<system name="a"><channel file="/etc/passwd"/></system>'},
        ),
    ),
    case(
        "aircraft-xml-fifo",
        2,
        r"planes/mine/Systems/f\.xml: is not a regular file",
        _own_aircraft('<system file="f"/>', fifo="Systems/f.xml"),
    ),
    case(
        "aircraft-xml-own-files",
        0,
        "",
        _own_aircraft(
            '<system file="a"/>',
            {"Systems/a.xml": '<system name="a"><channel name="c"/></system>'},
        ),
    ),
]


def _allowed_outside(work: Path, base: Path) -> list[str]:
    _outside_file(work)
    _scenario(work, BASE_TOML.replace(LINE, f'file = "../{work.name}-outside.geojson"'))
    return ["validate", "s.toml", "--allow-outside-paths"]


SCENARIO_CASES.append(case("file-outside-allowed", 0, "", _allowed_outside))


# -- routes ---------------------------------------------------------------------------------------


def _fly(make):
    """fly BASE_TOML along the route file ``r.geojson`` that ``make(work, base)`` makes."""

    def setup(work: Path, base: Path) -> list[str]:
        _scenario(work)
        make(work, base)
        return ["fly", "s.toml", "--route", "r.geojson", "-o", "f.mcap"]

    return setup


def _route_text(text: str | bytes):
    return lambda work, base: _write("r.geojson", text)(work)


def _route_coords(coords: list) -> str:
    return json.dumps(
        {
            "type": "FeatureCollection",
            "features": [
                {
                    "type": "Feature",
                    "properties": {},
                    "geometry": {"type": "LineString", "coordinates": coords},
                }
            ],
        }
    )


ROUTE_CASES = [
    case("route-missing", 2, r"r\.geojson: file not found", _fly(lambda w, b: None)),
    case(
        "route-fifo",
        2,
        r"r\.geojson: is not a regular file",
        _fly(lambda w, b: _fifo("r.geojson")(w)),
    ),
    case(
        "route-is-folder",
        2,
        r"r\.geojson: is a directory",
        _fly(lambda w, b: (w / "r.geojson").mkdir()),
    ),
    case(
        "route-too-large",
        2,
        r"r\.geojson: is 10\.0 MiB, more than the 10\.0 MiB allowed",
        _fly(lambda w, b: _sparse("r.geojson", MAX_ROUTE_BYTES + 1)(w)),
    ),
    case(
        "route-binary-secret",
        2,
        NO_SECRET + r".*r\.geojson: not a route file \(not UTF-8 text\)",
        _fly(_route_text(b"\xff" + SECRET.encode())),
    ),
    case(
        "route-text-secret",
        2,
        NO_SECRET + r".*r\.geojson: not valid JSON",
        _fly(_route_text(f"token {SECRET}")),
    ),
    case(
        "route-deep-nesting", 2, r"r\.geojson: nested too deeply", _fly(_route_text(_nested(10**5)))
    ),
    case(
        "route-too-many-waypoints",
        2,
        r"r\.geojson: 20000 waypoints, more than the 10000 allowed",
        _fly(_route_text(_route_coords([[10.0 + i * 1e-6, 49.9985] for i in range(20_000)]))),
    ),
    case(
        "route-1e308",
        2,
        r"r\.geojson: position 1 .* is not a lon/lat pair",
        _fly(_route_text(_route_coords([[10.002, 49.9985], [1e308, 49.9985]]))),
    ),
    case(
        "route-huge-int",
        2,
        r"r\.geojson: position 0",
        _fly(
            _route_text(
                '{"type": "LineString", "coordinates": [[1'
                + "0" * 400
                + ", 49.9], [10.048, 49.9985]]}"
            )
        ),
    ),
    case(
        "route-other-scenario",
        2,
        r"r\.geojson: the route starts .* from the scenario's start",
        _fly(_route_text(_route_coords([[11.0, 49.9985], [11.04, 49.9985]]))),
    ),
]


# -- outputs that are inputs ----------------------------------------------------------------------


def _copy_base(work: Path, base: Path) -> None:
    for name in ("route.geojson", "flight.mcap"):
        (work / name).write_bytes((base / name).read_bytes())
    _scenario(work)


def _argv(*args: str):
    def setup(work: Path, base: Path) -> list[str]:
        _copy_base(work, base)
        return list(args)

    return setup


def _with(make, *args: str):
    def setup(work: Path, base: Path) -> list[str]:
        _copy_base(work, base)
        make(work)
        return list(args)

    return setup


def _line_scenario(work: Path) -> None:
    _write("line.geojson", LINE_GEOJSON)(work)
    _scenario(work, BASE_TOML.replace(LINE, 'file = "line.geojson"'), "ls.toml")


def _killed_flight(work: Path) -> None:
    (work / "flight.mcap").rename(work / "gone.mcap.4242.tmp")


OVERWRITE = r"-o: .* is the %s; writing there would overwrite it"
OUTPUT_CASES = [
    case(
        "plan-over-scenario",
        2,
        OVERWRITE % "scenario file",
        _argv("plan", "s.toml", "-o", "s.toml"),
    ),
    case(
        "plan-over-line-file",
        2,
        OVERWRITE % "infrastructure file",
        _with(_line_scenario, "plan", "ls.toml", "-o", "line.geojson"),
    ),
    case(
        "plan-over-scenario-symlink",
        2,
        OVERWRITE % "scenario file",
        _with(
            lambda w: (w / "out.geojson").symlink_to("s.toml"),
            "plan",
            "s.toml",
            "-o",
            "out.geojson",
        ),
    ),
    case(
        "plan-over-scenario-hardlink",
        2,
        OVERWRITE % "scenario file",
        _with(
            lambda w: os.link(w / "s.toml", w / "h.geojson"), "plan", "s.toml", "-o", "h.geojson"
        ),
    ),
    case(
        "plan-over-scenario-dotdot",
        2,
        OVERWRITE % "scenario file",
        _with(lambda w: (w / "sub").mkdir(), "plan", "s.toml", "-o", "sub/../s.toml"),
    ),
    case(
        "fly-over-route",
        2,
        OVERWRITE % "route",
        _argv("fly", "s.toml", "--route", "route.geojson", "-o", "route.geojson"),
    ),
    case(
        "fly-over-scenario",
        2,
        OVERWRITE % "scenario file",
        _argv("fly", "s.toml", "--route", "route.geojson", "-o", "s.toml"),
    ),
    case(
        "report-over-log",
        2,
        OVERWRITE % "flight log",
        _argv("report", "flight.mcap", "-o", "flight.mcap"),
    ),
    case(
        "report-default-over-log",
        2,
        r"-o is needed here: the default output .*f\.html is the flight log; writing there would"
        r" overwrite it",
        _with(lambda w: (w / "flight.mcap").rename(w / "f.html"), "report", "f.html"),
    ),
    case(
        "run-over-scenario",
        2,
        OVERWRITE % "scenario file",
        _with(lambda w: (w / "s.toml").rename(w / "check.json"), "run", "check.json", "-o", "."),
    ),
    case(
        "plan-into-folder",
        2,
        r"-o: .* is a directory; give a file name",
        _with(lambda w: (w / "d").mkdir(), "plan", "s.toml", "-o", "d"),
    ),
    case(
        "check-killed-flight",
        2,
        r"gone\.mcap: not found; .* left gone\.mcap\.4242\.tmp",
        _with(_killed_flight, "check", "gone.mcap"),
    ),
]

CASES = SCENARIO_CASES + ROUTE_CASES + OUTPUT_CASES


@pytest.mark.slow
@pytest.mark.parametrize("hostile", CASES, ids=[c.name for c in CASES])
def test_hostile_input(hostile: HostileCase, tmp_path: Path, clean_flight: Path) -> None:
    assert_clean(hostile, tmp_path / "work", clean_flight)


def test_cases_are_many_and_named_uniquely() -> None:
    names = [c.name for c in CASES]
    assert len(names) == len(set(names))
    assert len(CASES) >= 45


# -- processes that end ---------------------------------------------------------------------------

# a 21 km line: a flight of ~700 s simulated, a few seconds of wall time, long enough to be hit
# a flight still in the air a second or two after its log writer starts (the tests stop it
# 0.7 s in): 64 km, 1,600 s simulated (21 km, the flight of a first version, now ends in 0.7 s)
LONG_TOML = FLYABLE_TOML.replace("[10.05, 50.0]", "[10.9, 50.0]").replace(
    "goal = [10.048, 49.9985]", "goal = [10.898, 49.9985]"
)


def _fitl(*args: str, cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "fitl", *args],
        cwd=cwd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``."""
    kids = []
    for stat in glob.glob("/proc/[0-9]*/stat"):
        try:
            fields = Path(stat).read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended while we looked
            continue
        if fields[0] != "Z" and int(fields[1]) == pid:
            kids.append(int(Path(stat).parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _holding(folder: Path) -> list[int]:
    """Live processes with a ``.tmp`` file in ``folder`` open (a log writer with its log)."""
    pids = []
    for fd_dir in glob.glob("/proc/[0-9]*/fd"):
        try:
            links = [os.readlink(f"{fd_dir}/{fd}") for fd in os.listdir(fd_dir)]
        except OSError:  # ended while we looked, or not ours to read
            continue
        if any(link.startswith(f"{folder}/") and link.endswith(".tmp") for link in links):
            pids.append(int(fd_dir.split("/")[2]))
    return [pid for pid in pids if _alive(pid)]


def _wait_for(condition, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, "timed out waiting"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def long_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with long.toml and its planned route long.geojson."""
    from fitl.cli import main

    base = tmp_path_factory.mktemp("long")
    (base / "long.toml").write_text(LONG_TOML, encoding="utf-8")
    assert main(["plan", str(base / "long.toml"), "-o", str(base / "long.geojson")]) == 0
    return base


def _start_flight(command: str, long_flight: Path, work: Path) -> subprocess.Popen[bytes]:
    scenario = str(long_flight / "long.toml")
    if command == "fly":
        route = str(long_flight / "long.geojson")
        return _fitl("fly", scenario, "--route", route, "-o", "f.mcap", cwd=work)
    return _fitl("run", scenario, "-o", "out", cwd=work)


@pytest.mark.slow
@pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2,
    reason="on one core the log is written in the flight's own process (flightsim.loop."
    "LOG_IN_CHILD): a kill -9 leaves its .tmp, read back as truncated",
)
@pytest.mark.parametrize("delay_s", [0.0, 0.7])
@pytest.mark.parametrize("command", ["fly", "run"])
def test_kill_9_of_the_flight_leaves_no_process_and_frees_the_pipes_at_once(
    command: str, delay_s: float, long_flight: Path, tmp_path: Path
) -> None:
    proc = _start_flight(command, long_flight, tmp_path)
    folder = tmp_path if command == "fly" else tmp_path / "out"
    # the log writer has been forked and has its log open (the envelope check's turns, forked
    # before it, may be flying still or done)
    _wait_for(lambda: [pid for pid in _holding(folder) if pid != proc.pid])
    time.sleep(delay_s)  # 0: as the writer starts; 0.7 s: mid-flight
    writers = _children(proc.pid) + _holding(folder)
    proc.kill()
    t0 = time.monotonic()
    proc.communicate(timeout=10)  # EOF on both pipes: nobody else holds them
    assert time.monotonic() - t0 < 3.0
    _wait_for(lambda: not any(_alive(pid) for pid in writers), timeout_s=5.0)
    # the writer finalized what it had under the final name
    assert not list(folder.glob("*.tmp"))
    if delay_s > 0:
        from logs import read_log

        log = read_log(folder / ("f.mcap" if command == "fly" else "flight.mcap"))
        assert "the flight process went away" in log.events.message.iloc[-1]


# a flight process that dies at once, while a process it forked keeps its end of the log
# writer's pipe open: the pipe never reaches EOF, only the parent-death signal can end the writer
ORPHANED_WRITER = """
import os, sys, time, tomllib
import numpy as np
from flightsim.logsession import ChildLog, LogSession
from scenarios import parse_scenario
from tests.conftest import FLYABLE_TOML

scenario = parse_scenario(tomllib.loads(FLYABLE_TOML))
waypoints = np.array([scenario.mission.start, scenario.mission.goal])
log = ChildLog(LogSession(sys.argv[1], scenario, waypoints))
holder = os.fork()
if holder == 0:
    time.sleep(120)
    os._exit(0)
print(log._proc.pid, holder, flush=True)
os._exit(0)
"""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_writer_ends_with_its_parent_even_when_its_pipe_stays_open(tmp_path: Path) -> None:
    from flightsim.logsession import PARENT_GONE_GRACE_S

    repo = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        [sys.executable, "-c", ORPHANED_WRITER, str(tmp_path / "f.mcap")],
        cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    writer, holder = (int(v) for v in proc.stdout.readline().split())
    try:
        assert _alive(holder)  # the pipe is held open all along
        _wait_for(lambda: not _alive(writer), timeout_s=PARENT_GONE_GRACE_S + 10)
        assert _alive(holder)
    finally:
        os.kill(holder, signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stdout.close()


def _one_line(stderr: bytes) -> str:
    lines = stderr.decode().strip().splitlines()
    assert len(lines) == 1, lines
    assert "Traceback" not in lines[0]
    return lines[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "exit_code", "message"),
    [
        (signal.SIGTERM, 143, "fitl fly: stopped by SIGTERM"),
        (signal.SIGHUP, 129, "fitl fly: stopped by SIGHUP"),
        (signal.SIGINT, 130, "fitl fly: interrupted"),
    ],
)
def test_a_stopped_flight_finalizes_its_log_under_its_final_name(
    signum: int, exit_code: int, message: str, long_flight: Path, tmp_path: Path
) -> None:
    from logs import read_log

    proc = _start_flight("fly", long_flight, tmp_path)
    _wait_for(lambda: glob.glob(str(tmp_path / "f.mcap.*.tmp")))
    time.sleep(0.7)  # mid-flight
    writers = _children(proc.pid)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == exit_code
    assert _one_line(err) == message
    log = read_log(tmp_path / "f.mcap")
    assert not log.truncated
    assert "log closed early by KeyboardInterrupt" in log.events.message.iloc[-1]
    assert len(log.frames["/aircraft/state"]) > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap"]
    # its children ended with it (on one core the log is written in-process: none to wait for)
    assert writers or len(os.sched_getaffinity(0)) < 2
    assert not any(_alive(pid) for pid in writers)


@pytest.mark.slow
def test_four_runs_into_one_folder_each_finish_whole_or_refuse(tmp_path: Path) -> None:
    from logs import check_log, read_log

    _scenario(tmp_path, FLYABLE_TOML)
    procs = [_fitl("run", "s.toml", "-o", "out", cwd=tmp_path) for _ in range(4)]
    results = [(p.wait(timeout=300), p.communicate()[1].decode()) for p in procs]
    codes = [code for code, _ in results]
    assert set(codes) <= {0, 2} and 0 in codes, results
    for code, err in results:
        if code == 2:
            assert "out is in use by another fitl run" in _one_line(err.encode())
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["route.geojson", "flight.mcap", "check.json", "report.html"]
    )
    report = check_log(read_log(out / "flight.mcap"))
    assert report.ok and json.loads((out / "check.json").read_text())["ok"] is True


@pytest.mark.slow
def test_four_runs_started_together_get_four_folders(tmp_path: Path) -> None:
    _scenario(tmp_path)
    procs = [_fitl("plan", "s.toml", cwd=tmp_path) for _ in range(4)]
    assert [p.wait(timeout=300) for p in procs] == [0] * 4
    folders = sorted((tmp_path / "runs").iterdir())
    assert len(folders) == 4
    for folder in folders:
        assert [p.name for p in folder.iterdir()] == ["route.geojson"]
        json.loads((folder / "route.geojson").read_text())


@pytest.fixture
def full_disk(tmp_path: Path):
    """A 256 KiB tmpfs filled to the last byte (needs the right to mount: root here)."""
    mount = tmp_path / "full"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        with contextlib.suppress(OSError), open(mount / "filler", "wb", buffering=0) as f:
            while True:
                f.write(b"\0" * 4096)
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("command", "written"),
    [("plan", "full/r.geojson"), ("fly", "full/f.mcap"), ("run", "full/out/route.geojson")],
)
def test_a_full_disk_is_one_line_exit_2_and_nothing_left(
    command: str, written: str, full_disk: Path, clean_flight: Path, tmp_path: Path
) -> None:
    scenario = str(clean_flight / "scenario.toml")
    args = {
        "plan": ["plan", scenario, "-o", "full/r.geojson"],
        "fly": ["fly", scenario, "--route", str(clean_flight / "route.geojson"), "-o",
                "full/f.mcap"],
        "run": ["run", scenario, "-o", "full/out"],
    }[command]  # fmt: skip
    proc = _fitl(*args, cwd=tmp_path)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert _one_line(err) == f"fitl {command}: no space left on device writing {written}"
    assert [p.name for p in full_disk.iterdir()] == ["filler"]


# -- in-process: the output rules themselves ------------------------------------------------------


def test_a_locked_folder_refuses_a_second_writer_and_frees_on_exit(tmp_path: Path) -> None:
    from fitl.errors import UsageError
    from fitl.outputs import LOCK_NAME, locked_dir

    with (
        locked_dir(tmp_path),
        pytest.raises(UsageError, match="in use by another fitl run"),
        locked_dir(tmp_path),
    ):
        pass
    assert not (tmp_path / LOCK_NAME).exists()
    with locked_dir(tmp_path):  # free again
        pass


def test_claimed_folders_are_distinct(tmp_path: Path) -> None:
    from fitl.outputs import claim_dir

    base = tmp_path / "runs" / "x-20260101-000000"
    claimed = [claim_dir(base) for _ in range(5)]
    assert len(set(claimed)) == 5 and all(p.is_dir() for p in claimed)
    assert claimed[0] == base and claimed[1].name == base.name + "-2"


def test_plan_onto_its_scenario_is_refused_and_the_scenario_kept(tmp_path: Path, capsys) -> None:
    from fitl.cli import main

    path = _scenario(tmp_path)
    assert main(["plan", str(path), "-o", str(path)]) == 2
    assert path.read_text(encoding="utf-8") == BASE_TOML
    assert "writing there would overwrite it" in capsys.readouterr().err
