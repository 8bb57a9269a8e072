"""Topics, schemas and event levels of the flight log (SPEC.md "Flight log").

The JSON schemas live in ``logs/data`` as package data, so Foxglove and any other MCAP tool
see exactly what the writer declares; this module only names and loads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from functools import cache
from importlib.resources import files
from pathlib import Path

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"


class EventLevel(IntEnum):
    """foxglove.LogLevel: the ``level`` of an ``/events`` message."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


@dataclass(frozen=True)
class Topic:
    name: str
    schema: str


SCENARIO = Topic("/scenario", "fitl.Scenario")
ROUTE = Topic("/route", "foxglove.GeoJSON")
FIX = Topic("/aircraft/fix", "foxglove.LocationFix")
STATE = Topic("/aircraft/state", "fitl.AircraftState")
LINK = Topic("/link", "fitl.LinkState")
EVENTS = Topic("/events", "foxglove.Log")
TOPICS = (SCENARIO, ROUTE, FIX, STATE, LINK, EVENTS)
# the live view's running check (flightsim.live), never in a log: the log's check is fitl check
VIOLATIONS = Topic("/violations", "fitl.Violation")

# SPEC.md's field lists; the reader guarantees these columns (NaN/None where a writer left
# one out), so checks never meet a missing column.
STATE_FIELDS = (
    "t_s", "x_m", "y_m", "alt_m", "airspeed_mps", "groundspeed_mps", "roll_deg", "pitch_deg",
    "heading_deg", "throttle", "waypoint", "crosstrack_m",
)  # fmt: skip
LINK_FIELDS = (
    "t_s", "station", "distance_m", "pathloss_db", "snr_db", "rate_mbps", "buffer_mb",
    "dropped_mb",
)  # fmt: skip
FIX_FIELDS = ("latitude", "longitude", "altitude")


@cache
def schema_bytes(schema_name: str) -> bytes:
    """The JSON schema document of ``schema_name`` (e.g. ``foxglove.LocationFix``), as stored."""
    return (files("logs") / "data" / f"{schema_name}.json").read_bytes()


LAYOUT_FILE = "foxglove_layout.json"


def foxglove_layout_path() -> Path:
    """The Foxglove layout shipped with fitl (Map with track and route; plots of separation,
    SNR and rate, buffer; the /events log): import it in Foxglove, Layouts -> Import."""
    return Path(str(files("logs") / "data" / LAYOUT_FILE))


TIME_INDEX = "log_time_s"  # the index of every frame: message log time, seconds
# the topics whose messages must each hold every SPEC.md field (else LogError)
REQUIRED_FIELDS = {STATE.name: STATE_FIELDS, LINK.name: LINK_FIELDS}
