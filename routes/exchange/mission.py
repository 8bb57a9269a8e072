"""The neutral mission model both ground-station formats read into and write from.

A mission is what a QGroundControl ``.plan`` and a ``QGC WPL 110`` file hold in common: an
optional home position and a list of MAVLink mission items (``MISSION_ITEM_INT``: a command, an
altitude frame, params 1-4 and a position). Numbers are MAVLink's (common.xml); only the ones
fitl reads or writes have names here, any other number is kept as it was read and named by
:func:`command_name` / :func:`frame_name` in messages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from ..errors import RouteError


class MavCmd(IntEnum):
    """MAV_CMD values fitl handles (MAVLink common.xml)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_LOITER_TO_ALT = 31
    NAV_SPLINE_WAYPOINT = 82
    NAV_VTOL_TAKEOFF = 84
    NAV_VTOL_LAND = 85
    NAV_DELAY = 93
    CONDITION_DELAY = 112
    CONDITION_DISTANCE = 114
    CONDITION_YAW = 115
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_RELAY = 181
    DO_REPEAT_RELAY = 182
    DO_SET_SERVO = 183
    DO_REPEAT_SERVO = 184
    DO_CHANGE_ALTITUDE = 186
    DO_LAND_START = 189
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_NONE = 197
    DO_SET_ROI = 201
    DO_DIGICAM_CONFIGURE = 202
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_FENCE_ENABLE = 207
    DO_AUTOTUNE_ENABLE = 212
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    VIDEO_START_CAPTURE = 2500
    VIDEO_STOP_CAPTURE = 2501


class MavFrame(IntEnum):
    """MAV_FRAME values of mission items (MAVLink common.xml)."""

    GLOBAL = 0  # WGS84, altitude above mean sea level
    LOCAL_NED = 1
    MISSION = 2  # not a position: the item's params are not coordinates
    GLOBAL_RELATIVE_ALT = 3  # WGS84, altitude above the home position
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10  # WGS84, altitude above the terrain under the aircraft
    GLOBAL_TERRAIN_ALT_INT = 11


class SpeedType(IntEnum):
    """MAV_CMD_DO_CHANGE_SPEED param 1 (SPEED_TYPE)."""

    AIRSPEED = 0
    GROUNDSPEED = 1
    CLIMB_SPEED = 2
    DESCENT_SPEED = 3


AMSL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_INT})
RELATIVE_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT})
GLOBAL_FRAMES = AMSL_FRAMES | RELATIVE_FRAMES | TERRAIN_FRAMES


def command_name(command: int) -> str:
    """``MAV_CMD_NAV_WAYPOINT (16)``, or ``MAV_CMD 4242`` for a number fitl does not know."""
    try:
        return f"MAV_CMD_{MavCmd(command).name} ({command})"
    except ValueError:
        return f"MAV_CMD {command}"


def frame_name(frame: int) -> str:
    try:
        return f"MAV_FRAME_{MavFrame(frame).name} ({frame})"
    except ValueError:
        return f"MAV_FRAME {frame}"


@dataclass(frozen=True)
class MissionItem:
    """One mission item as the file holds it.

    ``seq``: its sequence number as ground stations show it (home is 0, the first item 1).
    ``where``: how a message names its place in the file (``FILE:LINE`` or ``FILE``).
    ``params``: MAVLink params 1-4 (None where the file has null: "not set").
    ``lat_deg``/``lon_deg``/``alt_m``: params 5-7; ``alt_m`` in ``frame`` (None: not set).
    Params 5-7 are a position only in a global frame; elsewhere they keep their own meaning and
    are not checked as coordinates.
    ``terrain_alt``: the file asks for an altitude above terrain that it did not resolve (a
    QGroundControl "calculated above terrain" item without its AMSL altitude).
    """

    seq: int
    where: str
    command: int
    frame: int
    params: tuple[float | None, float | None, float | None, float | None]
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None
    terrain_alt: bool = False
    # a QGroundControl ComplexItem (survey, corridor scan...): ``sub`` 0 for the complex item
    # itself (not a MAVLink command), k for the k-th mission item saved in it
    complex_type: str = ""
    sub: int = 0

    @classmethod
    def from_values(
        cls,
        seq: int,
        where: str,
        command: int,
        frame: int,
        values: Sequence[float | None],
        **more: Any,
    ) -> MissionItem:
        """The item from MAVLink's seven values (param1-4, lat, lon, alt), as both the .plan
        and the WPL format store them."""
        p1, p2, p3, p4, lat, lon, alt = values
        return cls(seq, where, command, frame, (p1, p2, p3, p4), lat, lon, alt, **more)

    def __post_init__(self) -> None:
        if self.frame not in GLOBAL_FRAMES:
            return
        if self.lat_deg is not None and not (
            math.isfinite(self.lat_deg) and -90 <= self.lat_deg <= 90
        ):
            raise self.error(f"latitude {self.lat_deg} is not in [-90, 90]")
        if self.lon_deg is not None and not (
            math.isfinite(self.lon_deg) and -180 <= self.lon_deg <= 180
        ):
            raise self.error(f"longitude {self.lon_deg} is not in [-180, 180]")
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise self.error(f"altitude {self.alt_m} is not a number")

    @property
    def label(self) -> str:
        """``item 5 (MAV_CMD_NAV_WAYPOINT (16))``: how every message names this item."""
        if self.complex_type and self.sub:
            return (
                f"item {self.seq}.{self.sub} ({command_name(self.command)}, in the"
                f" {self.complex_type} ComplexItem)"
            )
        if self.complex_type:
            return f"item {self.seq} ({self.complex_type} ComplexItem)"
        return f"item {self.seq} ({command_name(self.command)})"

    def error(self, what: str) -> RouteError:
        """Bad input about this item: ``FILE[:LINE]: item N (MAV_CMD_...): what``."""
        return RouteError(f"{self.where}: {self.label}: {what}")

    def param(self, number: int, default: float = 0.0) -> float:
        """MAVLink param ``number`` (1-4); ``default`` where the file left it unset or NaN."""
        value = self.params[number - 1]
        return default if value is None or math.isnan(value) else value


@dataclass(frozen=True)
class HomePosition:
    """The mission's home: WGS84 degrees, altitude above mean sea level in metres."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class Mission:
    """A ground-station mission: where it came from, its home (if the file has one), its items."""

    source: str  # the file, for messages
    kind: str  # "QGroundControl plan" or "QGC WPL 110 file"
    home: HomePosition | None
    items: tuple[MissionItem, ...]

    def __post_init__(self) -> None:
        if not self.items:
            raise RouteError(f"{self.source}: the mission has no items (an empty {self.kind})")
