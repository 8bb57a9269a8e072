"""Does every plan end, and does a signal stop one at once? The planner's budget and stop.

1. ``fitl plan`` on a 4 km corridor on whose constrained-theta lattice an independent review's
   search found no route in 10 minutes (before the budget): exit code, wall time, peak RSS,
   its last line; its wall time against the powerline's plan in the same run.
2. A signal 4 s after ``fitl plan`` (and ``fitl run``) starts, inside the search (imports and
   the world take ~2 s; the searches picked run for 5 s to minutes): exit code and the time
   from the signal to the process's end, per signal. (A* and Theta* searches last a second
   or less here; tests/test_planner_interrupt.py stops them in a loop of searches.)
3. The share of its move budget each bundled scenario's plan spends (in-process ``plan``),
   per algorithm: how far from giving up a real corridor is.

    python bench/plan_stop.py [--out bench/results/plan_stop.txt] [--skip-bruteforce]

Wall times are on a shared machine; compare ratios within one run.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[0] = str(REPO)  # run as a script, bench/ would come first

from scenarios import Algorithm, load_scenario, resolve_scenario  # noqa: E402

# An independent review's lb3.toml: 200 m legs and 30 deg turns must weave round a 1.1 km
# coverage hole (d_zero 0.96 km) inside the 240 m bands of a 4 km corridor.
from tests.test_planner_budget import LB3 as NO_ROUTE_CORRIDOR  # noqa: E402

BUNDLED = ("powerline", "pipeline", "rail", "holes")
SIGNAL_AFTER_S = 4.0


def budget_shares(algorithms: list[Algorithm]) -> list[str]:
    from planner import plan  # after the commands ran: a child's peak RSS counts its parent's

    lines = ["scenario algorithm status expansions(last search) moves(all) budget share"]
    for name in BUNDLED:
        s = load_scenario(resolve_scenario(name))
        for algo in algorithms:
            r = plan(s, algo)
            lines.append(
                f"{name} {algo.value} {r.status.value} {r.expansions} {r.moves / 1e6:.2f}M"
                f" {r.budget_moves / 1e6:.0f}M {r.moves / r.budget_moves:.2%}"
                f" ({r.plan_time_s:.1f} s)"
            )
            print(lines[-1], flush=True)
    return lines


def fitl(args: list[str], cwd: Path) -> subprocess.Popen[str]:
    """A fitl command, stdout and stderr in one pipe."""
    return subprocess.Popen(
        [sys.executable, "-m", "fitl.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_rusage(child: subprocess.Popen[str]) -> tuple[int, float]:
    """(exit code, peak RSS MB) of a child, reaped here. Linux keeps the high-water mark across
    fork and exec, so the parent must be smaller than its children: the commands run first."""
    _, status, usage = os.wait4(child.pid, 0)
    child.returncode = os.waitstatus_to_exitcode(status)
    return child.returncode, usage.ru_maxrss / 1024


def gave_up_run(work: Path) -> list[str]:
    lines = []
    walls = {}
    for where in ("powerline", "lb3.toml"):
        t0 = time.perf_counter()
        child = fitl(["plan", where, "-o", str(work / "r.geojson")], work)
        assert child.stdout is not None
        err = child.stdout.read()
        code, rss_mb = wait_rusage(child)
        walls[where] = time.perf_counter() - t0
        last = err.strip().splitlines()[-1]
        lines.append(f"fitl plan {where}: exit {code}, {walls[where]:.1f} s, {rss_mb:.0f} MB")
        lines.append(f"  {last}")
        print("\n".join(lines[-2:]), flush=True)
    lines.append(
        "no-route corridor / powerline plan wall time:"
        f" {walls['lb3.toml'] / walls['powerline']:.1f}"
    )
    return lines


def stop_latencies(work: Path) -> list[str]:
    lines = ["command algorithm scenario signal exit seconds-from-signal-to-end"]
    cases = [
        ("plan", "constrained-theta", "lb3.toml", signal.SIGINT),
        ("plan", "constrained-theta", "lb3.toml", signal.SIGTERM),
        ("plan", "constrained-theta", "lb3.toml", signal.SIGHUP),
        ("plan", "bruteforce", "powerline", signal.SIGINT),
        ("plan", "bruteforce", "powerline", signal.SIGTERM),
        ("run", "constrained-theta", "lb3.toml", signal.SIGTERM),
        ("run", "constrained-theta", "lb3.toml", signal.SIGINT),
    ]
    for command, algo, where, signum in cases:
        out = ["-o", str(work / ("r.geojson" if command == "plan" else "runs"))]
        pick = ["--algorithm", algo] if command == "plan" else []  # run: the scenario's
        child = fitl([command, where, *pick, *out], work)
        assert child.stdout is not None
        time.sleep(SIGNAL_AFTER_S)
        running = child.poll() is None
        sent = time.perf_counter()
        child.send_signal(signum)
        rest = child.stdout.read()
        code, _ = wait_rusage(child)
        latency = time.perf_counter() - sent
        last = rest.strip().splitlines()[-1] if rest.strip() else ""
        lines.append(
            f"fitl {command} {algo} {where} {signal.Signals(signum).name} exit {code}"
            f" {latency:.2f} s{'' if running else ' (had ended before the signal)'}: {last}"
        )
        print(lines[-1], flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results/plan_stop.txt"))
    ap.add_argument("--skip-bruteforce", action="store_true", help="minutes on rail alone")
    args = ap.parse_args()
    algorithms = [Algorithm.CONSTRAINED_THETA, Algorithm.THETA, Algorithm.ASTAR]
    if not args.skip_bruteforce:
        algorithms.append(Algorithm.BRUTEFORCE)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "lb3.toml").write_text(NO_ROUTE_CORRIDOR)
        lines = ["# a corridor with no route found on the lattice"]
        lines += gave_up_run(work)
        lines += ["", f"# a signal {SIGNAL_AFTER_S:g} s into the command"]
        lines += stop_latencies(work)
        lines += ["", "# the plan's move budget spent by the bundled scenarios"]
        lines += budget_shares(algorithms)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
