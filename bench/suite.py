"""Where the quick test subset's time goes (issue 12: ``pytest -m "not slow"`` <= 30 s, one
process, on this 2-core machine).

Run from the repository root: ``python -m bench.suite [-o bench/results/suite.txt]``. It runs
``python -m pytest -m "not slow" -p no:cacheprovider`` in a child process with this module
loaded as a pytest plugin (``-p bench.suite``), which times, per test, what the test spends in
each expensive mechanism:

- ``subprocess``: child processes started with :mod:`subprocess` (the CLI run as a user runs
  it: a fresh interpreter and its imports each time), from start to reaped;
- ``flight``: :func:`flightsim.loop.fly` (a real JSBSim flight, its log written);
- ``envelope``: :func:`flightsim.envelope.begin_envelope_check` outside a flight (the check
  before flight: JSBSim holds, turns and climbs; :func:`flightsim.check_envelope` calls it);
- ``jsbsim load``: :class:`flightsim.sim.Simulator` construction outside a flight (a model load);
- ``plan``: :func:`planner.plan` (rasterize and search);
- ``report``: :func:`logs.report.report_html` (the plotly page);
- ``hypothesis``: the rest of a property test's time (its examples).

Apart from those, the time the cyclic garbage collector takes over the whole run (collection
included), from :data:`gc.callbacks`: ``tests/conftest.py`` freezes what lives on at each module
boundary so that it does not walk the imports' objects again and again.

A test's time goes to the mechanism that took most of it (over half, else ``other``), and its
setup phase (fixtures) is counted apart. Then a second child collects only, which gives the
collection cost (importing every test module), and each module's import share. The first run
after an install also compiles the planner's numba kernels: run it twice and read the second.
The machine is shared: the load average is printed beside the figures, and ``--vs REV``
also times the plain suite (no plugin) here and at git revision REV, round robin after a
warm-up of each, and gives the ratios: ``python -m bench.suite --vs main --rounds 2``.
"""

from __future__ import annotations

import argparse
import functools
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

TARGET_S = 30.0
PYTEST = [sys.executable, "-m", "pytest", "-m", "not slow", "-p", "no:cacheprovider", "-q"]
RESULTS_ENV = "FITL_BENCH_SUITE_OUT"  # where the plugin, in the child, writes its tallies

# -- the plugin (loaded in the child by ``-p bench.suite``) -------------------------------------

_current: dict[str, float] = defaultdict(float)  # the running test's seconds per mechanism
_depth: dict[str, int] = defaultdict(int)  # re-entrancy: a flight builds a Simulator
_tests: list[dict[str, Any]] = []
_modules: dict[str, float] = {}
_calls: dict[str, int] = defaultdict(int)  # per mechanism, over the whole run
_collector = {"s": 0.0, "full_s": 0.0, "runs": 0, "started": 0.0}  # gc.callbacks' tally


def _time_the_collector(phase: str, info: dict[str, int]) -> None:
    if phase == "start":
        _collector["started"] = time.perf_counter()
        return
    spent_s = time.perf_counter() - _collector["started"]
    _collector["s"] += spent_s
    _collector["runs"] += 1
    if info["generation"] == 2:
        _collector["full_s"] += spent_s


def _timed(kind: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        outer = all(d == 0 for d in _depth.values())
        _depth[kind] += 1
        _calls[kind] += outer  # counted where it is charged: a flight's own check is the flight's
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            _depth[kind] -= 1
            if outer:  # only the outermost is charged: a flight's model load is the flight's
                _current[kind] += time.perf_counter() - t0

    return wrapper


def _instrument() -> None:
    import flightsim.envelope
    import flightsim.loop
    import flightsim.sim
    import logs.report
    import planner
    import planner.registry

    # every later `from x import y` (the test modules import after configure) gets the wrapper
    flightsim.loop.fly = _timed("flight", flightsim.loop.fly)  # type: ignore[assignment]
    # check_envelope looks it up in its module; a flight's own check is the flight's
    begin = flightsim.envelope.begin_envelope_check

    def envelope(*args: Any, **kwargs: Any) -> Any:
        check = begin(*args, **kwargs)
        check.result()  # its turns too (check_envelope waits for them at once)
        return check

    flightsim.envelope.begin_envelope_check = _timed("envelope", envelope)  # type: ignore[assignment]
    # ... which conftest's cache calls only for a check it has not seen: count what is asked
    asked = flightsim.envelope.check_envelope

    @functools.wraps(asked)
    def counted(*args: Any, **kwargs: Any) -> Any:
        _calls["envelope asked"] += 1
        return asked(*args, **kwargs)

    flightsim.envelope.check_envelope = counted  # type: ignore[assignment]
    sim = flightsim.sim.Simulator
    sim.__init__ = _timed("jsbsim load", sim.__init__)  # type: ignore[method-assign]
    timed_plan = _timed("plan", planner.registry.plan)
    planner.registry.plan = timed_plan  # type: ignore[assignment]
    planner.plan = timed_plan  # type: ignore[assignment]
    # write_report_html looks report_html up in its module: both are timed
    logs.report.report_html = _timed("report", logs.report.report_html)  # type: ignore[assignment]
    popen = subprocess.Popen
    for name in ("__init__", "communicate", "wait"):
        setattr(popen, name, _timed("subprocess", getattr(popen, name)))


def pytest_configure(config: pytest.Config) -> None:
    if os.environ.get(RESULTS_ENV):
        _instrument()
        gc.callbacks.append(_time_the_collector)


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Iterator[None]:
    t0 = time.perf_counter()
    try:
        return (yield)
    finally:
        if isinstance(collector, pytest.Module):  # importing it, and listing its tests
            _modules[collector.nodeid] = time.perf_counter() - t0


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    _current.clear()
    try:
        return (yield)
    finally:
        hypothesis = getattr(getattr(item, "obj", None), "is_hypothesis_test", False)
        _tests.append({"id": item.nodeid, "hypothesis": hypothesis, **_current})


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    _current[f"phase {report.when}"] += report.duration


def pytest_unconfigure(config: pytest.Config) -> None:
    out = os.environ.get(RESULTS_ENV)
    if out:
        data = {"tests": _tests, "modules": _modules, "calls": _calls, "collector": _collector}
        Path(out).write_text(json.dumps(data), encoding="utf-8")


# -- the bench ----------------------------------------------------------------------------------

KINDS = ("subprocess", "flight", "envelope", "jsbsim load", "plan", "report")


def classify(test: dict[str, Any]) -> str:
    """The mechanism that took over half of the test's call and teardown, else its kind."""
    spent_s = test.get("phase call", 0.0) + test.get("phase teardown", 0.0)
    kind, most_s = max(((k, test.get(k, 0.0)) for k in KINDS), key=lambda kv: kv[1])
    if most_s > 0.5 * spent_s:
        return kind
    return "hypothesis" if test["hypothesis"] else "other"


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def run(extra: list[str]) -> list[str]:
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "suite.json"
        env = {**os.environ, RESULTS_ENV: str(out)}
        load_before = _load()
        t0 = time.perf_counter()
        done = subprocess.run(
            [*PYTEST, "-p", "bench.suite", *extra], cwd=root, env=env, capture_output=True
        )
        wall_s = time.perf_counter() - t0
        if done.returncode != 0:
            sys.stderr.write(done.stdout.decode(errors="replace")[-3000:])
            raise SystemExit(f"bench.suite: the suite failed (exit {done.returncode})")
        data = json.loads(out.read_text(encoding="utf-8"))
        t0 = time.perf_counter()
        listed = subprocess.run(
            [*PYTEST, "--collect-only", *extra], cwd=root, capture_output=True, text=True
        )
        collect_s = time.perf_counter() - t0
        # "561/788 tests collected (227 deselected) in 3.1s": the quick subset of the whole
        collected = listed.stdout.strip().splitlines()[-1].split(" in ")[0]
        load_after = _load()

    tests, calls, collector = data["tests"], data["calls"], data["collector"]
    by_kind: dict[str, list[float]] = defaultdict(list)
    setup_s = 0.0
    for t in tests:
        setup_s += t.get("phase setup", 0.0)
        by_kind[classify(t)].append(t.get("phase call", 0.0) + t.get("phase teardown", 0.0))
    tests_s = setup_s + sum(sum(v) for v in by_kind.values())
    inside = {k: sum(t.get(k, 0.0) for t in tests) for k in KINDS}
    launches = sum(1 for t in tests if t.get("subprocess", 0.0) > 0)

    lines = [
        f'pytest -m "not slow", one process ({len(tests)} tests): {wall_s:.1f} s wall '
        f"(target <= {TARGET_S:.0f} s); load average before {load_before}, after {load_after}",
        f"  collection alone (a second child, --collect-only): {collect_s:.1f} s ({collected};"
        " the deselected carry the slow marker)",
        f"  tests' own time: {tests_s:.1f} s, of which fixtures' setup {setup_s:.1f} s",
        "",
        "each test's call charged to the mechanism that took over half of it:",
        f"  {'kind':<12} {'tests':>5} {'s':>6} {'share':>6}",
    ]
    for kind, times in sorted(by_kind.items(), key=lambda kv: -sum(kv[1])):
        lines.append(
            f"  {kind:<12} {len(times):>5} {sum(times):>6.1f} {sum(times) / tests_s:>6.0%}"
        )
    lines += [
        f"  {'setup':<12} {'':>5} {setup_s:>6.1f} {setup_s / tests_s:>6.0%}",
        "",
        "time inside each mechanism, over all tests and phases (setup included):",
        *(f"  {k:<12} {inside[k]:>6.1f} s" for k in KINDS),
        f"  ({launches} tests start a child process with subprocess)",
        f"  the garbage collector, over the whole run: {collector['s']:.1f} s in"
        f" {collector['runs']} collections, {collector['full_s']:.1f} s of it in full ones",
        f"  envelope checks outside flights: {calls.get('envelope asked', 0)} asked,"
        f" {calls.get('envelope', 0)} run (a repeat is answered by tests/conftest.py's cache)",
        "",
        "slowest tests (setup + call + teardown):",
    ]
    phases = ("phase setup", "phase call", "phase teardown")
    slowest = sorted(tests, key=lambda t: -sum(t.get(p, 0.0) for p in phases))[:15]
    for t in slowest:
        lines.append(f"  {sum(t.get(p, 0.0) for p in phases):5.2f} s  {classify(t):<11} {t['id']}")
    by_file: dict[str, float] = defaultdict(float)
    count: dict[str, int] = defaultdict(int)
    for t in tests:
        name = t["id"].split("::")[0]
        by_file[name] += sum(t.get(p, 0.0) for p in phases)
        count[name] += 1
    lines += ["", "slowest test files (their tests' setup + call + teardown):"]
    for name, s in sorted(by_file.items(), key=lambda kv: -kv[1])[:10]:
        lines.append(f"  {s:5.1f} s  {count[name]:>3} tests  {name}")
    lines += ["", "slowest test modules to import and collect:"]
    for module, s in sorted(data["modules"].items(), key=lambda kv: -kv[1])[:8]:
        lines.append(f"  {s:5.2f} s  {module}")
    return lines


# what compiles the planner's numba kernels into their on-disk cache, before a timed run
WARM_UP = ["tests/test_planner_kernels.py", "tests/test_planner.py", "tests/test_verify.py"]


def _timed_suite(tree: Path, extra: list[str]) -> tuple[float, float, str]:
    """(wall s, CPU s of pytest and every process it waited for, pytest's tally) of one quiet
    run in ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}  # that tree's packages, not the install's
    before = os.times()
    t0 = time.perf_counter()
    done = subprocess.run([*PYTEST, *extra], cwd=tree, env=env, capture_output=True)
    wall_s = time.perf_counter() - t0
    after = os.times()
    if done.returncode not in (0, 1):  # 1: some tests failed, still a whole run to time
        sys.stderr.write(done.stdout.decode(errors="replace")[-3000:])
        raise SystemExit(f"bench.suite: the suite did not run in {tree} (exit {done.returncode})")
    cpu_s = (after.children_user - before.children_user) + (
        after.children_system - before.children_system
    )
    tally = done.stdout.decode(errors="replace").strip().splitlines()[-1].split(" in ")[0]
    return wall_s, cpu_s, tally.strip("= ")


def versus(rev: str, rounds: int, extra: list[str]) -> list[str]:
    """The suite here and at git revision ``rev`` (a temporary worktree), round robin, so that
    the machine's load touches both alike: the ratios are the figures that matter."""
    import statistics

    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "rev"
        subprocess.run(
            ["git", "-C", str(root), "worktree", "add", "--detach", "-q", str(other), rev],
            check=True,
        )
        try:
            trees = {"here": root, rev: other}
            for tree in trees.values():  # compile caches written, not timed
                subprocess.run([*PYTEST, *WARM_UP], cwd=tree, capture_output=True,
                               env={**os.environ, "PYTHONPATH": str(tree)})  # fmt: skip
            times: dict[str, list[tuple[float, float, str]]] = {name: [] for name in trees}
            load_before = _load()
            for _ in range(rounds):
                for name, tree in trees.items():
                    times[name].append(_timed_suite(tree, extra))
            load_after = _load()
        finally:
            subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(other)])

    def median(name: str, k: int) -> float:
        return statistics.median(t[k] for t in times[name])

    lines = [
        f'pytest -m "not slow" here and at {rev}, {rounds} round(s) round robin (medians); '
        f"load average before {load_before}, after {load_after}",
        f"  {'':<12} {'wall s':>7} {'CPU s':>7}",
    ]
    for name in trees:
        tally = times[name][-1][2]
        lines.append(f"  {name:<12} {median(name, 0):>7.1f} {median(name, 1):>7.1f}  {tally}")
    lines.append(
        f"  here / {rev}: wall {median('here', 0) / median(rev, 0):.2f}x, "
        f"CPU {median('here', 1) / median(rev, 1):.2f}x"
    )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    parser.add_argument("--vs", metavar="REV", help="also time the suite at this git revision")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of --vs (default 1)")
    parser.add_argument("pytest_args", nargs="*", help="passed to pytest (after --)")
    args = parser.parse_args()
    from bench._common import emit

    lines = run(args.pytest_args)
    if args.vs:
        lines += ["", *versus(args.vs, args.rounds, args.pytest_args)]
    emit(lines, args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
