"""Which flight-log format a file is, by its first bytes (not its name): PX4 ULog, MCAP,
ArduPilot DataFlash, MAVLink telemetry. No heavy imports: ``fitl check`` asks this before it
loads numpy, to refuse a file that is no log at once."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_HEAD = b"\xa3\x95\x80"  # the first message of a DataFlash log: the FMT of FMT
MCAP_MAGIC = b"\x89MCAP"
MCAP_FULL_MAGIC = b"\x89MCAP0\r\n"
MAVLINK_STX = (0xFE, 0xFD)  # MAVLink 1 and 2 start bytes
# a tlog record: a big-endian uint64 receive time (us since 1970), then one MAVLink frame;
# a time before 2000 or after 2200 is not a tlog's
_TLOG_US = (946_684_800 * 10**6, 7_258_118_400 * 10**6)


class LogFormat(Enum):
    ULOG = "ULog"
    TLOG = "MAVLink telemetry"
    DATAFLASH = "DataFlash"
    MCAP = "MCAP"


_STARTS = {
    LogFormat.ULOG: ULOG_MAGIC,
    LogFormat.MCAP: MCAP_FULL_MAGIC,
    LogFormat.DATAFLASH: DATAFLASH_HEAD,
}
_SUFFIXES = {
    ".ulg": LogFormat.ULOG,
    ".tlog": LogFormat.TLOG,
    ".bin": LogFormat.DATAFLASH,
    ".mcap": LogFormat.MCAP,
}
_MAVLINK_SHORTEST = 8  # a MAVLink 1 frame without payload: 6 header and 2 checksum bytes


def sniff_format(path: str | Path) -> LogFormat | None:
    """The format of the file at ``path`` by its first bytes, or None for none fitl reads (and
    for what is no regular file: opening a FIFO would wait for a writer)."""
    try:
        if not Path(path).is_file():
            return None
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return None
    if head.startswith(ULOG_MAGIC):
        return LogFormat.ULOG
    if head.startswith(MCAP_MAGIC):
        return LogFormat.MCAP
    if head.startswith(DATAFLASH_HEAD):
        return LogFormat.DATAFLASH
    if len(head) >= 9 and head[8] in MAVLINK_STX:
        us = int.from_bytes(head[:8], "big")
        if _TLOG_US[0] <= us <= _TLOG_US[1]:
            return LogFormat.TLOG
    return None


def _could_start_tlog(head: bytes) -> bool:
    """Whether ``head`` (shorter than a tlog record) begins as a tlog does: the first bytes of
    an 8-byte big-endian time in the years a tlog's can be, then a MAVLink start byte."""
    if len(head) > 8:
        return False
    low = int.from_bytes(head.ljust(8, b"\x00"), "big")
    high = int.from_bytes(head.ljust(8, b"\xff"), "big")
    return low <= _TLOG_US[1] and high >= _TLOG_US[0]


def unrecognized(path: str | Path) -> str | None:
    """What to tell of a file :func:`sniff_format` names no format of, beyond "not MCAP":
    the start of a format's file cut short (its first bytes, or its name), or a name that
    promises a format its bytes do not hold; None when nothing more can be said (a missing
    file, an empty one, one named .mcap or nothing fitl reads)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError:
        return None
    if not head:
        return None
    for fmt, start in _STARTS.items():
        if len(head) < len(start) and start.startswith(head):
            return (
                f"a truncated {fmt.value} file: {size} bytes, shorter than the"
                f" {len(start)} bytes every {fmt.value} file starts with"
            )
    named = _SUFFIXES.get(path.suffix.lower())
    tlog = named is LogFormat.TLOG or (named is None and _could_start_tlog(head))
    if tlog and size <= 8:  # longer, its first record would have shown whether it is one
        return (
            f"a truncated MAVLink telemetry log (tlog): {size} bytes, too short for one record"
            f" (an 8-byte receive time, then a MAVLink frame of {_MAVLINK_SHORTEST} bytes or more)"
        )
    if named not in (None, LogFormat.MCAP):
        return (
            f"named {path.suffix} but not a {named.value} file: its first bytes are not"
            f" a {named.value} file's"
        )
    return None
