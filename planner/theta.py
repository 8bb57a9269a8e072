"""Basic Theta* (Nash, Daniel, Koenig, Felner, "Theta*: Any-Angle Path Planning on Grids",
JAIR 39, 2010): A* on cell centres where a neighbour takes the current node's parent as its
own whenever the two see each other. No turn, leg or storage constraint: the seed's baseline.
The loop is ``_best_first``'s, with the shortcut.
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
    """Shortest any-angle path on free cells; ``constraints`` is ignored (the baseline)."""
    return _best_first.search(world, start_m, goal_m, True, max_moves)
