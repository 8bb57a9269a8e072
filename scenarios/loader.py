"""Scenario files (TOML + GeoJSON) -> :class:`scenarios.model.Scenario`, and back to plain data.

SPEC.md "Scenario file" is the contract. Parsing is driven by the dataclasses of
:mod:`scenarios.model`: a section's allowed keys are its dataclass's fields, their types are
the field annotations and their defaults the field defaults, so the format, the defaults and
the checks cannot drift apart. Every problem becomes one :class:`ScenarioError` line:
``FILE[:LINE]: FIELD: what is wrong``.
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry import Point

from .aircraft_dirs import check_aircraft_available
from .errors import ScenarioError
from .fields import GEOMETRY_ALIASES, Source, as_table, build, show, to_enum, to_float, to_str
from .frame import (
    scale_error_at,
)
from .geometry_fields import (
    Coords,
    base_stations,
    check_lonlat,
    infrastructure_line,
    no_fly_zones,
    read_geojson,
)
from .limits import (
    MAX_SCENARIO_BYTES,
    read_bounded,
)
from .link import height_range_problem
from .model import (
    Aircraft,
    BaseStation,
    Crs,
    FieldError,
    Infrastructure,
    Mission,
    NoFlyZone,
    PlannerSettings,
    Radio,
    Scenario,
    SimSettings,
    Storage,
    Validation,
)
from .terrain_fields import KEYS as TERRAIN_KEYS
from .terrain_fields import terrain_section

TOP_LEVEL_KEYS = frozenset(
    {"name", "description", "crs", "origin", "infrastructure", "mission", "aircraft",
     "no_fly", "base_station", "radio", "storage", "planner", "sim", "validation", "terrain"}
)  # fmt: skip
# the local frame may stretch distances by at most this at the scenario's far edge: 1 % is a
# corridor reaching ~900 km east or west of the origin's meridian; beyond it the origin is a
# mistake (a swapped lon/lat, another site's), and ROW/DOF verdicts would shift with it
MAX_FRAME_SCALE_ERROR = 0.01


# the sections of a scenario file read into the model's dataclasses ([terrain] has its own)
SECTION_MODELS: dict[str, type] = {
    "infrastructure": Infrastructure,
    "mission": Mission,
    "aircraft": Aircraft,
    "no_fly": NoFlyZone,
    "base_station": BaseStation,
    "radio": Radio,
    "storage": Storage,
    "planner": PlannerSettings,
    "sim": SimSettings,
    "validation": Validation,
}


def scenario_keys() -> dict[str, frozenset[str]]:
    """Every key a scenario file may hold, as the loader reads it: ``""`` for the top level's
    own values, else per section (a table, or each table of an array of them). What
    docs/scenario.md documents (tests/test_docs.py holds the two to each other)."""
    keys = {"": TOP_LEVEL_KEYS - set(SECTION_MODELS) - {"terrain"}}
    for section, cls in SECTION_MODELS.items():
        fields = {f.name for f in dataclasses.fields(cls) if f.init}
        keys[section] = frozenset(fields | GEOMETRY_ALIASES.get(cls, set()))
    keys["terrain"] = frozenset(TERRAIN_KEYS)
    return keys


def _unset_nulls(data: dict[str, Any]) -> dict[str, Any]:
    """SPEC.md "Flight log": an optional field given as JSON null is not set (a log's
    ``/scenario`` from another tool; TOML has no null). Keys, section keys and the keys of
    each table in a list of tables (``no_fly``, ``base_station``) whose value is null go."""

    def table(t: Any) -> Any:
        return {k: v for k, v in t.items() if v is not None} if isinstance(t, dict) else t

    out = {}
    for key, value in data.items():
        if value is not None:
            out[key] = [table(t) for t in value] if isinstance(value, list) else table(value)
    return out


def parse_scenario(
    data: Any,
    label: str = "<scenario>",
    base_dir: Path | None = None,
    text: str | None = None,
    *,
    allow_outside_paths: bool = False,
) -> Scenario:
    """Plain data (a parsed TOML document, or a log's ``/scenario``) -> a validated Scenario.

    ``label`` names the source in messages; ``base_dir`` is where referenced GeoJSON files
    are looked up (inside it only, unless ``allow_outside_paths``). Does not check that the
    JSBSim aircraft exists (see :func:`load_scenario`): a log must stay checkable on a machine
    without that aircraft.
    """
    src = Source(label, base_dir, text, allow_outside_paths)
    if not isinstance(data, dict):
        raise src.error("(top level)", "must be a table")
    data = _unset_nulls(data)
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            raise src.error(str(key), f"unknown key (allowed: {', '.join(sorted(TOP_LEVEL_KEYS))})")
    try:
        if "name" not in data:
            raise FieldError("name", "is required")
        name = to_str(data["name"], "name").strip()
        if not name:
            raise FieldError("name", "must not be empty")
        description = to_str(data.get("description", ""), "description")
        crs = to_enum(Crs, data.get("crs", Crs.WGS84.value), "crs")
    except FieldError as e:
        raise src.error(e.field, e.reason) from None
    assert isinstance(crs, Crs)

    for section in ("infrastructure", "mission", "aircraft"):
        if section not in data:
            raise src.error(section, "is required")
    tables: dict[str, dict[str, Any]] = {}
    for section in (
        "infrastructure", "mission", "aircraft", "radio", "storage", "planner", "sim", "validation"
    ):  # fmt: skip
        try:
            tables[section] = as_table(data.get(section, {}), section)
        except FieldError as e:
            raise src.error(section, e.reason) from None

    origin = _origin(data, crs, tables["infrastructure"], src)
    coords = Coords(crs, origin)

    line = infrastructure_line(tables["infrastructure"], coords, src)
    infrastructure = build(
        Infrastructure, tables["infrastructure"], "infrastructure", src, {"line": line}
    )
    mission_geo = {}
    for key in ("start", "goal"):
        if key not in tables["mission"]:
            raise src.error(f"mission.{key}", "is required")
        try:
            mission_geo[key] = coords.point(tables["mission"][key], key)
        except FieldError as e:
            raise src.error(f"mission.{e.field}", e.reason) from None
    mission = build(Mission, tables["mission"], "mission", src, mission_geo)
    aircraft = build(Aircraft, tables["aircraft"], "aircraft", src)
    no_fly = no_fly_zones(data.get("no_fly", []), coords, src)
    stations = base_stations(data.get("base_station", []), coords, src)
    radio = build(Radio, tables["radio"], "radio", src)
    terrain = terrain_section(
        data.get("terrain"), src, origin, infrastructure, stations,
        [mission.start, mission.goal],
    )  # fmt: skip
    scenario = Scenario(
        name=name,
        crs=crs,
        origin=origin,
        infrastructure=infrastructure,
        mission=mission,
        aircraft=aircraft,
        no_fly=tuple(no_fly),
        base_stations=tuple(stations),
        radio=radio,
        storage=build(Storage, tables["storage"], "storage", src),
        planner=build(PlannerSettings, tables["planner"], "planner", src),
        sim=build(SimSettings, tables["sim"], "sim", src),
        validation=build(Validation, tables["validation"], "validation", src),
        description=description,
        terrain=terrain,
    )
    _check_cross_section(scenario, src)
    return scenario


def _origin(data: dict, crs: Crs, infra: dict, src: Source) -> tuple[float, float]:
    if "origin" in data:
        try:
            if not isinstance(data["origin"], list | tuple) or len(data["origin"]) != 2:
                raise FieldError("origin", f"must be a [lon, lat] pair, got {show(data['origin'])}")
            lon, lat = (to_float(v, "origin") for v in data["origin"])
            check_lonlat(lon, lat, "origin")
        except FieldError as e:
            raise src.error(e.field, e.reason) from None
        if abs(lat) > 89.0:
            raise src.error("origin", f"latitude {lat} is too close to a pole for the local frame")
        return lon, lat
    if crs is Crs.LOCAL:
        raise src.error("origin", 'is required when crs = "local"')
    # default: the first vertex of the infrastructure line, read in lon/lat
    first: Any = None
    first_field = "line[0]"
    if isinstance(infra.get("line"), list) and infra["line"]:
        first = infra["line"][0]
    elif "line" in infra:  # there, but not points: say so, not that it is missing
        raise src.error(
            "infrastructure.line",
            f"must be a list of [lon, lat] points, got {show(infra['line'])}",
        )
    elif "file" in infra:
        first_field = "file"
        try:
            features = read_geojson(src, infra["file"], "file")
            if not features:
                raise FieldError("file", f"{infra['file']} contains no features")
            first = list(shapely.get_coordinates(features[0][1])[0])
        except FieldError as e:
            raise src.error(f"infrastructure.{e.field}", e.reason) from None
    if first is None:
        raise src.error("infrastructure.line", 'is required (line = [...] or file = "...")')
    try:
        lon, lat = Coords(Crs.WGS84, (0.0, 0.0)).pair(first, first_field)
    except FieldError as e:
        raise src.error(f"infrastructure.{e.field}", e.reason) from None
    if abs(lat) > 89.0:
        raise src.error("infrastructure.line[0]", "too close to a pole for the local frame")
    return lon, lat


def farthest_easting_m(s: Scenario) -> float:
    """How far east or west of the origin's meridian the scenario reaches, metres: its
    corridor (the line's bounds padded by dof_m), base stations and no-fly zones."""
    infra = s.infrastructure
    min_x, _, max_x, _ = infra.line.bounds
    reach = [abs(min_x - infra.dof_m), abs(max_x + infra.dof_m)]
    reach += [abs(station.position[0]) for station in s.base_stations]
    for zone in s.no_fly:
        zone_min_x, _, zone_max_x, _ = zone.polygon.bounds
        reach += [abs(zone_min_x), abs(zone_max_x)]
    return max(reach)


def _check_frame(s: Scenario, src: Source) -> None:
    reach_m = farthest_easting_m(s)
    stretch = float(scale_error_at(reach_m))
    if not stretch <= MAX_FRAME_SCALE_ERROR:
        raise src.error(
            "origin",
            f"the local frame centred at {list(s.origin)} stretches distances by {stretch:.1%}"
            f" where the scenario reaches, {reach_m / 1000:,.0f} km east or west of its meridian"
            f" (at most {MAX_FRAME_SCALE_ERROR:.0%}: ROW and DOF distances would be off by as"
            " much); put the origin on or near the corridor (the default is its first vertex)",
        )


def _check_cross_section(s: Scenario, src: Source) -> None:
    _check_frame(s, src)
    infra = s.infrastructure
    for key in ("start", "goal"):
        x, y = getattr(s.mission, key)
        sep = infra.separation_m(x, y)
        if not infra.row_m <= sep <= infra.dof_m:
            raise src.error(
                f"mission.{key}",
                f"is {sep:.1f} m from the infrastructure line, outside the corridor "
                f"[row_m={infra.row_m:g}, dof_m={infra.dof_m:g}]",
            )
        for zone in s.no_fly:
            if zone.polygon.intersects(Point(x, y)):
                raise src.error(f"mission.{key}", f"is inside no-fly zone {zone.name!r}")
    out_of_range = height_range_problem(s.radio, s.mission.altitude_m)
    if out_of_range:
        raise src.error("mission.altitude_m", out_of_range)


def load_scenario(path: str | Path, *, allow_outside_paths: bool = False) -> Scenario:
    """Read, parse and fully validate a scenario file, including its JSBSim aircraft.

    The files it names (GeoJSON ``file =``, ``aircraft_dir``) must lie inside its folder
    unless ``allow_outside_paths``.
    """
    path = Path(path)
    label = str(path)
    raw = read_bounded(path, label, MAX_SCENARIO_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{label}: not a UTF-8 text file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(_toml_syntax_message(label, str(e))) from None
    except RecursionError:
        raise ScenarioError(f"{label}: invalid TOML: nested too deeply") from None
    scenario = parse_scenario(
        data, label, path.parent, text, allow_outside_paths=allow_outside_paths
    )
    check_aircraft_available(scenario, path.parent, label, allow_outside_paths)
    return scenario


def scenario_inputs(path: str | Path) -> dict[str, Path]:
    """The files a loaded scenario was read from, ``{what: path}``: the scenario file and the
    GeoJSON files it names (what a command must never write over)."""
    path = Path(path)
    inputs = {"scenario file": path}
    try:
        data = tomllib.loads(read_bounded(path, str(path), MAX_SCENARIO_BYTES).decode("utf-8"))
    except (ScenarioError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return inputs  # not loadable: the load that follows says why
    infra = data.get("infrastructure", {})
    if isinstance(infra.get("file"), str):
        inputs["infrastructure file"] = path.parent / infra["file"]
    for i, zone in enumerate(data.get("no_fly", [])):
        if isinstance(zone, dict) and isinstance(zone.get("file"), str):
            inputs[f"no_fly[{i}] file"] = path.parent / zone["file"]
    terrain = data.get("terrain", {})
    if isinstance(terrain, dict) and isinstance(terrain.get("file"), str):
        inputs["terrain file"] = path.parent / terrain["file"]
    return inputs


def _toml_syntax_message(label: str, message: str) -> str:
    """tomllib's "X (at line 16, column 9)" -> "FILE:16: invalid TOML: X (column 9)"."""
    m = re.fullmatch(r"(.*) \(at line (\d+), column (\d+)\)", message)
    if m is None:
        return f"{label}: invalid TOML: {message}"
    return f"{label}:{m.group(2)}: invalid TOML: {m.group(1)} (column {m.group(3)})"
