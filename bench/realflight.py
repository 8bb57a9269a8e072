"""Real flight logs: `fitl check` of a one-hour PX4 ULog at 50 Hz, and what its parts cost.

Run from the repository root: ``python -m bench.realflight [-o bench/results/realflight.txt]``.
Target: ``fitl check hour.ulg --scenario powerline`` of a one-hour ULog with
``vehicle_global_position`` and ``vehicle_attitude`` at 50 Hz and ``airspeed_validated`` at
10 Hz (396,000 messages, 12 MB), the whole process from start to verdict, in <= 2 s.

The log is the tests' own ULog writer's (tests/ulog_writer.py) of the synthetic flight of the
bundled powerline scenario, back and forth along its line for an hour. The honest limit is the
format's own reader: pyulog parsing the same file for the positions alone, which `fitl check`
must do in any case; the rest (the positions made a flight log, every check) is measured
against it, as a ratio in the same run. Beside it, the same hour converted by ``fitl convert``
and checked as an MCAP (fitl's own pass over the records, the JSON decoded by msgspec), as a
ratio to the check of the ULog in the same run. The machine is shared and noisy: each figure is the
best of several repeats, and the whole-process figure is given as wall and CPU time.
"""

from __future__ import annotations

import argparse
import gc
import io
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# run as a script, sys.path[0] is bench/, where this very file would shadow the `logs` package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import best_time_s, emit  # noqa: E402
from logs import check_log  # noqa: E402
from logs.realflight import flight_log_of  # noqa: E402
from logs.synthetic import synthetic_flight  # noqa: E402
from logs.ulog import POSITION_TOPICS, read_ulog  # noqa: E402
from scenarios import load_scenario, resolve_scenario  # noqa: E402
from tests import ulog_writer as ulw  # noqa: E402

DURATION_S = 3600.0
RATE_HZ = 50.0
TARGET_S = 2.0
REPEATS = 5


def write_hour(path: Path) -> int:
    """The one-hour ULog; its message count."""
    scenario = load_scenario(resolve_scenario("powerline"))
    f = synthetic_flight(scenario, rate_hz=RATE_HZ, duration_s=DURATION_S)
    us = np.round((f.t_s + 30.0) * 1e6).astype(np.int64)  # the first fix 30 s after boot
    n = len(us)
    q = ulw.quaternion(np.zeros(n), np.full(n, 2.0), f.heading_deg)
    slow = us[:: int(RATE_HZ / 10)] + 2000
    ulw.write_ulog(
        path,
        {
            ulw.GLOBAL_POSITION: (us, [f.lat_deg, f.lon_deg, f.alt_m]),
            ulw.ATTITUDE: (us + 1000, [q]),
            ulw.AIRSPEED: (slow, [np.full(len(slow), 39.0), np.full(len(slow), 40.0)]),
        },
    )
    return 2 * n + len(slow)


def whole_process(argv: list[str], repeats: int = REPEATS) -> tuple[float, float]:
    """(best wall s, its CPU s) of running ``argv`` to its end, ``repeats`` times after one."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    best = (float("inf"), float("inf"))
    for i in range(repeats + 1):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run(argv, env=env, capture_output=True, check=False)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if done.returncode not in (0, 1):
            raise SystemExit(f"{argv}: exit {done.returncode}: {done.stderr.decode()}")
        if i and wall < best[0]:
            best = (wall, cpu)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path, help="also write the results here")
    args = parser.parse_args()
    scenario = load_scenario(resolve_scenario("powerline"))
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.ulg"
        messages = write_hour(path)
        size_mb = path.stat().st_size / 1e6
        from pyulog import ULog

        raw = path.read_bytes()
        read = read_ulog(path, display=False)
        log = flight_log_of(read, scenario)
        report = check_log(log)
        # round robin: each repeat times every part once, so a burst of load falls on all
        parts = {
            "pyulog": lambda: ULog(io.BytesIO(raw), list(POSITION_TOPICS)),
            "read": lambda: read_ulog(path, display=False),
            "made": lambda: flight_log_of(read, scenario),
            "check": lambda: check_log(log),
        }
        best = dict.fromkeys(parts, float("inf"))
        for _ in range(REPEATS):
            for name, fn in parts.items():
                gc.collect()  # the last part's garbage is not this one's to free
                best[name] = min(best[name], best_time_s(fn, 1))
        pyulog_s, read_s, made_s, check_s = (best[k] for k in parts)
        command = [sys.executable, "-m", "fitl", "check", str(path), "--scenario", "powerline"]
        wall_s, cpu_s = whole_process(command)
        bare_s, bare_cpu_s = whole_process([sys.executable, "-c", "import numpy, shapely, pyproj"])
        mcap = Path(tmp) / "hour.mcap"
        fitl = [sys.executable, "-m", "fitl"]
        convert_s, convert_cpu_s = whole_process([*fitl, "convert", str(path), "-o", str(mcap)], 1)
        converted = [*fitl, "check", str(mcap), "--scenario", "powerline"]
        converted_s, converted_cpu_s = whole_process(converted)
    samples = len(read.time_ns)
    verdict = "OK" if report.ok else f"FAIL ({len(report.violations)} violations)"
    lines = [
        "# fitl check of a one-hour PX4 ULog at 50 Hz (bench/realflight.py)",
        f"machine: {platform.machine()}, {os.cpu_count()} cores,"
        f" Python {platform.python_version()}; load average {load_before:.1f} before,"
        f" {os.getloadavg()[0]:.1f} after",
        f"log: {messages} messages ({samples} positions, attitude at 50 Hz, airspeed at 10 Hz),"
        f" {size_mb:.1f} MB; verdict {verdict}",
        "",
        f"whole process, `fitl check hour.ulg --scenario powerline`: {wall_s:.2f} s wall"
        f" ({cpu_s:.2f} s CPU), best of {REPEATS}; target <= {TARGET_S:g} s:"
        f" {'PASS' if wall_s <= TARGET_S else 'FAIL'}",
        f"  beside it, a bare Python that imports numpy, shapely and pyproj: {bare_s:.2f} s wall"
        f" ({bare_cpu_s:.2f} s CPU)",
        f"in the process, best of {REPEATS} rounds of each part in turn:",
        f"  pyulog alone, the positions topic (the format's reader: the floor): {pyulog_s:.3f} s",
        f"  logs.ulog.read_ulog (pyulog, the fix filter, the cut test): {read_s:.3f} s"
        f" ({read_s / pyulog_s:.2f}x pyulog alone)",
        f"  positions to a flight log (frame, jumps, link budget, buffer): {made_s:.3f} s",
        f"  check_log (every check, chainage): {check_s:.3f} s",
        f"  read + flight log + check: {read_s + made_s + check_s:.3f} s"
        f" ({(read_s + made_s + check_s) / pyulog_s:.2f}x pyulog alone)",
        "the converted log (not targets):",
        f"  `fitl convert hour.ulg -o hour.mcap` (positions, attitude, airspeed), best of 1:"
        f" {convert_s:.2f} s wall ({convert_cpu_s:.2f} s CPU)",
        f"  `fitl check hour.mcap --scenario powerline`, best of {REPEATS}: {converted_s:.2f} s"
        f" wall ({converted_cpu_s:.2f} s CPU): {converted_s / wall_s:.2f}x the check of the ULog's"
        f" wall time, {converted_cpu_s / cpu_s:.2f}x its CPU time",
    ]
    emit(lines, args.output)


if __name__ == "__main__":
    main()
