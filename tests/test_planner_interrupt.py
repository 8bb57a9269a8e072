"""Ctrl-C while planning is a clean KeyboardInterrupt (exit 130), never a crash.

A signal that arrives during a numba search is handled when the kernel's result is boxed;
a result tuple holding an array then lost an item and the process segfaulted (see
planner/_search_common.py). The searches now return scalars only.
"""

from __future__ import annotations

import math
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

# The real CLI, with the registry's constrained-theta entry wrapped to say when the search
# starts and whether the KeyboardInterrupt came out of it: the signal then provably landed
# inside the search, not before or after it.
CLI_WITH_TRACED_SEARCH = textwrap.dedent(
    """
    import runpy, sys
    import planner
    from scenarios import Algorithm

    inner = planner.ALGORITHMS[Algorithm.CONSTRAINED_THETA]
    REPEATS = 200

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

    planner.ALGORITHMS[Algorithm.CONSTRAINED_THETA] = traced
    runpy.run_module("fitl.cli", run_name="__main__", alter_sys=True)
    """
)
# The traced search runs the powerline search 200 times (> 30 s); the signal lands inside it.
SIGNAL_DELAY_S = 0.3
CHILD_TIMEOUT_S = 300.0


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
    child = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-c", CLI_WITH_TRACED_SEARCH, "plan", "powerline",
         "--algorithm", "constrained-theta", "-o", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )  # fmt: skip
    assert child.stderr is not None
    head = []
    for line in child.stderr:
        head.append(line)
        if line.startswith("search: start"):
            break
    time.sleep(SIGNAL_DELAY_S)
    child.send_signal(signal.SIGINT)
    try:
        _, rest = child.communicate(timeout=CHILD_TIMEOUT_S)
    finally:
        child.kill()
    err = "".join(head) + rest
    assert child.returncode == 130, f"exit {child.returncode}, stderr:\n{err}"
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
