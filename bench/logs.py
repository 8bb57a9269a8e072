"""Flight-log cost: write, read, check and report a synthetic one-hour 10 Hz flight.

Run from the repository root: ``python -m bench.logs [-o bench/results/logs.txt]``. Targets:
``fitl check`` of a one-hour log, reading and checking, takes <= 1 s in all (issue 12); the
reader's pass over the records is compared with the ``mcap`` package's own StreamReader on the
same file (a ratio within the run); the writer's cost per logged sample (one /aircraft/fix,
/aircraft/state and /link message) is small against the JSBSim steps it logs, measured here in
the same run (c172x at the scenario's 120 Hz, so 12 steps per 10 Hz sample). Two parts of that
cost on their own: the MCAP writer's per message (the Foxglove SDK's, as logs.writer drives
it, against the ``mcap`` package's pure-Python Writer on the same payloads, a ratio within
the run), and the flight's own writing side (flightsim.logsession: projection, link budget,
buffer, three messages per sample) fed the samples in the flight loop's batches. The
machine is shared and noisy: each figure is the best of several repeats, and the comparison
is a ratio within one run.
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
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

# run as a script, sys.path[0] is bench/, where this very file would shadow the `logs` package
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import bare_simulator, best_time_s, emit  # noqa: E402
from flightsim.logsession import LogSession  # noqa: E402
from flightsim.loop import LOG_BATCH  # noqa: E402
from logs import (  # noqa: E402
    EventLevel,
    FlightLogWriter,
    check_log,
    fastdecode,
    mcapscan,
    read_log,
    schemas,
    write_report_html,
)
from logs import reader as log_reader  # noqa: E402
from logs.synthetic import SyntheticFlight, synthetic_flight, write_flight  # noqa: E402
from logs.writer import CHUNK_SIZE_BYTES  # noqa: E402
from scenarios import Scenario, bundled_scenarios, load_scenario  # noqa: E402

CHECK_TARGET_S = 1.0


def _stages(path: Path) -> tuple[Callable[[], object], Callable[[], object]]:
    """read_log's two stages on their own: the pass over the MCAP records (mcapscan: CRCs,
    summary, every message's time and payload), and the typed decoding of the per-sample
    topics (fastdecode: /aircraft/fix, /aircraft/state, /link) from payloads scanned before."""
    data = path.read_bytes()

    def scan() -> object:
        return mcapscan.scan(data, "bench", lambda topic: topic in log_reader._SPEC_TOPICS)

    topics = scan().topics  # type: ignore[attr-defined]
    per_sample = [(t, topics[t].payloads) for t in ("/aircraft/fix", "/aircraft/state", "/link")]

    def decode() -> object:
        return [fastdecode.columns(topic, payloads) for topic, payloads in per_sample]

    return scan, decode


def _mcap_stream(path: Path) -> int:
    """Every record through mcap's StreamReader with CRCs checked (what the reader did before)."""
    with open(path, "rb") as f:
        return sum(1 for _ in StreamReader(f, validate_crcs=True).records)


Payloads = list[tuple[str, int, bytes]]  # (topic, log time ns, data), in file order


def _payloads(path: Path) -> Payloads:
    with open(path, "rb") as f:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]


def _mcap_package(path: Path, payloads: Payloads) -> None:
    """``payloads`` through the ``mcap`` package's Writer, set up as logs.writer used it."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=CHUNK_SIZE_BYTES, compression=CompressionType.ZSTD,
                   enable_data_crcs=True)  # fmt: skip
        w.start(profile="", library="bench")
        channels = {}
        for topic in schemas.TOPICS:
            schema = w.register_schema(topic.schema, schemas.SCHEMA_ENCODING,
                                       schemas.schema_bytes(topic.schema))  # fmt: skip
            channels[topic.name] = w.register_channel(topic.name, schemas.MESSAGE_ENCODING, schema)
        sequence = dict.fromkeys(channels.values(), 0)
        for topic, t_ns, data in payloads:
            channel = channels[topic]
            w.add_message(channel, t_ns, data, t_ns, sequence[channel])
            sequence[channel] += 1
        w.finish()


def _foxglove_sdk(path: Path, payloads: Payloads) -> None:
    """``payloads`` through the Foxglove SDK's writer, as logs.writer drives it."""
    with FlightLogWriter(path) as w:
        for topic, t_ns, data in payloads:
            w._put(w._channels[topic], t_ns, data)


def _recorder_input(flight: SyntheticFlight) -> list[list[tuple[float, ...]]]:
    """The flight as the flight loop hands it to its log: flightsim.logsession.sample_row's
    rows (angles in radians), in batches of flightsim.loop.LOG_BATCH."""
    n = len(flight)
    speed = np.hypot(np.gradient(flight.x_m), np.gradient(flight.y_m)) * flight.rate_hz
    rows = np.column_stack([
        flight.t_s, np.radians(flight.lat_deg), np.radians(flight.lon_deg), flight.alt_m,
        speed, speed, np.zeros(n), np.zeros(n), np.radians(flight.heading_deg),
        np.full(n, 0.6), np.zeros(n),
    ]).tolist()  # fmt: skip
    return [[tuple(r) for r in rows[i : i + LOG_BATCH]] for i in range(0, n, LOG_BATCH)]


def _record(path: Path, scenario: Scenario, flight: SyntheticFlight, batches: list) -> None:
    # the route 3 m north of the path flown: a cross-track as a real flight's (on the path
    # itself it would be ~1e-12 m, which json writes as an exponent: the dict path)
    session = LogSession(path, scenario, flight.route_m + np.array([0.0, 3.0]))
    session.open()
    for batch in batches:
        session.write(list(batch), [])  # a list of its own, as the loop's: write empties it
    session.finish(float(flight.t_s[-1]), EventLevel.INFO, "bench")


def run(duration_s: float, repeats: int) -> list[str]:
    scenario = load_scenario(bundled_scenarios()["powerline"])
    flight = synthetic_flight(scenario, rate_hz=10.0, duration_s=duration_s)
    n = len(flight)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight.mcap"
        write_s = best_time_s(lambda: write_flight(path, scenario, flight), repeats)
        size_mb = path.stat().st_size / 1e6
        read_s = best_time_s(lambda: read_log(path), repeats)
        scan, decode = _stages(path)
        scan_s, decode_s = best_time_s(scan, repeats), best_time_s(decode, repeats)
        stream_s = best_time_s(lambda: _mcap_stream(path), repeats)
        log = read_log(path)
        check_s = best_time_s(lambda: check_log(log), repeats)
        report = check_log(log)
        html = Path(tmp) / "report.html"
        report_s = best_time_s(lambda: write_report_html(log, report, html), max(1, repeats // 2))
        html_mb = html.stat().st_size / 1e6
        payloads = _payloads(path)
        other = Path(tmp) / "other.mcap"
        mcap_s = best_time_s(lambda: _mcap_package(other, payloads), repeats)
        sdk_s = best_time_s(lambda: _foxglove_sdk(other, payloads), repeats)
        batches = _recorder_input(flight)
        record_s = best_time_s(lambda: _record(other, scenario, flight, batches), repeats)

    rate_hz = scenario.sim.rate_hz
    steps_per_sample = rate_hz / scenario.sim.log_rate_hz
    steps = 2400
    sim = bare_simulator(scenario)
    step_s = best_time_s(lambda: sim.run(steps), repeats) / steps
    per_sample_s = write_s / n
    return [
        f"# bench/logs.py  python {platform.python_version()}  numpy {np.__version__}"
        f"  {platform.machine()}  {os.cpu_count()} cpus (shared; best of {repeats})",
        f"# synthetic flight on powerline: {duration_s:g} s at 10 Hz = {n} samples"
        " (3 messages each: /aircraft/fix, /aircraft/state, /link), zstd chunks",
        f"write      {write_s:7.3f} s  {per_sample_s * 1e6:6.1f} us/sample"
        f"  {per_sample_s / 3 * 1e6:5.1f} us/message  file {size_mb:.1f} MB",
        f"  the MCAP writer alone, the same {len(payloads)} messages: Foxglove SDK (as"
        f" logs.writer drives it) {sdk_s / len(payloads) * 1e6:.2f} us/message, the mcap"
        f" package's Writer {mcap_s / len(payloads) * 1e6:.2f} us/message:"
        f" {mcap_s / sdk_s:.1f}x",
        f"  the flight's writing side (flightsim.logsession, batches of {LOG_BATCH}):"
        f" {record_s:.3f} s, {record_s / n * 1e6:.1f} us/sample",
        f"read       {read_s:7.3f} s  (read_log: MCAP -> frames)",
        f"  of which {scan_s:7.3f} s ({scan_s / read_s * 100:.0f}%) the pass over the records"
        " (CRCs, summary, chunk indexes)",
        f"       and {decode_s:7.3f} s ({decode_s / read_s * 100:.0f}%) decoding /aircraft/fix,"
        " /aircraft/state, /link into typed columns",
        f"read + check {read_s + check_s:5.3f} s  target <= {CHECK_TARGET_S:g} s"
        f"  {'ok' if read_s + check_s <= CHECK_TARGET_S else 'ABOVE TARGET'}"
        f"  ({read_s / (read_s + check_s) * 100:.0f}% reading; {(read_s + check_s) / step_s:,.0f}"
        " JSBSim steps of this run, a machine-independent measure)",
        f"  mcap's StreamReader over the same records: {stream_s:.3f} s, the pass above is"
        f" {stream_s / scan_s:.1f}x faster",
        f"check      {check_s:7.3f} s  (check_log: every check, the link and buffer recomputed)",
        f"report     {report_s:7.3f} s  page {html_mb:.1f} MB (plotly.js inlined)",
        f"jsbsim     {step_s * 1e6:6.1f} us/step (c172x, {rate_hz:g} Hz);"
        f" {steps_per_sample:g} steps per logged sample = {step_s * steps_per_sample * 1e6:.0f} us",
        f"write overhead per logged sample: {per_sample_s / step_s:.2f} JSBSim steps,"
        f" {per_sample_s / (step_s * steps_per_sample) * 100:.0f}% of the simulation it logs;"
        f" the flight's writing side {record_s / n / step_s:.2f} steps,"
        f" {record_s / n / (step_s * steps_per_sample) * 100:.0f}%",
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
