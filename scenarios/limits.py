"""What an untrusted scenario or route may ask of the machine (README "Scenarios from strangers").

A CI service runs scenarios that strangers submit, so every input is bounded here, once: the
size of every file read, the route's waypoint count, and the planning grid's memory, which is
estimated from the scenario alone, before anything is allocated.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import ScenarioError

MIB = 1024 * 1024
MAX_SCENARIO_BYTES = 10 * MIB  # a scenario TOML; an inline 10 000-point line is ~0.5 MB
MAX_GEOJSON_BYTES = 100 * MIB  # a GeoJSON file a scenario names (a long line from OSM)
MAX_ROUTE_BYTES = 10 * MIB  # a route GeoJSON
MAX_AIRCRAFT_XML_BYTES = 10 * MIB  # a JSBSim aircraft definition under aircraft_dir
MAX_ROUTE_WAYPOINTS = 10_000  # a planned route has tens; more is not a route for a UAV
MAX_PLANNING_BYTES = 4 * 1024 * MIB  # the planner's arrays for one scenario

# What the planner allocates per cell (planner/scenario_world.py, planner/_search_common.py,
# planner/constrained_theta.py): per cell of the corridor's bounding box, the distance raster
# (float32) and its float32/bool temporaries, the free/hole/clearance/ring masks and the compact
# ids (int32); per free cell, 16 heading states of parent, g, local, run, leg (8 bytes each)
# and two flags, plus the hole-mask evaluation at five points. Keep in step with the planner.
BYTES_PER_BOX_CELL = 24
BYTES_PER_FREE_CELL = 16 * (5 * 8 + 2) + 8 + 5 * 24


class InputFileError(ScenarioError):
    """An input file that cannot be read as one: missing, unreadable, past its bound, or not a
    regular file (FIFO, device, folder)."""


def planning_grid_bytes(box_area_m2: float, corridor_area_m2: float, cell_m: float) -> float:
    """Estimated peak memory of planning on ``cell_m`` cells, bytes.

    ``box_area_m2``: area of the rasterized bounding box (the corridor's bounds, padded);
    ``corridor_area_m2``: area of the ROW/DOF band, where cells are free. The estimate is the
    sum of the per-cell costs above; it is a float so that absurd scenarios cannot overflow it.
    """
    cell_area_m2 = cell_m * cell_m
    return (
        box_area_m2 / cell_area_m2 * BYTES_PER_BOX_CELL
        + corridor_area_m2 / cell_area_m2 * BYTES_PER_FREE_CELL
    )


def read_bounded(path: Path, shown: str, max_bytes: int) -> bytes:
    """The bytes of regular file ``path``, refused if larger than ``max_bytes``.

    ``shown`` is the path as the user wrote it: messages name it, never the resolved path, and
    never quote the content. A FIFO or a device is refused before it is opened (reading one
    could block forever or never end).
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise InputFileError(f"{shown}: file not found") from None
    except OSError as e:
        raise InputFileError(f"{shown}: cannot read: {e.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputFileError(f"{shown}: is a directory, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise InputFileError(f"{shown}: is not a regular file")
    if info.st_size > max_bytes:
        size, limit = format_bytes(info.st_size), format_bytes(max_bytes)
        raise InputFileError(f"{shown}: is {size}, more than the {limit} allowed")
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)  # the file may have grown since stat
    except OSError as e:
        raise InputFileError(f"{shown}: cannot read: {e.strerror}") from None
    if len(data) > max_bytes:
        raise InputFileError(f"{shown}: is more than the {format_bytes(max_bytes)} allowed")
    return data


def format_bytes(n_bytes: float) -> str:
    if n_bytes >= 1024 * MIB:
        return f"{n_bytes / (1024 * MIB):.1f} GiB"
    if n_bytes >= MIB:
        return f"{n_bytes / MIB:.1f} MiB"
    return f"{n_bytes:,.0f} bytes"
