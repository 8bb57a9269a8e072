"""Command-line values: wind as ``SPEED@FROM_DEG``, seeds."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from scenarios.options import MAX_WIND_MPS


@dataclass(frozen=True)
class Wind:
    speed_mps: float
    from_deg: float


def parse_wind(text: str) -> Wind:
    """``SPEED@FROM_DEG`` (m/s, compass degrees the wind blows from), e.g. ``10@270``."""
    speed, sep, direction = text.partition("@")
    try:
        if not sep:
            raise ValueError
        wind = Wind(float(speed), float(direction))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected SPEED@FROM_DEG in m/s and degrees, e.g. 10@270, got {text!r}"
        ) from None
    problem = wind_problem(wind)
    if problem:
        raise argparse.ArgumentTypeError(f"{problem}, got {text!r}")
    return wind


def wind_problem(wind: Wind) -> str:
    """What is wrong with ``wind`` ("" if nothing): its speed in [0, MAX_WIND_MPS] m/s, its
    direction a compass bearing in [0, 360] degrees."""
    if not (math.isfinite(wind.speed_mps) and 0 <= wind.speed_mps <= MAX_WIND_MPS):
        return f"speed must be between 0 and {MAX_WIND_MPS:g} m/s"
    if not 0 <= wind.from_deg <= 360:
        return "direction must be a compass bearing in [0, 360] degrees"
    return ""


def parse_int(text: str, low: int, high: int | None = None) -> int:
    """An integer in [low, high] (no upper bound when ``high`` is None)."""
    try:
        value = int(text)
        ok = value >= low and (high is None or value <= high)
    except ValueError:
        ok = False
    if not ok:
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise argparse.ArgumentTypeError(f"expected an integer {bound}, got {text!r}")
    return value


def parse_seed(text: str) -> int:
    return parse_int(text, 0)
