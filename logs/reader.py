"""Read a flight log (any MCAP written to SPEC.md "Flight log") into pandas frames.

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
"""

from __future__ import annotations

import json
import math
import mmap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from scenarios import Scenario, ScenarioError, parse_scenario

from . import fastdecode, mcapscan, schemas
from .errors import LogError
from .logfile import open_mcap
from .mcapscan import Damage

TIME_INDEX = "log_time_s"  # the index of every frame: message log time, seconds

_NUMERIC_STATE = tuple(f for f in schemas.STATE_FIELDS if f != "waypoint")
_NUMERIC_LINK = tuple(f for f in schemas.LINK_FIELDS if f != "station")

# Fields that may be JSON null. /link: no station in range (SPEC.md "station (name or null)")
# leaves no distance, path loss or SNR. /aircraft/state: every value but the time, as
# fitl.AircraftState declares: a simulation that diverged is logged as nulls, and that is a
# loss_of_control to report, not a broken log.
_NULLABLE = {
    schemas.STATE.name: frozenset(schemas.STATE_FIELDS) - {"t_s"},
    schemas.LINK.name: frozenset({"station", "distance_m", "pathloss_db", "snr_db"}),
}
_REQUIRED_FIELDS = {
    schemas.STATE.name: schemas.STATE_FIELDS,
    schemas.LINK.name: schemas.LINK_FIELDS,
}
_STRING_FIELDS = frozenset({"station"})
_SPEC_TOPICS = {topic.name: topic.schema for topic in schemas.TOPICS}
# the topics that must cover the whole flight (SPEC.md "Check report": evidence)
EVIDENCE_TOPICS = (schemas.FIX.name, schemas.STATE.name, schemas.LINK.name)


@dataclass(frozen=True)
class FlightLog:
    """One flight log, read.

    ``scenario``: the logged ``/scenario`` dict, as written. ``scenario_model``: the same,
    parsed and validated. ``frames``: topic -> DataFrame indexed by log time in seconds
    (``log_time_s``), columns as SPEC.md names the fields. ``route``: the ``/route`` GeoJSON
    FeatureCollection, or None. ``truncated``: the file ended before its footer (a crash),
    or a record was unreadable; everything before that point is here.
    """

    path: Path
    scenario: dict[str, Any]
    scenario_model: Scenario
    frames: dict[str, pd.DataFrame]
    route: dict[str, Any] | None = None
    truncated: bool = False
    skipped_topics: tuple[str, ...] = field(default=())
    damage: tuple[Damage, ...] = ()
    evidence_topics: tuple[str, ...] = EVIDENCE_TOPICS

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
        return _typed_frame(topic, [], [])


def read_log(path: str | Path) -> FlightLog:
    """Read the MCAP flight log at ``path``; raises :class:`LogError` if it is not one."""
    path = Path(path)
    label = str(path)
    with open_mcap(path, label) as stream:
        try:
            data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError) as e:
            raise LogError(f"{label}: cannot read: {e}") from None
        with data:
            scanned = mcapscan.scan(data, label, lambda topic: topic in _SPEC_TOPICS)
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

    frames = {
        topic: _typed_frame(topic, times, columns) for topic, (times, columns) in fast.items()
    }
    for topic, msgs in raw.items():
        if topic in _REQUIRED_FIELDS:
            _require_fields(label, topic, msgs)
        bodies = [m[1] if isinstance(m[1], dict) else {"value": m[1]} for m in msgs]
        frames[topic] = _typed_frame(topic, [m[0] for m in msgs], bodies, label)
    if schemas.STATE.name not in frames:
        raise LogError(
            f"{label}: no /aircraft/state messages{lost}: a flight log needs /scenario and"
            ' /aircraft/state (SPEC.md "Flight log")'
        )
    return FlightLog(
        path=path,
        scenario=scenario,
        scenario_model=model,
        frames=frames,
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
        times, payloads = got.times_ns, got.payloads or []
        t = np.asarray(times, dtype=np.uint64)
        if len(t) > 1 and (t[1:] < t[:-1]).any():
            order = np.argsort(t, kind="stable").tolist()
            times, payloads = [times[i] for i in order], [payloads[i] for i in order]
        columns = fastdecode.columns(topic, payloads)
        if columns is not None:
            fast[topic] = (times, columns)
            continue
        decoded = _decode_json(payloads)
        # an undecodable message of a topic the checker needs stays in, to be refused there
        keep_bad = topic in _REQUIRED_FIELDS or topic == schemas.SCENARIO.name
        pairs = zip(times, decoded, strict=True)
        raw[topic] = [(t, body) for t, body in pairs if keep_bad or body is not _BAD]
    return raw, fast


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


def _at(time_s: float) -> str:
    return f"(message at log time {time_s:.3f} s)"


def _require_fields(label: str, topic: str, msgs: list[tuple[int, Any]]) -> None:
    """Every message of ``topic`` is a JSON object with every SPEC.md field, or LogError."""
    need = frozenset(_REQUIRED_FIELDS[topic])
    for t_ns, body in msgs:
        if not isinstance(body, dict):
            what = "not valid JSON" if body is _BAD else "not a JSON object"
            raise LogError(f"{label}: {topic}: {what} {_at(t_ns / 1e9)}")
        if not need <= body.keys():
            missing = ", ".join(f for f in _REQUIRED_FIELDS[topic] if f not in body)
            raise LogError(f"{label}: {topic}: field {missing} missing {_at(t_ns / 1e9)}")


def _require_types(label: str, topic: str, frame: pd.DataFrame) -> None:
    """Numbers (ints or floats, not booleans) where SPEC.md has numbers, a name where it has
    one, null only where allowed; else LogError. Runs on the columns as decoded, before any
    coercion."""
    nullable = _NULLABLE[topic]
    for name in _REQUIRED_FIELDS[topic]:
        is_name = name in _STRING_FIELDS
        bad = _first_bad(frame[name], is_name, name in nullable)
        if bad is None:
            continue
        i, got = bad
        what = ("a name" if is_name else "a number") + (" or null" if name in nullable else "")
        raise LogError(f"{label}: {topic}: {name} must be {what}, got {got} {_at(frame.index[i])}")


def _first_bad(col: pd.Series, is_name: bool, nullable: bool) -> tuple[int, str] | None:
    """(position, the value as JSON) of the first value that does not fit, or None."""
    kind = col.dtype.kind
    if not is_name:  # a numeric dtype settles a whole column at once, as it nearly always does
        if kind in "iu" or (kind == "f" and nullable):
            return None
        if kind == "f":  # null (or a foreign writer's NaN) where a number must be
            bad = np.flatnonzero(~np.isfinite(col.to_numpy()))
            return (int(bad[0]), "null") if len(bad) else None
    fits = _is_name if is_name else _is_number
    for i, v in enumerate(col.tolist()):
        if not (fits(v) or (nullable and _is_null(v))):
            text = "null" if _is_null(v) else json.dumps(v)
            return i, text if len(text) <= 40 else text[:37] + "..."
    return None


def _is_number(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, int) and not isinstance(value, bool)


def _is_null(value: Any) -> bool:
    # Python's json reads a foreign writer's NaN; the checks take it for the null it stands for
    return value is None or (isinstance(value, float) and not math.isfinite(value))


def _is_name(value: Any) -> bool:
    return isinstance(value, str)


def _geojson(message: Any, label: str) -> dict[str, Any] | None:
    text = message.get("geojson") if isinstance(message, dict) else None
    if not isinstance(text, str):
        return None
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: nested deeper than Python decodes
        raise LogError(f"{label}: /route: geojson is not valid JSON") from None
    return data if isinstance(data, dict) else None


def _typed_frame(
    topic: str, times_ns: list[int], bodies: list[dict[str, Any]] | dict[str, Any], label: str = ""
) -> pd.DataFrame:
    """A frame indexed by log time (s), with SPEC.md columns typed and present, of ``bodies``:
    one JSON object per message (the required topics' columns are checked, LogError, before
    they are coerced) or columns already typed (:mod:`logs.fastdecode`)."""
    # uint64: MCAP's log time, which a hostile log may push to 2^64 - 1 ns
    index = pd.Index(np.asarray(times_ns, dtype=np.uint64) / 1e9, name=TIME_INDEX)
    if isinstance(bodies, dict):
        frame = pd.DataFrame(bodies, index=index)
    else:
        frame = (
            pd.DataFrame.from_records(bodies, index=index) if bodies else pd.DataFrame(index=index)
        )
        if bodies and topic in _REQUIRED_FIELDS:
            _require_types(label, topic, frame)
    if topic == schemas.STATE.name:
        _numeric(frame, _NUMERIC_STATE)
        waypoint = pd.to_numeric(
            frame.get("waypoint", pd.Series(index=index, dtype=float)), errors="coerce"
        )
        # an index is whole: a foreign 1.5 is no waypoint (and would not cast)
        frame["waypoint"] = waypoint.where(waypoint == np.floor(waypoint)).astype("Int64")
    elif topic == schemas.LINK.name:
        _numeric(frame, _NUMERIC_LINK)
        station = frame.get("station", pd.Series(index=index, dtype=object))
        frame["station"] = station.astype(object).where(station.notna(), None)
    elif topic == schemas.FIX.name:
        _numeric(frame, schemas.FIX_FIELDS)
    elif topic == schemas.EVENTS.name:
        level = pd.to_numeric(frame.get("level", pd.Series(index=index)), errors="coerce")
        frame["level"] = level.fillna(0).astype(int)
        for name in ("message", "name"):
            frame[name] = frame.get(name, pd.Series("", index=index)).fillna("").astype(str)
        frame["t_s"] = index.to_numpy()
    return frame


def _numeric(frame: pd.DataFrame, columns: tuple[str, ...]) -> None:
    for col in columns:
        if col in frame:
            frame[col] = pd.to_numeric(frame[col], errors="coerce").astype(float)
        else:
            frame[col] = np.nan
