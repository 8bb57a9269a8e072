"""Local planning constraints: bounds that hold along a stretch of the line, not everywhere.

A flight that leaves the corridor at one bend says nothing about the rest of the line, so
what is learnt from it (:func:`fitl.repair`) is kept to a chainage range (metres along the
infrastructure line from its first vertex, :mod:`logs.chainage`): a cell, a route vertex or a
no-fly zone is "in" a range when its nearest point on the line is. They are applied where the
search's world is built (:func:`planner.scenario_world.scenario_world`), so the searches see
them only through their raster world (:class:`planner.world.RasterWorld`):

- :class:`EdgeMargin`: keep this much further inside the ROW (near) and the DOF (far) edge
  (fewer free cells there);
- :class:`ZoneClearance`: keep this far from one no-fly zone (a buffered copy blocks cells);
- :class:`HoleStretch`: a contiguous stretch in the coverage holes that passes through the
  range (some point of it is in the range) is at most this long, all of it: the buffer it
  fills overflows at the stretch's end, wherever that is. The world holds the bound in every
  cell some point of which may be in the range (``hole_bound_m``; less the raster margin the
  scenario's d_zero gets, ``scenario_world.HOLE_MARGIN_CELLS``), and a search holds each
  stretch to the least bound of the hole cells it crosses;
- :class:`TurnLimit`: the turn at a route vertex in the range is at most this much. The
  world holds it in every cell some point of which may be in the range (``turn_limit_deg``),
  and a search bounds the turn at a vertex by its cell's limit: the vertex's own place, not
  its legs' (the aircraft turns round the vertex; a limit over the legs would let one bend's
  limit reach along a kilometre-long leg).

Elsewhere the route's own limit holds. :func:`planner.verify.verify_local` checks a route
against these bounds on exact geometry, independently of the searches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import PlannerError


def _check_range(from_m: float, to_m: float) -> None:
    if not (math.isfinite(from_m) and math.isfinite(to_m) and from_m <= to_m):
        raise PlannerError(f"a chainage range needs finite from_m <= to_m, got {from_m}..{to_m}")


def _check_nonnegative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise PlannerError(f"{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True, order=True)
class EdgeMargin:
    """Between chainages ``from_m`` and ``to_m`` keep the route ``row_margin_m`` beyond the
    ROW (separation >= row_m + margin) and ``dof_margin_m`` inside the DOF (separation <=
    dof_m - margin); metres."""

    from_m: float
    to_m: float
    row_margin_m: float = 0.0
    dof_margin_m: float = 0.0

    def __post_init__(self) -> None:
        _check_range(self.from_m, self.to_m)
        _check_nonnegative("row_margin_m", self.row_margin_m)
        _check_nonnegative("dof_margin_m", self.dof_margin_m)


@dataclass(frozen=True, order=True)
class ZoneClearance:
    """Keep the route more than ``clearance_m`` (metres) from the no-fly zone ``zone``."""

    zone: str
    clearance_m: float

    def __post_init__(self) -> None:
        if not self.zone:
            raise PlannerError("a zone clearance needs the zone's name")
        _check_nonnegative("clearance_m", self.clearance_m)


@dataclass(frozen=True, order=True)
class HoleStretch:
    """Between chainages ``from_m`` and ``to_m`` fly at most ``max_run_m`` (metres) in a
    coverage hole without a break."""

    from_m: float
    to_m: float
    max_run_m: float

    def __post_init__(self) -> None:
        _check_range(self.from_m, self.to_m)
        _check_nonnegative("max_run_m", self.max_run_m)


@dataclass(frozen=True, order=True)
class TurnLimit:
    """Between chainages ``from_m`` and ``to_m`` turn at most ``max_turn_deg`` at a vertex."""

    from_m: float
    to_m: float
    max_turn_deg: float

    def __post_init__(self) -> None:
        _check_range(self.from_m, self.to_m)
        if not 0 < self.max_turn_deg <= 180:
            raise PlannerError(f"max_turn_deg must be in (0, 180], got {self.max_turn_deg}")


@dataclass(frozen=True)
class LocalConstraints:
    """Every local bound of one plan (module docstring); empty: the scenario's own rules."""

    margins: tuple[EdgeMargin, ...] = ()
    clearances: tuple[ZoneClearance, ...] = ()
    hole_stretches: tuple[HoleStretch, ...] = ()
    turn_limits: tuple[TurnLimit, ...] = ()

    def __post_init__(self) -> None:
        for name, kind in (
            ("margins", EdgeMargin),
            ("clearances", ZoneClearance),
            ("hole_stretches", HoleStretch),
            ("turn_limits", TurnLimit),
        ):
            items = getattr(self, name)
            if not isinstance(items, tuple) or not all(isinstance(i, kind) for i in items):
                raise PlannerError(f"LocalConstraints.{name} must be a tuple of {kind.__name__}")

    @property
    def empty(self) -> bool:
        return not (self.margins or self.clearances or self.hole_stretches or self.turn_limits)

    def __len__(self) -> int:
        return (
            len(self.margins)
            + len(self.clearances)
            + len(self.hole_stretches)
            + len(self.turn_limits)
        )

    def plus(self, other: LocalConstraints) -> LocalConstraints:
        """Both sets of bounds (each kept in a canonical order: the same bounds, the same
        value, whatever order they were learnt in)."""
        return LocalConstraints(
            margins=tuple(sorted({*self.margins, *other.margins})),
            clearances=tuple(sorted({*self.clearances, *other.clearances})),
            hole_stretches=tuple(sorted({*self.hole_stretches, *other.hole_stretches})),
            turn_limits=tuple(sorted({*self.turn_limits, *other.turn_limits})),
        )

    def max_hole_run_m(self, route_max_hole_run_m: float) -> float:
        """The least hole-stretch bound anywhere: the route's, or the least local one (a floor
        for a new bound; the searches take each where it holds)."""
        return min([route_max_hole_run_m, *(h.max_run_m for h in self.hole_stretches)])

    def clearance_m(self, zone: str) -> float:
        """The clearance asked from ``zone`` (0: none beyond the plan's own)."""
        return max([0.0, *(c.clearance_m for c in self.clearances if c.zone == zone)])
