"""Read a flight log (any MCAP written to SPEC.md "Flight log") into numpy columns per topic.

Liberal in what it reads, because the checker must work on logs fitl did not write: zstd,
lz4 or uncompressed chunks (or none), ints where floats are expected, extra fields, extra
topics, missing optional topics, messages out of time order. :mod:`logs.mcapscan` reads the
file in one pass over its records, not through the summary section, so a damaged file (cut
short by a crash, a flipped bit) yields every message that could be read, with the damage
listed: the checker makes each one an ``evidence`` finding. What is not an MCAP flight log at
all (no MCAP magic, no ``/scenario``, a scenario that does not validate, no
``/aircraft/state``) is a :class:`LogError`, and so is a message of ``/aircraft/state`` or
``/link`` without every field of the "Flight log" table, or with something other than a number
where a number belongs: checking it would be a guess.

The checks take the columns (:class:`~logs.columns.Columns`); ``FlightLog.frames`` makes the
pandas frames of the same columns on first use, so a check never imports pandas.
"""

from __future__ import annotations

import json
import mmap
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from scenarios import Scenario, ScenarioError, parse_scenario

from . import fastdecode, mcapscan, schemas
from .columns import EVENT_FIELDS, Columns
from .errors import LogError, at_text
from .logfile import open_mcap
from .mcapscan import Damage
from .schemas import REQUIRED_FIELDS

if TYPE_CHECKING:
    import pandas as pd

_SPEC_TOPICS = {topic.name: topic.schema for topic in schemas.TOPICS}
# the topics that must cover the whole flight (SPEC.md "Check report": evidence)
EVIDENCE_TOPICS = (schemas.FIX.name, schemas.STATE.name, schemas.LINK.name)
_INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class FlightLog:
    """One flight log, read.

    ``scenario``: the logged ``/scenario`` dict, as written. ``scenario_model``: the same,
    parsed and validated. ``tables``: topic -> :class:`~logs.columns.Columns` (log time in
    seconds, one array per field as SPEC.md names them); :meth:`table` gives one, and
    ``frames`` the same as pandas DataFrames indexed by log time (``log_time_s``). ``route``:
    the ``/route`` GeoJSON FeatureCollection, or None. ``truncated``: the file ended before its
    footer (a crash), or a record was unreadable; everything before that point is here.
    ``own_scenario``: the log's own ``/scenario``, parsed, when ``scenario_model`` is another
    the user gave (``fitl check --scenario``), else None: ``/aircraft/state`` positions are in
    its local frame, and the logged ``/link`` was computed for it.
    """

    path: Path
    scenario: dict[str, Any]
    scenario_model: Scenario
    tables: Mapping[str, Columns]
    route: dict[str, Any] | None = None
    truncated: bool = False
    skipped_topics: tuple[str, ...] = field(default=())
    damage: tuple[Damage, ...] = ()
    evidence_topics: tuple[str, ...] = EVIDENCE_TOPICS
    own_scenario: Scenario | None = None

    def table(self, topic: str) -> Columns:
        """The columns of ``topic``; no rows, with the SPEC.md fields, if it is absent."""
        found = self.tables.get(topic)
        return Columns.empty(topic) if found is None else found

    @cached_property
    def frames(self) -> dict[str, pd.DataFrame]:
        """topic -> DataFrame indexed by log time in seconds (``log_time_s``), columns as
        SPEC.md names the fields (made on first use: pandas is loaded only then)."""
        from .frames import to_frame

        return {topic: to_frame(topic, table) for topic, table in self.tables.items()}

    @property
    def events(self) -> pd.DataFrame:
        """``/events`` (empty, with the foxglove.Log columns, when the log has none)."""
        return self.frame(schemas.EVENTS.name)

    @property
    def state(self) -> pd.DataFrame:
        return self.frame(schemas.STATE.name)

    @property
    def link(self) -> pd.DataFrame:
        return self.frame(schemas.LINK.name)

    def frame(self, topic: str) -> pd.DataFrame:
        """The frame of ``topic``; an empty frame with the SPEC.md columns if it is absent."""
        if topic in self.frames:
            return self.frames[topic]
        from .frames import typed_frame

        return typed_frame(topic, [], [])


def read_log(path: str | Path) -> FlightLog:
    """Read the MCAP flight log at ``path``; raises :class:`LogError` if it is not one."""
    path = Path(path)
    return log_of_scan(path, scan_mcap(path, lambda topic: topic in _SPEC_TOPICS))


def scan_mcap(path: Path, keep_payloads: Callable[[str], bool]) -> mcapscan.Scan:
    """One :func:`logs.mcapscan.scan` of the MCAP file at ``path`` (mapped, not read into
    memory), keeping the payloads of the topics ``keep_payloads`` names; :class:`LogError`
    for a file that is missing, unreadable or not MCAP."""
    label = str(path)
    with open_mcap(path, label) as stream:
        try:
            data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as e:
            raise LogError(f"{label}: cannot read: {e}") from None
        with data:
            return mcapscan.scan(data, label, keep_payloads)


def log_of_scan(path: Path, scanned: mcapscan.Scan) -> FlightLog:
    """The fitl flight log ``scanned`` holds (:func:`scan_mcap` of ``path``, keeping at least
    SPEC.md's topics); raises :class:`LogError` if it is not one."""
    label = str(path)
    raw, fast = _spec_topics(label, scanned)
    lost = "".join(f" ({d.what})" for d in scanned.damage[:1])

    scenario_msgs = raw.pop(schemas.SCENARIO.name, [])
    if not scenario_msgs:
        raise LogError(f"{label}: no /scenario message{lost}: the log cannot be checked")
    scenario = scenario_msgs[-1][1]
    if not isinstance(scenario, dict):
        raise LogError(f"{label}: /scenario: expected a JSON object")
    try:
        model = parse_scenario(scenario, f"{label}: /scenario")
    except ScenarioError as e:
        raise LogError(str(e)) from None
    except Exception as e:  # a value of a type the loader never meets in TOML
        raise LogError(f"{label}: /scenario: cannot be read: {_short(repr(e))}") from None

    route = None
    route_msgs = raw.pop(schemas.ROUTE.name, [])
    if route_msgs:
        route = _geojson(route_msgs[-1][1], label)

    tables = {topic: Columns(_seconds(times), columns) for topic, (times, columns) in fast.items()}
    for topic, msgs in raw.items():
        if topic in REQUIRED_FIELDS:
            _require_fields(label, topic, msgs)
        bodies = [m[1] if isinstance(m[1], dict) else {"value": m[1]} for m in msgs]
        tables[topic] = _json_columns(label, topic, _seconds([m[0] for m in msgs]), bodies)
    if schemas.STATE.name not in tables:
        raise LogError(
            f"{label}: no /aircraft/state messages{lost}: a flight log needs /scenario and"
            ' /aircraft/state (SPEC.md "Flight log")'
        )
    return FlightLog(
        path=path,
        scenario=scenario,
        scenario_model=model,
        tables=tables,
        route=route,
        truncated=not scanned.complete,
        skipped_topics=tuple(sorted(t for t in scanned.topics if t not in _SPEC_TOPICS)),
        damage=scanned.damage,
    )


def _spec_topics(
    label: str, scanned: mcapscan.Scan
) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, tuple[list[int], dict[str, Any]]]]:
    """SPEC.md's topics, sorted by log time (stable: equal times keep file order): the per-sample
    ones that :mod:`logs.fastdecode` takes as (times, columns), the others as
    [(log_time_ns, decoded JSON)]. A SPEC topic in another encoding or under another schema
    name is not SPEC's topic: a LogError, since checking it as one would be a guess."""
    raw, fast = {}, {}
    for topic in _SPEC_TOPICS:
        got = scanned.topics.get(topic)
        if got is None or not got.times_ns:
            continue
        want = _SPEC_TOPICS[topic]
        if got.encoding.lower() != schemas.MESSAGE_ENCODING:
            raise LogError(
                f"{label}: {topic}: message encoding {_short(got.encoding)!r}, where SPEC.md"
                ' "Flight log" has json'
            )
        if got.schema_name not in ("", want):  # "": schemaless JSON, allowed by MCAP
            raise LogError(
                f"{label}: {topic}: schema {_short(got.schema_name)!r}, where SPEC.md"
                f' "Flight log" has {want}'
            )
        times, payloads = time_sorted(got.times_ns, got.payloads or [])
        columns = fastdecode.columns(topic, payloads)
        if columns is not None:
            fast[topic] = (times, columns)
            continue
        decoded = _decode_json(payloads)
        # an undecodable message of a topic the checker needs stays in, to be refused there
        keep_bad = topic in REQUIRED_FIELDS or topic == schemas.SCENARIO.name
        pairs = zip(times, decoded, strict=True)
        raw[topic] = [(t, body) for t, body in pairs if keep_bad or body is not _BAD]
    return raw, fast


def time_sorted(times: list[int], payloads: list[bytes]) -> tuple[list[int], list[bytes]]:
    """Log times (ns) and their payloads, sorted by log time (stable: equal times keep the
    file's order)."""
    t = np.asarray(times, dtype=np.uint64)
    if len(t) > 1 and (t[1:] < t[:-1]).any():
        order = np.argsort(t, kind="stable").tolist()
        return [times[i] for i in order], [payloads[i] for i in order]
    return times, payloads


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


_BAD = object()


def _decode_json(payloads: list[bytes]) -> list[Any]:
    """JSON messages -> values; one parse of the whole topic as an array is several times
    faster than a parse per message, and a bad message (rare) falls back to one by one."""
    try:
        values = json.loads(b"[" + b",".join(payloads) + b"]")
        if len(values) == len(payloads):  # else a payload held a comma-separated list
            return values
    except (ValueError, UnicodeDecodeError, RecursionError):
        pass
    values = []
    for data in payloads:
        try:
            values.append(json.loads(data))
        except (ValueError, UnicodeDecodeError, RecursionError):  # RecursionError: nesting
            values.append(_BAD)
    return values


def _require_fields(label: str, topic: str, msgs: list[tuple[int, Any]]) -> None:
    """Every message of ``topic`` is a JSON object with every SPEC.md field, or LogError."""
    need = frozenset(REQUIRED_FIELDS[topic])
    for t_ns, body in msgs:
        if not isinstance(body, dict):
            what = "not valid JSON" if body is _BAD else "not a JSON object"
            raise LogError(f"{label}: {topic}: {what} {at_text(t_ns / 1e9)}")
        if not need <= body.keys():
            missing = ", ".join(f for f in REQUIRED_FIELDS[topic] if f not in body)
            raise LogError(f"{label}: {topic}: field {missing} missing {at_text(t_ns / 1e9)}")


def _geojson(message: Any, label: str) -> dict[str, Any] | None:
    text = message.get("geojson") if isinstance(message, dict) else None
    if not isinstance(text, str):
        return None
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: nested deeper than Python decodes
        raise LogError(f"{label}: /route: geojson is not valid JSON") from None
    return data if isinstance(data, dict) else None


def _seconds(times_ns: list[int]) -> np.ndarray:
    # uint64: MCAP's log time, which a hostile log may push to 2^64 - 1 ns
    return np.asarray(times_ns, dtype=np.uint64) / 1e9


def _json_columns(
    label: str, topic: str, log_time_s: np.ndarray, bodies: list[dict[str, Any]]
) -> Columns:
    """The columns of messages decoded one by one: plain ``/events`` (what fitl writes) here,
    anything else through :mod:`logs.frames` (pandas), which checks and coerces the values."""
    if topic == schemas.EVENTS.name:
        plain = _plain_events(log_time_s, bodies)
        if plain is not None:
            return plain
    from .frames import from_frame, typed_frame

    return from_frame(typed_frame(topic, log_time_s, bodies, check=label), bodies)


def _plain_events(log_time_s: np.ndarray, bodies: list[dict[str, Any]]) -> Columns | None:
    """``/events`` whose ``level`` is an int and ``message``/``name`` strings (each may be
    absent: 0 and ""), as columns; None for anything else, which the pandas path coerces."""
    defaults = {"level": 0, "message": "", "name": ""}
    values: dict[str, list[Any]] = {name: [] for name in EVENT_FIELDS}
    for body in bodies:
        for name, default in defaults.items():
            v = body.get(name, default)
            if type(v) is not type(default) or (name == "level" and abs(v) > _INT64_MAX):
                return None
            values[name].append(v)
    fields: dict[str, np.ndarray] = {"level": np.array(values["level"], dtype=np.int64)}
    for name in ("message", "name"):
        fields[name] = np.array(values[name], dtype=object)
    fields["t_s"] = log_time_s
    return Columns(log_time_s, fields, tuple(bodies))
