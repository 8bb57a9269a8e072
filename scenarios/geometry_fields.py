"""A scenario's geometry fields read into local metres: coordinates in its crs, GeoJSON files
beside it (inside its folder unless allowed), the infrastructure line, no-fly polygons, base
stations."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, shape
from shapely.ops import linemerge
from shapely.validation import explain_validity

from .errors import ScenarioError
from .fields import Source, as_table, build, show, to_float, to_str
from .frame import (
    geometry_lonlat_to_local,
    lonlat_to_local,
)
from .limits import (
    MAX_GEOJSON_BYTES,
    read_bounded,
)
from .model import (
    BaseStation,
    Crs,
    FieldError,
    NoFlyZone,
)


class Coords:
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
                field_path, f"must be a [{names[0]}, {names[1]}] pair, got {show(value)}"
            )
        a, b = (to_float(v, field_path) for v in value)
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


GEOJSON_TYPES = frozenset(
    {"FeatureCollection", "Feature", "Point", "MultiPoint", "LineString", "MultiLineString",
     "Polygon", "MultiPolygon", "GeometryCollection"}
)  # fmt: skip


def read_geojson(src: Source, ref: Any, field_path: str) -> list[tuple[dict, shapely.Geometry]]:
    """(properties, geometry) of every feature of a GeoJSON file named relative to the scenario."""
    name = to_str(ref, field_path)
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


def infrastructure_line(table: dict[str, Any], coords: Coords, src: Source) -> LineString:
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
        for _, g in read_geojson(src, table["file"], "file"):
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


def _polygon_from_rings(value: Any, coords: Coords, field_path: str) -> Polygon:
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


def no_fly_zones(entries: Any, coords: Coords, src: Source) -> list[NoFlyZone]:
    if not isinstance(entries, list):
        raise src.error("no_fly", "must be an array of tables ([[no_fly]])")
    zones: list[NoFlyZone] = []
    for i, entry in enumerate(entries):
        section = f"no_fly[{i}]"
        try:
            table = as_table(entry, "")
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
            zones.append(build(NoFlyZone, table, section, src, {"polygon": poly}))
            continue
        try:
            features = read_geojson(src, table["file"], "file")
            base = to_str(table.get("name", Path(str(table["file"])).stem), "name")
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
                zones.append(build(NoFlyZone, {"name": name}, section, src, {"polygon": part}))
    return zones


def base_stations(entries: Any, coords: Coords, src: Source) -> list[BaseStation]:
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
        stations.append(build(BaseStation, entry, section, src, {"position": pos}))
    names = [s.name for s in stations]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise src.error(f"base_station[{i}].name", f"duplicate station name {n!r}")
    return stations
