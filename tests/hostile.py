"""The hostile-input harness (issue "trustworthy verdicts"): one case = one damaged or malicious
input, the `fitl` command run on it in a real child process, and what must come out.

A case prepares its files in a fresh folder (given the folder and a folder holding one real,
clean flight: ``route.geojson``, ``flight.mcap``, ``scenario.toml``), returns the command's
arguments, and states the exit code and a pattern its stderr must match. The runner sorts every
outcome into one of :class:`Outcome`'s kinds, which ``bench/hostile.py`` tallies into
``bench/results/hostile.md``. Test modules (``tests/test_hostile_*.py``) expose their cases as a
module-level ``CASES`` list and parametrize one test over it with :func:`assert_clean`.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

# a case prepares its inputs in ``work`` (empty) from the clean flight in ``base`` (read only)
# and returns the arguments of `fitl` (without the program name)
Setup = Callable[[Path, Path], list[str]]
# after the run: an extra condition on the folder (nothing half-written, input untouched);
# returns a description of what is wrong, or None
After = Callable[[Path], str | None]


class Outcome(Enum):
    CLEAN = "clean"  # expected exit code, message matched, no traceback, the after-check held
    TRACEBACK = "traceback"  # a Python traceback on stderr
    HANG = "hang"  # still running at the time limit (killed)
    WRONG_VERDICT = "wrong verdict"  # another exit code than expected (e.g. 0 on a broken log)
    WRONG_MESSAGE = "wrong message"  # the right exit code, but not the one-line message
    LEFTOVERS = "leftovers"  # the after-check failed (a partial file, a clobbered input)


@dataclass(frozen=True)
class HostileCase:
    name: str  # the test id: short, unique across all modules
    setup: Setup
    exit_code: int
    message: str  # a regular expression searched in stderr (re.search); "" matches anything
    after: After | None = None
    timeout_s: float = 60.0
    env: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Result:
    case: HostileCase
    outcome: Outcome
    exit_code: int | None
    stderr: str
    detail: str = ""


def run_case(case: HostileCase, work: Path, base: Path) -> Result:
    """Run one case in a child process (``python -m fitl``) and classify what happened."""
    work.mkdir(parents=True, exist_ok=True)
    argv = case.setup(work, base)
    env = {**os.environ, **case.env}
    try:
        done = subprocess.run(
            [sys.executable, "-m", "fitl", *argv],
            cwd=work,
            capture_output=True,
            text=True,
            timeout=case.timeout_s,
            env=env,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired as e:
        err = e.stderr.decode(errors="replace") if isinstance(e.stderr, bytes) else e.stderr or ""
        return Result(case, Outcome.HANG, None, err, f"no exit after {case.timeout_s:g} s")
    err = done.stderr
    if "Traceback (most recent call last)" in err:
        return Result(case, Outcome.TRACEBACK, done.returncode, err)
    if done.returncode != case.exit_code:
        return Result(
            case,
            Outcome.WRONG_VERDICT,
            done.returncode,
            err,
            f"exit {done.returncode}, expected {case.exit_code}; stdout: {done.stdout[-400:]!r}",
        )
    if case.message and not re.search(case.message, err):
        return Result(case, Outcome.WRONG_MESSAGE, done.returncode, err, f"/{case.message}/")
    if case.after is not None:
        problem = case.after(work)
        if problem:
            return Result(case, Outcome.LEFTOVERS, done.returncode, err, problem)
    return Result(case, Outcome.CLEAN, done.returncode, err)


def assert_clean(case: HostileCase, work: Path, base: Path) -> None:
    result = run_case(case, work, base)
    assert result.outcome is Outcome.CLEAN, (
        f"{case.name}: {result.outcome.value} ({result.detail})\nstderr:\n{result.stderr[-2000:]}"
    )


def make_clean_flight(base: Path) -> Path:
    """Fill ``base`` with one real, clean flight of conftest's FLYABLE_TOML (``scenario.toml``,
    ``route.geojson``, ``flight.mcap``: a few seconds of JSBSim); the ``base`` of every case."""
    from fitl.cli import main

    from .conftest import FLYABLE_TOML

    scenario = base / "scenario.toml"
    scenario.write_text(FLYABLE_TOML, encoding="utf-8")
    route, flight = base / "route.geojson", base / "flight.mcap"
    assert main(["plan", str(scenario), "-o", str(route)]) == 0
    assert main(["fly", str(scenario), "--route", str(route), "-o", str(flight)]) == 0
    assert main(["check", str(flight)]) == 0, "the clean flight must check clean"
    return base
