"""A ground-station mission -> the route fitl flies, every item handled and the user told how.

Each item is one of:
- a plain waypoint (MAV_CMD_NAV_WAYPOINT above mean sea level): flown, nothing said;
- applied, with a note: a waypoint whose altitude is relative to home (home's AMSL altitude
  added), a loiter (flown as its circles, :func:`loiter_path`), an airspeed change in force
  for the whole route (the flight's airspeed);
- skipped, with a note, where the path over ground does not change: takeoff (fitl starts
  airborne), landing (the flight ends at the last waypoint), payload and condition commands,
  ground/climb speed changes (fitl flies a set airspeed);
- refused (bad input) where fitl cannot fly it honestly: altitudes above terrain in a scenario
  without ``[terrain]`` (with it they are applied, the ground there added), jumps, unlimited
  loiters, return to launch, an airspeed change mid-route (one airspeed per flight), commands
  fitl does not know. ``skip_unsupported`` turns each refusal into a
  skipped item with a note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from scenarios.frame import lonlat_to_local
from scenarios.model import MAX_ALTITUDE_M, AltitudeRef, Scenario
from scenarios.terrain import ground_m

from ..errors import RouteError
from .mission import (
    AMSL_FRAMES,
    RELATIVE_FRAMES,
    TERRAIN_FRAMES,
    MavCmd,
    Mission,
    MissionItem,
    SpeedType,
    frame_name,
)

G_MPS2 = 9.80665
# heading change between two vertices of a loiter's circle: 24 vertices a turn
LOITER_STEP_DEG = 15.0
# a loiter to altitude climbs or descends along its circles at most this steeply (rise over
# run): 0.6 m/s at 25 m/s, inside the J3Cub's idle-thrust sink there (0.8 m/s, flightsim's
# envelope), the gentlest of the shipped fixed-wings fitl flies
LOITER_GRADIENT = 0.025
# a loiter without a radius flies this many times the tightest turn at the bank limit,
# r = V^2 / (g tan(bank)), so the autopilot has room to hold it
DEFAULT_LOITER_RADIUS_FACTOR = 1.5

_PAYLOAD = "a payload command: the path over ground does not change"
SKIPPED: dict[int, str] = {
    MavCmd.NAV_TAKEOFF: "fitl starts airborne, at the first waypoint",
    MavCmd.NAV_VTOL_TAKEOFF: "fitl starts airborne, at the first waypoint",
    MavCmd.NAV_LAND: "the flight ends at the last waypoint",
    MavCmd.NAV_VTOL_LAND: "the flight ends at the last waypoint",
    MavCmd.DO_LAND_START: "it marks where a landing starts: the path does not change",
    MavCmd.CONDITION_DELAY: "it delays the next DO command: the path does not change",
    MavCmd.CONDITION_DISTANCE: "it delays the next DO command: the path does not change",
    MavCmd.CONDITION_YAW: "a fixed-wing's heading follows its path",
    MavCmd.DO_FENCE_ENABLE: "fitl checks the scenario's corridor and no-fly zones instead",
    MavCmd.DO_AUTOTUNE_ENABLE: "it tunes the vehicle's autopilot: the path does not change",
    MavCmd.DO_SET_RELAY: _PAYLOAD,
    MavCmd.DO_REPEAT_RELAY: _PAYLOAD,
    MavCmd.DO_SET_SERVO: _PAYLOAD,
    MavCmd.DO_REPEAT_SERVO: _PAYLOAD,
    MavCmd.DO_SET_ROI_LOCATION: _PAYLOAD,
    MavCmd.DO_SET_ROI_NONE: _PAYLOAD,
    MavCmd.DO_SET_ROI: _PAYLOAD,
    MavCmd.DO_DIGICAM_CONFIGURE: _PAYLOAD,
    MavCmd.DO_DIGICAM_CONTROL: _PAYLOAD,
    MavCmd.DO_MOUNT_CONTROL: _PAYLOAD,
    MavCmd.DO_SET_CAM_TRIGG_DIST: _PAYLOAD,
    MavCmd.DO_GIMBAL_MANAGER_PITCHYAW: _PAYLOAD,
    MavCmd.IMAGE_START_CAPTURE: _PAYLOAD,
    MavCmd.IMAGE_STOP_CAPTURE: _PAYLOAD,
    MavCmd.VIDEO_START_CAPTURE: _PAYLOAD,
    MavCmd.VIDEO_STOP_CAPTURE: _PAYLOAD,
}
REFUSED: dict[int, str] = {
    MavCmd.NAV_LOITER_UNLIM: "it loiters until told otherwise, so the rest is never flown",
    MavCmd.NAV_RETURN_TO_LAUNCH: "it returns to launch; fitl's flight ends at the last waypoint",
    MavCmd.NAV_SPLINE_WAYPOINT: "a spline waypoint curves the path; fitl flies straight legs",
    MavCmd.NAV_DELAY: "it waits at its position, on a circle fitl cannot know",
    MavCmd.DO_SET_HOME: "it moves home mid-mission, and with it every relative altitude",
    MavCmd.DO_CHANGE_ALTITUDE: "it changes the altitude between waypoints",
}
LOITERS = frozenset({MavCmd.NAV_LOITER_TURNS, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LOITER_TO_ALT})


@dataclass(frozen=True)
class ImportedRoute:
    """The route a mission flies. ``waypoints_m``: (n x 3) local x_m, y_m and alt_m (above
    mean sea level, or above the ground in a scenario whose ``altitude_ref`` is "agl").
    ``notes``: one line per item that is not a plain waypoint, saying what
    fitl did with it. ``airspeed_mps``: an airspeed the mission sets for the whole route, or
    None (the scenario's)."""

    waypoints_m: NDArray[np.float64]
    notes: tuple[str, ...] = ()
    airspeed_mps: float | None = None


class _Unflyable(Exception):
    """An item fitl cannot fly honestly; refused, or skipped under ``skip_unsupported``."""


@dataclass(frozen=True)
class _Fix:
    x_m: float
    y_m: float
    alt_m: float


@dataclass(frozen=True)
class _Loiter:
    """A circle about (x_m, y_m); ``direction`` +1 counter-clockwise, -1 clockwise (seen from
    above); ``turns`` full circles before leaving, at ``alt_m``. ``to_alt``
    (MAV_CMD_NAV_LOITER_TO_ALT): the climb or descent to ``alt_m`` is flown on the way in, and
    on circles only where the way in is too short for it (:func:`loiter_path`)."""

    x_m: float
    y_m: float
    alt_m: float
    radius_m: float
    direction: int
    turns: float
    to_alt: bool


@dataclass
class _Reading:
    """What the items so far have built (one mission_route call owns it)."""

    scenario: Scenario
    mission: Mission
    nodes: list[_Fix | _Loiter] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    airspeed_mps: float | None = None

    @property
    def flown_airspeed_mps(self) -> float:
        return self.airspeed_mps or self.scenario.mission.airspeed_mps

    def note(self, item: MissionItem, what: str) -> None:
        self.notes.append(f"{item.where}: {item.label}: {what}")


def mission_route(
    mission: Mission, scenario: Scenario, *, skip_unsupported: bool = False
) -> ImportedRoute:
    """Fly ``mission`` in ``scenario``'s local frame; RouteError for an item it cannot fly."""
    reading = _Reading(scenario, mission)
    for item in mission.items:
        try:
            _read(item, reading)
        except _Unflyable as e:
            if not skip_unsupported:
                raise item.error(f"{e} (--skip-unsupported skips it)") from None
            reading.note(item, f"skipped: {e}")
    waypoints = _in_scenario_reference(scenario, _expand(reading.nodes))
    if len(waypoints) < 2:
        raise RouteError(
            f"{mission.source}: the {mission.kind} leaves {len(waypoints)} position(s) to fly;"
            " a route needs at least 2"
        )
    return ImportedRoute(waypoints, tuple(reading.notes), reading.airspeed_mps)


def _read(item: MissionItem, reading: _Reading) -> None:
    if item.complex_type and not item.sub:
        raise _Unflyable(
            "QGroundControl saved no mission items in it (TransectStyleComplexItem.Items), and"
            " fitl does not generate them"
        )
    command = item.command
    if command == MavCmd.NAV_WAYPOINT:
        fix, how = _fix(item, reading)
        reading.nodes.append(fix)
        hold_s = item.param(1)
        if hold_s > 0:
            how += ("; " if how else "") + f"hold {hold_s:g} s not flown (a fixed-wing flies on)"
        if how:
            reading.note(item, f"applied: {how}")
    elif command in LOITERS:
        reading.nodes.append(_loiter(item, reading))
    elif command == MavCmd.DO_CHANGE_SPEED:
        _change_speed(item, reading)
    elif command == MavCmd.DO_JUMP:
        raise _Unflyable(
            f"it jumps to item {item.param(1):g} ({item.param(2):g} times); fitl flies a route"
            " once, in order"
        )
    elif command in SKIPPED:
        reading.note(item, f"skipped: {SKIPPED[command]}")
    elif command in REFUSED:
        raise _Unflyable(REFUSED[command])
    else:
        raise _Unflyable("fitl does not know this command, so not how it changes the path")


def _in_scenario_reference(scenario: Scenario, wp: NDArray[np.float64]) -> NDArray[np.float64]:
    """Waypoints above MSL as the scenario's altitudes: above the ground with "agl"."""
    if scenario.mission.altitude_ref is not AltitudeRef.AGL:
        return wp
    out = np.array(wp, dtype=float)
    out[:, 2] -= ground_m(scenario.terrain, out[:, 0], out[:, 1])
    return out


def _altitude(item: MissionItem, reading: _Reading, x_m: float, y_m: float) -> tuple[float, str]:
    """The item's altitude above mean sea level, and how it was converted ("" if AMSL);
    (x_m, y_m) is where it is, in the local frame (the terrain under it)."""
    frame = item.frame
    if item.terrain_alt:
        raise _Unflyable(
            "its altitude is above terrain (QGroundControl's 'calculated above terrain', not"
            " resolved to AMSL in the file) and the file does not say which terrain"
        )
    if item.alt_m is None:
        raise _Unflyable("it has no altitude")
    if frame in TERRAIN_FRAMES:
        terrain = reading.scenario.terrain
        if terrain is None:
            raise _Unflyable(
                f"its altitude is above terrain ({frame_name(frame)}) and the scenario has no"
                " [terrain]"
            )
        ground = terrain.height_at_m(x_m, y_m)
        if not math.isfinite(ground):
            raise _Unflyable(f"its altitude is above terrain ({frame_name(frame)}) and the"
                             " scenario's terrain has no data under it")  # fmt: skip
        alt = item.alt_m + ground
        return alt, (
            f"{item.alt_m:g} m above the terrain -> {alt:.1f} m AMSL (the scenario's ground"
            f" {ground:.1f} m AMSL there)"
        )
    if frame in AMSL_FRAMES:
        return item.alt_m, ""
    if frame in RELATIVE_FRAMES:
        home = reading.mission.home
        if home is None:
            raise _Unflyable("its altitude is relative to home, and the file has no home position")
        alt = item.alt_m + home.alt_m
        return alt, f"{item.alt_m:g} m above home -> {alt:g} m AMSL (home {home.alt_m:g} m AMSL)"
    raise _Unflyable(f"its position is in {frame_name(frame)}; fitl reads global frames only")


def _fix(item: MissionItem, reading: _Reading) -> tuple[_Fix, str]:
    if item.lat_deg is None or item.lon_deg is None:
        raise _Unflyable("it has no latitude/longitude")
    x, y = (float(v) for v in lonlat_to_local(item.lon_deg, item.lat_deg, reading.scenario.origin))
    alt, how = _altitude(item, reading, x, y)
    if not 0 < alt <= MAX_ALTITUDE_M:
        # above the sea level at least (the flat ground without [terrain])
        raise item.error(
            f"altitude {alt:g} m AMSL is outside (0, {MAX_ALTITUDE_M:g}] m above mean sea level"
        )
    return _Fix(x, y, alt), how


def default_loiter_radius_m(scenario: Scenario, airspeed_mps: float) -> float:
    """DEFAULT_LOITER_RADIUS_FACTOR x the level turn radius at the bank limit,
    r = V^2 / (g tan(bank)) (coordinated turn), metres."""
    bank = math.radians(scenario.aircraft.max_bank_deg)
    return DEFAULT_LOITER_RADIUS_FACTOR * airspeed_mps**2 / (G_MPS2 * math.tan(bank))


def _loiter(item: MissionItem, reading: _Reading) -> _Loiter:
    fix, how = _fix(item, reading)
    command = item.command
    # MAVLink: radius param 3 (param 2 for LOITER_TO_ALT), positive clockwise, negative
    # counter-clockwise
    number = 2 if command == MavCmd.NAV_LOITER_TO_ALT else 3
    radius = item.param(number)
    if not math.isfinite(radius):
        raise item.error(f"param {number} (radius) must be a number of metres, got {radius}")
    airspeed = reading.flown_airspeed_mps
    said = []
    if radius == 0:
        radius = default_loiter_radius_m(reading.scenario, airspeed)
        said.append(f"no radius given: {radius:.0f} m clockwise")
    direction = -1 if radius > 0 else 1
    radius = abs(radius)
    if command == MavCmd.NAV_LOITER_TURNS:
        turns = item.param(1)
        if not (math.isfinite(turns) and turns >= 0):
            raise item.error(f"param 1 (turns) must be a number >= 0, got {turns}")
        shape = f"{turns:g} turn(s)"
    elif command == MavCmd.NAV_LOITER_TIME:
        seconds = item.param(1)
        if not (math.isfinite(seconds) and seconds >= 0):
            raise item.error(f"param 1 (time) must be a number of seconds >= 0, got {seconds}")
        turns = seconds * airspeed / (2 * math.pi * radius)
        shape = f"{seconds:g} s = {turns:.2f} turn(s) at {airspeed:g} m/s"
    else:
        turns = 0.0
        shape = (
            f"climbing or descending at most {LOITER_GRADIENT:.1%} steep on the way in (on"
            " circles if the way is too short)"
        )
    side = "clockwise" if direction < 0 else "counter-clockwise"
    alt_text = how or f"{fix.alt_m:g} m AMSL"
    reading.note(
        item,
        "applied: flown as its circles, "
        + ", ".join([*said, f"{shape} of {radius:.0f} m {side} at {alt_text}"])
        + ", left on the tangent to what follows",
    )
    to_alt = command == MavCmd.NAV_LOITER_TO_ALT
    return _Loiter(fix.x_m, fix.y_m, fix.alt_m, radius, direction, turns, to_alt)


def _change_speed(item: MissionItem, reading: _Reading) -> None:
    speed_type, speed = item.param(1), item.param(2, -1.0)
    current = reading.flown_airspeed_mps
    if speed <= 0:
        reading.note(item, f"skipped: param 2 (speed) is {speed:g}: no change")
        return
    if speed_type != SpeedType.AIRSPEED:
        try:
            kind = SpeedType(int(speed_type)).name.lower().replace("_", " ")
        except ValueError:
            raise _Unflyable(f"param 1 (speed type) {speed_type:g} is not a SPEED_TYPE") from None
        reading.note(
            item,
            f"skipped: it sets a {kind} of {speed:g} m/s; fitl flies a set airspeed"
            f" ({current:g} m/s) and the path over ground does not change",
        )
        return
    # before the second position no leg has been flown: the speed holds for the whole route
    if len(reading.nodes) <= 1:
        reading.airspeed_mps = speed
        reading.note(item, f"applied: the whole flight flies at {speed:g} m/s airspeed")
    elif math.isclose(speed, current):
        reading.note(item, f"applied: {speed:g} m/s is the airspeed already flown")
    else:
        raise _Unflyable(
            f"it changes the airspeed to {speed:g} m/s mid-route; fitl flies one airspeed per"
            f" flight ({current:g} m/s)"
        )


# -- geometry --------------------------------------------------------------------------------


def _circle_velocity(theta: float, direction: int) -> NDArray[np.float64]:
    return direction * np.array([-math.sin(theta), math.cos(theta)])


def tangent_angle(
    centre: tuple[float, float],
    radius_m: float,
    point: tuple[float, float],
    direction: int,
    *,
    entering: bool,
) -> float:
    """Where a path from ``point`` joins (``entering``) or leaves toward ``point`` a circle
    flown in ``direction`` (+1 counter-clockwise): the tangent point's angle about the centre,
    radians from east. From inside the circle, the radial point toward ``point``."""
    cx, cy = centre
    dx, dy = point[0] - cx, point[1] - cy
    dist = math.hypot(dx, dy)
    phi = math.atan2(dy, dx)
    if dist <= radius_m:
        return phi
    alpha = math.acos(radius_m / dist)
    best, best_dot = phi, -math.inf
    for theta in (phi + alpha, phi - alpha):
        on = np.array([cx + radius_m * math.cos(theta), cy + radius_m * math.sin(theta)])
        travel = on - np.asarray(point) if entering else np.asarray(point) - on
        dot = float(travel @ _circle_velocity(theta, direction))
        if dot > best_dot:
            best, best_dot = theta, dot
    return best


def loiter_path(
    loiter: _Loiter, before: _Fix | None, after: tuple[float, float] | None
) -> list[_Fix]:
    """The loiter's circles as vertices LOITER_STEP_DEG apart: joined on the tangent from
    ``before``, ``turns`` full circles, then on round to the tangent toward ``after``; the
    altitude is ``alt_m`` throughout, but for a loiter to altitude whose way in from ``before``
    is too short to climb or descend at LOITER_GRADIENT: it reaches the circle with what the way
    allowed, and circles (as many whole turns as the rest needs at that gradient) down or up.
    Each circle of a loiter to altitude is then at another altitude over the same ground."""
    centre = (loiter.x_m, loiter.y_m)
    r, d = loiter.radius_m, loiter.direction
    if before is not None:
        theta_in = tangent_angle(centre, r, (before.x_m, before.y_m), d, entering=True)
    elif after is not None:
        theta_in = tangent_angle(centre, r, after, d, entering=False)
    else:
        theta_in = math.pi / 2
    circles = 2 * math.pi * loiter.turns
    extra = 0.0  # from where the turns end (a fractional turn too) on round to the exit
    if after is not None:
        theta_out = tangent_angle(centre, r, after, d, entering=False)
        extra = ((theta_out - (theta_in + d * circles)) * d) % (2 * math.pi)
    alt_in = loiter.alt_m
    if loiter.to_alt and before is not None:
        entry = (loiter.x_m + r * math.cos(theta_in), loiter.y_m + r * math.sin(theta_in))
        reach_m = math.dist((before.x_m, before.y_m), entry) * LOITER_GRADIENT
        change_m = loiter.alt_m - before.alt_m
        if abs(change_m) > reach_m:
            alt_in = before.alt_m + math.copysign(reach_m, change_m)
            rest_m = abs(change_m) - reach_m
            circles = 2 * math.pi * math.ceil(rest_m / (LOITER_GRADIENT * 2 * math.pi * r) - 1e-9)
    sweep = circles + extra
    # one vertex for no sweep at all (in on the tangent, straight out again)
    n = math.ceil(math.degrees(sweep) / LOITER_STEP_DEG - 1e-9) if sweep > 1e-9 else 0
    out = []
    for k in range(n + 1):
        fraction = k / n if n else 1.0
        theta = theta_in + d * sweep * fraction
        alt = alt_in + (loiter.alt_m - alt_in) * fraction
        out.append(_Fix(loiter.x_m + r * math.cos(theta), loiter.y_m + r * math.sin(theta), alt))
    return out


def _expand(nodes: list[_Fix | _Loiter]) -> NDArray[np.float64]:
    out: list[_Fix] = []
    for i, node in enumerate(nodes):
        if isinstance(node, _Fix):
            out.append(node)
            continue
        nxt = nodes[i + 1] if i + 1 < len(nodes) else None
        after = (nxt.x_m, nxt.y_m) if nxt is not None else None
        out.extend(loiter_path(node, out[-1] if out else None, after))
    return np.array([[f.x_m, f.y_m, f.alt_m] for f in out], dtype=float).reshape(-1, 3)
