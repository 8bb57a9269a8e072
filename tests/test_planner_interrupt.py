"""Ctrl-C while planning is a clean KeyboardInterrupt (exit 130), never a crash, and it ends
the process at once however long the search would still run.

A signal that arrives during a numba search is handled when the kernel's result is boxed;
a result tuple holding an array then lost an item and the process segfaulted (see
planner/_search_common.py). The searches now return scalars only. A kernel also held the
signal until it returned (minutes, on a large lattice); the kernels now run in a worker
thread that the interrupted main thread stops (planner/_stoppable.py).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from numba.core import types

from planner import _best_first, astar, constrained_theta, plan, theta
from planner.world import Constraints, RasterWorld
from scenarios import load_scenario, resolve_scenario

from .test_planner_budget import LB3

# The real CLI, with the registry's constrained-theta entry wrapped to say when the search
# starts and whether the KeyboardInterrupt came out of it: the signal then provably landed
# inside the search, not before or after it.
CLI_WITH_TRACED_SEARCH = textwrap.dedent(
    """
    import os, runpy, sys
    import planner
    from scenarios import Algorithm

    ALGORITHM = Algorithm(os.environ.get("TRACED_ALGORITHM", "constrained-theta"))
    inner = planner.ALGORITHMS[ALGORITHM]
    REPEATS = int(os.environ.get("TRACED_REPEATS", "200"))

    def traced(*args, **kwargs):
        print("search: start", file=sys.stderr, flush=True)
        try:
            # the search again and again, so that the signal meets it running however fast it
            # is (the powerline search takes a fraction of a second)
            for _ in range(REPEATS - 1):
                inner(*args, **kwargs)
            return inner(*args, **kwargs)
        except KeyboardInterrupt:
            print("search: interrupted", file=sys.stderr, flush=True)
            raise

    planner.ALGORITHMS[ALGORITHM] = traced
    runpy.run_module("fitl.cli", run_name="__main__", alter_sys=True)
    """
)
# The traced search runs the powerline search 200 times (> 30 s); the signal lands inside it.
SIGNAL_DELAY_S = 0.3
CHILD_TIMEOUT_S = 300.0


def signal_inside_search(
    argv: list[str],
    cwd: Path,
    signum: int,
    delay_s: float,
    env: dict[str, str] | None = None,
) -> tuple[int, str, float]:
    """Run the traced CLI with ``argv``, send ``signum`` ``delay_s`` into its search:
    (exit code, stderr, seconds from the signal to the child's end)."""
    child = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-c", CLI_WITH_TRACED_SEARCH, *argv],
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env=env,
    )
    assert child.stderr is not None
    head = []
    for line in child.stderr:
        head.append(line)
        if line.startswith("search: start"):
            break
    time.sleep(delay_s)
    assert child.poll() is None, "".join(head)  # the search is still running
    sent = time.monotonic()
    child.send_signal(signum)
    try:
        _, rest = child.communicate(timeout=CHILD_TIMEOUT_S)
    finally:
        child.kill()
    return child.returncode, "".join(head) + rest, time.monotonic() - sent


def small_world() -> RasterWorld:
    free = np.ones((12, 40), dtype=bool)
    hole = np.zeros_like(free)
    hole[:, 18:22] = True
    return RasterWorld(free=free, hole=hole, cell_m=10.0)


SMALL_START_M = (15.0, 60.0)
SMALL_GOAL_M = (385.0, 60.0)
SMALL_CONSTRAINTS = Constraints(max_turn_deg=30.0, min_leg_m=20.0, max_hole_run_m=100.0)


@pytest.mark.slow
def test_ctrl_c_during_the_search_exits_130_and_writes_nothing(tmp_path: Path) -> None:
    # Compile (or load) the kernel here first, for the very world the child plans, so that the
    # child loads it from numba's cache and the signal meets the kernel running, not numba
    # compiling it (a KeyboardInterrupt inside llvmlite's compile is swallowed as "Exception
    # ignored in ObjectRef.__del__": a fresh clone's CI run saw exit 0 that way).
    assert constrained_theta.search(
        small_world(), SMALL_START_M, SMALL_GOAL_M, SMALL_CONSTRAINTS
    ).found
    assert plan(load_scenario(resolve_scenario("powerline"))).found
    out = tmp_path / "route.geojson"
    returncode, err, _ = signal_inside_search(
        ["plan", "powerline", "--algorithm", "constrained-theta", "-o", str(out)],
        tmp_path,
        signal.SIGINT,
        SIGNAL_DELAY_S,
    )
    assert returncode == 130, f"exit {returncode}, stderr:\n{err}"
    assert "search: interrupted" in err, err  # the KeyboardInterrupt came out of the search
    assert "fitl plan: interrupted" in err
    assert "Fatal Python error" not in err and "SystemError" not in err, err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("module", "kernel"),
    [
        (astar, _best_first._astar),
        (theta, _best_first._theta),
        (constrained_theta, constrained_theta._search),
    ],
    ids=["astar", "theta", "constrained_theta"],
)
def test_search_kernels_return_no_array(module, kernel) -> None:
    """A kernel's result tuple must not hold an array (the boxing that breaks under Ctrl-C);
    checked on the compiled signatures, since a timed SIGINT per algorithm would be slow."""
    out = module.search(small_world(), SMALL_START_M, SMALL_GOAL_M, SMALL_CONSTRAINTS)
    assert out.found and math.dist(out.waypoints_m[-1], SMALL_GOAL_M) < 1e-9
    signatures = kernel.nopython_signatures
    assert signatures
    for sig in signatures:
        ret = sig.return_type
        items = ret.types if isinstance(ret, types.BaseTuple) else (ret,)
        assert not any(isinstance(t, types.Array) for t in items), sig


# (signal, algorithm, scenario, repeats): one long search each. The reviewer's 4 km corridor
# searches one constrained-theta lattice for 5-10 s before it gives up (over 10 minutes before
# the budget); brute force on the powerline re-plans with Theta* for minutes; the baselines'
# powerline search takes a second or two and runs again and again.
LONG_SEARCHES = [
    ("SIGINT", "constrained-theta", "lb3.toml", 1),
    ("SIGTERM", "constrained-theta", "lb3.toml", 1),
    ("SIGHUP", "bruteforce", "powerline", 1),
    ("SIGINT", "theta", "powerline", 50),
    ("SIGTERM", "astar", "powerline", 50),
]
# The signal lands this long after the search started: well inside it, past any kernel's load.
INSIDE_DELAY_S = 2.0
# A stopped search ends the process within this (measured: 0.2-0.6 s, the interpreter's exit
# included; before the worker thread, the rest of the kernel's run, up to minutes).
STOP_LATENCY_S = 1.5
EXIT_FOR = {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}
LINE_FOR = {
    "SIGINT": "fitl plan: interrupted",
    "SIGTERM": "fitl plan: stopped by SIGTERM",
    "SIGHUP": "fitl plan: stopped by SIGHUP",
}


@pytest.mark.slow
@pytest.mark.parametrize(("signame", "algorithm", "where", "repeats"), LONG_SEARCHES)
def test_a_signal_inside_a_long_search_ends_the_plan_at_once(
    tmp_path: Path, signame: str, algorithm: str, where: str, repeats: int
) -> None:
    (tmp_path / "lb3.toml").write_text(LB3)
    out = tmp_path / "route.geojson"
    env = {**os.environ, "TRACED_ALGORITHM": algorithm, "TRACED_REPEATS": str(repeats)}
    returncode, err, latency_s = signal_inside_search(
        ["plan", where, "--algorithm", algorithm, "-o", str(out)],
        tmp_path,
        getattr(signal, signame),
        INSIDE_DELAY_S,
        env,
    )
    assert returncode == EXIT_FOR[signame], f"exit {returncode}, stderr:\n{err}"
    assert LINE_FOR[signame] in err, err
    assert "search: interrupted" in err, err  # it came out of the search
    assert "Fatal Python error" not in err and "SystemError" not in err, err
    assert latency_s < STOP_LATENCY_S, f"{signame} took {latency_s:.2f} s to end the plan"
    assert not out.exists()
