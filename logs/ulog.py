"""PX4 ULog (``.ulg``), read with pyulog: positions, attitude, airspeed, and the damage found.

Positions from ``vehicle_global_position`` (the estimator's: ``lat``, ``lon`` in degrees,
``alt`` above MSL), else the receiver's ``vehicle_gps_position`` / ``sensor_gps`` (``lat``,
``lon`` in 1e-7 degrees and ``alt`` in mm, or PX4 1.14's ``latitude_deg``, ``longitude_deg``,
``altitude_msl_m``; samples with ``fix_type`` under 2 have no fix). Attitude from
``vehicle_attitude``'s quaternion ``q`` (Hamilton, w first, body FRD to NED), airspeed from
``airspeed_validated.true_airspeed_m_s``; instance 0 of each. Times: each message's
``timestamp`` (us since boot).

A ULog has no end marker: a file cut inside a message is known by that message being short,
which is what the pyulog parser meets last (:class:`_LastRead` watches it). pyulog marks a file
whose messages it had to skip (``file_corruption``), and the logger writes a dropout message
where it lost data: both are damage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .autopilot import (
    AIRSPEED_TOPIC,
    ATTITUDE_TOPIC,
    AutopilotLog,
    LogFormat,
    Series,
    increasing,
    quiet_stdout,
    with_fix,
)
from .errors import LogError
from .mcapscan import Damage

POSITION_TOPICS = ("vehicle_global_position", "vehicle_gps_position", "sensor_gps")
ATTITUDE = "vehicle_attitude"
AIRSPEED = "airspeed_validated"
NO_FIX_BELOW = 2  # fix_type: 0-1 no fix, 2 2D, 3 3D, ...


class _LastRead:
    """The file, with the size asked for and the size got of its last ``read``: pyulog stops
    reading at the end of the file, and whether it stopped between two messages or inside one
    is only in those two numbers."""

    def __init__(self, raw: Any) -> None:
        self._raw = raw
        self.seek, self.tell, self.close = raw.seek, raw.tell, raw.close
        self.asked = self.got = self.at = 0

    def read(self, n: int = -1) -> bytes:
        self.at = self._raw.tell()
        data = self._raw.read(n)
        self.asked, self.got = n, len(data)
        return data

    @property
    def cut_at(self) -> int:
        """Where the message the file ends in starts (byte): a header read's own start, or
        3 bytes (its header) before a payload read's."""
        return self.at if self.asked == 3 else self.at - 3

    @property
    def cut(self) -> bool:
        """The last read came short, and not as the 3-byte header read at the end of a whole
        file does (it gets nothing)."""
        return self.got < self.asked and not (self.asked == 3 and self.got == 0)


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


def read_ulog(path: str | Path) -> AutopilotLog:
    """The positions (and attitude, airspeed) of the ULog at ``path``; :class:`LogError` when
    it is not a ULog pyulog can parse, or holds no position with a fix."""
    from pyulog import ULog
    from pyulog.core import ULogException

    path = Path(path)
    wanted = [*POSITION_TOPICS, ATTITUDE, AIRSPEED]
    try:
        with open(path, "rb") as raw, quiet_stdout():
            watched = _LastRead(raw)
            ulog = ULog(watched, wanted, True)
    except OSError as e:
        raise LogError(f"{path}: cannot read: {e.strerror}") from None
    except (ULogException, ValueError, KeyError, IndexError, TypeError) as e:
        raise LogError(f"{path}: not a ULog pyulog can read: {e}") from None
    for topic in POSITION_TOPICS:
        data = _dataset(ulog, topic)
        if data is not None:
            break
    else:
        raise LogError(
            f"{path}: no {', '.join(POSITION_TOPICS[:-1])} or {POSITION_TOPICS[-1]} messages:"
            " no positions to check"
        )
    t, lat, lon, alt = with_fix(*_positions(data, topic))
    if not len(t):
        raise LogError(f"{path}: {topic}: no position with a fix: nothing to check")
    series = {}
    if (att := _dataset(ulog, ATTITUDE)) is not None and "q[3]" in att:
        series[ATTITUDE_TOPIC] = _attitude(att)
    if (arsp := _dataset(ulog, AIRSPEED)) is not None and "true_airspeed_m_s" in arsp:
        t_arsp = arsp["timestamp"].astype(np.int64) * 1000
        series[AIRSPEED_TOPIC] = increasing(t_arsp, {"airspeed_mps": arsp["true_airspeed_m_s"]})
    damage = []
    last_s = float(t[-1]) / 1e9
    if watched.cut:
        damage.append(
            Damage(
                f"the file ends inside the message at byte {watched.cut_at}: the log is cut"
                f" short; the last position read is at log time {last_s:.1f} s",
                last_s,
                last_s,
            )
        )
    if ulog.file_corruption:
        damage.append(Damage("pyulog found corrupt data and skipped it: messages are lost"))
    for d in ulog.dropouts:
        at_s, lost_s = d.timestamp / 1e6, d.duration / 1e3
        damage.append(
            Damage(f"the logger dropped {lost_s * 1e3:.0f} ms of messages", at_s, at_s + lost_s)
        )
    return AutopilotLog(
        path=path,
        format=LogFormat.ULOG,
        source=topic,
        time_ns=t,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        series=series,
        damage=tuple(damage),
        complete=not watched.cut,
    )
