"""The narrow world a search sees: a raster of free cells and coverage-hole cells.

Like OMPL's StateValidityChecker, this is the only thing the search modules know about the
world: is this cell free, is this segment clear, how long is the hole stretch along it. A
scenario (:mod:`planner.scenario_world`) and a MovingAI grid map (:mod:`planner.movingai`)
are two ways to build one; the searches never import either.

Cell (iy, ix) covers x in [x0 + ix c, x0 + (ix + 1) c], y in [y0 + iy c, y0 + (iy + 1) c]
(metres, c = ``cell_m``, (x0, y0) = ``origin_m``, the lower-left corner of cell (0, 0)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from . import _kernels
from .errors import PlannerError

XY = tuple[float, float]


@dataclass(frozen=True)
class Constraints:
    """What a route must satisfy beyond staying on free cells.

    ``max_turn_deg``: largest heading change at an inner waypoint (180 = unlimited).
    ``min_leg_m``: shortest leg that ends in a turn. ``max_hole_run_m``: longest contiguous
    stretch inside coverage holes (math.inf = no storage constraint).
    """

    max_turn_deg: float = 180.0
    min_leg_m: float = 0.0
    max_hole_run_m: float = math.inf

    def __post_init__(self) -> None:
        if not 0 < self.max_turn_deg <= 180:
            raise PlannerError(f"max_turn_deg must be in (0, 180], got {self.max_turn_deg}")
        if not self.min_leg_m >= 0:
            raise PlannerError(f"min_leg_m must be >= 0, got {self.min_leg_m}")
        if not self.max_hole_run_m >= 0:
            raise PlannerError(f"max_hole_run_m must be >= 0, got {self.max_hole_run_m}")


@dataclass(frozen=True)
class ExactZones:
    """No-fly polygons kept exact, for the searches that test segments against them.

    ``vertex[iy, ix]``: the cell's centre may be a route vertex (in the band, and farther than
    ``clearance_cells`` from every zone, and outside them); ``passable[iy, ix]``: a segment may
    cross the cell as far as the corridor goes (zones aside); ``edges``: every zone ring's
    edges, (x1, y1, x2, y2) in grid units; ``near[iy, ix]``: the cell's closed square lies
    within ``clearance_cells`` of a zone (only segments touching such a cell are tested
    against ``edges``).
    """

    vertex: NDArray[np.bool_]
    passable: NDArray[np.bool_]
    edges: NDArray[np.float64]
    near: NDArray[np.bool_]
    clearance_cells: float = 0.0

    def __post_init__(self) -> None:
        shape = self.vertex.shape
        if not (self.passable.shape == self.near.shape == shape):
            raise PlannerError("vertex, passable and near must have the same shape")
        if self.edges.ndim != 2 or self.edges.shape[1] != 4:
            raise PlannerError("edges must be an (n, 4) array")
        if not (math.isfinite(self.clearance_cells) and self.clearance_cells >= 0):
            raise PlannerError(f"clearance_cells must be >= 0, got {self.clearance_cells}")


@dataclass(frozen=True)
class RasterWorld:
    """``free[iy, ix]``: navigable (the whole closed square clear of everything: a segment
    touching only free cells is valid); ``hole[iy, ix]``: coverage hole (both bool, same
    shape); ``exact``: the no-fly zones kept as polygons (None: ``free`` says it all).

    Limits that hold in some places only (:mod:`planner.local`), float32 a cell, None where
    none is given (the searches then run exactly as without them): ``turn_limit_deg[iy, ix]``
    bounds the turn at a route vertex inside the cell (180: no bound beyond the route's);
    ``hole_bound_m[iy, ix]`` bounds every contiguous hole stretch that crosses the cell (inf:
    none; a stretch is held to the least bound of the hole cells it crosses: the buffer it
    fills overflows at its end, wherever that is). A search takes the lesser of these and its
    :class:`Constraints`.
    """

    free: NDArray[np.bool_]
    hole: NDArray[np.bool_]
    cell_m: float
    origin_m: XY = (0.0, 0.0)
    exact: ExactZones | None = None
    turn_limit_deg: NDArray[np.float32] | None = None
    hole_bound_m: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        if self.free.ndim != 2 or self.free.shape != self.hole.shape:
            raise PlannerError("free and hole must be 2-D arrays of the same shape")
        if not (math.isfinite(self.cell_m) and self.cell_m > 0):
            raise PlannerError(f"cell_m must be > 0, got {self.cell_m}")
        if self.exact is not None and self.exact.vertex.shape != self.free.shape:
            raise PlannerError("exact zones must have the world's shape")
        for name in ("turn_limit_deg", "hole_bound_m"):
            v = getattr(self, name)
            if v is not None and (v.shape != self.free.shape or v.dtype != np.float32):
                raise PlannerError(f"{name} must be a float32 array of the world's shape")
        if self.turn_limit_deg is not None and not np.all(self.turn_limit_deg > 0):
            raise PlannerError("turn_limit_deg must be > 0 everywhere")
        if self.hole_bound_m is not None and not np.all(self.hole_bound_m >= 0):
            raise PlannerError("hole_bound_m must be >= 0 everywhere")

    @property
    def local_turns(self) -> bool:
        """Does the turn limit vary by place (``turn_limit_deg``)?"""
        return self.turn_limit_deg is not None

    @property
    def local_holes(self) -> bool:
        """Does the hole-run bound vary by place (``hole_bound_m``)?"""
        return self.hole_bound_m is not None

    @cached_property
    def turn_limit_grid(self) -> NDArray[np.float32]:
        """``turn_limit_deg`` as the kernels take it (a 1 x 1 array of 180 when None)."""
        if self.turn_limit_deg is None:
            return np.full((1, 1), 180.0, np.float32)
        return np.ascontiguousarray(self.turn_limit_deg)

    @cached_property
    def hole_bound_cells(self) -> NDArray[np.float32]:
        """``hole_bound_m`` in grid units, as the kernels take it (a 1 x 1 array of inf when
        None)."""
        if self.hole_bound_m is None:
            return np.full((1, 1), np.inf, np.float32)
        # rounded down, never up: a bound in float32 must not allow more than it says
        cells = (self.hole_bound_m / np.float32(self.cell_m)).astype(np.float32)
        return np.ascontiguousarray(np.nextafter(cells, np.float32(0.0)))

    @cached_property
    def hole_bound_uniform(self) -> NDArray[np.uint8]:
        """:attr:`hole_uniform` of the hole mask and the bound together (for skipping the
        bounded hole-run work; :attr:`hole_uniform` when there is no local bound)."""
        if self.hole_bound_m is None:
            return self.hole_uniform
        key = np.where(self.hole, self.hole_bound_cells, np.float32(-1.0))
        return _kernels.uniform_radius(np.ascontiguousarray(key, dtype=np.float32))

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape  # (ny, nx)

    @cached_property
    def free_u8(self) -> NDArray[np.uint8]:
        return np.ascontiguousarray(self.free, dtype=np.uint8)

    @cached_property
    def hole_u8(self) -> NDArray[np.uint8]:
        return np.ascontiguousarray(self.hole, dtype=np.uint8)

    @cached_property
    def clearance(self) -> NDArray[np.uint8]:
        """Chessboard distance to the nearest blocked cell (for skipping line-of-sight work)."""
        return _kernels.chebyshev_clearance(self.free_u8)

    @cached_property
    def vertex_u8(self) -> NDArray[np.uint8]:
        """Cells whose centre may be a vertex of the exact searches."""
        v = self.free if self.exact is None else self.exact.vertex
        return np.ascontiguousarray(v, dtype=np.uint8)

    @cached_property
    def passable_u8(self) -> NDArray[np.uint8]:
        """Cells an exact search's segment may cross (zones tested on their own)."""
        v = self.free if self.exact is None else self.exact.passable
        return np.ascontiguousarray(v, dtype=np.uint8)

    @cached_property
    def passable_clearance(self) -> NDArray[np.uint8]:
        return _kernels.chebyshev_clearance(self.passable_u8)

    @cached_property
    def zone_edges(self) -> NDArray[np.float64]:
        if self.exact is None:
            return np.zeros((0, 4))
        return np.ascontiguousarray(self.exact.edges, dtype=np.float64)

    @cached_property
    def far_u8(self) -> NDArray[np.uint8]:
        """Cells whose closed square is beyond the clearance of every zone."""
        if self.exact is None:
            return np.ones_like(self.free_u8)
        return np.ascontiguousarray(~self.exact.near, dtype=np.uint8)

    @cached_property
    def far_clearance(self) -> NDArray[np.uint8]:
        return _kernels.chebyshev_clearance(self.far_u8)

    @property
    def clearance_cells(self) -> float:
        return 0.0 if self.exact is None else self.exact.clearance_cells

    @cached_property
    def hole_uniform(self) -> NDArray[np.uint8]:
        """Rings around each cell with the same hole value (for skipping hole-run work)."""
        return _kernels.uniform_radius(self.hole_u8)

    def to_grid(self, x_m: float, y_m: float) -> XY:
        """Metres -> grid units (cell (iy, ix) spans [ix, ix + 1] x [iy, iy + 1])."""
        return ((x_m - self.origin_m[0]) / self.cell_m, (y_m - self.origin_m[1]) / self.cell_m)

    def to_metres(self, gx: NDArray[np.float64], gy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Grid units -> (n x 2) metres."""
        return np.column_stack(
            [self.origin_m[0] + gx * self.cell_m, self.origin_m[1] + gy * self.cell_m]
        )

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(ix, iy) of the cell containing the point (may lie outside the raster)."""
        gx, gy = self.to_grid(x_m, y_m)
        return math.floor(gx), math.floor(gy)

    def is_free(self, ix: int, iy: int) -> bool:
        ny, nx = self.shape
        return 0 <= ix < nx and 0 <= iy < ny and bool(self.free[iy, ix])

    def segment_clear(self, a_m: XY, b_m: XY) -> bool:
        """True if the segment touches only free cells (closed squares: corners count)."""
        ax, ay = self.to_grid(*a_m)
        bx, by = self.to_grid(*b_m)
        return bool(_kernels.segment_clear(self.free_u8, ax, ay, bx, by))

    def hole_run_m(self, a_m: XY, b_m: XY, run0_m: float = 0.0) -> tuple[float, float]:
        """(longest, final) contiguous hole stretch along a-b, given ``run0_m`` at a; metres."""
        ax, ay = self.to_grid(*a_m)
        bx, by = self.to_grid(*b_m)
        best, end = _kernels.hole_run(self.hole_u8, ax, ay, bx, by, run0_m / self.cell_m)
        return best * self.cell_m, end * self.cell_m

    def turn_limit_at_deg(self, x_m: float, y_m: float, route_deg: float) -> float:
        """The turn limit (deg) at a route vertex at (x_m, y_m): ``route_deg`` or the smaller
        local one of its cell."""
        if self.turn_limit_deg is None:
            return route_deg
        ix, iy = self.cell_of(x_m, y_m)
        ny, nx = self.shape
        if 0 <= ix < nx and 0 <= iy < ny:
            return min(route_deg, float(self.turn_limit_deg[iy, ix]))
        return route_deg

    def hole_excess_m(
        self, a_m: XY, b_m: XY, budget_m: float, run0_m: float = 0.0, least0_m: float = math.inf
    ) -> tuple[float, float, float]:
        """(excess, final, least) along a-b, metres, given the stretch ``run0_m`` at a and the
        least bound ``least0_m`` of the cells it crossed: excess the most a contiguous hole
        stretch exceeds the least bound (``budget_m`` or a smaller ``hole_bound_m``) of the
        hole cells it crossed (<= 0: kept; -inf: no hole crossed); final and least: the
        stretch at b and its least bound so far."""
        ax, ay = self.to_grid(*a_m)
        bx, by = self.to_grid(*b_m)
        c = self.cell_m
        budget = math.inf if math.isinf(budget_m) else budget_m / c
        excess, end, least = _kernels.hole_run_bounded(
            self.hole_u8, self.hole_bound_cells, budget, ax, ay, bx, by, run0_m / c, least0_m / c
        )
        return excess * c, end * c, least * c

    def with_free(self, free: NDArray[np.bool_]) -> RasterWorld:
        """The same world with another free mask (the brute-force baseline blocks cells)."""
        return RasterWorld(
            free=free,
            hole=self.hole,
            cell_m=self.cell_m,
            origin_m=self.origin_m,
            exact=None,
            turn_limit_deg=self.turn_limit_deg,
            hole_bound_m=self.hole_bound_m,
        )


@dataclass(frozen=True)
class SearchOutcome:
    """What a search returns: a route in metres (start first, goal last, no inner vertex where
    it goes straight on) or why there is none."""

    found: bool
    waypoints_m: NDArray[np.float64]
    expansions: int
    iterations: int = 1
    backtracks: int = 0
    reason: str = ""
    # the expansion budget ran out: nothing was found and nothing was proved
    gave_up: bool = False
    # every move (successor examined) this outcome cost, the plan's budget's unit; it counts
    # the searches that named the binding constraint too
    moves: int = 0
    # no route exists at all (start or goal enclosed, no free connection): a proof, where
    # a search that merely closed its own lattice proves nothing beyond it
    proved: bool = False
    # the route (or the last attempt) came from the off-lattice fallback
    off_lattice: bool = False

    @property
    def length_m(self) -> float:
        if len(self.waypoints_m) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.waypoints_m, axis=0).T)))


def grid_endpoints(world: RasterWorld, start_m: XY, goal_m: XY) -> tuple[XY, XY, int, int]:
    """Start and goal in grid units and their flat cell indices (iy * nx + ix).

    Raises PlannerError when either lies outside the raster: a caller's error, not an
    outcome of the search.
    """
    ny, nx = world.shape
    out = []
    for label, p in (("start", start_m), ("goal", goal_m)):
        ix, iy = world.cell_of(*p)
        if not (0 <= ix < nx and 0 <= iy < ny):
            raise PlannerError(f"{label} {p} lies outside the planning grid")
        out.append(iy * nx + ix)
    return world.to_grid(*start_m), world.to_grid(*goal_m), out[0], out[1]


def simplify_collinear(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop inner waypoints where the route goes straight on (heading change ~ 0).

    Merging two collinear legs keeps every constraint: the merged leg is longer and ends in
    the same turn as the second one did.
    """
    if len(points) <= 2:
        return points
    keep = [0]
    for i in range(1, len(points) - 1):
        a = points[keep[-1]]
        b = points[i]
        c = points[i + 1]
        if _kernels.turn_rad(a[0], a[1], b[0], b[1], c[0], c[1]) > 1e-9:
            keep.append(i)
    keep.append(len(points) - 1)
    return points[keep]
