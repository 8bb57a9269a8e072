"""Start-up cost of the command line: what a user waits for before any work, and ``fitl check``
of a one-hour log in all.

Run from the repository root: ``python -m bench.startup [-o bench/results/startup.txt]``.
Targets (issue 12), each the median of N runs as the user's shell starts them, against
``python -c pass`` measured in the same rounds: ``fitl --help`` <= 0.3 s above it, a refusal of
bad input <= 0.5 s, ``fitl check`` of a 1 h log <= 1.0 s in all. The commands are timed round
robin (one run of each per round), so a change in the machine's load touches every figure
alike; the medians' differences from the baseline are the figures that matter.

Then where ``fitl check``'s time goes: each third-party package it imports, timed alone in a
fresh interpreter (median; pandas too, which it no longer imports: ``FlightLog.frames`` loads
it on first use), and the in-process read and check of the same log. The machine's load
average is recorded before and after: on a shared machine every figure grows with it, the
ratios to ``python -c pass`` much less.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# run as a script, sys.path[0] is bench/, where bench/logs.py would shadow the `logs` package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import best_time_s, emit  # noqa: E402

HELP_ABOVE_S = 0.3
REFUSAL_S = 0.5
CHECK_S = 1.0
# what `fitl check` imports beyond the standard library, each timed alone; and pandas, which
# it must not import (the checks read numpy columns)
CHECK_IMPORTS = ("numpy", "shapely", "pyproj", "msgspec", "mcap.records", "zstandard", "pandas")
HEAVY = ("numba", "plotly", "jsbsim", "pandas")  # what none of these commands may import


def _fitl() -> list[str]:
    beside = Path(sys.executable).with_name("fitl")  # the console script of this environment
    found = str(beside) if beside.exists() else shutil.which("fitl")
    return [found] if found else [sys.executable, "-m", "fitl"]


def _cpu_children_s() -> float:
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def _run_s(argv: list[str], expect: int) -> tuple[float, float]:
    """(wall, cpu) seconds of one run: cpu (user + system, the system's own accounting of the
    finished child) waits less on a busy machine's other processes than the wall clock."""
    cpu0, t0 = _cpu_children_s(), time.perf_counter()
    done = subprocess.run(argv, capture_output=True, timeout=120)
    elapsed, cpu = time.perf_counter() - t0, _cpu_children_s() - cpu0
    if done.returncode != expect:
        raise SystemExit(f"{argv}: exit {done.returncode}, expected {expect}: {done.stderr!r}")
    return elapsed, cpu


def _medians_s(
    commands: dict[str, tuple[list[str], int]], rounds: int
) -> dict[str, tuple[float, float]]:
    """Each command's median (wall, cpu) seconds over ``rounds`` round-robin runs."""
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
    for argv, expect in commands.values():  # warm-up: file caches, numba's on-disk cache
        _run_s(argv, expect)
    for _ in range(rounds):
        for name, (argv, expect) in commands.items():
            times[name].append(_run_s(argv, expect))
    return {
        name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
        for name, t in times.items()
    }


def _one_hour_log(path: Path) -> int:
    from logs.synthetic import synthetic_flight, write_flight
    from scenarios import bundled_scenarios, load_scenario

    scenario = load_scenario(bundled_scenarios()["powerline"])
    flight = synthetic_flight(scenario, rate_hz=10.0, duration_s=3600.0)
    write_flight(path, scenario, flight)
    return len(flight)


def _heavy_imported(argv: list[str]) -> list[str]:
    """Which of HEAVY the command imports (``python -X importtime``'s list of modules)."""
    probe = [sys.executable, "-X", "importtime", "-m", "fitl", *argv]
    err = subprocess.run(probe, capture_output=True, text=True, timeout=120).stderr
    names = {line.rsplit("|", 1)[-1].strip().split(".")[0] for line in err.splitlines()}
    return sorted(names & set(HEAVY))


def _verdict(value_s: float, target_s: float, what: str) -> str:
    ok = "ok" if value_s <= target_s else "ABOVE TARGET"
    return f"{what} {value_s:.3f} s, target <= {target_s:g} s: {ok}"


def run(rounds: int) -> list[str]:
    load_before = os.getloadavg()[0]
    fitl = _fitl()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "flight.mcap"
        samples = _one_hour_log(log)
        bad = Path(tmp) / "bad.toml"
        bad.write_text('name = "bad"\n[mission]\nstart = [0, 0]\n', encoding="utf-8")
        garbage = Path(tmp) / "garbage.mcap"
        garbage.write_bytes(b"not an MCAP file\n")
        commands = {
            "python -c pass": ([sys.executable, "-c", "pass"], 0),
            "fitl --help": ([*fitl, "--help"], 0),
            "fitl run BAD.toml": ([*fitl, "run", str(bad)], 2),
            "fitl check GARBAGE.mcap": ([*fitl, "check", str(garbage)], 2),
            "fitl check 1h.mcap": ([*fitl, "check", str(log)], 0),
        }
        timed = _medians_s(commands, rounds)
        medians = {name: wall for name, (wall, _) in timed.items()}
        heavy = {
            name: _heavy_imported(argv[len(fitl) :])
            for name, (argv, _) in commands.items()
            if name.startswith("fitl")
        }
        imports = {
            m: wall
            for m, (wall, _) in _medians_s(
                {m: ([sys.executable, "-c", f"import {m}"], 0) for m in CHECK_IMPORTS}, rounds
            ).items()
        }
        from logs import check_log, read_log

        read_s = best_time_s(lambda: read_log(log), 3)
        flight = read_log(log)
        check_s = best_time_s(lambda: check_log(flight), 3)

    base = medians["python -c pass"]
    refusal = max(medians["fitl run BAD.toml"], medians["fitl check GARBAGE.mcap"])
    verdicts = {
        "fitl --help": _verdict(medians["fitl --help"] - base, HELP_ABOVE_S, "above python"),
        "fitl run BAD.toml": _verdict(refusal, REFUSAL_S, "the slower refusal"),
        "fitl check 1h.mcap": _verdict(medians["fitl check 1h.mcap"], CHECK_S, "in all"),
    }
    lines = [
        f"# bench/startup.py  python {platform.python_version()}  {platform.machine()}"
        f"  {os.cpu_count()} cpus (shared; load average {load_before:.1f} before,"
        f" {os.getloadavg()[0]:.1f} after); median of {rounds} rounds",
        f"# 1h.mcap: a synthetic one-hour 10 Hz flight on powerline ({samples} samples)",
        "# median wall seconds, above python -c pass, and its ratio; median cpu seconds"
        " (user + system of the child)",
        f"{'command':<26}{'median':>8}  {'above python':>12}  {'x python':>8}  {'cpu':>7}  verdict",
    ]
    for name, median in medians.items():
        row = (
            f"{name:<26}{median:7.3f}s  {median - base:+11.3f}s  {median / base:7.1f}x"
            f"  {timed[name][1]:6.3f}s  {verdicts.get(name, '')}"
        )
        lines.append(row.rstrip())
    found = "; ".join(f"{name}: {', '.join(mods) or 'none'}" for name, mods in heavy.items())
    lines += [
        f"# {', '.join(HEAVY)} imported by each command (none wanted): {found}",
        "# what `fitl check` imports, each alone in a fresh python, median above python -c pass"
        " (they overlap: numpy is inside shapely and pandas)",
    ]
    lines += [f"import {module:<22}{median - base:+7.3f}s" for module, median in imports.items()]
    lines.append(f"in process: read_log {read_s:.3f} s, check_log {check_s:.3f} s (best of 3)")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-n", "--rounds", type=int, default=10)
    args = ap.parse_args()
    emit(run(args.rounds), args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
