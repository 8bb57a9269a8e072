"""MAVLink telemetry (``.tlog``) and ArduPilot DataFlash (``.bin``), read with pymavlink.

tlog: a ground station's recording, each MAVLink message after the 8-byte time it was received
(us since 1970, big-endian). Positions from ``GLOBAL_POSITION_INT`` (the autopilot's estimate:
``lat``/``lon`` in 1e-7 degrees, ``alt`` in mm above MSL), else ``GPS_RAW_INT`` (the receiver;
``fix_type`` under 2 is no fix); attitude from ``ATTITUDE`` (rad), airspeed from ``VFR_HUD``.
The clock is the tlog's own receive time, which every message has (``VFR_HUD`` carries no
time of its own); a position message repeated with the same ``time_boot_ms`` (heard over two
links) is one position. Only the vehicle (system id) that sent the most positions is read.
A message that fails its checksum is corrupt data (pymavlink's ``BAD_DATA``); bytes left
unparsed at the end are a cut.

DataFlash: the autopilot's own log, read by pymavlink's ``DFReader_binary``. Positions from
``POS`` (``Lat``, ``Lng`` degrees, ``Alt`` m above MSL), else ``GPS`` (``Status`` under 2 is no
fix); attitude from ``ATT`` (deg), airspeed from ``ARSP``; each message's ``TimeUS`` (us since
boot). A last message that the file ends inside is a cut; bytes that are no message (pymavlink
says "bad header") are corruption.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections import Counter, defaultdict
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
    truncated,
)
from .errors import LogError
from .mcapscan import Damage

NO_FIX_BELOW = 2  # GPS_RAW_INT.fix_type / DataFlash GPS.Status: 0-1 no fix

TLOG_POSITIONS = ("GLOBAL_POSITION_INT", "GPS_RAW_INT")
TLOG_TYPES = [*TLOG_POSITIONS, "ATTITUDE", "VFR_HUD"]
DATAFLASH_POSITIONS = ("POS", "GPS")
DATAFLASH_TYPES = [*DATAFLASH_POSITIONS, "ATT", "ARSP"]


def read_mavlog(path: str | Path, fmt: LogFormat, *, display: bool = True) -> AutopilotLog:
    """The positions (and attitude, airspeed) of the tlog or DataFlash log at ``path``."""
    path = Path(path)
    caught = io.StringIO()
    try:
        with contextlib.redirect_stdout(caught), contextlib.redirect_stderr(caught):
            if fmt is LogFormat.TLOG:
                return _read_tlog(path, display)
            return _read_dataflash(path, display)
    except LogError:
        raise
    except OSError as e:
        raise LogError(f"{path}: cannot read: {e.strerror}") from None
    except Exception as e:  # pymavlink raises what its parsing meets
        raise LogError(f"{path}: not a {fmt.value} log pymavlink can read: {e}") from None


def _read(
    path: Path,
    fmt: LogFormat,
    source: str | None,
    positions: tuple[list, ...] | None,
    series: dict[str, Series],
    damage: list[Damage],
    cut: str | None,
) -> AutopilotLog:
    names = " or ".join(TLOG_POSITIONS if fmt is LogFormat.TLOG else DATAFLASH_POSITIONS)
    if (source is None or positions is None) and cut is not None:
        raise truncated(path, fmt, cut, f"{names} position")
    if source is None or positions is None:
        raise LogError(f"{path}: no {names} messages: no positions to check")
    t, lat, lon, alt = (np.asarray(v) for v in positions)
    return autopilot_log(path, fmt, source, (t, lat, lon, alt), series, damage, cut)


# -- tlog ----------------------------------------------------------------------------------------


def _read_tlog(path: Path, display: bool) -> AutopilotLog:
    from pymavlink import mavutil

    mlog = mavutil.mavlogfile(str(path), robust_parsing=True)
    rows: dict[str, dict[int, list[tuple]]] = defaultdict(lambda: defaultdict(list))
    bad = 0
    bad_at_s: float | None = None
    wanted = set(TLOG_TYPES if display else TLOG_POSITIONS)
    end = 0  # where the last message read ends: the parser reads no further than it needs
    try:
        while True:
            m = mlog.recv_msg()
            if m is None:
                break
            end = mlog.f.tell()
            kind = m.get_type()
            if kind == "BAD_DATA":
                bad += 1
                bad_at_s = bad_at_s if bad_at_s is not None else float(m._timestamp)
                continue
            if kind not in wanted:
                continue
            t_ns = round(m._timestamp * 1e9)
            sysid = m.get_srcSystem()
            if kind == "GLOBAL_POSITION_INT":
                row = (t_ns, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, m.time_boot_ms)
            elif kind == "GPS_RAW_INT":
                lat = m.lat * 1e-7 if m.fix_type >= NO_FIX_BELOW else math.nan
                row = (t_ns, lat, m.lon * 1e-7, m.alt * 1e-3, m.time_usec)
            elif kind == "ATTITUDE":
                row = (t_ns, math.degrees(m.roll), math.degrees(m.pitch), math.degrees(m.yaw))
            else:
                row = (t_ns, float(m.airspeed))
            rows[kind][sysid].append(row)
        # bytes left in the parser, or a record's time cut short after the last message
        complete = mlog.mav.buf_len() == 0 and end == mlog.filesize
    finally:
        mlog.close()
    source = next((k for k in TLOG_POSITIONS if rows.get(k)), None)
    positions = None
    vehicle = None
    if source is not None:
        vehicle = Counter({s: len(r) for s, r in rows[source].items()}).most_common(1)[0][0]
        kept, last_stamp = [], None
        for row in rows[source][vehicle]:
            if row[4] != last_stamp:  # the same sample heard twice is one position
                kept.append(row[:4])
            last_stamp = row[4]
        positions = tuple(list(c) for c in zip(*kept, strict=True))
    series = {}
    if vehicle is not None and (att := rows.get("ATTITUDE", {}).get(vehicle)):
        t, roll, pitch, yaw = (np.asarray(c) for c in zip(*att, strict=True))
        cols = {"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": yaw % 360.0}
        series[ATTITUDE_TOPIC] = increasing(t, cols)
    if vehicle is not None and (hud := rows.get("VFR_HUD", {}).get(vehicle)):
        t, airspeed = (np.asarray(c) for c in zip(*hud, strict=True))
        series[AIRSPEED_TOPIC] = increasing(t, {"airspeed_mps": airspeed})
    damage = []
    if bad:
        damage.append(
            Damage(
                f"{bad} message{'s' * (bad != 1)} from here on fail their MAVLink checksum"
                " (corrupt data)",
                bad_at_s,
            )
        )
    cut = None if complete else f"inside a message (the file is {mlog.filesize} bytes)"
    return _read(path, LogFormat.TLOG, source, positions, series, damage, cut)


# -- DataFlash -----------------------------------------------------------------------------------


def _dataflash_row(kind: str, m: Any) -> tuple:
    t_ns = int(m.TimeUS) * 1000
    if kind == "POS":
        return (t_ns, m.Lat, m.Lng, m.Alt)
    if kind == "GPS":
        lat = m.Lat if m.Status >= NO_FIX_BELOW else math.nan
        return (t_ns, lat, m.Lng, m.Alt)
    if kind == "ATT":
        return (t_ns, m.Roll, m.Pitch, m.Yaw)
    return (t_ns, m.Airspeed)


def _dataflash_damage(reader: Any) -> tuple[bool, int]:
    """(cut, bytes skipped) of a DataFlash file, from the index pymavlink builds of where each
    message starts: the file is cut when it ends inside its last message (or inside the header
    of one more); the bytes up to the last message's end that no message covers are corrupt."""
    last_ofs, last_type, covered = -1, None, 0
    for mtype, offsets in enumerate(reader.offsets):
        if not offsets:
            continue
        fmt = reader.formats.get(mtype)
        covered += len(offsets) * (fmt.len if fmt is not None else 0)
        if offsets[-1] > last_ofs:
            last_ofs, last_type = offsets[-1], mtype
    if last_type is None or last_type not in reader.formats:
        return True, 0
    end = last_ofs + reader.formats[last_type].len
    if end > reader.data_len:
        return True, max(reader.data_len - covered, 0)
    tail = bytes(reader.data_map[end : reader.data_len])
    cut = 0 < len(tail) <= 3 and b"\xa3\x95".startswith(tail[:2])  # inside a header
    return cut, end - covered


def _read_dataflash(path: Path, display: bool) -> AutopilotLog:
    from pymavlink.DFReader import DFReader_binary

    reader = DFReader_binary(str(path), zero_time_base=False)
    rows: dict[str, list[tuple]] = defaultdict(list)
    types = DATAFLASH_TYPES if display else list(DATAFLASH_POSITIONS)
    try:
        while True:
            m = reader.recv_match(type=types)
            if m is None:
                break
            kind = m.get_type()
            rows[kind].append(_dataflash_row(kind, m))
        cut, skipped = _dataflash_damage(reader)
    finally:
        reader.data_map.close()
        reader.filehandle.close()
    source = next((k for k in DATAFLASH_POSITIONS if rows.get(k)), None)
    positions = (
        tuple(list(c) for c in zip(*rows[source], strict=True)) if source is not None else None
    )
    series = {}
    if att := rows.get("ATT"):
        t, roll, pitch, yaw = (np.asarray(c) for c in zip(*att, strict=True))
        cols = {"roll_deg": roll, "pitch_deg": pitch, "yaw_deg": yaw % 360.0}
        series[ATTITUDE_TOPIC] = increasing(t, cols)
    if arsp := rows.get("ARSP"):
        t, airspeed = (np.asarray(c) for c in zip(*arsp, strict=True))
        series[AIRSPEED_TOPIC] = increasing(t, {"airspeed_mps": airspeed})
    damage = []
    if skipped:
        damage.append(Damage(f"{skipped} bytes of the file are no DataFlash message (corrupt)"))
    where = f"inside its last message (the file is {reader.data_len} bytes)" if cut else None
    return _read(path, LogFormat.DATAFLASH, source, positions, series, damage, where)
