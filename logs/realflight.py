"""A real flight's log (ULog, tlog, DataFlash) as the :class:`~logs.reader.FlightLog` that
``fitl check`` and ``fitl report`` take: the positions through the same path as a foreign
MCAP's (:func:`logs.foreign.positions_log`), so every check runs on it unchanged, and the
attitude and airspeed the log has alongside, for the report (:func:`with_display_values`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from scenarios import Scenario

from . import schemas
from .autopilot import AIRSPEED_TOPIC, ATTITUDE_TOPIC, AutopilotLog
from .columns import Columns
from .errors import LogError
from .foreign import LoadedFlight, positions_log
from .logformat import LogFormat, sniff_format, unrecognized
from .mavlog import read_mavlog
from .reader import FlightLog
from .ulog import read_ulog

HOLD_S = 1.0  # a display value is shown at most this long after its sample (no invention)


def read_autopilot_log(path: str | Path, *, display: bool = True) -> AutopilotLog:
    """Read a ULog, tlog or DataFlash log, by its content; ``display``: the attitude and
    airspeed too. Raises :class:`LogError` for a file that is none of them, or that holds no
    position with a fix."""
    path = Path(path)
    found = sniff_format(path)
    if found is LogFormat.ULOG:
        return read_ulog(path, display=display)
    if found in (LogFormat.TLOG, LogFormat.DATAFLASH):
        return read_mavlog(path, found, display=display)
    why = unrecognized(path) or "not a ULog, MAVLink telemetry (tlog) or DataFlash log"
    raise LogError(f"{path}: {why}")


def flight_log_of(log: AutopilotLog, scenario: Scenario) -> FlightLog:
    """``log``'s positions as a :class:`FlightLog` checked against ``scenario``."""
    fix = np.column_stack([log.lat_deg, log.lon_deg, log.alt_m])
    series = {topic: Columns(s.time_ns / 1e9, s.columns) for topic, s in log.series.items()}
    return positions_log(
        log.path,
        scenario,
        log.source,
        log.time_ns,
        fix,
        complete=log.complete,
        damage=log.damage,
        series=series,
    )


def load_real_flight(path: str | Path, scenario: Scenario, *, display: bool = True) -> LoadedFlight:
    """What ``fitl check LOG --scenario S`` checks for a ULog, tlog or DataFlash ``LOG``;
    ``display``: read the attitude and airspeed too (for the report; the checks need only
    the positions)."""
    log = read_autopilot_log(path, display=display)
    notes = [f"{log.format.value}: positions from {log.source}"]
    return LoadedFlight(flight_log_of(log, scenario), tuple(notes))


def _held(times_s: np.ndarray, values: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """``values`` at the times ``at_s``: the last sample at or before each, if it is at most
    :data:`HOLD_S` old; NaN elsewhere."""
    if not len(times_s):
        return np.full(len(at_s), np.nan)
    i = np.searchsorted(times_s, at_s, side="right") - 1
    ok = (i >= 0) & (at_s - times_s[np.clip(i, 0, None)] <= HOLD_S)
    return np.where(ok, values[np.clip(i, 0, None)], np.nan)


def with_display_values(log: FlightLog) -> FlightLog:
    """``log`` with the attitude and airspeed it read beside the positions put into
    ``/aircraft/state`` (``roll_deg``, ``pitch_deg``, ``airspeed_mps``), where the report plots
    them. Only for the report: the checks judge positions alone (a real log's airspeed and
    attitude on the ground, before take-off, would be a stall and an upset)."""
    att, arsp = log.tables.get(ATTITUDE_TOPIC), log.tables.get(AIRSPEED_TOPIC)
    if att is None and arsp is None:
        return log
    state = log.table(schemas.STATE.name)
    t = state.log_time_s
    fields = dict(state.fields)
    if att is not None:
        fields["roll_deg"] = _held(att.log_time_s, att["roll_deg"], t)
        fields["pitch_deg"] = _held(att.log_time_s, att["pitch_deg"], t)
    if arsp is not None:
        fields["airspeed_mps"] = _held(arsp.log_time_s, arsp["airspeed_mps"], t)
    tables = {**log.tables, schemas.STATE.name: Columns(t, fields)}
    return dataclasses.replace(log, tables=tables)
