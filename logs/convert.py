"""``fitl convert``: a real flight's log (ULog, tlog, DataFlash) as an MCAP beside fitl's own.

Written by fitl's log writer (:class:`~logs.writer.FlightLogWriter`: JSON, jsonschema, zstd,
CRCs, a temporary name renamed when whole), so it opens in Foxglove with fitl's layout:

- ``/aircraft/fix``: every position read, ``foxglove.LocationFix``, at its log time;
- ``/aircraft/attitude`` (``fitl.Attitude``: roll, pitch, yaw in degrees) and
  ``/aircraft/airspeed`` (``fitl.Airspeed``), where the log has them;
- ``/source`` (``fitl.Source``), once: the format, the message the positions came from, and
  the damage found in the original (a cut, corrupt data), which the check of the MCAP reads
  back, so that it gives the same verdict as the check of the original;
- ``/events``: that damage again, as ERROR lines for Foxglove's Log panel.

Log times are the original's clock (us since boot, or a ground station's wall-clock time), so
the check counts seconds from the first position in both. No ``/scenario``: a real log has
none; the check takes one with ``--scenario``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .autopilot import AIRSPEED, ATTITUDE, SOURCE, AutopilotLog, source_message
from .schemas import FIX, EventLevel
from .writer import FlightLogWriter


def write_converted(log: AutopilotLog, out: str | Path) -> dict[str, int]:
    """Write ``log`` to the MCAP ``out``; the number of messages per topic written."""
    t0_s = float(log.time_ns[0]) / 1e9
    counts: dict[str, int] = {}
    with FlightLogWriter(out) as writer:
        writer.write_message(SOURCE, t0_s, source_message(log))
        times_s = log.time_ns / 1e9
        rows = zip(
            times_s.tolist(),
            log.lat_deg.tolist(),
            log.lon_deg.tolist(),
            log.alt_m.tolist(),
            strict=True,
        )
        for t, lat, lon, alt in rows:
            writer.write_fix(t, lat, lon, alt)
        counts[FIX.name] = len(times_s)
        for topic in (ATTITUDE, AIRSPEED):
            series = log.series.get(topic.name)
            if series is None:
                continue
            names = list(series.columns)
            values = np.column_stack([series.columns[n] for n in names]).tolist()
            for t, row in zip((series.time_ns / 1e9).tolist(), values, strict=True):
                writer.write_message(topic, t, dict(zip(names, row, strict=True)))
            counts[topic.name] = len(series.time_ns)
        for d in log.damage:
            at_s = d.t_start_s if d.t_start_s is not None else t0_s
            writer.write_event(max(at_s, 0.0), EventLevel.ERROR, f"{log.path.name}: {d.what}")
    return counts
