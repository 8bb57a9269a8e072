"""The flown track as the checks read it: ``/aircraft/state`` as arrays in the local frame of
the scenario a log is checked against, with the numeric helpers the checks share."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray

from scenarios import Scenario
from scenarios.frame import local_to_lonlat, lonlat_to_local

from .columns import Columns
from .schemas import STATE

if TYPE_CHECKING:
    from .reader import FlightLog

# a logged x_m, y_m or alt_m beyond this (m) is not a place: a quarter of the way round the
# Earth from the origin, where the local frame (transverse Mercator) has long stopped meaning
# anything, or as high; the checker takes it as a diverged state
POSITION_LIMIT_M = 1.0e7

Bools = NDArray[np.bool_]
Floats = NDArray[np.float64]


@dataclass(frozen=True)
class Track:
    """The flown samples as arrays: sim time (s), local position (m), from ``/aircraft/state``
    (which the reader guarantees; ``/aircraft/fix`` is only for Foxglove's map)."""

    t_s: Floats
    x_m: Floats
    y_m: Floats
    alt_m: Floats
    state: Columns  # every /aircraft/state field, for the checks that read more than these
    _separation: dict[int, Floats] = field(default_factory=dict, repr=False, compare=False)

    @cached_property
    def known_xy(self) -> Bools:
        """Where the horizontal position is known (finite; :func:`plausible_m` made an absurd
        one NaN)."""
        return np.isfinite(self.x_m) & np.isfinite(self.y_m)

    @cached_property
    def known_xyz(self) -> Bools:
        """Where the whole position, altitude included, is known: elsewhere the state diverged."""
        return self.known_xy & np.isfinite(self.alt_m)

    @cached_property
    def points(self) -> NDArray[np.object_]:
        """The positions as shapely points (made once: shapely.points is the costly part);
        None where the position is not known, which shapely's functions take as missing (a
        NaN point makes GEOS raise in some of them)."""
        known = self.known_xy
        out = np.full(len(self.x_m), None, dtype=object)
        out[known] = shapely.points(self.x_m[known], self.y_m[known])
        return out

    def separation_m(self, scenario: Scenario) -> Floats:
        """:func:`separation_m` of the track, computed once per infrastructure line."""
        line = scenario.infrastructure.line
        key = id(line)
        if key not in self._separation:
            with np.errstate(invalid="ignore"):
                sep = shapely.distance(line, self.points)
            self._separation[key] = np.where(self.known_xy, sep, np.nan)
        return self._separation[key]

    @staticmethod
    def from_log(log: FlightLog) -> Track:
        """The track in the local frame of ``log.scenario_model``, the scenario it is checked
        against: positions logged in the frame of another (``log.own_scenario``, when
        ``fitl check --scenario`` gave one about another origin) are taken through WGS84."""
        written = Track.as_logged(log)
        own = log.own_scenario
        if own is None or own.origin == log.scenario_model.origin:
            return written
        finite = np.isfinite(written.x_m) & np.isfinite(written.y_m)
        lon, lat = local_to_lonlat(written.x_m, written.y_m, own.origin)
        x, y = lonlat_to_local(lon, lat, log.scenario_model.origin)
        # PROJ maps a NaN (a diverged state) to inf: it stays the NaN it was
        x_m, y_m = np.where(finite, x, np.nan), np.where(finite, y, np.nan)
        return Track(written.t_s, x_m, y_m, written.alt_m, written.state)

    @staticmethod
    def as_logged(log: FlightLog) -> Track:
        """The track as ``/aircraft/state`` logged it: in the local frame of the log's own
        ``/scenario`` (``log.own_scenario`` when another replaced it)."""
        state = log.table(STATE.name)
        return Track(
            t_s=as_floats(state["t_s"]),
            x_m=plausible_m(state["x_m"]),
            y_m=plausible_m(state["y_m"]),
            alt_m=plausible_m(state["alt_m"]),
            state=state,
        )

    def lonlat(self, i: int, origin: tuple[float, float]) -> tuple[float, float]:
        if not (math.isfinite(self.x_m[i]) and math.isfinite(self.y_m[i])):
            return math.nan, math.nan
        lon, lat = local_to_lonlat(self.x_m[i], self.y_m[i], origin)
        return float(lon), float(lat)


def as_floats(values: Any) -> Floats:
    return np.asarray(values, dtype=float)


def plausible_m(values: Any) -> Floats:
    """A logged coordinate (m), NaN where it is not finite or farther than
    :data:`POSITION_LIMIT_M` from the origin: no aircraft is there, the simulation (or the
    writer) diverged, and geometry on such a number overflows."""
    v = as_floats(values)
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(v) <= POSITION_LIMIT_M, v, np.nan)


def separation_m(scenario: Scenario, x_m: Floats, y_m: Floats) -> Floats:
    """Horizontal distance (m) from each point to the nearest point of the infrastructure line
    (SPEC.md "Check report"); NaN where the position is not finite."""
    with np.errstate(invalid="ignore"):  # a NaN position gives NaN, as it should
        sep = shapely.distance(scenario.infrastructure.line, shapely.points(x_m, y_m))
    return np.where(np.isfinite(x_m) & np.isfinite(y_m), sep, np.nan)


def nan_stat(fn: Callable[[Floats], Any], values: Floats) -> float | None:
    finite = values[np.isfinite(values)]
    return float(fn(finite)) if len(finite) else None
