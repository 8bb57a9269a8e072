"""The per-sample topics decoded straight into typed columns (msgspec), the reader's fast path.

``/aircraft/state``, ``/link`` and ``/aircraft/fix`` are nearly all of a log's messages.
msgspec decodes a topic's JSON into typed structs in one C pass, checking SPEC.md's types as
it goes (numbers where numbers belong, ints taken for floats, booleans refused, null only
where the schema allows it, every required field present): about 3x faster than ``json`` and
no dict per message. Anything it does not take, a foreign writer's ``NaN`` included, returns
None, and the reader decodes that topic the slow way, which says exactly what is wrong and
where. :func:`positions` and :func:`numbers` do the same for the JSON topics of a foreign log
(:mod:`logs.foreign`: a converted real flight's positions, attitude and airspeed).
"""

from __future__ import annotations

from functools import cache
from operator import attrgetter
from typing import Any

import msgspec
import numpy as np

from . import schemas


class _State(msgspec.Struct, gc=False):
    """fitl.AircraftState: every value but the time may be null (a diverged simulation)."""

    t_s: float
    x_m: float | None
    y_m: float | None
    alt_m: float | None
    airspeed_mps: float | None
    groundspeed_mps: float | None
    roll_deg: float | None
    pitch_deg: float | None
    heading_deg: float | None
    throttle: float | None
    waypoint: float | None
    crosstrack_m: float | None
    separation_m: float | None = None  # fitl's extra field for Foxglove's plots


class _Link(msgspec.Struct, gc=False):
    """fitl.LinkState: no station in range leaves no distance, path loss or SNR."""

    t_s: float
    station: str | None
    distance_m: float | None
    pathloss_db: float | None
    snr_db: float | None
    rate_mbps: float
    buffer_mb: float
    dropped_mb: float


class _Fix(msgspec.Struct, gc=False):
    """foxglove.LocationFix, the fields the checker and the report read."""

    latitude: float | None = None
    longitude: float | None = None
    altitude: float | None = None


_TYPES: dict[str, type[msgspec.Struct]] = {
    schemas.STATE.name: _State,
    schemas.LINK.name: _Link,
    schemas.FIX.name: _Fix,
}
_DECODERS = {topic: msgspec.json.Decoder(list[t]) for topic, t in _TYPES.items()}
_TEXT = frozenset({"station"})


def columns(topic: str, payloads: list[bytes]) -> dict[str, Any] | None:
    """``topic``'s messages as columns (float arrays, NaN for null; objects for ``station``), or
    None if the topic has no fast path or a message does not fit it."""
    decoder = _DECODERS.get(topic)
    if decoder is None:
        return None
    try:
        values = decoder.decode(b"[" + b",".join(payloads) + b"]")
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    if len(values) != len(payloads):  # a payload that was itself a comma-separated list
        return None
    out: dict[str, Any] = {}
    for name in _TYPES[topic].__struct_fields__:
        col = list(map(attrgetter(name), values))  # one C loop per field, no tuple per message
        if name in _TEXT:
            out[name] = np.array(col, dtype=object)
            continue
        # msgspec refuses numbers out of float range: these are finite or null; fromiter is
        # the quick conversion, and a None in the column makes it raise (cheaper than a scan)
        try:
            out[name] = np.fromiter(col, dtype=float, count=len(col))
        except TypeError:
            out[name] = np.array(col, dtype=float)  # numpy's float of None is NaN
    return out


class _Position(msgspec.Struct, gc=False):
    """A foreign log's foxglove.LocationFix in JSON: the three numbers, each required, none
    null (a message without them is the slow path's to name)."""

    latitude: float
    longitude: float
    altitude: float


_POSITION = msgspec.json.Decoder(_Position)


def positions(payloads: list[bytes]) -> np.ndarray | None:
    """n x 3 latitude, longitude, altitude of JSON position messages, each decoded on its
    own (a C call per message: exact, and quicker than one parse of them joined), or None if
    one is not an object with the three as numbers (ints taken, booleans and null refused)."""
    try:
        values = list(map(_POSITION.decode, payloads))
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    out = np.empty((len(values), 3))
    for i, name in enumerate(_Position.__struct_fields__):
        out[:, i] = np.fromiter(map(attrgetter(name), values), dtype=float, count=len(values))
    return out


@cache
def _numbers_decoder(fields: tuple[str, ...]) -> msgspec.json.Decoder:
    struct = msgspec.defstruct("Numbers", [(name, float | None, None) for name in fields], gc=False)
    return msgspec.json.Decoder(struct)


def numbers(payloads: list[bytes], fields: tuple[str, ...]) -> dict[str, np.ndarray] | None:
    """``fields`` of JSON messages as float columns, NaN where a field is null or absent; None
    if one message is not an object or holds something other than a number or null there."""
    decode = _numbers_decoder(fields).decode
    try:
        values = list(map(decode, payloads))
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return {name: np.array(list(map(attrgetter(name), values)), dtype=float) for name in fields}
