"""TOML values into the typed fields of :mod:`scenarios.model`'s dataclasses: a section's
allowed keys are its dataclass's fields, their types the annotations, their defaults the
field defaults; every problem one ``FILE[:LINE]: FIELD: what is wrong`` line."""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .model import (
    FieldError,
    Infrastructure,
    NoFlyZone,
)

MAX_NUMBER = 1e9  # the magnitude of any real number in a scenario (the Earth is 4e7 m around)
MAX_INTEGER = 2**63 - 1  # TOML's integers are 64-bit; tomllib reads any length
MAX_LIST_ITEMS = 10_000  # a list in a scenario longer than this is a mistake


class Source:
    """Where a scenario came from: a label for messages, a folder for its GeoJSON files (which
    must lie inside it unless ``allow_outside``), and the TOML text (to point at the line of a
    bad key)."""

    def __init__(
        self, label: str, base_dir: Path | None, text: str | None, allow_outside: bool = False
    ) -> None:
        self.label = label
        self.base_dir = base_dir
        self.text = text
        self.allow_outside = allow_outside

    def error(self, field_path: str, message: str) -> ScenarioError:
        message = " ".join(message.split())  # one line, whatever a library's text holds
        line = _toml_line(self.text, field_path) if self.text else None
        where = f"{self.label}:{line}" if line else self.label
        return ScenarioError(f"{where}: {field_path}: {message}")


def _toml_line(text: str, field_path: str) -> int | None:
    """1-based line of ``section[i].key`` in TOML ``text``, if it can be found by eye."""
    m = re.fullmatch(r"(?:(\w+)(?:\[(\d+)\])?\.)?(\w+)(?:\..*)?", field_path)
    if not m:
        return None
    section, index, key = m.group(1), int(m.group(2) or 0), m.group(3)
    current, seen = None, {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        header = re.fullmatch(r"\[\[?\s*([A-Za-z_][\w.]*)\s*\]\]?\s*(#.*)?", line)
        if header:
            current = header.group(1)
            seen[current] = seen.get(current, -1) + 1
            continue
        if re.match(rf"{re.escape(key)}\s*=", line):
            if section is None and current is None:
                return lineno
            if current == section and seen.get(section, 0) == index:
                return lineno
    return None


def to_float(value: Any, field_path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FieldError(field_path, f"must be a number, got {show(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise FieldError(field_path, f"number out of range: {value}") from None
    if not math.isfinite(result):
        raise FieldError(field_path, f"must be a finite number, got {value}")
    if abs(result) > MAX_NUMBER:
        raise FieldError(field_path, f"number out of range: {value:g} (at most {MAX_NUMBER:g})")
    return result


def to_int(value: Any, field_path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise FieldError(field_path, f"must be an integer, got {show(value)}")
    if abs(value) > MAX_INTEGER:
        raise FieldError(field_path, f"integer out of range: {value:.3g} (at most 2**63 - 1)")
    return value


def to_str(value: Any, field_path: str) -> str:
    if not isinstance(value, str):
        raise FieldError(field_path, f"must be a string, got {show(value)}")
    return value


def to_enum(enum: type[Enum], value: Any, field_path: str) -> Enum:
    choices = ", ".join(f'"{m.value}"' for m in enum)
    if not isinstance(value, str):
        raise FieldError(field_path, f"must be one of {choices}, got {show(value)}")
    for member in enum:
        if member.value == value:
            return member
    raise FieldError(field_path, f"unknown value {value!r}; expected one of {choices}")


def show(value: Any) -> str:
    kind = type(value).__name__
    text = repr(value)
    return f"{kind} {text if len(text) <= 40 else text[:37] + '...'}"


def _list_converter(item: Any) -> Callable[[Any, str], tuple[Any, ...]]:
    """A TOML array -> a tuple of ``item`` values (a lone value is refused: say ``[0]``)."""
    convert, _ = _scalar_converter(item)

    def to_tuple(value: Any, field_path: str) -> tuple[Any, ...]:
        if not isinstance(value, list):
            raise FieldError(field_path, f"must be a list, got {show(value)}")
        if len(value) > MAX_LIST_ITEMS:
            raise FieldError(field_path, f"has {len(value)} items (at most {MAX_LIST_ITEMS})")
        return tuple(convert(v, field_path) for v in value)

    return to_tuple


def _scalar_converter(annotation: Any) -> tuple[Callable[[Any, str], Any], bool]:
    """(converter, optional) for a dataclass field annotation (scalars and tuples of them)."""
    optional = False
    if typing.get_origin(annotation) is tuple:
        item, ellipsis = typing.get_args(annotation)
        assert ellipsis is Ellipsis, annotation  # only homogeneous tuples are fields
        return _list_converter(item), False
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        optional = len(args) < len(typing.get_args(annotation))
        annotation = args[0]
    if annotation is float:
        return to_float, optional
    if annotation is int:
        return to_int, optional
    if annotation is str:
        return to_str, optional
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        enum = annotation
        return (lambda v, f: to_enum(enum, v, f)), optional
    raise TypeError(f"no converter for {annotation!r}")  # a bug in model.py, not bad input


def as_table(data: Any, field_path: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise FieldError(field_path, f"must be a table, got {show(data)}")
    return data


def build(
    cls: type,
    table: dict[str, Any],
    section: str,
    src: Source,
    geometry: dict[str, Any] | None = None,
) -> Any:
    """Construct dataclass ``cls`` from a TOML table, geometry fields already converted."""
    geometry = geometry or {}
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    known = names | set(geometry) | GEOMETRY_ALIASES.get(cls, set())
    for key in table:
        if key not in known:
            raise src.error(
                f"{section}.{key}", f"unknown key (allowed: {', '.join(sorted(known))})"
            )
    kwargs: dict[str, Any] = dict(geometry)
    for f in dataclasses.fields(cls):
        if f.name in geometry:
            continue
        if f.name not in table:
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            if required:
                raise src.error(f"{section}.{f.name}", "is required")
            continue
        convert, _ = _scalar_converter(hints[f.name])
        try:
            kwargs[f.name] = convert(table[f.name], f.name)
        except FieldError as e:
            raise src.error(f"{section}.{e.field}", e.reason) from None
    try:
        return cls(**kwargs)
    except FieldError as e:
        raise src.error(f"{section}.{e.field}", e.reason) from None


# keys of a section that are not dataclass fields but alternative spellings of geometry
GEOMETRY_ALIASES: dict[type, set[str]] = {
    Infrastructure: {"file"},
    NoFlyZone: {"file"},
}
