"""A read log's topics as pandas frames (``FlightLog.frames``), and the reader's JSON path.

pandas is imported here only: ``fitl check`` of a log the fast decoder takes never loads it.
A frame is indexed by log time in seconds (``log_time_s``), with SPEC.md's columns typed and
present. The reader's JSON path (messages :mod:`logs.fastdecode` does not take, ``/events``
that are not plain) goes through :func:`typed_frame` with ``check``, which names the field
and the log time of the first value that does not fit SPEC.md.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from . import schemas
from .columns import Columns
from .errors import LogError, at_text
from .schemas import REQUIRED_FIELDS, TIME_INDEX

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
_STRING_FIELDS = frozenset({"station"})


def to_frame(topic: str, table: Columns) -> pd.DataFrame:
    """The frame of ``topic``'s table: made from its records when it was read message by
    message (every field they hold), else from its columns."""
    if table.records is not None:
        return typed_frame(topic, table.log_time_s, list(table.records))
    return typed_frame(topic, table.log_time_s, dict(table.fields))


def from_frame(frame: pd.DataFrame, records: list[dict[str, Any]] | None) -> Columns:
    """The columns of a typed frame (nullable ints as float with NaN, texts as objects)."""
    fields = {}
    for name in frame.columns:
        col = frame[name]
        if isinstance(col.dtype, pd.Int64Dtype):
            fields[str(name)] = col.to_numpy(dtype=float, na_value=np.nan)
        elif col.dtype.kind in "biuf":
            fields[str(name)] = col.to_numpy()
        else:
            fields[str(name)] = col.to_numpy(dtype=object)
    recs = None if records is None else tuple(records)
    return Columns(frame.index.to_numpy(dtype=float), fields, recs)


def typed_frame(
    topic: str,
    log_time_s: ArrayLike,
    bodies: list[dict[str, Any]] | dict[str, Any],
    check: str | None = None,
) -> pd.DataFrame:
    """A frame indexed by log time (s), with SPEC.md columns typed and present, of ``bodies``:
    one JSON object per message or columns already typed. ``check``: the log's label, to check
    the required topics' JSON values (LogError) before they are coerced."""
    index = pd.Index(np.asarray(log_time_s, dtype=float), name=TIME_INDEX)
    if isinstance(bodies, dict):
        frame = pd.DataFrame(bodies, index=index)
    else:
        frame = (
            pd.DataFrame.from_records(bodies, index=index) if bodies else pd.DataFrame(index=index)
        )
        if check is not None and bodies and topic in REQUIRED_FIELDS:
            _require_types(check, topic, frame)
    if topic == schemas.STATE.name:
        _numeric(frame, _NUMERIC_STATE)
        waypoint = pd.to_numeric(
            frame.get("waypoint", pd.Series(index=index, dtype=float)), errors="coerce"
        )
        # an index is whole and fits an int: a foreign 1.5, an Infinity or a 1e300 is no
        # waypoint (and would not cast)
        whole = (waypoint == np.floor(waypoint)) & (waypoint.abs() <= 2**53)
        frame["waypoint"] = waypoint.where(whole).astype("Int64")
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


def _require_types(label: str, topic: str, frame: pd.DataFrame) -> None:
    """Numbers (ints or floats, not booleans) where SPEC.md has numbers, a name where it has
    one, null only where allowed; else LogError. Runs on the columns as decoded, before any
    coercion."""
    nullable = _NULLABLE[topic]
    for name in REQUIRED_FIELDS[topic]:
        is_name = name in _STRING_FIELDS
        bad = _first_bad(frame[name], is_name, name in nullable)
        if bad is None:
            continue
        i, got = bad
        what = ("a name" if is_name else "a number") + (" or null" if name in nullable else "")
        raise LogError(
            f"{label}: {topic}: {name} must be {what}, got {got} {at_text(frame.index[i])}"
        )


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
