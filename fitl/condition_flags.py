"""The command-line flags that set flight conditions: one value for ``run``/``fly``, lists for
``sweep``, where they replace fields of the scenario's ``[validation]`` table.

List syntax (``sweep``): a comma-separated list of values or ranges ``START:STOP[:STEP]``, the
stop included (``0:15:5`` is 0, 5, 10, 15; STEP defaults to 1). ``--wind SPEEDS@DIRECTIONS``
pairs two such lists, m/s and compass degrees the wind blows from: ``0,5,10,15@0:315:45`` is
4 speeds x 8 directions; ``10@270`` is one case. ``--turbulence none,light`` and
``--aircraft c172x,J3Cub`` are plain lists, ``--seeds 0:9`` a list of integers.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import TYPE_CHECKING

from scenarios.options import MAX_VALIDATION_CASES, MAX_WIND_MPS, Turbulence

from .errors import UsageError
from .wind import parse_int

if TYPE_CHECKING:  # the parser imports this module: no geometry until a command runs
    from scenarios.model import Scenario

RANGE_DECIMALS = 9  # 0:1:0.1 gives 0.3, not 0.30000000000000004


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{what}: expected a finite number, got {text!r}")
    return value


def parse_number_list(text: str, what: str = "list") -> tuple[float, ...]:
    """``0,5,10`` or ``0:315:45`` (stop included) or a mix: ``0,10:20:5``. Each value once, in
    the order written."""
    values: list[float] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            raise argparse.ArgumentTypeError(f"{what}: empty item in {text!r}")
        parts = item.split(":")
        if len(parts) == 1:
            values.append(_number(item, what))
            continue
        if len(parts) > 3:
            raise argparse.ArgumentTypeError(f"{what}: expected START:STOP[:STEP], got {item!r}")
        start, stop = _number(parts[0], what), _number(parts[1], what)
        step = _number(parts[2], what) if len(parts) == 3 else 1.0
        if step <= 0:
            raise argparse.ArgumentTypeError(f"{what}: the step must be > 0, got {item!r}")
        if stop < start:
            raise argparse.ArgumentTypeError(f"{what}: STOP is below START in {item!r}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if len(values) + count > MAX_VALIDATION_CASES:
            raise argparse.ArgumentTypeError(
                f"{what}: {item!r} has {count} values (at most {MAX_VALIDATION_CASES})"
            )
        values.extend(round(start + k * step, RANGE_DECIMALS) for k in range(count))
    return tuple(dict.fromkeys(values))


def parse_wind_grid(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``SPEEDS@DIRECTIONS``: (speeds in m/s, compass directions the wind blows from)."""
    speeds_text, sep, directions_text = text.partition("@")
    if not sep:
        raise argparse.ArgumentTypeError(
            f"expected SPEEDS@DIRECTIONS, e.g. 0,5,10@0:315:45 or 10@270, got {text!r}"
        )
    speeds = parse_number_list(speeds_text, "wind speeds")
    directions = parse_number_list(directions_text, "wind directions")
    for v in speeds:
        if not 0 <= v <= MAX_WIND_MPS:
            raise argparse.ArgumentTypeError(
                f"wind speeds: every speed must be in [0, {MAX_WIND_MPS:g}] m/s, got {v:g}"
            )
    for v in directions:
        if not 0 <= v <= 360:
            raise argparse.ArgumentTypeError(
                f"wind directions: every direction must be in [0, 360] degrees, got {v:g}"
            )
    return speeds, directions


def parse_seed_list(text: str) -> tuple[int, ...]:
    seeds = parse_number_list(text, "seeds")
    for v in seeds:
        if v < 0 or v != int(v):
            raise argparse.ArgumentTypeError(f"seeds: expected integers >= 0, got {v:g}")
    return tuple(int(v) for v in seeds)


def parse_turbulence(text: str) -> Turbulence:
    try:
        return Turbulence(text.strip())
    except ValueError:
        names = ", ".join(t.value for t in Turbulence)
        raise argparse.ArgumentTypeError(f"expected one of {names}, got {text!r}") from None


def parse_turbulence_list(text: str) -> tuple[Turbulence, ...]:
    return tuple(dict.fromkeys(parse_turbulence(item) for item in text.split(",")))


def parse_name_list(text: str) -> tuple[str, ...]:
    names = tuple(dict.fromkeys(item.strip() for item in text.split(",")))
    if not all(names):
        raise argparse.ArgumentTypeError(f"empty name in {text!r}")
    return names


def parse_samples(text: str) -> int:
    return parse_int(text, 0, MAX_VALIDATION_CASES)


def with_turbulence(scenario: Scenario, turbulence: Turbulence | None) -> Scenario:
    """``scenario`` flown in ``turbulence`` (None: as it is)."""
    if turbulence is None:
        return scenario
    return dataclasses.replace(
        scenario, sim=dataclasses.replace(scenario.sim, turbulence=turbulence)
    )


# the sweep's flags, the [validation] field each replaces
_VALIDATION_FLAGS = {
    "wind_mps": "--wind",
    "wind_from_deg": "--wind",
    "turbulence": "--turbulence",
    "seeds": "--seeds",
    "aircraft": "--aircraft",
    "samples": "--samples",
}


def override_validation(
    scenario: Scenario,
    *,
    wind: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
    turbulence: tuple[Turbulence, ...] | None = None,
    seeds: tuple[int, ...] | None = None,
    aircraft: tuple[str, ...] | None = None,
    samples: int | None = None,
) -> Scenario:
    """``scenario`` with the sweep's flags replacing its ``[validation]`` fields (None: the
    table's). ``aircraft`` lists every model to fly: the first becomes ``[aircraft] model``,
    the rest ``validation.aircraft``. Raises :class:`UsageError` naming the flag."""
    from scenarios.model import FieldError

    changes: dict[str, object] = {}
    if wind is not None:
        changes["wind_mps"], changes["wind_from_deg"] = wind
    if turbulence is not None:
        changes["turbulence"] = turbulence
    if seeds is not None:
        changes["seeds"] = seeds
    if samples is not None:
        changes["samples"] = samples
    model = scenario.aircraft
    if aircraft is not None:
        model = dataclasses.replace(scenario.aircraft, model=aircraft[0])
        changes["aircraft"] = aircraft[1:]
    try:
        validation = dataclasses.replace(scenario.validation, **changes)
    except FieldError as e:
        flag = _VALIDATION_FLAGS.get(e.field, e.field)
        raise UsageError(f"{flag}: {e.reason}") from None
    return dataclasses.replace(scenario, aircraft=model, validation=validation)
