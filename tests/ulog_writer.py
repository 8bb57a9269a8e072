"""A minimal PX4 ULog writer for the tests, written from the format's documentation (PX4 "ULog
File Format"), not from fitl's reader: a 16-byte header, the flag bits, one format message per
topic, a subscription per topic, then data messages in time order (and logger dropouts).
pyulog reading the file back is the test of the writer itself (tests/test_real_flight_logs.py).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np

MAGIC = b"ULog\x01\x12\x35"
_STRUCT = {
    "uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H",
    "int16_t": "h", "uint8_t": "B", "int8_t": "b", "float": "f", "double": "d",
}  # fmt: skip


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


class Topic:
    """A topic's format: ``fields`` as (type, name) pairs after ``uint64_t timestamp``;
    an array is ("float", "q", 4)."""

    def __init__(self, name: str, fields: Sequence[tuple]) -> None:
        self.name = name
        self.fields = [("uint64_t", "timestamp"), *fields]
        codes = []
        for f in self.fields:
            codes.append(_STRUCT[f[0]] * (f[2] if len(f) > 2 else 1))
        self.struct = struct.Struct("<" + "".join(codes))

    def format_message(self) -> bytes:
        parts = []
        for f in self.fields:
            kind = f"{f[0]}[{f[2]}]" if len(f) > 2 else f[0]
            parts.append(f"{kind} {f[1]};")
        return _message("F", f"{self.name}:{''.join(parts)}".encode())


GLOBAL_POSITION = Topic(
    "vehicle_global_position", [("double", "lat"), ("double", "lon"), ("float", "alt")]
)
GPS_POSITION = Topic(
    "vehicle_gps_position",
    [("int32_t", "lat"), ("int32_t", "lon"), ("int32_t", "alt"), ("uint8_t", "fix_type")],
)
ATTITUDE = Topic("vehicle_attitude", [("float", "q", 4)])
AIRSPEED = Topic(
    "airspeed_validated", [("float", "indicated_airspeed_m_s"), ("float", "true_airspeed_m_s")]
)


def quaternion(roll_deg, pitch_deg, yaw_deg) -> np.ndarray:
    """(n x 4) w, x, y, z of the ZYX Euler angles (NED, as PX4's vehicle_attitude.q)."""
    r, p, y = (np.radians(np.asarray(a, dtype=float)) / 2 for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.column_stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def write_ulog(
    path: Path,
    streams: dict[Topic, tuple[np.ndarray, list[np.ndarray]]],
    dropouts: Sequence[tuple[int, int]] = (),
) -> None:
    """``streams``: topic -> (timestamps in us, one array per field after the timestamp, an
    array field as an n x k array). ``dropouts``: (timestamp us, duration ms) pairs, written
    after the last data message at or before the timestamp."""
    start_us = min(int(t[0]) for t, _ in streams.values())
    out = bytearray(MAGIC + b"\x01" + struct.pack("<Q", start_us))
    out += _message("B", bytes(16) + bytes(24))  # no compat/incompat flags, no appended data
    info = b"char[8] sys_name" + b"PX4-test"
    out += _message("I", bytes([len(b"char[8] sys_name")]) + info)
    for topic in streams:
        out += topic.format_message()
    items = []
    for msg_id, (topic, (t_us, columns)) in enumerate(streams.items()):
        out += _message("A", struct.pack("<BH", 0, msg_id) + topic.name.encode())
        flat = [np.asarray(c) for c in columns]
        for i, t in enumerate(t_us):
            values = [int(t)]
            for (kind, *_rest), col in zip(topic.fields[1:], flat, strict=True):
                v = col[i]
                if np.ndim(v):
                    values.extend(v.tolist())
                else:
                    values.append(int(v) if _STRUCT[kind] not in "fd" else float(v))
            items.append((int(t), msg_id, topic.struct.pack(*values)))
    items.sort(key=lambda item: (item[0], item[1]))
    drops = sorted(dropouts)
    for t, msg_id, payload in items:
        while drops and drops[0][0] < t:
            out += _message("O", struct.pack("<H", drops.pop(0)[1]))
        out += _message("D", struct.pack("<H", msg_id) + payload)
    path.write_bytes(bytes(out))
