"""MovingAI grid maps (Sturtevant, "Benchmarks for Grid-Based Pathfinding", IEEE TCIAIG
4(2), 2012) as raster worlds, and strips cut from them for the seed's benchmark.

Map format: ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W characters;
``.``, ``G``, ``S`` are passable, everything else (``@ O T W``) is blocked. Row r of the file
becomes grid row iy = r (a mirror image: distances and turn angles are unchanged).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import PlannerError
from .world import RasterWorld

PASSABLE = frozenset(".GS")


def read_map(path: str | Path) -> NDArray[np.bool_]:
    """A .map file -> free[iy, ix] (True = passable)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise PlannerError(f"{path}: cannot read map ({e})") from None
    header: dict[str, str] = {}
    k = 0
    while k < len(lines) and lines[k].strip() != "map":
        key, _, value = lines[k].partition(" ")
        header[key] = value.strip()
        k += 1
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise PlannerError(f"{path}: missing height/width header") from None
    rows = lines[k + 1 : k + 1 + h]
    if len(rows) != h or any(len(r) < w for r in rows):
        raise PlannerError(f"{path}: expected {h} rows of {w} characters")
    passable = np.frombuffer("".join(r[:w] for r in rows).encode(), dtype=np.uint8).reshape(h, w)
    return np.isin(passable, np.frombuffer("".join(sorted(PASSABLE)).encode(), dtype=np.uint8))


def strip_world(
    free: NDArray[np.bool_], x0: int, y0: int, w: int, h: int, cell_m: float
) -> RasterWorld:
    """The w x h cells from (x0, y0) as a world with ``cell_m`` cells and no coverage holes."""
    sub = np.ascontiguousarray(free[y0 : y0 + h, x0 : x0 + w])
    if sub.shape != (h, w):
        raise PlannerError(f"strip {w}x{h} at ({x0}, {y0}) does not fit the map")
    return RasterWorld(free=sub, hole=np.zeros_like(sub), cell_m=cell_m)
