"""Scenario files (TOML + GeoJSON) -> :class:`scenarios.model.Scenario`, and back to plain data.

SPEC.md "Scenario file" is the contract. Parsing is driven by the dataclasses of
:mod:`scenarios.model`: a section's allowed keys are its dataclass's fields, their types are
the field annotations and their defaults the field defaults, so the format, the defaults and
the checks cannot drift apart. Every problem becomes one :class:`ScenarioError` line:
``FILE[:LINE]: FIELD: what is wrong``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re
import tomllib
import types
import typing
import warnings
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, shape
from shapely.ops import linemerge
from shapely.validation import explain_validity

from .aircraft_xml import AircraftFileError, aircraft_files
from .errors import ScenarioError
from .frame import (
    geometry_local_to_lonlat,
    geometry_lonlat_to_local,
    lonlat_to_local,
    scale_error_at,
)
from .limits import (
    MAX_AIRCRAFT_XML_BYTES,
    MAX_GEOJSON_BYTES,
    MAX_PLANNING_BYTES,
    MAX_SCENARIO_BYTES,
    format_bytes,
    planning_grid_bytes,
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

TOP_LEVEL_KEYS = frozenset(
    {"name", "description", "crs", "origin", "infrastructure", "mission", "aircraft",
     "no_fly", "base_station", "radio", "storage", "planner", "sim", "validation"}
)  # fmt: skip
# the local frame may stretch distances by at most this at the scenario's far edge: 1 % is a
# corridor reaching ~900 km east or west of the origin's meridian; beyond it the origin is a
# mistake (a swapped lon/lat, another site's), and ROW/DOF verdicts would shift with it
MAX_FRAME_SCALE_ERROR = 0.01
MAX_NUMBER = 1e9  # the magnitude of any real number in a scenario (the Earth is 4e7 m around)
MAX_INTEGER = 2**63 - 1  # TOML's integers are 64-bit; tomllib reads any length
LONLAT_DECIMALS = 10  # how scenario_to_dict writes degrees


class _Source:
    """Where a scenario came from: a label for messages, a folder for its GeoJSON files (which
    must lie inside it unless ``allow_outside``), and the TOML text (to point at the line of a
    bad key)."""

    def __init__(
        self, label: str, base_dir: Path | None, text: str | None, allow_outside: bool = False
    ) -> None:
        self.label = label
        self.base_dir = base_dir
        self.text = text
        self.allow_outside = allow_outside

    def error(self, field_path: str, message: str) -> ScenarioError:
        message = " ".join(message.split())  # one line, whatever a library's text holds
        line = _toml_line(self.text, field_path) if self.text else None
        where = f"{self.label}:{line}" if line else self.label
        return ScenarioError(f"{where}: {field_path}: {message}")


def _toml_line(text: str, field_path: str) -> int | None:
    """1-based line of ``section[i].key`` in TOML ``text``, if it can be found by eye."""
    m = re.fullmatch(r"(?:(\w+)(?:\[(\d+)\])?\.)?(\w+)(?:\..*)?", field_path)
    if not m:
        return None
    section, index, key = m.group(1), int(m.group(2) or 0), m.group(3)
    current, seen = None, {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        header = re.fullmatch(r"\[\[?\s*([A-Za-z_][\w.]*)\s*\]\]?\s*(#.*)?", line)
        if header:
            current = header.group(1)
            seen[current] = seen.get(current, -1) + 1
            continue
        if re.match(rf"{re.escape(key)}\s*=", line):
            if section is None and current is None:
                return lineno
            if current == section and seen.get(section, 0) == index:
                return lineno
    return None


# -- scalar conversion ---------------------------------------------------------------------------


def _to_float(value: Any, field_path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FieldError(field_path, f"must be a number, got {_show(value)}")
    try:
        result = float(value)
    except OverflowError:
        raise FieldError(field_path, f"number out of range: {value}") from None
    if not math.isfinite(result):
        raise FieldError(field_path, f"must be a finite number, got {value}")
    if abs(result) > MAX_NUMBER:
        raise FieldError(field_path, f"number out of range: {value:g} (at most {MAX_NUMBER:g})")
    return result


def _to_int(value: Any, field_path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise FieldError(field_path, f"must be an integer, got {_show(value)}")
    if abs(value) > MAX_INTEGER:
        raise FieldError(field_path, f"integer out of range: {value:.3g} (at most 2**63 - 1)")
    return value


def _to_str(value: Any, field_path: str) -> str:
    if not isinstance(value, str):
        raise FieldError(field_path, f"must be a string, got {_show(value)}")
    return value


def _to_enum(enum: type[Enum], value: Any, field_path: str) -> Enum:
    choices = ", ".join(f'"{m.value}"' for m in enum)
    if not isinstance(value, str):
        raise FieldError(field_path, f"must be one of {choices}, got {_show(value)}")
    for member in enum:
        if member.value == value:
            return member
    raise FieldError(field_path, f"unknown value {value!r}; expected one of {choices}")


def _show(value: Any) -> str:
    kind = type(value).__name__
    text = repr(value)
    return f"{kind} {text if len(text) <= 40 else text[:37] + '...'}"


MAX_LIST_ITEMS = 10_000  # a list in a scenario longer than this is a mistake


def _list_converter(item: Any) -> Callable[[Any, str], tuple[Any, ...]]:
    """A TOML array -> a tuple of ``item`` values (a lone value is refused: say ``[0]``)."""
    convert, _ = _scalar_converter(item)

    def to_tuple(value: Any, field_path: str) -> tuple[Any, ...]:
        if not isinstance(value, list):
            raise FieldError(field_path, f"must be a list, got {_show(value)}")
        if len(value) > MAX_LIST_ITEMS:
            raise FieldError(field_path, f"has {len(value)} items (at most {MAX_LIST_ITEMS})")
        return tuple(convert(v, field_path) for v in value)

    return to_tuple


def _scalar_converter(annotation: Any) -> tuple[Callable[[Any, str], Any], bool]:
    """(converter, optional) for a dataclass field annotation (scalars and tuples of them)."""
    optional = False
    if typing.get_origin(annotation) is tuple:
        item, ellipsis = typing.get_args(annotation)
        assert ellipsis is Ellipsis, annotation  # only homogeneous tuples are fields
        return _list_converter(item), False
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        optional = len(args) < len(typing.get_args(annotation))
        annotation = args[0]
    if annotation is float:
        return _to_float, optional
    if annotation is int:
        return _to_int, optional
    if annotation is str:
        return _to_str, optional
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        enum = annotation
        return (lambda v, f: _to_enum(enum, v, f)), optional
    raise TypeError(f"no converter for {annotation!r}")  # a bug in model.py, not bad input


def _table(data: Any, field_path: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise FieldError(field_path, f"must be a table, got {_show(data)}")
    return data


def _build(
    cls: type,
    table: dict[str, Any],
    section: str,
    src: _Source,
    geometry: dict[str, Any] | None = None,
) -> Any:
    """Construct dataclass ``cls`` from a TOML table, geometry fields already converted."""
    geometry = geometry or {}
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    known = names | set(geometry) | _GEOMETRY_ALIASES.get(cls, set())
    for key in table:
        if key not in known:
            raise src.error(
                f"{section}.{key}", f"unknown key (allowed: {', '.join(sorted(known))})"
            )
    kwargs: dict[str, Any] = dict(geometry)
    for f in dataclasses.fields(cls):
        if f.name in geometry:
            continue
        if f.name not in table:
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            if required:
                raise src.error(f"{section}.{f.name}", "is required")
            continue
        convert, _ = _scalar_converter(hints[f.name])
        try:
            kwargs[f.name] = convert(table[f.name], f.name)
        except FieldError as e:
            raise src.error(f"{section}.{e.field}", e.reason) from None
    try:
        return cls(**kwargs)
    except FieldError as e:
        raise src.error(f"{section}.{e.field}", e.reason) from None


# keys of a section that are not dataclass fields but alternative spellings of geometry
_GEOMETRY_ALIASES: dict[type, set[str]] = {
    Infrastructure: {"file"},
    NoFlyZone: {"file"},
}


# -- geometry ------------------------------------------------------------------------------------


class _Coords:
    """Reads coordinates in the scenario's crs and turns them into local metres."""

    def __init__(self, crs: Crs, origin: tuple[float, float]) -> None:
        self.crs = crs
        self.origin = origin

    def array(self, value: Any, field_path: str, min_points: int = 1) -> np.ndarray:
        """A list of [a, b] pairs -> an (n, 2) array in local metres."""
        if not isinstance(value, list | tuple) or len(value) < min_points:
            raise FieldError(field_path, f"must be a list of at least {min_points} [x, y] points")
        pts = [self.pair(p, f"{field_path}[{i}]") for i, p in enumerate(value)]
        raw = np.array(pts, dtype=float).reshape(-1, 2)
        return self.to_local(raw)

    def point(self, value: Any, field_path: str) -> tuple[float, float]:
        xy = self.to_local(np.array([self.pair(value, field_path)], dtype=float))[0]
        return float(xy[0]), float(xy[1])

    def pair(self, value: Any, field_path: str) -> tuple[float, float]:
        names = ("lon", "lat") if self.crs is Crs.WGS84 else ("x", "y")
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise FieldError(
                field_path, f"must be a [{names[0]}, {names[1]}] pair, got {_show(value)}"
            )
        a, b = (_to_float(v, field_path) for v in value)
        if self.crs is Crs.WGS84:
            check_lonlat(a, b, field_path)
        return a, b

    def to_local(self, raw: np.ndarray) -> np.ndarray:
        if self.crs is Crs.LOCAL:
            return raw
        x, y = lonlat_to_local(raw[:, 0], raw[:, 1], self.origin)
        return np.column_stack([x, y])

    def geometry(self, geom: shapely.Geometry, field_path: str) -> shapely.Geometry:
        """A GeoJSON-read geometry (in the scenario's crs) -> local metres."""
        coords = shapely.get_coordinates(geom)
        if coords.size and not np.isfinite(coords).all():
            raise FieldError(field_path, "has non-finite coordinates")
        if self.crs is Crs.LOCAL:
            return geom
        for lon, lat in coords:
            check_lonlat(float(lon), float(lat), field_path)
        return geometry_lonlat_to_local(geom, self.origin)


def check_lonlat(lon: float, lat: float, field_path: str) -> None:
    if not -180.0 <= lon <= 180.0:
        raise FieldError(field_path, f"longitude {lon} is outside [-180, 180]")
    if not -90.0 <= lat <= 90.0:
        raise FieldError(field_path, f"latitude {lat} is outside [-90, 90]")


def _read_geojson(src: _Source, ref: Any, field_path: str) -> list[tuple[dict, shapely.Geometry]]:
    """(properties, geometry) of every feature of a GeoJSON file named relative to the scenario."""
    name = _to_str(ref, field_path)
    if src.base_dir is None:
        raise FieldError(field_path, "a file reference needs a scenario file to be relative to")
    path = inside_folder(src.base_dir, name, src.allow_outside, field_path)
    try:
        data = json.loads(read_bounded(path, name, MAX_GEOJSON_BYTES).decode("utf-8"))
    except ScenarioError as e:
        raise FieldError(field_path, str(e)) from None
    except UnicodeDecodeError:  # the content is not quoted: the file may be anything
        raise FieldError(field_path, f"{name} is not UTF-8 text") from None
    except json.JSONDecodeError as e:
        raise FieldError(field_path, f"{name} is not valid JSON ({e})") from None
    except RecursionError:
        raise FieldError(field_path, f"{name} is nested too deeply to be GeoJSON") from None
    if not isinstance(data, dict) or data.get("type") not in GEOJSON_TYPES:
        raise FieldError(field_path, f"{name} is not a GeoJSON object")
    if data["type"] == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise FieldError(field_path, f"{name}: FeatureCollection without a features list")
    elif data["type"] == "Feature":
        features = [data]
    else:
        features = [{"type": "Feature", "properties": {}, "geometry": data}]
    out = []
    for i, feature in enumerate(features):
        where = f"{name} feature {i}"
        if not isinstance(feature, dict) or not isinstance(feature.get("geometry"), dict):
            raise FieldError(field_path, f"{where} has no geometry")
        kind = feature["geometry"].get("type")
        if kind not in GEOJSON_TYPES:
            raise FieldError(field_path, f"{where}: no GeoJSON geometry type")
        try:
            with warnings.catch_warnings():  # NaN coordinates warn on stderr; refused below
                warnings.simplefilter("ignore", RuntimeWarning)
                geom = shape(feature["geometry"])
        except RecursionError:
            raise FieldError(field_path, f"{where}: coordinates nested too deeply") from None
        except Exception:  # shapely raises many kinds; its text may quote the file
            raise FieldError(field_path, f"{where}: invalid GeoJSON geometry ({kind})") from None
        coords = shapely.get_coordinates(geom)
        if geom.is_empty or not np.isfinite(coords).all():
            raise FieldError(field_path, f"{where}: empty or non-finite coordinates")
        props = feature.get("properties")
        out.append((props if isinstance(props, dict) else {}, geom))
    return out


GEOJSON_TYPES = frozenset(
    {"FeatureCollection", "Feature", "Point", "MultiPoint", "LineString", "MultiLineString",
     "Polygon", "MultiPolygon", "GeometryCollection"}
)  # fmt: skip


def inside_folder(base_dir: Path, name: str, allow_outside: bool, field_path: str) -> Path:
    """``name`` (as written in a scenario) resolved against the scenario's folder.

    A scenario is untrusted input: unless ``allow_outside``, the file must resolve (symlinks
    followed, ``..`` applied) inside ``base_dir``, so a submitted scenario cannot read files
    elsewhere on the machine. Messages quote ``name`` as written, never the resolved path.
    """
    path = base_dir / name
    if not allow_outside and not path.resolve().is_relative_to(base_dir.resolve()):
        raise FieldError(
            field_path,
            f"{name} is outside the scenario's folder (--allow-outside-paths allows it)",
        )
    return path


def _infrastructure_line(table: dict[str, Any], coords: _Coords, src: _Source) -> LineString:
    has_line, has_file = "line" in table, "file" in table
    if has_line == has_file:
        raise src.error("infrastructure.line", 'give exactly one of line = [...] or file = "..."')
    if has_line:
        try:
            return LineString(coords.array(table["line"], "line", min_points=2))
        except FieldError as e:
            raise src.error(f"infrastructure.{e.field}", e.reason) from None
    try:
        parts: list[LineString] = []
        for _, g in _read_geojson(src, table["file"], "file"):
            if g.geom_type not in ("LineString", "MultiLineString"):
                raise FieldError("file", f"expected LineString features, found {g.geom_type}")
            parts.extend(g.geoms if g.geom_type == "MultiLineString" else [g])
        if not parts:
            raise FieldError("file", f"{table['file']} contains no features")
        merged = parts[0] if len(parts) == 1 else linemerge(parts)
        if merged.geom_type != "LineString":
            raise FieldError("file", "the features do not join into one connected line")
        return coords.geometry(merged, "file")
    except FieldError as e:
        raise src.error(f"infrastructure.{e.field}", e.reason) from None


def _polygon_from_rings(value: Any, coords: _Coords, field_path: str) -> Polygon:
    """``[[x, y], ...]`` (one ring) or ``[[[x, y], ...], [hole...], ...]`` (rings)."""
    if (
        isinstance(value, list)
        and value
        and isinstance(value[0], list)
        and value[0]
        and isinstance(value[0][0], list)
    ):
        rings = [coords.array(r, f"{field_path}[{i}]", min_points=3) for i, r in enumerate(value)]
    else:
        rings = [coords.array(value, field_path, min_points=3)]
    try:
        return Polygon(rings[0], rings[1:])
    except (ValueError, shapely.errors.GEOSException) as e:
        raise FieldError(field_path, f"is not a polygon ({e})") from None


def _no_fly_zones(entries: Any, coords: _Coords, src: _Source) -> list[NoFlyZone]:
    if not isinstance(entries, list):
        raise src.error("no_fly", "must be an array of tables ([[no_fly]])")
    zones: list[NoFlyZone] = []
    for i, entry in enumerate(entries):
        section = f"no_fly[{i}]"
        try:
            table = _table(entry, "")
        except FieldError:
            raise src.error(section, "must be a table") from None
        has_poly, has_file = "polygon" in table, "file" in table
        if has_poly == has_file:
            raise src.error(
                f"{section}.polygon", 'give exactly one of polygon = [...] or file = "..."'
            )
        if has_poly:
            if "name" not in table:
                raise src.error(f"{section}.name", "is required")
            try:
                poly = _polygon_from_rings(table["polygon"], coords, "polygon")
            except FieldError as e:
                raise src.error(f"{section}.{e.field}", e.reason) from None
            zones.append(_build(NoFlyZone, table, section, src, {"polygon": poly}))
            continue
        try:
            features = _read_geojson(src, table["file"], "file")
            base = _to_str(table.get("name", Path(str(table["file"])).stem), "name")
        except FieldError as e:
            raise src.error(f"{section}.{e.field}", e.reason) from None
        for k, (props, geom) in enumerate(features):
            if geom.geom_type not in ("Polygon", "MultiPolygon"):
                raise src.error(
                    f"{section}.file",
                    f"feature {k}: expected Polygon or MultiPolygon, found {geom.geom_type}",
                )
            label = props.get("name") if isinstance(props.get("name"), str) else f"{base}-{k}"
            try:
                local = coords.geometry(geom, "file")
            except FieldError as e:
                raise src.error(f"{section}.file", f"feature {k}: {e.reason}") from None
            if not local.is_valid:
                raise src.error(
                    f"{section}.file",
                    f"feature {k} ({label}) is not a valid polygon ({explain_validity(local)})",
                )
            parts = list(local.geoms) if isinstance(local, MultiPolygon) else [local]
            for j, part in enumerate(parts):
                name = label if len(parts) == 1 else f"{label}-{j}"
                zones.append(_build(NoFlyZone, {"name": name}, section, src, {"polygon": part}))
    return zones


def _base_stations(entries: Any, coords: _Coords, src: _Source) -> list[BaseStation]:
    if not isinstance(entries, list):
        raise src.error("base_station", "must be an array of tables ([[base_station]])")
    stations = []
    for i, entry in enumerate(entries):
        section = f"base_station[{i}]"
        if not isinstance(entry, dict):
            raise src.error(section, "must be a table")
        if "position" not in entry:
            raise src.error(f"{section}.position", "is required")
        try:
            pos = coords.point(entry["position"], "position")
        except FieldError as e:
            raise src.error(f"{section}.{e.field}", e.reason) from None
        stations.append(_build(BaseStation, entry, section, src, {"position": pos}))
    names = [s.name for s in stations]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise src.error(f"base_station[{i}].name", f"duplicate station name {n!r}")
    return stations


# -- the scenario --------------------------------------------------------------------------------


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
    src = _Source(label, base_dir, text, allow_outside_paths)
    if not isinstance(data, dict):
        raise src.error("(top level)", "must be a table")
    data = _unset_nulls(data)
    for key in data:
        if key not in TOP_LEVEL_KEYS:
            raise src.error(str(key), f"unknown key (allowed: {', '.join(sorted(TOP_LEVEL_KEYS))})")
    try:
        if "name" not in data:
            raise FieldError("name", "is required")
        name = _to_str(data["name"], "name").strip()
        if not name:
            raise FieldError("name", "must not be empty")
        description = _to_str(data.get("description", ""), "description")
        crs = _to_enum(Crs, data.get("crs", Crs.WGS84.value), "crs")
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
            tables[section] = _table(data.get(section, {}), section)
        except FieldError as e:
            raise src.error(section, e.reason) from None

    origin = _origin(data, crs, tables["infrastructure"], src)
    coords = _Coords(crs, origin)

    line = _infrastructure_line(tables["infrastructure"], coords, src)
    infrastructure = _build(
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
    mission = _build(Mission, tables["mission"], "mission", src, mission_geo)
    aircraft = _build(Aircraft, tables["aircraft"], "aircraft", src)
    no_fly = _no_fly_zones(data.get("no_fly", []), coords, src)
    stations = _base_stations(data.get("base_station", []), coords, src)
    radio = _build(Radio, tables["radio"], "radio", src)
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
        storage=_build(Storage, tables["storage"], "storage", src),
        planner=_build(PlannerSettings, tables["planner"], "planner", src),
        sim=_build(SimSettings, tables["sim"], "sim", src),
        validation=_build(Validation, tables["validation"], "validation", src),
        description=description,
    )
    _check_cross_section(scenario, src)
    return scenario


def _origin(data: dict, crs: Crs, infra: dict, src: _Source) -> tuple[float, float]:
    if "origin" in data:
        try:
            if not isinstance(data["origin"], list | tuple) or len(data["origin"]) != 2:
                raise FieldError(
                    "origin", f"must be a [lon, lat] pair, got {_show(data['origin'])}"
                )
            lon, lat = (_to_float(v, "origin") for v in data["origin"])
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
            f"must be a list of [lon, lat] points, got {_show(infra['line'])}",
        )
    elif "file" in infra:
        first_field = "file"
        try:
            features = _read_geojson(src, infra["file"], "file")
            if not features:
                raise FieldError("file", f"{infra['file']} contains no features")
            first = list(shapely.get_coordinates(features[0][1])[0])
        except FieldError as e:
            raise src.error(f"infrastructure.{e.field}", e.reason) from None
    if first is None:
        raise src.error("infrastructure.line", 'is required (line = [...] or file = "...")')
    try:
        lon, lat = _Coords(Crs.WGS84, (0.0, 0.0)).pair(first, first_field)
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


def _check_frame(s: Scenario, src: _Source) -> None:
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


def _check_cross_section(s: Scenario, src: _Source) -> None:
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
    min_x, min_y, max_x, max_y = infra.line.bounds
    pad_m = infra.dof_m + 2 * s.planner.cell_m  # as planner/scenario_world.py rasterizes
    box_m2 = (max_x - min_x + 2 * pad_m) * (max_y - min_y + 2 * pad_m)
    need = planning_grid_bytes(box_m2, infra.corridor.area, s.planner.cell_m)
    if not need <= MAX_PLANNING_BYTES:
        raise src.error(
            "planner.cell_m",
            f"{s.planner.cell_m:g} m cells over this corridor (dof_m={infra.dof_m:g}) make a"
            f" planning grid of about {format_bytes(need)}, more than the"
            f" {format_bytes(MAX_PLANNING_BYTES)} allowed; use larger cells or a narrower corridor",
        )
    band_m = infra.dof_m - infra.row_m
    if s.planner.cell_m > band_m / 2:
        raise src.error(
            "planner.cell_m",
            f"{s.planner.cell_m:g} m cells cannot resolve a corridor {band_m:g} m wide "
            f"(dof_m - row_m); use at most {band_m / 2:g} m",
        )
    out_of_range = height_range_problem(s.radio, s.mission.altitude_m)
    if out_of_range:
        raise src.error("mission.altitude_m", out_of_range)


# -- files ---------------------------------------------------------------------------------------


def jsbsim_root_dir() -> Path | None:
    """The folder of the installed jsbsim package (its aircraft/ ships beside), without importing
    jsbsim (only `flightsim` does that)."""
    spec = importlib.util.find_spec("jsbsim")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def available_aircraft(aircraft_dir: Path | None = None) -> list[str]:
    """Names of JSBSim aircraft: those shipped with jsbsim, plus those under ``aircraft_dir``."""
    roots = [d for d in (aircraft_dir, _shipped_aircraft_dir()) if d is not None]
    names = set()
    for root in roots:
        if root.is_dir():
            names.update(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())
    return sorted(names)


def _shipped_aircraft_dir() -> Path | None:
    root = jsbsim_root_dir()
    return root / "aircraft" if root else None


def resolve_aircraft_dir(scenario: Scenario, base_dir: Path | None) -> Path | None:
    """The scenario's ``aircraft_dir`` as a path (relative to the scenario file's folder)."""
    if scenario.aircraft.aircraft_dir is None:
        return None
    path = Path(scenario.aircraft.aircraft_dir)
    return path if path.is_absolute() or base_dir is None else base_dir / path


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
    return inputs


def _toml_syntax_message(label: str, message: str) -> str:
    """tomllib's "X (at line 16, column 9)" -> "FILE:16: invalid TOML: X (column 9)"."""
    m = re.fullmatch(r"(.*) \(at line (\d+), column (\d+)\)", message)
    if m is None:
        return f"{label}: invalid TOML: {message}"
    return f"{label}:{m.group(2)}: invalid TOML: {m.group(1)} (column {m.group(3)})"


def check_aircraft_available(
    scenario: Scenario, base_dir: Path | None, label: str, allow_outside_paths: bool = False
) -> None:
    written = scenario.aircraft.aircraft_dir
    aircraft_dir = resolve_aircraft_dir(scenario, base_dir)
    if aircraft_dir is not None and written is not None:
        where = f"{label}: aircraft.aircraft_dir"
        if base_dir is not None:
            try:
                inside_folder(base_dir, written, allow_outside_paths, "aircraft_dir")
            except FieldError as e:
                raise ScenarioError(f"{where}: {e.reason}") from None
        if not aircraft_dir.is_dir():
            raise ScenarioError(f"{where}: folder not found: {written}")
        for model in dict.fromkeys((scenario.aircraft.model, *scenario.validation.aircraft)):
            xml = aircraft_dir / model / f"{model}.xml"
            if not xml.exists():  # a shipped model of that name, or unknown (below)
                continue
            try:
                if allow_outside_paths:
                    read_bounded(xml, f"{written}/{model}/{xml.name}", MAX_AIRCRAFT_XML_BYTES)
                else:
                    aircraft_files(xml, aircraft_dir, jsbsim_root_dir(), written)
            except (ScenarioError, AircraftFileError) as e:
                raise ScenarioError(f"{where}: {e}") from None
    names = available_aircraft(aircraft_dir)
    wanted = [("aircraft.model", scenario.aircraft.model)]
    wanted += [("validation.aircraft", model) for model in scenario.validation.aircraft]
    for field_path, model in wanted:
        if model not in names:
            shown = ", ".join(names) if names else "none (is jsbsim installed?)"
            raise ScenarioError(
                f"{label}: {field_path}: unknown JSBSim aircraft {model!r}; available: {shown}"
            )


# -- back to plain data --------------------------------------------------------------------------


def scenario_to_dict(s: Scenario) -> dict[str, Any]:
    """The resolved scenario as plain data: TOML layout, every default, geometry inline in
    ``s.crs``; :func:`parse_scenario` of the result gives back an equal scenario (to the
    round-trip precision of the local frame)."""

    def xy(geom: shapely.Geometry) -> shapely.Geometry:
        if s.crs is Crs.LOCAL:
            return geom
        # 1e-10 degrees is 0.01 mm: the round trip through the frame then gives back the
        # numbers as written (12.8, not 12.800000000000004)
        lonlat = geometry_local_to_lonlat(geom, s.origin)
        return shapely.transform(lonlat, lambda c: np.round(c, LONLAT_DECIMALS))

    def pt(p: tuple[float, float]) -> list[float]:
        return [float(v) for v in shapely.get_coordinates(xy(Point(p)))[0]]

    def ring_list(poly: Polygon) -> list[Any]:
        rings = [poly.exterior, *poly.interiors]
        out = [[list(map(float, c)) for c in xy(r).coords] for r in rings]
        return out[0] if len(out) == 1 else out

    def fields(obj: Any, skip: tuple[str, ...] = ()) -> dict[str, Any]:
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if f.name in skip or v is None:
                continue
            if isinstance(v, tuple):
                out[f.name] = [x.value if isinstance(x, Enum) else x for x in v]
            else:
                out[f.name] = v.value if isinstance(v, Enum) else v
        return out

    infra = s.infrastructure
    return {
        "name": s.name,
        "description": s.description,
        "crs": s.crs.value,
        "origin": [float(s.origin[0]), float(s.origin[1])],
        "infrastructure": {
            "line": [list(map(float, c)) for c in xy(infra.line).coords],
            "row_m": infra.row_m,
            "dof_m": infra.dof_m,
        },
        "mission": {"start": pt(s.mission.start), "goal": pt(s.mission.goal),
                    **fields(s.mission, ("start", "goal"))},
        "aircraft": fields(s.aircraft),
        "no_fly": [{"name": z.name, "polygon": ring_list(z.polygon)} for z in s.no_fly],
        "base_station": [
            {"name": b.name, "position": pt(b.position), **fields(b, ("name", "position"))}
            for b in s.base_stations
        ],
        "radio": fields(s.radio),
        "storage": fields(s.storage),
        "planner": fields(s.planner),
        "sim": fields(s.sim),
        "validation": fields(s.validation),
    }  # fmt: skip
