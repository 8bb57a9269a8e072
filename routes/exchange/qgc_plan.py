"""QGroundControl ``.plan`` files (JSON), read and written.

The layout follows QGroundControl's "Plan File Format" (its developer guide): a top-level
object with ``fileType: "Plan"``, ``version`` 1, ``groundStation``, ``mission`` (version 2:
``firmwareType`` and ``vehicleType`` as MAV_AUTOPILOT / MAV_TYPE numbers, ``cruiseSpeed``,
``globalPlanAltitudeMode``, ``plannedHomePosition`` [lat, lon, AMSL alt], ``items``), a required
``geoFence`` (version 2: ``polygons`` of [lat, lon] vertices wound clockwise, each with
``inclusion``, and ``circles``) and required ``rallyPoints`` (version 2, may be empty).

A ``SimpleItem`` is one MAVLink MISSION_ITEM: ``command`` (MAV_CMD), ``frame`` (MAV_FRAME),
``params`` (param1-4, lat, lon, alt; JSON null = NaN = not set), ``autoContinue``, ``doJumpId``,
and QGroundControl's own ``AltitudeMode`` (see :class:`QgcAltitudeMode`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from ..errors import RouteError
from .mission import HomePosition, MavCmd, MavFrame, Mission, MissionItem

PLAN_FILE_TYPE = "Plan"
GROUND_STATION = "fitl"
MAV_TYPE_FIXED_WING = 1


class Firmware(IntEnum):
    """``mission.firmwareType``: the MAV_AUTOPILOT the plan is made for."""

    ARDUPILOT = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    PX4 = 12  # MAV_AUTOPILOT_PX4


class QgcAltitudeMode(IntEnum):
    """QGroundControl's per-item ``AltitudeMode`` (and ``globalPlanAltitudeMode``)."""

    MIXED = 0
    RELATIVE = 1  # MAV_FRAME_GLOBAL_RELATIVE_ALT: above home
    ABSOLUTE = 2  # MAV_FRAME_GLOBAL: above mean sea level
    CALC_ABOVE_TERRAIN = 3  # the user gave a height above terrain; QGC wrote it as AMSL
    TERRAIN_FRAME = 4  # MAV_FRAME_GLOBAL_TERRAIN_ALT: the vehicle follows terrain itself


@dataclass(frozen=True)
class Geofence:
    """Fence polygons as rings of (lat_deg, lon_deg), clockwise, without a closing vertex."""

    inclusion: tuple[tuple[tuple[float, float], ...], ...] = ()
    exclusion: tuple[tuple[tuple[float, float], ...], ...] = ()


# -- reading -------------------------------------------------------------------------------------


def _number(value: Any) -> float | None:
    """A JSON number, or None for null; anything else is not a number (raises ValueError)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{value!r} is not a number")
    return float(value)


def _integer(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise ValueError(f"{what}: {value!r} is not an integer")
    return int(value)


def is_plan_document(doc: Any) -> bool:
    """Whether a parsed JSON document claims to be a ground-station file (has ``fileType``)."""
    return isinstance(doc, dict) and "fileType" in doc


def read_plan(doc: Any, source: str) -> Mission:
    """A parsed ``.plan`` document -> :class:`Mission`; RouteError ``FILE: where: what``."""
    if not isinstance(doc, dict) or doc.get("fileType") != PLAN_FILE_TYPE:
        got = doc.get("fileType") if isinstance(doc, dict) else None
        raise RouteError(
            f"{source}: fileType: is {got!r}, expected {PLAN_FILE_TYPE!r} (a QGroundControl plan)"
        )
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise RouteError(f"{source}: mission: missing or not an object")
    items = mission.get("items")
    if not isinstance(items, list):
        raise RouteError(f"{source}: mission.items: missing or not a list")
    return Mission(
        source=source,
        kind="QGroundControl plan",
        home=_read_home(mission.get("plannedHomePosition"), source),
        items=tuple(item for i, raw in enumerate(items) for item in _read_items(raw, i, source)),
    )


def _read_home(raw: Any, source: str) -> HomePosition | None:
    if raw is None:
        return None
    try:
        if not isinstance(raw, list) or len(raw) != 3:
            raise ValueError("expected [latitude, longitude, AMSL altitude]")
        lat, lon, alt = (_number(v) for v in raw)
        if lat is None or lon is None or alt is None:
            raise ValueError("has a null")
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise ValueError(f"[{lat}, {lon}, {alt}] is not a position")
    except ValueError as e:
        raise RouteError(f"{source}: mission.plannedHomePosition: {e}") from None
    return HomePosition(lat, lon, alt)


def _read_items(raw: Any, index: int, source: str) -> list[MissionItem]:
    """``mission.items[index]``: one SimpleItem, or a ComplexItem's saved mission items."""
    seq = index + 1  # QGroundControl numbers mission items from 1 (its plan view, doJumpId)
    if isinstance(raw, dict) and raw.get("type") == "ComplexItem":
        return _complex_items(raw, seq, source)
    return [_read_item(raw, seq, f"item {seq} (mission.items[{index}])", source)]


def _read_item(
    raw: Any, seq: int, where: str, source: str, sub: int = 0, complex_type: str = ""
) -> MissionItem:
    try:
        if not isinstance(raw, dict):
            raise ValueError("not an object")
        kind = raw.get("type")
        if kind != "SimpleItem":
            raise ValueError(f"type: {kind!r} is neither 'SimpleItem' nor 'ComplexItem'")
        command = _integer(raw.get("command"), "command")
        frame = _integer(raw.get("frame"), "frame")
        params = raw.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise ValueError("params: expected 7 numbers or nulls (param1-4, lat, lon, alt)")
        p = [_number(v) for v in params]
        mode = raw.get("AltitudeMode")
        unresolved = mode == QgcAltitudeMode.CALC_ABOVE_TERRAIN and p[6] is None
    except ValueError as e:
        raise RouteError(f"{source}: {where}: {e}") from None
    return MissionItem.from_values(
        seq, source, command, frame, p, terrain_alt=unresolved, sub=sub, complex_type=complex_type
    )


def _complex_items(raw: dict[str, Any], seq: int, source: str) -> list[MissionItem]:
    """A survey or corridor scan: the mission items QGroundControl saved in it
    (``TransectStyleComplexItem.Items``), numbered ``seq.1``, ``seq.2``...; a complex item
    without them (a structure scan, a landing pattern) is one item fitl cannot fly."""
    name = raw.get("complexItemType")
    kind = name if isinstance(name, str) and name else "unnamed"
    transect = raw.get("TransectStyleComplexItem")
    saved = transect.get("Items") if isinstance(transect, dict) else None
    if isinstance(saved, list) and saved:
        out = []
        for k, item in enumerate(saved, start=1):
            where = f"item {seq}.{k} (mission.items[{seq - 1}]...Items[{k - 1}])"
            out.append(_read_item(item, seq, where, source, sub=k, complex_type=kind))
        return out
    placeholder = MissionItem(
        seq=seq,
        where=source,
        command=0,
        frame=MavFrame.MISSION,
        params=(None, None, None, None),
        lat_deg=None,
        lon_deg=None,
        alt_m=None,
        complex_type=kind,
    )
    return [placeholder]


# -- writing -------------------------------------------------------------------------------------


def _ring(ring: Sequence[tuple[float, float]], inclusion: bool) -> dict[str, Any]:
    return {"inclusion": inclusion, "polygon": [[lat, lon] for lat, lon in ring], "version": 1}


def plan_document(
    waypoints_lat_lon_alt: Sequence[tuple[float, float, float]],
    *,
    home: HomePosition,
    cruise_speed_mps: float,
    firmware: Firmware,
    fence: Geofence,
) -> dict[str, Any]:
    """A ``.plan`` document: every waypoint a MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL (AMSL).

    ``waypoints_lat_lon_alt``: degrees and metres above mean sea level, start first.
    """
    items = []
    for i, (lat, lon, alt) in enumerate(waypoints_lat_lon_alt):
        items.append(
            {
                "AMSLAltAboveTerrain": None,
                "Altitude": alt,
                "AltitudeMode": int(QgcAltitudeMode.ABSOLUTE),
                "autoContinue": True,
                "command": int(MavCmd.NAV_WAYPOINT),
                "doJumpId": i + 1,
                "frame": int(MavFrame.GLOBAL),
                # hold 0 s, acceptance radius 0 and pass radius 0 (the firmware's defaults),
                # yaw NaN (unchanged; a fixed-wing ignores it), then the position
                "params": [0, 0, 0, None, lat, lon, alt],
                "type": "SimpleItem",
            }
        )
    polygons = [_ring(r, True) for r in fence.inclusion] + [
        _ring(r, False) for r in fence.exclusion
    ]
    return {
        "fileType": PLAN_FILE_TYPE,
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "groundStation": GROUND_STATION,
        "mission": {
            "cruiseSpeed": cruise_speed_mps,
            "firmwareType": int(firmware),
            "globalPlanAltitudeMode": int(QgcAltitudeMode.ABSOLUTE),
            "items": items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
            "vehicleType": MAV_TYPE_FIXED_WING,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
