"""A minimal ArduPilot DataFlash (``.bin``) writer for the tests, from the format as ArduPilot
documents it (not from fitl's reader): each message is 0xA3 0x95, a type byte and a packed
little-endian body; type 128 (FMT) describes every type, itself first. pymavlink reading the
file back is the test of the writer itself (tests/test_real_flight_logs.py)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

HEAD = b"\xa3\x95"
# DataFlash format characters -> (struct code, scale applied when written)
_CODES = {"Q": ("Q", 1), "B": ("B", 1), "L": ("i", 1e7), "e": ("i", 100), "f": ("f", 1),
          "c": ("h", 100), "C": ("H", 100)}  # fmt: skip


class Message:
    def __init__(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        self.type_id, self.name, self.fmt, self.columns = type_id, name, fmt, columns
        self.struct = struct.Struct("<" + "".join(_CODES[c][0] for c in fmt))
        self.length = 3 + self.struct.size

    def fmt_message(self) -> bytes:
        body = struct.pack(
            "<BB4s16s64s",
            self.type_id,
            self.length,
            self.name.encode(),
            self.fmt.encode(),
            self.columns.encode(),
        )
        return HEAD + bytes([0x80]) + body

    def pack(self, values: list[float]) -> bytes:
        out = []
        for c, v in zip(self.fmt, values, strict=True):
            code, scale = _CODES[c]
            out.append(round(v * scale) if code not in "f" else float(v))
        return HEAD + bytes([self.type_id]) + self.struct.pack(*out)


POS = Message(0x81, "POS", "QLLf", "TimeUS,Lat,Lng,Alt")
GPS = Message(0x82, "GPS", "QBLLe", "TimeUS,Status,Lat,Lng,Alt")
ATT = Message(0x83, "ATT", "Qcccc", "TimeUS,DesRoll,Roll,DesPitch,Pitch")
ATT_YAW = Message(0x83, "ATT", "QccccCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
ARSP = Message(0x84, "ARSP", "Qff", "TimeUS,Airspeed,DiffPress")


def _fmt_of_fmt() -> bytes:
    body = struct.pack("<BB4s16s64s", 0x80, 89, b"FMT", b"BBnNZ",
                       b"Type,Length,Name,Format,Columns")  # fmt: skip
    return HEAD + bytes([0x80]) + body


def write_dataflash(path: Path, streams: dict[Message, list[np.ndarray]]) -> None:
    """``streams``: message -> columns in its Columns' order (TimeUS first, in us)."""
    out = bytearray(_fmt_of_fmt())
    for message in streams:
        out += message.fmt_message()
    items = []
    for order, (message, columns) in enumerate(streams.items()):
        for i in range(len(columns[0])):
            values = [float(c[i]) for c in columns]
            items.append((int(columns[0][i]), order, message.pack(values)))
    items.sort(key=lambda item: (item[0], item[1]))
    out += b"".join(item[2] for item in items)
    path.write_bytes(bytes(out))
