"""MAVLink plain-text mission files (``QGC WPL 110``), read and written.

The format as mavlink.io's "File Formats" page gives it: the first line ``QGC WPL 110``, then
one mission item per line, twelve tab-separated fields: INDEX, CURRENT WP (0/1), COORD FRAME
(MAV_FRAME), COMMAND (MAV_CMD), PARAM1-4, PARAM5/latitude, PARAM6/longitude, PARAM7/altitude,
AUTOCONTINUE (0/1). Item 0 is the home position (QGroundControl, Mission Planner and ArduPilot
all write it so); the mission's items are 1 onwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ..errors import RouteError
from .mission import AMSL_FRAMES, HomePosition, MavCmd, MavFrame, Mission, MissionItem, frame_name

WPL_HEADER = "QGC WPL 110"
_FIELDS = 12


def is_wpl_text(text: str) -> bool:
    """Whether a file's text is a plain-text mission (its first line starts ``QGC WPL``)."""
    return text.lstrip("\ufeff").lstrip().startswith("QGC WPL")


def _field_int(value: str, what: str) -> int:
    try:
        return int(value)
    except ValueError:
        pass
    number = float(value)  # "16.0" is written by some tools; ValueError for words
    if number != int(number):
        raise ValueError(f"{what} {value!r} is not an integer")
    return int(number)


def read_wpl(text: str, source: str) -> Mission:
    """A ``QGC WPL 110`` file's text -> :class:`Mission`; RouteError ``FILE:LINE: what``."""
    lines = text.lstrip("\ufeff").splitlines()
    header = lines[0].strip() if lines else ""
    if header != WPL_HEADER:
        raise RouteError(f"{source}:1: expected the header {WPL_HEADER!r}, got {header!r}")
    home: HomePosition | None = None
    items: list[MissionItem] = []
    expected_seq = 0
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        where = f"{source}:{number}"
        fields = line.split()
        if len(fields) != _FIELDS:
            raise RouteError(
                f"{where}: expected {_FIELDS} tab-separated fields (INDEX CURRENT FRAME COMMAND"
                f" PARAM1-4 LAT LON ALT AUTOCONTINUE), got {len(fields)}"
            )
        try:
            seq = _field_int(fields[0], "INDEX")
            frame = _field_int(fields[2], "COORD FRAME")
            command = _field_int(fields[3], "COMMAND")
            values = [float(v) for v in fields[4:11]]
        except ValueError as e:
            raise RouteError(f"{where}: not a number ({e})") from None
        if seq != expected_seq:
            raise RouteError(f"{where}: INDEX is {seq}, expected {expected_seq} (items in order)")
        expected_seq += 1
        item = MissionItem.from_values(seq, where, command, frame, values)
        if seq == 0:
            home = _home(item)
        else:
            items.append(item)
    return Mission(source=source, kind="QGC WPL 110 file", home=home, items=tuple(items))


def _home(item: MissionItem) -> HomePosition:
    if item.frame not in AMSL_FRAMES:
        raise RouteError(
            f"{item.where}: home (item 0) must be in MAV_FRAME_GLOBAL (above mean sea level),"
            f" got {frame_name(item.frame)}"
        )
    assert item.lat_deg is not None and item.lon_deg is not None and item.alt_m is not None
    return HomePosition(item.lat_deg, item.lon_deg, item.alt_m)


def _line(seq: int, current: int, lat: float, lon: float, alt: float) -> str:
    # MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL (AMSL): hold 0 s, acceptance and pass radius 0
    # (the firmware's defaults), yaw 0; 1e-10 deg and 1e-6 m keep every digit a GeoJSON needs
    fields = [seq, current, int(MavFrame.GLOBAL), int(MavCmd.NAV_WAYPOINT), 0, 0, 0, 0]
    position = [f"{lat:.10f}", f"{lon:.10f}", f"{alt:.6f}"]
    return "\t".join([*(str(f) for f in fields), *position, "1"])


def wpl_text(
    waypoints_lat_lon_alt: Sequence[tuple[float, float, float]], home: HomePosition
) -> str:
    """The file: home as item 0, then every waypoint (degrees, metres AMSL) in order."""
    for lat, lon, alt in [(home.lat_deg, home.lon_deg, home.alt_m), *waypoints_lat_lon_alt]:
        if not all(math.isfinite(v) for v in (lat, lon, alt)):
            raise RouteError(f"cannot write a waypoint at ({lat}, {lon}, {alt})")
    lines = [WPL_HEADER, _line(0, 1, home.lat_deg, home.lon_deg, home.alt_m)]
    lines += [_line(i, 0, *wp) for i, wp in enumerate(waypoints_lat_lon_alt, start=1)]
    return "\n".join(lines) + "\n"
