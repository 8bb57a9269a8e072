"""Hostile route files for `fitl fly --route` and `fitl export` (issue 15), each run in a real
child process: one line naming the file (and line or item), exit 2, no traceback, no output file,
the input untouched."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.hostile import After, HostileCase, assert_clean

from .test_exchange import shared_plan

HOME = "0\t1\t0\t16\t0\t0\t0\t0\t50.0\t10.0\t100.0\t1"


def _plan(items: list[dict]) -> str:
    mission = {"items": items, "plannedHomePosition": [50.0, 10.0, 100.0], "firmwareType": 3}
    return json.dumps({"fileType": "Plan", "version": 1, "mission": mission})


def _waypoint(lat: float, lon: float) -> dict:
    params = [0, 0, 0, None, lat, lon, 150.0]
    return {"type": "SimpleItem", "command": 16, "frame": 0, "params": params}


def _untouched(name: str, content: str) -> After:
    def after(work: Path) -> str | None:
        left = sorted(p.name for p in work.iterdir() if p.name not in (name, "scenario.toml"))
        if left:
            return f"left behind: {left}"
        if (work / name).read_text(encoding="utf-8") != content:
            return f"{name} was changed"
        return None

    return after


def _case(name: str, file: str, content: str, command: str, message: str) -> HostileCase:
    def setup(work: Path, base: Path) -> list[str]:
        (work / "scenario.toml").write_text((base / "scenario.toml").read_text())
        (work / file).write_text(content, encoding="utf-8")
        if command == "fly":
            return ["fly", "scenario.toml", "--route", file, "-o", "out.mcap"]
        return ["export", file, "--scenario", "scenario.toml", "--format", "kml", "-o", "out.kml"]

    return HostileCase(
        f"{name}-{command}",
        setup,
        2,
        rf"^fitl {command}: {file}{message}",
        _untouched(file, content),
    )


FILES: list[tuple[str, str, str, str]] = [
    ("not-json", "r.plan", "{ not json", r": not valid JSON"),
    ("wrong-filetype", "r.plan", json.dumps({"fileType": "Mission"}), r": fileType: is 'Mission'"),
    ("lat-95", "r.plan", _plan([_waypoint(49.9985, 10.002), _waypoint(95.0, 10.048)]),
     r": item 2 \(MAV_CMD_NAV_WAYPOINT \(16\)\): latitude 95"),
    ("empty-mission", "r.plan", _plan([]), r": the mission has no items"),
    ("wpl-11-fields", "r.waypoints",
     f"QGC WPL 110\n{HOME}\n1\t0\t0\t16\t0\t0\t0\t0\t49.9985\t10.002\t150\n",
     r":3: expected 12 tab-separated fields"),
]  # fmt: skip
CASES: list[HostileCase] = [
    _case(name, file, content, command, message)
    for name, file, content, message in FILES
    for command in ("fly", "export")
]


def _shared(work: Path, base: Path) -> list[str]:
    plan = shared_plan()
    (work / "mission.plan").write_text(plan.read_text(encoding="utf-8"), encoding="utf-8")
    scenario = Path(__file__).parent / "data" / "canberra-sitl.toml"
    return ["fly", str(scenario), "--route", "mission.plan", "-o", "out.mcap"]


def _no_flight(work: Path) -> str | None:
    return "a flight log was written" if (work / "out.mcap").exists() else None


# QGroundControl's own plan (shared/exchange/, found when the case runs): its item 4 is refused
CASES.append(
    HostileCase(
        "qgc-sitl-plan-without-the-flag",
        _shared,
        2,
        r"^fitl fly: mission\.plan: item 4 \(MAV_CMD_NAV_LOITER_TURNS \(18\)\): .*terrain.*"
        r"\(--skip-unsupported skips it\)\n$",
        _no_flight,
    )
)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_hostile_route_files(case: HostileCase, tmp_path: Path, clean_flight: Path) -> None:
    assert_clean(case, tmp_path, clean_flight)
