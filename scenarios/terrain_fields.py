"""``[terrain]`` of a scenario file -> :class:`scenarios.terrain.Terrain`: the DEM found (inside
the scenario's folder), its window cut to what the flight needs, and refused where it has no
data there, with the place named. A log's ``/scenario`` (plain data, no scenario folder)
carries the grid the flight used inline (``grid``): it is read from there, never from the file
the log names."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely

from .fields import Source, as_table, to_float, to_int, to_str
from .geometry_fields import inside_folder
from .model import BaseStation, FieldError, Infrastructure
from .terrain import (
    LEGACY_GRID_DTYPE,
    Terrain,
    TerrainError,
    TerrainGrid,
    Window,
    file_sha256,
    first_gap,
    grid_from_parts,
    load,
    place_text,
    post_xy,
)

KEYS = ("file", "elevation_m", "fresnel_clearance")  # what a scenario file's [terrain] holds
# and what a log's /scenario adds: the file's digest and the grid the flight read from it
LOGGED_KEYS = ("sha256", "grid")
GRID_KEYS = ("x0_m", "y0_m", "post_m", "shape", "heights_m_base64")
GRID_OPTIONAL_KEYS = ("dtype",)  # (absent in logs written before it was stated: float64)
# the window reaches this far past the corridor and the stations: the band terrain following
# samples beside the route (flightsim.terrain_following.BAND_M) and the resampling kernel
WINDOW_PAD_M = 100.0


def terrain_section(
    value: Any,
    src: Source,
    origin: tuple[float, float],
    infrastructure: Infrastructure,
    stations: list[BaseStation],
    extra_xy: list[tuple[float, float]],
) -> Terrain | None:
    """The scenario's terrain (None without ``[terrain]``). ``extra_xy``: more local points the
    window must hold (the mission's start and goal)."""
    if value is None:
        return None
    try:
        table = as_table(value, "terrain")
        logged = src.base_dir is None  # plain data: a log's /scenario (or made like one)
        allowed = KEYS + LOGGED_KEYS if logged else KEYS
        for key in table:
            if key not in allowed:
                raise FieldError(key, f"unknown key (allowed: {', '.join(sorted(allowed))})")
        fresnel = to_float(table.get("fresnel_clearance", 0.0), "fresnel_clearance")
        if "elevation_m" in table:
            if "file" in table:
                raise FieldError("file", "give file or elevation_m, not both")
            return Terrain(
                elevation_m=to_float(table["elevation_m"], "elevation_m"),
                fresnel_clearance=fresnel,
            )
        if "file" not in table:
            raise FieldError("file", 'is required (file = "dem.tif", or elevation_m = HEIGHT)')
        name = to_str(table["file"], "file")
        sha256 = to_str(table["sha256"], "sha256") if "sha256" in table else None
        if logged:
            grid = _logged_grid(table.get("grid"), name)
            terrain = Terrain(file=name, fresnel_clearance=fresnel, sha256=sha256, grid=grid)
        else:
            path = _dem_path(src, name)
            window = _window(infrastructure, stations, extra_xy)
            grid = load(path, name, origin, window)
            terrain = Terrain(
                file=str(path.resolve()), fresnel_clearance=fresnel, sha256=file_sha256(path),
                grid=grid,
            )  # fmt: skip
        _refuse_gaps(grid, name, origin, infrastructure)
    except (FieldError, TerrainError) as e:
        raise src.error(f"terrain.{e.field}", e.reason) from None
    for i, station in enumerate(stations):
        if not np.isfinite(terrain.height_m(*station.position)):
            raise src.error(
                f"base_station[{i}].position",
                f"the terrain file {name} has no data at the station"
                f" ({place_text(*station.position, origin)}): its antenna height is above"
                " that ground",
            )
    return terrain


def _logged_grid(value: Any, name: str) -> TerrainGrid:
    """The grid a log's ``/scenario`` carries (:func:`scenarios.terrain.grid_to_dict`). Without
    it (a log written before logs held their ground) the log is refused: the file it names may
    have changed since, and a changed ground must never pass as the flight's."""
    if value is None:
        raise FieldError(
            "grid",
            f"missing: the terrain file {name} is named but the ground the flight used is not"
            " in the log (a log written before logs carried it); fitl does not read a file a"
            " log names: check it with --scenario SCENARIO.toml, or fly it again",
        )
    table = as_table(value, "grid")
    allowed = GRID_KEYS + GRID_OPTIONAL_KEYS
    for key in table:
        if key not in allowed:
            raise FieldError(f"grid.{key}", f"unknown key (allowed: {', '.join(allowed)})")
    missing = [key for key in GRID_KEYS if key not in table]
    if missing:
        raise FieldError(f"grid.{missing[0]}", "is required")
    shape = table["shape"]
    if not isinstance(shape, list) or len(shape) != 2:
        raise FieldError("grid.shape", "must be [ny, nx]")
    ny, nx = (to_int(n, "grid.shape") for n in shape)
    return grid_from_parts(
        to_float(table["x0_m"], "grid.x0_m"),
        to_float(table["y0_m"], "grid.y0_m"),
        to_float(table["post_m"], "grid.post_m"),
        (ny, nx),
        to_str(table["heights_m_base64"], "grid.heights_m_base64"),
        to_str(table.get("dtype", LEGACY_GRID_DTYPE), "grid.dtype"),
    )


def _dem_path(src: Source, name: str) -> Path:
    assert src.base_dir is not None  # (plain data carries its grid: _logged_grid)
    return inside_folder(src.base_dir, name, src.allow_outside, "file")


def _window(
    infrastructure: Infrastructure,
    stations: list[BaseStation],
    extra_xy: list[tuple[float, float]],
) -> Window:
    x0, y0, x1, y1 = infrastructure.line.bounds
    d = infrastructure.dof_m
    xs = [x0 - d, x1 + d, *(s.position[0] for s in stations), *(p[0] for p in extra_xy)]
    ys = [y0 - d, y1 + d, *(s.position[1] for s in stations), *(p[1] for p in extra_xy)]
    return Window.around((min(xs), min(ys), max(xs), max(ys)), WINDOW_PAD_M)


def _refuse_gaps(
    grid: TerrainGrid, name: str, origin: tuple[float, float], infrastructure: Infrastructure
) -> None:
    """No data anywhere the aircraft may fly (within dof_m of the line, and a post beyond for
    the bilinear cell) is bad input; gaps elsewhere only stop lines of sight from being
    judged there (a gap blocks nothing)."""
    near = np.isnan(grid.heights_m)  # only the gaps' distances are worth computing
    if not near.any():
        return
    x, y = post_xy(grid)
    reach_m = infrastructure.dof_m + 1.5 * grid.post_m
    near[near] = shapely.distance(infrastructure.line, shapely.points(x[near], y[near])) <= reach_m
    gap = first_gap(grid, near)
    if gap is None:
        return
    gx, gy, count = gap
    along_km = infrastructure.line.project(shapely.Point(gx, gy)) / 1000.0
    raise TerrainError(
        "file",
        f"{name} has no data where the flight needs it: {count} posts within dof_m of the"
        f" line, the first at {place_text(gx, gy, origin)} (km {along_km:.2f} along the line)",
    )
