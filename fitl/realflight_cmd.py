"""Real flight logs on the command line: ``fitl check``/``report`` of a ULog, tlog or DataFlash
log (``--scenario`` required: such a log carries no scenario), and ``fitl convert``, which
writes one as an MCAP (SPEC.md "Command line")."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import UsageError
from .exits import EXIT_OK
from .outputs import output_file, refuse_inputs
from .terminal import say

if TYPE_CHECKING:
    from logs import FlightLog
    from logs.autopilot import LogFormat


def real_flight_arg(args: argparse.Namespace, found: LogFormat) -> FlightLog:
    """The log of ``args.flight``, a real flight in the format ``found``, checked against
    ``--scenario``; what was read is said on stderr."""
    from logs.realflight import load_real_flight

    from .commands import _load

    if args.fix_topic is not None:
        raise UsageError(f"{args.flight}: --fix-topic is for MCAP logs; this is {found.value}")
    if args.scenario is None:
        raise UsageError(
            f"{args.flight}: a {found.value} log has no scenario: give the one to check it"
            " against with --scenario SCENARIO"
        )
    scenario, _ = _load(args.scenario, args)
    loaded = load_real_flight(args.flight, scenario)
    for note in loaded.notes:
        print(f"fitl {args.command}: {note}", file=sys.stderr)
    return loaded.log


def cmd_convert(args: argparse.Namespace) -> int:
    from logs.autopilot import LogFormat, read_autopilot_log, sniff_format
    from logs.convert import write_converted

    flight = Path(args.flight)
    if not flight.is_file():
        raise UsageError(f"{flight}: not found")
    found = sniff_format(flight)
    if found is LogFormat.MCAP:
        raise UsageError(f"{flight}: already an MCAP log: nothing to convert")
    out = output_file(args.output, flight.with_suffix(".mcap"))
    refuse_inputs([out], {"flight log": flight})
    log = read_autopilot_log(flight)  # LogError: not a log fitl reads (exit 2)
    counts = write_converted(log, out)
    what = ", ".join(f"{n} {topic}" for topic, n in counts.items())
    damaged = f"; damage carried over: {len(log.damage)}" if log.damage else ""
    say(f"converted: {out} ({log.format.value}, positions from {log.source}: {what}{damaged})")
    return EXIT_OK
