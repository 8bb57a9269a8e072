"""8-connected A* (Hart, Nilsson, Raphael 1968) on cell centres, octile moves, Euclidean
heuristic; a diagonal move must not clip a blocked corner. No turn, leg or storage
constraint: the seed's grid baseline. The loop is ``_best_first``'s, without the shortcut.
"""

from __future__ import annotations

from . import _best_first
from .world import XY, Constraints, RasterWorld, SearchOutcome


def search(
    world: RasterWorld,
    start_m: XY,
    goal_m: XY,
    constraints: Constraints | None = None,
    *,
    max_moves: int | None = None,
) -> SearchOutcome:
    """Shortest 8-connected grid path on free cells; ``constraints`` is ignored (the baseline)."""
    return _best_first.search(world, start_m, goal_m, False, max_moves)
