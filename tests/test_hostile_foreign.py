"""Hostile inputs to `fitl check`/`report` with --scenario and --fix-topic (logs from other
tools), run in a child process through the shared harness (tests/hostile.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from logs import read_log
from tests.hostile import HostileCase, assert_clean
from tests.test_foreign_logs import write_protobuf_fixes


def _fitl_log(work: Path, base: Path) -> None:
    shutil.copy(base / "flight.mcap", work / "flight.mcap")
    shutil.copy(base / "scenario.toml", work / "scenario.toml")


def _fixes_only(work: Path, base: Path, mangle=None) -> None:
    """The clean flight's /aircraft/fix as a protobuf LocationFix log of its own."""
    shutil.copy(base / "scenario.toml", work / "scenario.toml")
    fix = read_log(base / "flight.mcap").frame("/aircraft/fix")
    lat, lon = fix["latitude"].to_numpy(), fix["longitude"].to_numpy()
    alt = fix["altitude"].to_numpy()
    if mangle is not None:
        lat, lon, alt = mangle(lat.copy(), lon.copy(), alt.copy())
    write_protobuf_fixes(work / "gps.mcap", fix.index.to_numpy(), lat, lon, alt)


def _no_report(work: Path) -> str | None:
    return "a report was written" if (work / "r.html").exists() else None


def _wrong_topic(work: Path, base: Path) -> list[str]:
    _fitl_log(work, base)
    return ["check", "flight.mcap", "--scenario", "scenario.toml", "--fix-topic", "/nope"]


def _state_as_fixes(work: Path, base: Path) -> list[str]:
    _fitl_log(work, base)
    return ["report", "flight.mcap", "--fix-topic", "/aircraft/state", "-o", "r.html"]


def _missing_scenario(work: Path, base: Path) -> list[str]:
    _fixes_only(work, base)
    return ["report", "gps.mcap", "--scenario", "nope.toml", "-o", "r.html"]


def _no_fix_at_all(work: Path, base: Path) -> list[str]:
    _fixes_only(work, base, lambda lat, lon, alt: (lat * np.nan, lon, alt))
    return ["report", "gps.mcap", "--scenario", "scenario.toml", "-o", "r.html"]


def _no_scenario_anywhere(work: Path, base: Path) -> list[str]:
    _fixes_only(work, base)
    return ["check", "gps.mcap"]


def _clean_positions(work: Path, base: Path) -> list[str]:
    _fixes_only(work, base)
    return ["check", "gps.mcap", "--scenario", "scenario.toml"]


def _positions_cut_short(work: Path, base: Path) -> list[str]:
    _fixes_only(work, base)
    data = (work / "gps.mcap").read_bytes()
    (work / "gps.mcap").write_bytes(data[: len(data) * 2 // 3])
    return ["check", "gps.mcap", "--scenario", "scenario.toml"]


CASES = [
    HostileCase("foreign-wrong-topic", _wrong_topic, 2, r"--fix-topic /nope: no such topic"),
    HostileCase(
        "foreign-state-as-fixes", _state_as_fixes, 2, r"/aircraft/state: latitude", _no_report
    ),
    HostileCase("foreign-missing-scenario", _missing_scenario, 2, r"nope\.toml", _no_report),
    HostileCase("foreign-no-fix", _no_fix_at_all, 2, r"no position with a fix", _no_report),
    HostileCase("foreign-no-scenario", _no_scenario_anywhere, 2, r"--scenario SCENARIO"),
    HostileCase("foreign-clean", _clean_positions, 0, r"positions from /gps"),
    HostileCase("foreign-cut", _positions_cut_short, 1, r"positions from /gps"),
]


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_hostile_foreign_log(case: HostileCase, tmp_path: Path, clean_flight: Path) -> None:
    assert_clean(case, tmp_path, clean_flight)
