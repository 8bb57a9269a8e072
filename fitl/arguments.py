"""The public API's typed checks: an argument of the wrong type or value is a
:class:`fitl.UsageError` naming it (``wind: expected ...``), never a ValueError or TypeError
from deep inside a stage."""

from __future__ import annotations

import argparse
import numbers
import operator
import os
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

from .errors import UsageError
from .wind import Wind, parse_wind, wind_problem

E = TypeVar("E", bound=Enum)


def _kind(value: object) -> str:
    return type(value).__name__


def as_path(value: object, name: str, what: str = "a path (str or os.PathLike)") -> Path:
    """A file or folder path given as ``str`` or ``os.PathLike``; ``what`` is what the message
    says was expected."""
    if not isinstance(value, str | os.PathLike):
        raise UsageError(f"{name}: expected {what}, got {_kind(value)}")
    path = Path(value)
    if not str(value):
        raise UsageError(f"{name}: expected a path, got an empty string")
    return path


def as_output_file(value: object, name: str) -> Path:
    """A file to write: a path (:func:`as_path`) that is not a folder, in a folder that exists
    and may be written (the command line's ``-o FILE`` rule: nothing is created on the way)."""
    from .outputs import output_file

    path = as_path(value, name)
    return output_file(path, path, name)


def as_enum(value: object, enum: type[E], name: str) -> E:
    """A member of ``enum``, or its value (``"light"`` for ``Turbulence.LIGHT``)."""
    if isinstance(value, enum):
        return value
    try:
        return enum(value)
    except (ValueError, TypeError):
        names = ", ".join(str(m.value) for m in enum)
        raise UsageError(f"{name}: unknown {value!r}; one of: {names}") from None


def as_int(value: object, name: str, low: int, high: int | None = None) -> int:
    """An integer (not a bool, not a float) in [low, high]."""
    if isinstance(value, bool):  # an int to Python, never meant as one
        raise UsageError(f"{name}: expected an integer, got {value!r}")
    try:
        number = operator.index(value)  # int and numpy integers, never a float or a str
    except TypeError:
        raise UsageError(f"{name}: expected an integer, got {_kind(value)}") from None
    if number < low or (high is not None and number > high):
        bound = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise UsageError(f"{name}: expected an integer {bound}, got {number}")
    return number


def as_str(value: object, name: str) -> str:
    if not isinstance(value, str) or not value:
        raise UsageError(f"{name}: expected a non-empty string, got {value!r}")
    return value


def as_bool(value: object, name: str) -> bool:
    if not isinstance(value, bool):
        raise UsageError(f"{name}: expected True or False, got {value!r}")
    return value


def as_callable(value: object, name: str) -> Callable[..., Any]:
    if not callable(value):
        raise UsageError(f"{name}: expected a function, got {_kind(value)}")
    return value


def as_wind(value: object) -> tuple[float, float]:
    """``"SPEED@FROM_DEG"`` or ``(speed_mps, from_deg)`` -> (speed_mps, from_deg)."""
    if isinstance(value, str):
        try:
            wind = parse_wind(value)
        except argparse.ArgumentTypeError as e:
            raise UsageError(f"wind: {e}") from None
        return wind.speed_mps, wind.from_deg
    numbers_ok = isinstance(value, tuple | list) and len(value) == 2
    numbers_ok = numbers_ok and all(_is_number(v) for v in value)  # type: ignore[union-attr]
    if not numbers_ok:
        raise UsageError(f"wind: expected 'SPEED@FROM_DEG' or (speed_mps, from_deg), got {value!r}")
    wind = Wind(float(value[0]), float(value[1]))  # type: ignore[index]
    problem = wind_problem(wind)
    if problem:
        raise UsageError(f"wind: {problem}, got {value!r}")
    return wind.speed_mps, wind.from_deg


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)
