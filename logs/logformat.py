"""Which flight-log format a file is, by its first bytes (not its name): PX4 ULog, MCAP,
ArduPilot DataFlash, MAVLink telemetry. No heavy imports: ``fitl check`` asks this before it
loads numpy, to refuse a file that is no log at once."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_HEAD = b"\xa3\x95\x80"  # the first message of a DataFlash log: the FMT of FMT
MCAP_MAGIC = b"\x89MCAP"
MAVLINK_STX = (0xFE, 0xFD)  # MAVLink 1 and 2 start bytes
# a tlog record: a big-endian uint64 receive time (us since 1970), then one MAVLink frame;
# a time before 2000 or after 2200 is not a tlog's
_TLOG_US = (946_684_800 * 10**6, 7_258_118_400 * 10**6)


class LogFormat(Enum):
    ULOG = "ULog"
    TLOG = "MAVLink telemetry"
    DATAFLASH = "DataFlash"
    MCAP = "MCAP"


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
