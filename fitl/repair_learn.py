"""From a sweep's failures to local planning constraints (:mod:`planner.local`).

Each violation of a failed case is read back from the case's own files (``check.json``: kind,
chainage span, worst against the limit; ``flight.mcap``: the flown track) and turned into one
bound on the stretch of line where it happened, padded by :func:`pad_m` on each side (the
route has room to change shape before it, and a turn whose track flew there is in it):

- ROW/DOF excursion: an :class:`~planner.local.EdgeMargin` from that edge, as large as the
  flown track's largest deviation from the planned route toward that edge in the violation's
  span (the cross-track error the route has to leave room for) and at least the planned
  route's own margin there plus the excursion, plus :data:`MARGIN_SAFETY_M`. Where that
  margin and the other edge's there (taken to be at least as large: the envelope's other
  winds push the route the other way) add up to more than :meth:`Learner.room_m`, the
  errors themselves must shrink: a :class:`~planner.local.TurnLimit` there, the sharpest planned
  turn there times the square root of the share of the errors that fits (a fly-by turn cuts
  its corner, and overshoots after it, by about ``R * theta**2 / 8``: the error grows with
  the square of the turn), at most :data:`TURN_FACTOR` times it; and both margins scaled to
  the smaller turn. Where no route meets the margin, the margin that only shifts the route
  by the excursion, then the turn limit, are planned under in its place
  (:meth:`Learner.tries`);
- no-fly incursion: a :class:`~planner.local.ZoneClearance` of that zone: the route's planned
  clearance plus the depth flown inside, plus :data:`MARGIN_SAFETY_M`;
- storage overflow: a :class:`~planner.local.HoleStretch` shorter than the planned route's
  stretch in that hole (or its bound) by the distance flown with a full buffer, and a cell;
- loss of control: a :class:`~planner.local.TurnLimit` of :data:`TURN_FACTOR` times the
  sharpest planned turn in the span.

A bound that cannot be met is said at once, as a :class:`Finding` with ``unmet`` set: a flown
cross-track error as wide as the corridor; the two edge margins of one stretch together
wider than :meth:`Learner.room_m` with no turn there to make smaller; a stretch bound under a
cell. A kind that no planning constraint helps (a route not completed, a crash of the case) is
unmet too.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray

from logs.chainage import km_span_text
from planner.local import EdgeMargin, HoleStretch, LocalConstraints, TurnLimit, ZoneClearance
from scenarios.model import Scenario

if TYPE_CHECKING:
    from flightsim.terrain_following import TerrainWarning

# beyond the measured need, a learnt margin or clearance keeps this much more (m)
MARGIN_SAFETY_M = 2.0
# a learnt turn limit is this share of the sharpest planned turn where control was lost
TURN_FACTOR = 0.75
MIN_TURN_DEG = 5.0  # below this a turn limit is taken to be unmeetable


@dataclass(frozen=True)
class Finding:
    """One violation of one case, what was learnt from it (``constraint``: the added bound's
    one-line text) or why nothing can be (``unmet``)."""

    case: str
    kind: str
    where: str  # "km 3.9" or "km 3.9-4.1"
    wind: str  # "20 m/s from 330 deg"
    what: str  # the measurement, e.g. "separation 285.6 m against dof_m 285"
    constraint: str = ""
    unmet: str = ""

    def line(self) -> str:
        tail = f": {self.unmet}" if self.unmet else ""
        tail = tail or (f" -> {self.constraint}" if self.constraint else "")
        return f"{self.case}: {self.kind} at {self.where} in {self.wind} ({self.what}){tail}"


GROUND_KINDS = ("altitude", "terrain")  # violations the ground's shape can cause


def article(word: str) -> str:
    """'an' before a vowel, else 'a' (the kinds are plain English words)."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def _nearest(warnings: tuple[TerrainWarning, ...], c0_m: float, c1_m: float) -> str:
    """The text of the terrain warning whose place is nearest the chainages c0..c1 (m); of
    all of them where the violation has no place."""
    if not (math.isfinite(c0_m) and math.isfinite(c1_m)):
        return "; ".join(w.text for w in warnings)
    return min(warnings, key=lambda w: max(c0_m - w.chainage_m, w.chainage_m - c1_m, 0.0)).text


def pad_m(scenario: Scenario, wind_mps: float = 0.0) -> float:
    """How far (m) a bound reaches beyond the chainage span of what it was learnt from: the
    route's shortest leg, at least ten cells, and at least how far before its waypoint the
    sharpest turn the route may have starts at the fastest ground speed in that wind
    (:func:`flightsim.guidance.fly_by_distance_m`: the track there is that turn's)."""
    from flightsim.guidance import fly_by_distance_m

    a = scenario.aircraft
    fly_by_m = fly_by_distance_m(
        math.radians(a.max_turn_deg),
        scenario.mission.airspeed_mps + wind_mps,
        math.radians(a.max_bank_deg),
    )
    return max(a.min_leg_m, 10.0 * scenario.planner.cell_m, fly_by_m)


def wind_text(row: dict[str, Any]) -> str:
    return f"{float(row['wind_mps']):g} m/s from {float(row['wind_from_deg']):g} deg"


def _planned_points(scenario: Scenario, waypoints_m: NDArray[np.float64], step_m: float):
    """(xy, chainage, separation) of points every ``step_m`` along the planned route."""
    route = shapely.LineString(np.asarray(waypoints_m, dtype=float)[:, :2])
    points = shapely.line_interpolate_point(route, np.arange(0.0, route.length, step_m))
    line = scenario.infrastructure.line
    xy = shapely.get_coordinates(points)
    return xy, shapely.line_locate_point(line, points), shapely.distance(line, points)


def _flown_deviation_m(
    scenario: Scenario,
    case_dir: Path,
    waypoints_m: NDArray[np.float64],
    t0_s: float,
    t1_s: float,
) -> tuple[float, float]:
    """How far (m) the flown track went from the planned route toward the line (the ROW
    side) and away from it (the DOF side) between t0 and t1 (s): each sample's distance from
    the route, counted on the side where its separation from the line is smaller (larger)
    than that of the route's point nearest it. NaN, NaN: no sample there."""
    from logs import read_log
    from logs.track import Track

    track = Track.from_log(read_log(case_dir / "flight.mcap"))
    keep = (track.t_s >= t0_s) & (track.t_s <= t1_s)
    keep &= np.isfinite(track.x_m) & np.isfinite(track.y_m)
    if not keep.any():
        return math.nan, math.nan
    route = shapely.LineString(np.asarray(waypoints_m, dtype=float)[:, :2])
    flown = shapely.points(track.x_m[keep], track.y_m[keep])
    nearest = shapely.line_interpolate_point(route, shapely.line_locate_point(route, flown))
    line = scenario.infrastructure.line
    off_m = shapely.distance(route, flown)
    outward = shapely.distance(line, flown) >= shapely.distance(line, nearest)
    inward_m = float(np.max(off_m[~outward], initial=0.0))
    return inward_m, float(np.max(off_m[outward], initial=0.0))


def turns_deg(waypoints_m: NDArray[np.float64]) -> NDArray[np.float64]:
    d = np.diff(np.asarray(waypoints_m, dtype=float)[:, :2], axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.degrees(np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi))


class Learner:
    """Turns one round's failures into the next round's bounds (module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        waypoints_m: NDArray[np.float64],
        current: LocalConstraints,
        terrain_warnings: tuple[TerrainWarning, ...] = (),
    ) -> None:
        self.scenario = scenario
        self.terrain_warnings = terrain_warnings  # the route's, before it was flown
        self.waypoints_m = np.asarray(waypoints_m, dtype=float)
        self.current = current
        self.step_m = 0.5 * scenario.planner.cell_m
        self.xy_m, self.chainage_m, self.separation_m = _planned_points(
            scenario, self.waypoints_m, self.step_m
        )
        self.added: list[Any] = []  # the bounds learnt, in the order of the findings
        self.lesser: list[Any] = []  # what each is replaced by if no route meets them ...
        self.instead: list[Any] = []  # ... and then
        # margins asked before that a smaller turn there lets ask less: what they become
        self.replaced: dict[EdgeMargin, EdgeMargin] = {}

    def constraints(self) -> LocalConstraints:
        """The current bounds and every one learnt so far."""
        return self._with(self.added)

    def tries(self) -> list[LocalConstraints]:
        """The current bounds and every one learnt so far; then, for when no route meets
        them, each learnt margin only as large as the excursion asks; then each replaced by a
        smaller turn there, where there is one (distinct sets, in that order)."""
        out = [self.constraints(), self._with(self.lesser), self._with(self.instead)]
        return list(dict.fromkeys(out))

    def _with(self, learnt: list[Any]) -> LocalConstraints:
        current = dataclasses.replace(
            self.current, margins=tuple(self.replaced.get(m, m) for m in self.current.margins)
        )
        new = LocalConstraints(
            margins=tuple(self.replaced.get(b, b) for b in learnt if isinstance(b, EdgeMargin)),
            clearances=tuple(b for b in learnt if isinstance(b, ZoneClearance)),
            hole_stretches=tuple(b for b in learnt if isinstance(b, HoleStretch)),
            turn_limits=tuple(b for b in learnt if isinstance(b, TurnLimit)),
        )
        return LocalConstraints().plus(current).plus(new)

    def learn(self, row: dict[str, Any], case_dir: Path) -> list[Finding]:
        """The findings of one failed case (its ``check.json`` and log in ``case_dir``)."""
        report = json.loads((case_dir / "check.json").read_text(encoding="utf-8"))
        out = []
        for v in report["violations"]:
            out.append(self._one(row, case_dir, v))
        return out

    def _span(self, v: dict[str, Any]) -> tuple[float, float, str]:
        c0 = v.get("chainage_from_m")
        c1 = v.get("chainage_to_m")
        c = v.get("chainage_m")
        if c0 is None or c1 is None:
            c0 = c1 = c if c is not None else math.nan
        return float(c0), float(c1), km_span_text(c0, c1)

    def _one(self, row: dict[str, Any], case_dir: Path, v: dict[str, Any]) -> Finding:
        kind = v["kind"]
        c0, c1, where = self._span(v)
        lo, hi = self._range(c0, c1, float(row["wind_mps"]))
        base = {"case": row["case"], "kind": kind, "where": where, "wind": wind_text(row)}
        worst, limit = v.get("worst"), v.get("limit")
        if kind in ("row", "dof"):
            return self._edge(base, kind, lo, hi, float(worst), float(limit), case_dir, v)
        if kind == "no_fly":
            return self._zone(base, v.get("detail", ""), float(worst or 0.0))
        if kind == "storage_overflow":
            return self._storage(base, lo, hi, v)
        if kind == "loss_of_control":
            return self._turn(base, lo, hi, v.get("detail", ""))
        if kind in GROUND_KINDS and self.terrain_warnings:
            # the ground, not the route's place beside the line, made it: say what the
            # plan's terrain check found there (the slope, where), which no bound changes
            unmet = (
                f"{_nearest(self.terrain_warnings, c0, c1)}: no planning bound changes the ground"
            )
        else:
            unmet = f"the repair learns nothing from {article(kind)} '{kind}' violation"
        return Finding(**base, what=v.get("detail", "") or kind, unmet=unmet)

    def _range(self, c0: float, c1: float, wind_mps: float) -> tuple[float, float]:
        """The chainages a bound learnt from a violation between c0 and c1 holds between."""
        if not (math.isfinite(c0) and math.isfinite(c1)):
            return 0.0, float(self.scenario.infrastructure.line.length)
        pad = pad_m(self.scenario, wind_mps)
        return max(0.0, c0 - pad), c1 + pad

    def _margin_at(self, which: str, lo: float, hi: float) -> float:
        """The largest margin from edge ``which`` already asked between chainages lo and hi."""
        asked = [
            getattr(m, f"{which}_margin_m")
            for m in self._margins()
            if m.from_m <= hi and m.to_m >= lo
        ]
        return max([0.0, *asked])

    def _edge(
        self,
        base: dict[str, str],
        kind: str,
        lo: float,
        hi: float,
        worst_m: float,
        limit_m: float,
        case_dir: Path,
        v: dict[str, Any],
    ) -> Finding:
        infra = self.scenario.infrastructure
        excursion_m = abs(worst_m - limit_m)
        edge = "ROW" if kind == "row" else "DOF"
        what = f"separation {worst_m:.1f} m against {kind}_m {limit_m:g}"
        near = (self.chainage_m >= lo) & (self.chainage_m <= hi)
        sep = self.separation_m[near]
        if kind == "row":
            planned_margin_m = float(sep.min() - infra.row_m) if sep.size else 0.0
        else:
            planned_margin_m = float(infra.dof_m - sep.max()) if sep.size else 0.0
        inward_m, outward_m = _flown_deviation_m(
            self.scenario,
            case_dir,
            self.waypoints_m,
            float(v["t_start_s"]) - 5.0,
            float(v["t_end_s"]) + 5.0,
        )
        deviation_m = inward_m if kind == "row" else outward_m
        flown_m = 0.0 if math.isnan(deviation_m) else deviation_m
        need_m = max(planned_margin_m + excursion_m, flown_m)  # the error toward this edge
        margin_m = need_m + MARGIN_SAFETY_M
        what += f", flown {deviation_m:.1f} m off the route"
        other = "dof" if kind == "row" else "row"
        other_m = self._margin_at(other, lo, hi)
        width_m = infra.dof_m - infra.row_m
        room_m = self.room_m()
        at = f"at {base['where']} in {base['wind']}"
        if flown_m >= width_m:
            unmet = (
                f"the corridor ({width_m:g} m) is narrower than the flown cross-track error"
                f" ({flown_m:.1f} m) {at}"
            )
            return Finding(**base, what=what, unmet=unmet)
        # the envelope's other winds push the other way: the other edge is taken to need as
        # much as this one where it has not asked more yet
        if margin_m + max(other_m, margin_m) > room_m:  # no room for both: smaller turns there
            lo, hi = self._both_edges_range(other, lo, hi)
            other_need_m = max(other_m - MARGIN_SAFETY_M, need_m)
            scale = (room_m - 2.0 * MARGIN_SAFETY_M) / (need_m + other_need_m)
            turn = self._turn_limit(lo, hi, math.sqrt(min(scale, TURN_FACTOR**2)))
            if turn is None or scale <= 0:
                cells = math.sqrt(2.0) * self.scenario.planner.cell_m
                also = f", {other_m:.1f} m from the other edge" if other_m else ""
                unmet = (
                    f"the corridor ({width_m:g} m) has no room for the margin the flown"
                    f" cross-track error ({flown_m:.1f} m) asks {at} ({margin_m:.1f} m from the"
                    f" {edge}{also} and two {cells:.1f} m cell diagonals), and no turn there"
                    " to make smaller"
                )
                return Finding(**base, what=what, unmet=unmet)
            # a fly-by turn's error grows with the square of its angle: the errors flown at
            # the sharpest turn here, scaled to the smaller one, are the margins kept there
            scale = (turn.max_turn_deg / self._sharpest_turn_deg(lo, hi)) ** 2
            lowered = self._scale_margins(other, lo, hi, scale)
            margin_m = round(need_m * scale + MARGIN_SAFETY_M, 1)
            bound = self._margin(kind, lo, hi, margin_m)
            self._learnt(turn)
            self._learnt(bound, instead=turn)
            text = "; ".join(
                [f"{_turn_text(turn)}, {margin_m:.1f} m from the {edge} there", *lowered]
            )
            return Finding(**base, what=what, constraint=text)
        margin_m = round(margin_m, 1)
        bound = self._margin(kind, lo, hi, margin_m)
        shift_m = round(max(planned_margin_m + excursion_m + MARGIN_SAFETY_M, 0.0), 1)
        lesser = dataclasses.replace(
            bound,
            row_margin_m=min(shift_m, bound.row_margin_m),
            dof_margin_m=min(shift_m, bound.dof_margin_m),
        )
        self._learnt(bound, self._turn_limit(lo, hi), lesser)
        text = f"{margin_m:.1f} m from the {edge} at {km_span_text(lo, hi)}"
        return Finding(**base, what=what, constraint=text)

    def room_m(self) -> float:
        """The most (m) the two edge margins of one stretch may add up to: the corridor less
        two cell diagonals (the search's band keeps whole cells inside the edges, and a leg
        at any angle crosses cells up to half a diagonal either side of it)."""
        infra = self.scenario.infrastructure
        return infra.dof_m - infra.row_m - 2.0 * math.sqrt(2.0) * self.scenario.planner.cell_m

    @staticmethod
    def _margin(kind: str, lo: float, hi: float, margin_m: float) -> EdgeMargin:
        return EdgeMargin(
            round(lo, 1),
            round(hi, 1),
            row_margin_m=margin_m if kind == "row" else 0.0,
            dof_margin_m=margin_m if kind == "dof" else 0.0,
        )

    def _margins(self) -> list[EdgeMargin]:
        """Every margin asked so far, as replaced by :meth:`_scale_margins`."""
        learnt = (b for b in self.added if isinstance(b, EdgeMargin))
        return [self.replaced.get(m, m) for m in (*self.current.margins, *learnt)]

    def _both_edges_range(self, which: str, lo: float, hi: float) -> tuple[float, float]:
        """The chainages lo..hi widened to every margin from edge ``which`` that reaches
        between them: the stretch where the route is squeezed from both edges."""
        spans = [
            (m.from_m, m.to_m)
            for m in self._margins()
            if getattr(m, f"{which}_margin_m") > 0 and m.from_m <= hi and m.to_m >= lo
        ]
        return min([lo, *(a for a, _ in spans)]), max([hi, *(b for _, b in spans)])

    def _scale_margins(self, which: str, lo: float, hi: float, scale: float) -> list[str]:
        """Scale what the margins from edge ``which`` between chainages lo and hi ask beyond
        :data:`MARGIN_SAFETY_M` by ``scale`` (they were sized at a sharper turn there), and
        widen them to lo..hi (:meth:`_both_edges_range`); one line for each margin lowered."""
        learnt = (b for b in self.added if isinstance(b, EdgeMargin))
        edge = which.upper()
        said = []
        for m in (*self.current.margins, *learnt):
            now = self.replaced.get(m, m)
            value = getattr(now, f"{which}_margin_m")
            if now.from_m <= hi and now.to_m >= lo and value > 0:
                less = round(max(0.0, value - MARGIN_SAFETY_M) * scale + MARGIN_SAFETY_M, 1)
                wider = {
                    "from_m": min(now.from_m, round(lo, 1)),
                    "to_m": max(now.to_m, round(hi, 1)),
                }
                self.replaced[m] = dataclasses.replace(now, **wider, **{f"{which}_margin_m": less})
                was = km_span_text(now.from_m, now.to_m)
                span = km_span_text(wider["from_m"], wider["to_m"])
                said.append(f"{value:.1f} m from the {edge} at {was} now {less:.1f} m at {span}")
        return said

    def _learnt(self, bound: Any, instead: Any = None, lesser: Any = None) -> None:
        """Keep ``bound``; what to plan under in its place if no route meets it: ``lesser``
        (the margin that only shifts the route by the excursion), then ``instead``."""
        self.added.append(bound)
        self.lesser.append(lesser or bound)
        self.instead.append(instead or bound)

    def _sharpest_turn_deg(self, lo: float, hi: float) -> float:
        """The sharpest planned turn (deg) at a vertex between chainages lo and hi (0: none)."""
        inner = self.waypoints_m[1:-1, :2]
        if not len(inner):
            return 0.0
        at = shapely.line_locate_point(self.scenario.infrastructure.line, shapely.points(inner))
        turns = turns_deg(self.waypoints_m)[(at >= lo) & (at <= hi)]
        return float(turns.max()) if len(turns) else 0.0

    def _turn_limit(self, lo: float, hi: float, factor: float = TURN_FACTOR) -> TurnLimit | None:
        """``factor`` times the sharpest planned turn between chainages lo and hi (rounded
        down to 0.1 deg); None where there is no turn, or the limit would be under
        :data:`MIN_TURN_DEG`."""
        limit_deg = math.floor(10.0 * factor * self._sharpest_turn_deg(lo, hi)) / 10.0
        if limit_deg < MIN_TURN_DEG:
            return None
        return TurnLimit(round(lo, 1), round(hi, 1), limit_deg)

    def _zone(self, base: dict[str, str], zone: str, depth_m: float) -> Finding:
        what = f"{depth_m:.1f} m inside {zone or 'a no-fly zone'}"
        polygons = [z.polygon for z in self.scenario.no_fly if z.name == zone]
        if not polygons:
            return Finding(**base, what=what, unmet="the log names no zone of the scenario")
        route = shapely.LineString(self.waypoints_m[:, :2])
        planned_m = float(route.distance(polygons[0]))
        clearance_m = round(planned_m + depth_m + MARGIN_SAFETY_M, 1)
        clearance_m = max(clearance_m, self.current.clearance_m(zone) + MARGIN_SAFETY_M)
        self._learnt(ZoneClearance(zone, clearance_m))
        return Finding(**base, what=what, constraint=f"{clearance_m:.1f} m from {zone}")

    def _storage(self, base: dict[str, str], lo: float, hi: float, v: dict[str, Any]) -> Finding:
        from planner.scenario_world import scenario_constraints

        scenario = self.scenario
        bound_m = self.current.max_hole_run_m(scenario_constraints(scenario).max_hole_run_m)
        span_s = max(0.0, float(v["t_end_s"]) - float(v["t_start_s"]))
        short_m = span_s * scenario.mission.airspeed_mps + scenario.planner.cell_m
        what = f"buffer full for {span_s:.1f} s"
        planned_m, run_from_m, run_to_m = self._hole_stretch_m(lo, hi)
        lo, hi = min(lo, run_from_m), max(hi, run_to_m)  # the whole hole it flew
        what += f", {planned_m:.0f} m planned in the hole"
        # shorter than what was planned there by what overflowed, and than the bound at least
        new_m = round(min(planned_m - short_m, bound_m - scenario.planner.cell_m), 1)
        if new_m <= scenario.planner.cell_m:
            unmet = (
                f"the buffer stays full for {span_s:.1f} s: a hole stretch {short_m:.0f} m"
                f" shorter than the {planned_m:.0f} m planned leaves under a cell"
            )
            return Finding(**base, what=what, unmet=unmet)
        self._learnt(HoleStretch(round(lo, 1), round(hi, 1), new_m))
        text = f"hole stretch <= {new_m:.0f} m at {km_span_text(lo, hi)}"
        return Finding(**base, what=what, constraint=text)

    def _hole_stretch_m(self, lo: float, hi: float) -> tuple[float, float, float]:
        """(length m, from, to chainage) of the planned route's longest stretch in a coverage
        hole that reaches between chainages lo and hi (whole, sampled every half cell)."""
        from scenarios.coverage import hole_mask

        holes = np.asarray(hole_mask(self.scenario, self.xy_m[:, 0], self.xy_m[:, 1]), bool)
        best = (0.0, lo, hi)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], holes.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2], strict=True):  # runs holes[a:b]
            at = self.chainage_m[a:b]
            if at.max() >= lo and at.min() <= hi and (b - a) * self.step_m > best[0]:
                best = ((b - a) * self.step_m, float(at.min()), float(at.max()))
        return best

    def _turn(self, base: dict[str, str], lo: float, hi: float, detail: str) -> Finding:
        what = detail or "loss of control"
        turn = self._turn_limit(lo, hi)
        if turn is None:
            unmet = f"no turn there to make smaller (a limit under {MIN_TURN_DEG:g} deg or none)"
            return Finding(**base, what=what, unmet=unmet)
        self._learnt(turn)
        return Finding(**base, what=what, constraint=_turn_text(turn))


def _turn_text(turn: TurnLimit) -> str:
    return f"turns <= {turn.max_turn_deg:g} deg at {km_span_text(turn.from_m, turn.to_m)}"
