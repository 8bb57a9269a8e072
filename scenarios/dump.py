"""A resolved scenario back to plain data (the TOML layout, every default, geometry inline in
its crs): what each flight log carries on ``/scenario``, and what
:func:`scenarios.loader.parse_scenario` reads back to an equal scenario."""

from __future__ import annotations

import dataclasses
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from .frame import (
    geometry_local_to_lonlat,
)
from .options import Crs
from .terrain import grid_to_dict

if TYPE_CHECKING:
    from .model import Scenario

LONLAT_DECIMALS = 10  # how scenario_to_dict writes degrees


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
    mission = fields(s.mission, ("start", "goal"))
    aircraft = fields(s.aircraft)
    out = {
        "name": s.name,
        "description": s.description,
        "crs": s.crs.value,
        "origin": [float(s.origin[0]), float(s.origin[1])],
        "infrastructure": {
            "line": [list(map(float, c)) for c in xy(infra.line).coords],
            "row_m": infra.row_m,
            "dof_m": infra.dof_m,
        },
        "mission": {"start": pt(s.mission.start), "goal": pt(s.mission.goal), **mission},
        "aircraft": aircraft,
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
    if s.terrain is not None:
        # a file by its resolved path (for information) and the grid the flight read from it:
        # a log's checker uses the ground flown over, never the file, which may have changed
        out["terrain"] = fields(s.terrain, ("grid",))
        if s.terrain.grid is not None:
            out["terrain"]["grid"] = grid_to_dict(s.terrain.grid)
    return out
