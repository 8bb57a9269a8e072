"""PX4 ULog (``.ulg``), read with pyulog: positions, attitude, airspeed, and the damage found.

Positions from ``vehicle_global_position`` (the estimator's: ``lat``, ``lon`` in degrees,
``alt`` above MSL), else the receiver's ``vehicle_gps_position`` / ``sensor_gps`` (``lat``,
``lon`` in 1e-7 degrees and ``alt`` in mm, or PX4 1.14's ``latitude_deg``, ``longitude_deg``,
``altitude_msl_m``; samples with ``fix_type`` under 2 have no fix). Attitude from
``vehicle_attitude``'s quaternion ``q`` (Hamilton, w first, body FRD to NED), airspeed from
``airspeed_validated.true_airspeed_m_s``; instance 0 of each. Times: each message's
``timestamp`` (us since boot).

A ULog has no end marker: a file cut inside a message is known by that message being short
(:data:`_END` finds it). pyulog marks a file whose messages it had to skip
(``file_corruption``): damage. The logger's own dropout messages are not: where they cost a
position, the positions have a gap, which the check finds.
"""

from __future__ import annotations

import errno
import io
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .autopilot import (
    AIRSPEED_TOPIC,
    ATTITUDE_TOPIC,
    AutopilotLog,
    LogFormat,
    Series,
    autopilot_log,
    increasing,
    quiet_stdout,
    truncated,
)
from .errors import LogError
from .mcapscan import Damage

POSITION_TOPICS = ("vehicle_global_position", "vehicle_gps_position", "sensor_gps")
ATTITUDE = "vehicle_attitude"
AIRSPEED = "airspeed_validated"
NO_FIX_BELOW = 2  # fix_type: 0-1 no fix, 2 2D, 3 3D, ...


# A ULog has no end marker, and pyulog stops quietly at a message the file ends inside. So the
# reader appends one whole logging message of its own to the bytes it hands pyulog: parsed as
# the last message, the file ended between two messages; swallowed by a short message's
# payload (or misread after it), the file ends inside one.
_END_TEXT = b"fitl: end of the file as read"
_END = struct.pack("<HBBQ", 1 + 8 + len(_END_TEXT), ord("L"), ord("6"), 0) + _END_TEXT


class _Bytes(io.BytesIO):
    """The file's bytes for pyulog, whose recovery from a corrupt message seeks back over what
    it read: past the file's start a BytesIO stops at 0 and the parse starts over, for ever.
    A seek before the start is an error here, and so are more seeks back than the file has
    bytes (each recovery advances a byte; more is a loop). ``read`` stays BytesIO's own C."""

    def __init__(self, data: bytes) -> None:
        super().__init__(data)
        self._backs_left = len(data) + 1024

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        here = self.tell()
        base = {io.SEEK_SET: 0, io.SEEK_CUR: here, io.SEEK_END: len(self.getbuffer())}[whence]
        if base + offset < here:
            self._backs_left -= 1
            if base + offset < 0 or self._backs_left < 0:
                raise OSError(errno.EIO, "corrupt data the parser cannot get past")
        return super().seek(offset, whence)


_HEADER_BYTES = 16  # magic, version, timestamp
_MESSAGE_HEAD = struct.Struct("<HB")  # msg_size (of the payload), msg_type
_DATA_KINDS = frozenset(b"ADL")  # the first of these ends the definitions section


def _cut_text(raw: bytes) -> str | None:
    """Where the ULog ``raw`` ends inside a message, by its framing (PX4 "ULog File Format":
    a 16-byte header, then size, type and payload per message), e.g. "inside the message at
    byte 338 (the file is 340 bytes)"; None when it ends between two. Corrupt bytes read as a
    size can run past the end too: where pyulog gave up, the caller says "or corrupt"."""
    if len(raw) < _HEADER_BYTES:
        return f"inside its {_HEADER_BYTES}-byte header (the file is {len(raw)} bytes)"
    pos, in_data = _HEADER_BYTES, False
    while pos < len(raw):
        if pos + _MESSAGE_HEAD.size > len(raw):
            break
        size, kind = _MESSAGE_HEAD.unpack_from(raw, pos)
        if pos + _MESSAGE_HEAD.size + size > len(raw):
            break
        in_data = in_data or kind in _DATA_KINDS
        pos += _MESSAGE_HEAD.size + size
    else:
        return None
    section = "logged data" if in_data else "definitions"
    return f"inside the message at byte {pos} of its {section} (the file is {len(raw)} bytes)"


def _unreadable(path: Path, raw: bytes, why: str) -> LogError:
    """pyulog could not parse ``raw`` (``why``): a truncated ULog, if its framing ends inside
    a message, else a corrupt one."""
    cut = _cut_text(raw)
    if cut is not None:
        return LogError(f"{path}: a truncated or corrupt ULog: the file ends {cut}")
    return LogError(f"{path}: a corrupt ULog: pyulog cannot parse it ({why})")


def _ends_whole(ulog: Any) -> bool:
    last = ulog.logged_messages[-1:] if ulog.logged_messages else []
    return bool(last) and last[0].message == _END_TEXT.decode()


def _dataset(ulog: Any, name: str) -> dict[str, np.ndarray] | None:
    found = [d for d in ulog.data_list if d.name == name]
    if not found:
        return None
    found.sort(key=lambda d: d.multi_id)
    data = found[0].data
    return data if len(data.get("timestamp", ())) else None


def _positions(data: dict[str, np.ndarray], topic: str) -> tuple[np.ndarray, ...]:
    t = data["timestamp"].astype(np.int64) * 1000
    if topic == "vehicle_global_position":
        return t, data["lat"], data["lon"], data["alt"]
    if "latitude_deg" in data:
        lat, lon, alt = data["latitude_deg"], data["longitude_deg"], data["altitude_msl_m"]
    else:
        lat, lon = data["lat"] * 1e-7, data["lon"] * 1e-7
        alt = data["alt"] * 1e-3
    if "fix_type" in data:
        lat = np.where(data["fix_type"] >= NO_FIX_BELOW, lat, np.nan)
    return t, lat, lon, alt


def _attitude(data: dict[str, np.ndarray]) -> Series:
    """Roll, pitch, yaw (deg; yaw 0 north, clockwise) of the FRD->NED quaternion q."""
    w, x, y, z = (data[f"q[{i}]"].astype(float) for i in range(4))
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    yaw = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))) % 360.0
    t = data["timestamp"].astype(np.int64) * 1000
    return increasing(t, {"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": yaw})


def read_ulog(path: str | Path, *, display: bool = True) -> AutopilotLog:
    """The positions (and attitude, airspeed) of the ULog at ``path``; :class:`LogError` when
    it is not a ULog pyulog can parse, or holds no position with a fix."""
    from pyulog import ULog
    from pyulog.core import ULogException

    path = Path(path)
    # pyulog decodes only the topics asked for: the attitude is as many messages again
    wanted = [*POSITION_TOPICS, ATTITUDE, AIRSPEED] if display else list(POSITION_TOPICS)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise LogError(f"{path}: cannot read: {e.strerror}") from None
    try:
        with quiet_stdout():
            ulog = ULog(_Bytes(raw + _END), wanted, True)
    except OSError as e:
        raise _unreadable(path, raw, e.strerror) from None
    except (ULogException, ValueError, KeyError, IndexError, TypeError) as e:
        raise _unreadable(path, raw, str(e)) from None
    for topic in POSITION_TOPICS:
        data = _dataset(ulog, topic)
        if data is not None:
            break
    else:
        if not _ends_whole(ulog):
            cut = _cut_text(raw) or f"inside a message (the file is {len(raw)} bytes)"
            raise truncated(path, LogFormat.ULOG, cut, "position")
        raise LogError(
            f"{path}: no {', '.join(POSITION_TOPICS[:-1])} or {POSITION_TOPICS[-1]} messages:"
            " no positions to check"
        )
    series = {}
    if (att := _dataset(ulog, ATTITUDE)) is not None and "q[3]" in att:
        series[ATTITUDE_TOPIC] = _attitude(att)
    if (arsp := _dataset(ulog, AIRSPEED)) is not None and "true_airspeed_m_s" in arsp:
        t_arsp = arsp["timestamp"].astype(np.int64) * 1000
        series[AIRSPEED_TOPIC] = increasing(t_arsp, {"airspeed_mps": arsp["true_airspeed_m_s"]})
    damage = []
    if ulog.file_corruption:
        damage.append(Damage("pyulog found corrupt data and skipped it: messages are lost"))
    cut = None if _ends_whole(ulog) else f"inside a message (the file is {len(raw)} bytes)"
    positions = _positions(data, topic)
    return autopilot_log(path, LogFormat.ULOG, topic, positions, series, damage, cut)
