"""One topic of a read log as numpy columns: what the checks take (no pandas on their path).

A :class:`Columns` holds a topic's messages in log-time order: the log time of each (s) and
one array per field, typed as SPEC.md "Flight log" has it (float with NaN for null, ``station``
and ``/events`` texts as object arrays of ``str``/None, ``/events`` ``level`` as int).
:mod:`logs.frames` turns one into the pandas frame ``FlightLog.frames`` gives.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import schemas

Floats = NDArray[np.float64]

EVENT_FIELDS = ("level", "message", "name")
# the columns every topic's table has, even when the log has none of its messages
_SPEC_FIELDS = {
    schemas.STATE.name: schemas.STATE_FIELDS,
    schemas.LINK.name: schemas.LINK_FIELDS,
    schemas.FIX.name: schemas.FIX_FIELDS,
    schemas.EVENTS.name: EVENT_FIELDS,
}
_TEXT_FIELDS = frozenset({"station", "message", "name"})


@dataclass(frozen=True)
class Columns:
    """A topic's messages: ``log_time_s`` (s, non-decreasing) and ``fields`` (name -> array of
    the same length). ``records``: the messages as decoded JSON objects when they were read
    one by one (the frame is made from them, extra fields and all); None otherwise."""

    log_time_s: Floats
    fields: Mapping[str, np.ndarray]
    records: tuple[dict[str, Any], ...] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.log_time_s)
        for name, values in self.fields.items():
            if len(values) != n:
                raise ValueError(f"Columns: {name} has {len(values)} values, not {n}")
        if self.records is not None and len(self.records) != n:
            raise ValueError(f"Columns: {len(self.records)} records for {n} log times")
        object.__setattr__(self, "fields", dict(self.fields))  # the caller's dict is not held

    def __len__(self) -> int:
        return len(self.log_time_s)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[name]

    def __contains__(self, name: object) -> bool:
        return name in self.fields

    def __iter__(self) -> Iterator[str]:
        return iter(self.fields)

    @staticmethod
    def empty(topic: str) -> Columns:
        """No messages, with ``topic``'s SPEC.md fields (none for a topic SPEC.md lacks)."""
        names = _SPEC_FIELDS.get(topic, ())
        return Columns(
            np.empty(0),
            {n: np.empty(0, dtype=_dtype(n)) for n in names},
        )


def _dtype(name: str) -> type:
    return object if name in _TEXT_FIELDS else int if name == "level" else float
