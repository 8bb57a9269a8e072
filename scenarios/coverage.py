"""Coverage holes at the mission altitude: a mask for the planner, polygons for display.

SPEC.md "What a route must satisfy", storage: a coverage hole is where the achievable rate at
the mission altitude is below ``storage.video_mbps``. The mask evaluates the link budget itself
(:func:`scenarios.link.link_at`); the polygons use the same budget inverted per station into a
disc (a sector of a disc for sector antennas, cut by ``max_range_m``), which is exact up to the
polygonal approximation of circles.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import linemerge, substring

from .altitudes import mission_altitude_msl_m
from .buffer import integrate
from .link import coverage_radius_m, link_at, station_reach
from .model import BaseStation, Scenario
from .runs import runs
from .terrain import TerrainGrid

# Vertices per quarter circle of a coverage disc: the chord error is r (1 - cos(pi / 4q)),
# 0.45 m on a 6 km disc with 64.
_QUAD_SEGS = 64


def hole_mask(scenario: Scenario, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.bool_]:
    """True where the best rate at the mission altitude is below ``storage.video_mbps``.

    ``x_m, y_m``: local points (any broadcastable shapes). The planner calls this on its cell
    centres; the result has the points' broadcast shape.
    """
    link = link_at(scenario, x_m, y_m, mission_altitude_msl_m(scenario, x_m, y_m))
    return link.rate_mbps < scenario.storage.video_mbps


def station_coverage(scenario: Scenario, station: BaseStation) -> shapely.Geometry:
    """Where ``station`` alone delivers at least the video bitrate at the mission altitude."""
    r = coverage_radius_m(scenario, station, scenario.storage.video_mbps)
    if station.max_range_m is not None:
        r = min(r, station.max_range_m)
    if r <= 0:
        return Polygon()
    cx, cy = station.position
    disc = Point(cx, cy).buffer(r, quad_segs=_QUAD_SEGS)
    reach = station_reach(station, scenario.origin)
    if reach.grid_azimuth_deg is None:
        return disc
    # the wedge reaches past the disc so that the intersection leaves the arc of the disc
    half = reach.beamwidth_deg / 2.0
    n = max(2, int(np.ceil(reach.beamwidth_deg / 2.0)))
    axis = reach.grid_azimuth_deg  # grid bearings: the sector's true azimuth less the convergence
    bearings = np.radians(np.linspace(axis - half, axis + half, n))
    reach = 2.0 * r
    arc = np.column_stack([cx + reach * np.sin(bearings), cy + reach * np.cos(bearings)])
    wedge = Polygon(np.vstack([[cx, cy], arc]))
    return disc.intersection(wedge)


def covered_area(scenario: Scenario) -> shapely.Geometry:
    """The union of every station's coverage at the mission altitude (local frame)."""
    parts = [station_coverage(scenario, s) for s in scenario.base_stations]
    return shapely.union_all([p for p in parts if not p.is_empty])


def hole_polygons(scenario: Scenario) -> Polygon | shapely.MultiPolygon:
    """The coverage holes inside the corridor, as a (Multi)Polygon in the local frame: the
    stations' discs inverted from the budget on flat ground; over terrain, which hides and
    lifts, the hole mask itself on a raster (:func:`scenarios.hole_raster.hole_cells`)."""
    corridor = scenario.infrastructure.corridor
    if scenario.terrain is not None:
        holes = corridor.intersection(_terrain_hole_cells(scenario, scenario.terrain.grid))
    else:
        holes = corridor.difference(covered_area(scenario))
    # drop slivers left where a coverage arc grazes the corridor's polygonal edge
    parts = [g for g in getattr(holes, "geoms", [holes]) if g.area > 1.0]
    polys = [p for g in parts for p in getattr(g, "geoms", [g]) if isinstance(p, Polygon)]
    if not polys:
        return Polygon()
    return polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)


@lru_cache(maxsize=8)
def _terrain_hole_cells(scenario: Scenario, grid: TerrainGrid | None) -> shapely.Geometry:
    """:func:`scenarios.hole_raster.hole_cells` of ``scenario``'s hole mask, once per scenario
    and ground: a flight's route check and its log's map layers (written in a child forked
    after it) share it. ``grid`` is in the key by identity: a scenario compares its terrain
    by the file's name, and two logs may carry different ground under one name."""
    from .hole_raster import hole_cells

    return hole_cells(scenario, hole_mask)


# -- the corridor's coverage (fitl validate) -----------------------------------------------------

# Along the centre path the mask is sampled at least this densely, so every hole's entry and
# exit are within half a step of the truth.
_CENTRE_STEP_M = 1.0
_MAX_CENTRE_SAMPLES = 2_000_000


@dataclass(frozen=True)
class HoleCrossing:
    """One contiguous stretch of the centre path inside a coverage hole.

    ``entry_m``/``exit_m``: distance along the centre path from the start's end, metres.
    """

    entry_m: float
    exit_m: float
    d_zero_m: float

    def __post_init__(self) -> None:
        if not 0 <= self.entry_m <= self.exit_m:
            raise ValueError(f"HoleCrossing: need 0 <= entry <= exit, got {self}")

    @property
    def length_m(self) -> float:
        return self.exit_m - self.entry_m

    @property
    def within_d_zero(self) -> bool:
        """The seed's per-hole storage check: at most d_zero metres inside this hole."""
        return self.length_m <= self.d_zero_m


@dataclass(frozen=True)
class CorridorCoverage:
    """How well the stations cover the corridor at the mission altitude.

    ``covered_fraction``: share of the corridor's area (both sides of the line) outside every
    hole. ``centre_length_m``: the straight centre path, from the start's to the goal's
    projection onto the mission side's centre line (the line offset by (row_m + dof_m) / 2).
    ``holes``: the stretches of that path inside holes, in flight order.
    ``peak_buffer_mb``/``dropped_mb``: the video buffer flying that path at the mission
    airspeed, the physics the per-hole d_zero check only approximates.
    """

    covered_fraction: float
    centre_length_m: float
    holes: tuple[HoleCrossing, ...]
    d_zero_m: float
    altitude_m: float
    airspeed_mps: float
    capacity_mb: float
    peak_buffer_mb: float
    dropped_mb: float
    altitude_ref: str = "MSL"  # or "above the ground"

    def __post_init__(self) -> None:
        if not 0.0 <= self.covered_fraction <= 1.0 + 1e-9:
            raise ValueError(f"covered_fraction must be in [0, 1], got {self.covered_fraction}")

    @property
    def centre_covered_fraction(self) -> float:
        """Share of the centre path's length outside every hole."""
        if self.centre_length_m <= 0:
            return 1.0
        return 1.0 - sum(h.length_m for h in self.holes) / self.centre_length_m

    def summary_lines(self) -> list[str]:
        """Human-readable lines for ``fitl validate`` (same layout as its other lines)."""
        lines = [
            f"{'coverage':<16}{100 * self.covered_fraction:.1f}% of the corridor at"
            f" {self.altitude_m:g} m {self.altitude_ref}; centre path"
            f" {self.centre_length_m / 1000:.2f} km,"
            f" {100 * self.centre_covered_fraction:.1f}% covered",
        ]
        if not self.holes:
            lines.append(f"{'holes':<16}none on the centre path")
        for i, h in enumerate(self.holes, start=1):
            verdict = "<=" if h.within_d_zero else ">"
            note = "crossable" if h.within_d_zero else "too long: video is lost"
            lines.append(
                f"{f'hole {i}':<16}km {h.entry_m / 1000:.2f}-{h.exit_m / 1000:.2f} of the centre"
                f" path: {h.length_m / 1000:.2f} km {verdict} d_zero"
                f" {self.d_zero_m / 1000:.2f} km ({note})"
            )
        lost = f"{self.dropped_mb:.0f} MB of video lost" if self.dropped_mb > 0 else "no video lost"
        lines.append(
            f"{'buffer':<16}flying the centre path at {self.airspeed_mps:g} m/s: peak"
            f" {self.peak_buffer_mb:.0f} of {self.capacity_mb:g} MB, {lost}"
        )
        return lines


def centre_path(scenario: Scenario) -> LineString:
    """The straight corridor centre path, oriented start to goal.

    The infrastructure line offset to the start's side by (row_m + dof_m) / 2, cut between the
    projections of the start and the goal onto it.
    """
    infra = scenario.infrastructure
    offset = (infra.row_m + infra.dof_m) / 2.0
    start, goal = Point(scenario.mission.start), Point(scenario.mission.goal)
    # offset_curve: positive distances go to the left of the line's direction
    sides = [_as_line(infra.line.offset_curve(sign * offset, quad_segs=16)) for sign in (1, -1)]
    centre = min(sides, key=lambda c: c.distance(start))
    return substring(centre, centre.project(start), centre.project(goal))


def _as_line(geom: shapely.Geometry) -> LineString:
    if isinstance(geom, LineString):
        return geom
    merged = linemerge(geom)
    if isinstance(merged, LineString):
        return merged
    # parts come in the line's order; bridge the small gaps an offset leaves at sharp bends
    return LineString(np.vstack([np.asarray(g.coords) for g in merged.geoms]))


def corridor_coverage(scenario: Scenario) -> CorridorCoverage:
    """The corridor's coverage at the mission altitude, and the holes its centre path crosses."""
    corridor = scenario.infrastructure.corridor
    holes_area = hole_polygons(scenario).area
    covered = 1.0 - holes_area / corridor.area if corridor.area > 0 else 1.0
    path = centre_path(scenario)
    length = float(path.length)
    n = max(2, min(_MAX_CENTRE_SAMPLES, int(np.ceil(length / _CENTRE_STEP_M)) + 1))
    s = np.linspace(0.0, length, n)
    pts = shapely.line_interpolate_point(path, s)
    x, y = shapely.get_x(pts), shapely.get_y(pts)
    rate = link_at(scenario, x, y, mission_altitude_msl_m(scenario, x, y)).rate_mbps
    in_hole = rate < scenario.storage.video_mbps
    d_zero = scenario.d_zero_m
    crossings = tuple(
        HoleCrossing(entry_m=a, exit_m=b, d_zero_m=d_zero) for a, b in _runs(s, in_hole)
    )
    storage = scenario.storage
    buf = integrate(
        s / scenario.mission.airspeed_mps, rate, storage.capacity_mb, storage.video_mbps
    )
    return CorridorCoverage(
        covered_fraction=min(max(covered, 0.0), 1.0),
        centre_length_m=length,
        holes=crossings,
        d_zero_m=d_zero,
        altitude_m=scenario.mission.altitude_m,
        airspeed_mps=scenario.mission.airspeed_mps,
        capacity_mb=scenario.storage.capacity_mb,
        peak_buffer_mb=buf.peak_mb,
        dropped_mb=buf.final_dropped_mb,
        altitude_ref="above the ground" if scenario.mission.altitude_ref.value == "agl" else "MSL",
    )


def _runs(s: NDArray[np.float64], mask: NDArray[np.bool_]) -> list[tuple[float, float]]:
    """(entry, exit) of each run of True in ``mask`` sampled at ``s``; edges at midpoints."""
    mid = (s[:-1] + s[1:]) / 2.0
    last = len(mask) - 1
    return [
        (float(s[0] if i == 0 else mid[i - 1]), float(s[-1] if j == last else mid[j]))
        for i, j in runs(mask)
    ]
