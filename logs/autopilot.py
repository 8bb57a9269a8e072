"""A flight log off the aircraft: PX4 ULog, MAVLink telemetry, ArduPilot DataFlash.

Each format has its reader (:mod:`logs.ulog`, :mod:`logs.mavlog`), and every reader returns
the same :class:`AutopilotLog`: the positions (the one thing the checks need), attitude and
airspeed where the log has them (shown in the report, never judged), and what the reader
found damaged. :func:`logs.realflight.read_autopilot_log` chooses the reader by the file's
first bytes (:mod:`logs.logformat`), not by its name (a ``.bin`` renamed ``.log`` is still
DataFlash); :func:`logs.foreign.positions_log` turns the positions into the
:class:`~logs.reader.FlightLog` the checker takes, as for a foreign MCAP.

Times are the log's own clock (the autopilot's time since boot, or a ground station's
receive time), in nanoseconds; the check counts seconds from the first position.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import LogError
from .logformat import LogFormat
from .mcapscan import Damage
from .schemas import Topic

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]

# what `fitl convert` writes beside /aircraft/fix, and the check of its file reads back
SOURCE = Topic("/source", "fitl.Source")  # once: the format, where the positions came from, damage
ATTITUDE = Topic("/aircraft/attitude", "fitl.Attitude")  # roll, pitch, yaw (deg): display only
AIRSPEED = Topic("/aircraft/airspeed", "fitl.Airspeed")  # true airspeed (m/s): display only
ATTITUDE_TOPIC, AIRSPEED_TOPIC, SOURCE_TOPIC = ATTITUDE.name, AIRSPEED.name, SOURCE.name
SERIES_FIELDS = {
    ATTITUDE.name: ("roll_deg", "pitch_deg", "yaw_deg"),
    AIRSPEED.name: ("airspeed_mps",),
}


@dataclass(frozen=True)
class Series:
    """One signal of the log besides the positions: times (ns, the log's clock, increasing)
    and named float columns of the same length."""

    time_ns: Ints
    columns: dict[str, Floats]

    def __post_init__(self) -> None:
        for name, values in self.columns.items():
            if len(values) != len(self.time_ns):
                raise ValueError(
                    f"Series: {name} has {len(values)} values, not {len(self.time_ns)}"
                )


@dataclass(frozen=True)
class AutopilotLog:
    """What a reader took from one log. ``source``: the message or topic of the positions
    (``vehicle_global_position``, ``GLOBAL_POSITION_INT``, ``POS``...). ``time_ns`` increasing;
    ``lat_deg``/``lon_deg`` WGS84, ``alt_m`` above mean sea level as the autopilot gives it;
    only samples with a fix. ``series``: topic (:data:`ATTITUDE_TOPIC`, :data:`AIRSPEED_TOPIC`)
    -> its :class:`Series`. ``damage``: what could not be read whole, times in seconds of the
    log's clock; ``complete``: False when the file is cut short."""

    path: Path
    format: LogFormat
    source: str
    time_ns: Ints
    lat_deg: Floats
    lon_deg: Floats
    alt_m: Floats
    series: dict[str, Series] = field(default_factory=dict)
    damage: tuple[Damage, ...] = ()
    complete: bool = True


def truncated(path: Path, fmt: LogFormat, where: str, before: str) -> LogError:
    """The error on a log cut short before the first of what a check needs: the file ends
    ``where`` (e.g. "inside the message at byte 338"), before any ``before``."""
    name = fmt.value if fmt is LogFormat.ULOG else f"{fmt.value} log"
    return LogError(f"{path}: a truncated {name}: the file ends {where}, before any {before}")


def autopilot_log(
    path: Path,
    fmt: LogFormat,
    source: str,
    positions: tuple[Ints, Floats, Floats, Floats],
    series: dict[str, Series],
    damage: list[Damage],
    cut: str | None,
) -> AutopilotLog:
    """What a reader returns: the ``positions`` (time ns, lat, lon, alt) that have a fix
    (:func:`with_fix`; none is a :class:`LogError`), and, when the file is cut (``cut`` says
    where, e.g. "inside the message at byte 123"), that damage first."""
    t, lat, lon, alt = with_fix(*positions)
    if not len(t) and cut is not None:
        raise truncated(path, fmt, cut, "position with a fix")
    if not len(t):
        raise LogError(f"{path}: {source}: no position with a fix: nothing to check")
    if cut is not None:  # (texts give no times: the violation's are from the first position)
        last_s = float(t[-1]) / 1e9
        text = f"the file ends {cut}: the log is cut short after its last position"
        damage = [Damage(text, last_s, last_s), *damage]
    return AutopilotLog(
        path=path,
        format=fmt,
        source=source,
        time_ns=t,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        series=series,
        damage=tuple(damage),
        complete=cut is None,
    )


def with_fix(
    time_ns: Ints, lat_deg: Floats, lon_deg: Floats, alt_m: Floats
) -> tuple[Ints, Floats, Floats, Floats]:
    """The samples that are positions: finite, on Earth, not 0/0 (what autopilots send before
    their first fix), at a time after the previous kept one (a repeated or stale message is
    not a new position)."""
    t = np.asarray(time_ns, dtype=np.int64)
    lat, lon, alt = (np.asarray(v, dtype=float) for v in (lat_deg, lon_deg, alt_m))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(alt)
        ok &= (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0) & ~((lat == 0.0) & (lon == 0.0))
    t, lat, lon, alt = t[ok], lat[ok], lon[ok], alt[ok]
    if len(t) > 1:
        keep = np.concatenate([[True], t[1:] > np.maximum.accumulate(t)[:-1]])
        t, lat, lon, alt = t[keep], lat[keep], lon[keep], alt[keep]
    return t, lat, lon, alt


def increasing(time_ns: Ints, columns: dict[str, Floats]) -> Series:
    """A :class:`Series` of the samples whose time is after every earlier one's."""
    t = np.asarray(time_ns, dtype=np.int64)
    cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    if len(t) > 1:
        keep = np.concatenate([[True], t[1:] > np.maximum.accumulate(t)[:-1]])
        t, cols = t[keep], {k: v[keep] for k, v in cols.items()}
    return Series(t, cols)


@contextlib.contextmanager
def quiet_stdout() -> Iterator[io.StringIO]:
    """The format libraries print their warnings on stdout, where ``fitl check --json`` writes
    its report: they are caught here (the reader turns what matters into damage)."""
    caught = io.StringIO()
    with contextlib.redirect_stdout(caught):
        yield caught


@dataclass(frozen=True)
class SourceRecord:
    """``/source`` read back: whether the original log was whole, and its damage."""

    complete: bool = True
    damage: tuple[Damage, ...] = ()


def source_message(log: AutopilotLog) -> dict[str, Any]:
    """The ``/source`` message of ``log`` (JSON): what it was, and what was damaged in it,
    so that the check of a converted file finds what the check of the original found."""
    return {
        "format": log.format.value,
        "file": log.path.name,
        "positions_from": log.source,
        "complete": log.complete,
        "damage": [
            {"what": d.what, "t_start_s": d.t_start_s, "t_end_s": d.t_end_s, "lost_s": d.lost_s}
            for d in log.damage
        ],
    }


def _number_or_none(value: Any) -> float | None:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if ok else None


def source_record(message: Any) -> SourceRecord:
    """A ``/source`` message (or None: there was none) as a :class:`SourceRecord`; what is not
    as :func:`source_message` writes it is damage of its own, never a clean record."""
    if message is None:
        return SourceRecord()
    if not isinstance(message, dict) or not isinstance(message.get("damage"), list):
        return SourceRecord(False, (Damage("/source: unreadable: the original's damage unknown"),))
    damage = []
    for d in message["damage"]:
        d = d if isinstance(d, dict) else {}
        what = d.get("what") if isinstance(d.get("what"), str) else "damage (not described)"
        times = (_number_or_none(d.get(k)) for k in ("t_start_s", "t_end_s", "lost_s"))
        damage.append(Damage(f"{what} (in the original log)", *times))
    return SourceRecord(message.get("complete") is not False, tuple(damage))
