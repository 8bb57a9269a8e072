"""The hostile harness itself classifies outcomes right (so its tally can be trusted)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.hostile import HostileCase, Outcome, run_case


def _copy_log(work: Path, base: Path) -> list[str]:
    shutil.copy(base / "flight.mcap", work / "flight.mcap")
    return ["check", "flight.mcap"]


@pytest.mark.slow
def test_a_clean_log_is_clean_and_a_wrong_expectation_is_a_wrong_verdict(
    tmp_path: Path, clean_flight: Path
) -> None:
    ok = HostileCase("clean", _copy_log, 0, "")
    assert run_case(ok, tmp_path / "a", clean_flight).outcome is Outcome.CLEAN
    wrong = HostileCase("wrong", _copy_log, 1, "")
    assert run_case(wrong, tmp_path / "b", clean_flight).outcome is Outcome.WRONG_VERDICT


@pytest.mark.slow
def test_a_missing_file_is_bad_input_with_its_message(tmp_path: Path) -> None:
    case = HostileCase("missing", lambda w, b: ["check", "nope.mcap"], 2, r"nope\.mcap")
    assert run_case(case, tmp_path, tmp_path).outcome is Outcome.CLEAN
    other = HostileCase("missing", lambda w, b: ["check", "nope.mcap"], 2, r"^never$")
    assert run_case(other, tmp_path, tmp_path).outcome is Outcome.WRONG_MESSAGE
