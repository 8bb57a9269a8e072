"""Flight-log cost: write, read, check and report a synthetic one-hour 10 Hz flight.

Run from the repository root: ``python -m bench.logs [-o bench/results/logs.txt]``. Targets
(issue 5): checking takes <= 1 s; the writer's cost per logged sample (one /aircraft/fix,
/aircraft/state and /link message) is small against the JSBSim steps it logs, measured here in
the same run (c172x at the scenario's 120 Hz, so 12 steps per 10 Hz sample). The machine is
shared and noisy: each figure is the best of several repeats, and the comparison is a ratio
within one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

# run as a script, sys.path[0] is bench/, where this very file would shadow the `logs` package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import bare_simulator, best_time_s, emit  # noqa: E402
from logs import check_log, read_log, write_report_html  # noqa: E402
from logs import reader as log_reader  # noqa: E402
from logs.synthetic import synthetic_flight, write_flight  # noqa: E402
from scenarios import bundled_scenarios, load_scenario  # noqa: E402

CHECK_TARGET_S = 1.0


def _validation(path: Path) -> Callable[[], object]:
    """What read_log spends on refusing a broken log, on its own: the required-field and type
    checks of the two per-sample topics, over messages decoded beforehand."""
    scanned = log_reader.mcapscan.scan(path.read_bytes(), "bench", lambda topic: True)
    raw = log_reader._spec_topics("bench", scanned)
    frames = {
        topic: (raw[topic], pd.DataFrame.from_records([m[1] for m in raw[topic]]))
        for topic in ("/aircraft/state", "/link")
    }

    def validate() -> None:
        for topic, (msgs, frame) in frames.items():
            log_reader._require_fields("bench", topic, msgs)
            log_reader._require_types("bench", topic, frame)

    return validate


def run(duration_s: float, repeats: int) -> list[str]:
    scenario = load_scenario(bundled_scenarios()["powerline"])
    flight = synthetic_flight(scenario, rate_hz=10.0, duration_s=duration_s)
    n = len(flight)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight.mcap"
        write_s = best_time_s(lambda: write_flight(path, scenario, flight), repeats)
        size_mb = path.stat().st_size / 1e6
        read_s = best_time_s(lambda: read_log(path), repeats)
        validate_s = best_time_s(_validation(path), repeats)
        log = read_log(path)
        check_s = best_time_s(lambda: check_log(log), repeats)
        report = check_log(log)
        html = Path(tmp) / "report.html"
        report_s = best_time_s(lambda: write_report_html(log, report, html), max(1, repeats // 2))
        html_mb = html.stat().st_size / 1e6

    rate_hz = scenario.sim.rate_hz
    steps_per_sample = rate_hz / scenario.sim.log_rate_hz
    steps = 2400
    sim = bare_simulator(scenario)
    step_s = best_time_s(lambda: sim.run(steps), repeats) / steps
    per_sample_s = write_s / n
    ok = "ok" if check_s <= CHECK_TARGET_S else "ABOVE TARGET"
    return [
        f"# bench/logs.py  python {platform.python_version()}  numpy {np.__version__}"
        f"  {platform.machine()}  {os.cpu_count()} cpus (shared; best of {repeats})",
        f"# synthetic flight on powerline: {duration_s:g} s at 10 Hz = {n} samples"
        " (3 messages each: /aircraft/fix, /aircraft/state, /link), zstd chunks",
        f"write      {write_s:7.3f} s  {per_sample_s * 1e6:6.1f} us/sample"
        f"  {per_sample_s / 3 * 1e6:5.1f} us/message  file {size_mb:.1f} MB",
        f"read       {read_s:7.3f} s  (read_log: MCAP -> frames)",
        f"  of which {validate_s:7.3f} s ({validate_s / read_s * 100:.0f}%) checking the required"
        " fields and types of /aircraft/state and /link",
        f"check      {check_s:7.3f} s  target <= {CHECK_TARGET_S:g} s  {ok}",
        f"report     {report_s:7.3f} s  page {html_mb:.1f} MB (plotly.js inlined)",
        f"jsbsim     {step_s * 1e6:6.1f} us/step (c172x, {rate_hz:g} Hz);"
        f" {steps_per_sample:g} steps per logged sample = {step_s * steps_per_sample * 1e6:.0f} us",
        f"write overhead per logged sample: {per_sample_s / step_s:.2f} JSBSim steps,"
        f" {per_sample_s / (step_s * steps_per_sample) * 100:.0f}% of the simulation it logs",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-d", "--duration", type=float, default=3600.0, help="flight seconds")
    ap.add_argument("-r", "--repeats", type=int, default=3)
    args = ap.parse_args()
    emit(run(args.duration, args.repeats), args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
