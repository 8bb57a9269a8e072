"""``fitl convert``: a PX4 ULog, MAVLink tlog or ArduPilot DataFlash log written as an MCAP
(SPEC.md "Command line"; docs/realflight.md). ``fitl check``/``report`` of one is
``fitl.commands``' (a log like any other, with ``--scenario``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .errors import UsageError
from .exits import EXIT_OK
from .outputs import output_file, refuse_inputs
from .terminal import say


def cmd_convert(args: argparse.Namespace) -> int:
    from logs.convert import write_converted
    from logs.logformat import LogFormat, sniff_format
    from logs.realflight import read_autopilot_log

    flight = Path(args.flight)
    if not flight.is_file():
        raise UsageError(f"{flight}: file not found")
    found = sniff_format(flight)
    if found is LogFormat.MCAP:
        raise UsageError(f"{flight}: already an MCAP log: nothing to convert")
    out = output_file(args.output, flight.with_suffix(".mcap"))
    refuse_inputs([out], {"flight log": flight}, given=args.output is not None)
    log = read_autopilot_log(flight)  # LogError: not a log fitl reads (exit 2)
    counts = write_converted(log, out)
    what = ", ".join(f"{n} {topic}" for topic, n in counts.items())
    damaged = f"; damage carried over: {len(log.damage)}" if log.damage else ""
    say(f"converted: {out} ({log.format.value}, positions from {log.source}: {what}{damaged})")
    return EXIT_OK
