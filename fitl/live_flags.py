"""``--live [HOST:]PORT`` and ``--realtime FACTOR`` of ``fly`` and ``run``: watch the flight in
Foxglove as it is flown (:mod:`flightsim.live`), paced against the wall clock
(:mod:`flightsim.pacing`)."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the parser imports this module: no stage until a command runs
    from flightsim.live import LiveAddress

MAX_REALTIME_FACTOR = 1e6


def parse_live(text: str) -> LiveAddress:
    from flightsim.live import LiveAddress

    try:
        return LiveAddress.parse(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def parse_realtime(text: str) -> float:
    """A factor > 0 (simulated seconds per wall second), or 0: as fast as it flies (inf)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= MAX_REALTIME_FACTOR:  # also NaN
        raise argparse.ArgumentTypeError(
            f"expected a factor from 0 (as fast as it flies) to {MAX_REALTIME_FACTOR:g},"
            f" got {text!r}"
        )
    return math.inf if value == 0.0 else value


def add_live_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--live", type=parse_live, metavar="[HOST:]PORT",
                   help="serve the flight live to Foxglove (ws://HOST:PORT; HOST 127.0.0.1"
                   " unless given, PORT 0: any free one) while it is flown")  # fmt: skip
    p.add_argument("--realtime", type=parse_realtime, metavar="FACTOR",
                   help="fly FACTOR simulated seconds per wall second (default 1 with --live,"
                   " as fast as it flies without; 0: as fast as it flies)")  # fmt: skip
