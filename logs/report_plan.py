"""The flight report's plan view: the scenario in the local frame (line with km ticks,
corridor, no-fly zones, coverage holes, sector beams, stations), the planned route, the flown
track coloured by buffer fill and the violating stretches drawn in full."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import shapely
from shapely.geometry import Polygon

from scenarios import Scenario
from scenarios.frame import meridian_convergence_deg

from .chainage import chainage_m, tick_spacing_m
from .layers import LAYER_COLOURS, LayerKind, coverage_holes
from .plannedroute import planned_route
from .reader import FlightLog
from .report_style import (
    MAX_MARKED_VIOLATIONS,
    MAX_PLAN_POINTS,
    MAX_VIOLATION_POINTS,
    colour_of,
    plot_text,
    stride,
    violation_line,
    violation_samples,
    violation_xy,
)
from .track import Track
from .violations import CheckReport, ViolationKind

SECTOR_MIN_LENGTH_M = 500.0  # drawn length of a sector's edges without a max_range_m ...
SECTOR_LENGTH_FRACTION = 0.1  # ... else this much of the line's extent, if longer


def _rings(geom: shapely.Geometry) -> tuple[list[Polygon], list[Any]]:
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]
    return polys, [r for p in polys for r in p.interiors]


def _xy_path(rings: list[Any]) -> tuple[list[float | None], list[float | None]]:
    """Rings -> one x/y list with None between rings (one plotly trace, filled per ring)."""
    xs: list[float | None] = []
    ys: list[float | None] = []
    for ring in rings:
        c = np.asarray(ring.coords)
        xs += [*c[:, 0].tolist(), None]
        ys += [*c[:, 1].tolist(), None]
    return xs, ys


def _area_trace(geom: shapely.Geometry, name: str, colour: str, opacity: float) -> list[go.Scatter]:
    polys, interiors = _rings(geom)
    if not polys:
        return []
    x, y = _xy_path([p.exterior for p in polys])
    traces = [
        go.Scatter(
            x=x,
            y=y,
            mode="lines",
            fill="toself",
            name=name,
            line={"color": colour},
            fillcolor=colour,
            opacity=opacity,
            hoverinfo="name",
        )
    ]
    if interiors:  # 'toself' fills every ring, so an interior ring is painted back white
        x, y = _xy_path(interiors)
        traces.append(
            go.Scatter(
                x=x,
                y=y,
                mode="lines",
                fill="toself",
                fillcolor="white",
                line={"color": colour},
                opacity=1.0,
                showlegend=False,
                hoverinfo="skip",
            )
        )
    return traces


def _buffer_at(track: Track, link: pd.DataFrame) -> np.ndarray:
    """The logged buffer fill (MB) at each track sample (the latest link sample at or before)."""
    if link.empty or len(track.t_s) == 0:
        return np.full(len(track.t_s), np.nan)
    t_link = link["t_s"].to_numpy(dtype=float)
    idx = np.clip(np.searchsorted(t_link, track.t_s, side="right") - 1, 0, len(t_link) - 1)
    return link["buffer_mb"].to_numpy(dtype=float)[idx]


def _ray(x0_m: float, y0_m: float, bearing_deg: float, length_m: float) -> list[float]:
    """The point ``length_m`` from (x0, y0) on a compass bearing (0 north, clockwise)."""
    a = np.radians(bearing_deg)
    return [x0_m + length_m * float(np.sin(a)), y0_m + length_m * float(np.cos(a))]


def _sector_traces(s: Scenario) -> list[go.Scatter]:
    """Each sector antenna's beam: its two edges and its boresight (dotted) from the station,
    ``max_range_m`` long where set. The azimuth is from true north; on the local grid it is
    turned by the station's meridian convergence, as the link budget does."""
    minx, miny, maxx, maxy = s.infrastructure.line.bounds
    extent_m = float(np.hypot(maxx - minx, maxy - miny))
    default_m = max(SECTOR_MIN_LENGTH_M, SECTOR_LENGTH_FRACTION * extent_m)
    traces = []
    for b in s.base_stations:
        if b.azimuth_deg is None or b.beamwidth_deg is None:
            continue
        r = b.max_range_m or default_m
        x0, y0 = b.position
        half = b.beamwidth_deg / 2
        axis = b.azimuth_deg - meridian_convergence_deg(x0, y0, s.origin)
        edges = [_ray(x0, y0, axis - half, r), [x0, y0], _ray(x0, y0, axis + half, r)]
        bore = [[x0, y0], _ray(x0, y0, axis, r)]
        name = f"{plot_text(b.name)}: sector {b.azimuth_deg:g} deg, {b.beamwidth_deg:g} deg wide"
        for points, dash in ((edges, "solid"), (bore, "dot")):
            xy = np.asarray(points)
            traces.append(
                go.Scatter(
                    x=xy[:, 0],
                    y=xy[:, 1],
                    mode="lines",
                    name=name,
                    line={"color": "#555", "width": 1, "dash": dash},
                    hoverinfo="name",
                    showlegend=False,
                )
            )
    return traces


def _km_ticks(s: Scenario) -> go.Scatter:
    """Markers along the line at a round spacing, labelled with their chainage."""
    line = s.infrastructure.line
    step = tick_spacing_m(line.length)
    at = np.arange(0.0, line.length + 1e-6, step)
    xy = shapely.get_coordinates(shapely.line_interpolate_point(line, at))
    labels = [f"km {d / 1000:.{0 if step >= 1000 else 1}f}" for d in at]
    return go.Scatter(
        x=xy[:, 0],
        y=xy[:, 1],
        mode="markers+text",
        text=labels,
        textposition="top right",
        textfont={"size": 10, "color": "#444"},
        name="km along the line",
        marker={"size": 6, "symbol": "line-ns-open", "color": "#222"},
        hoverinfo="text",
    )


def plan_figure(log: FlightLog, report: CheckReport) -> go.Figure:
    """Plan view, local frame (x east, y north, metres), equal axes."""
    s: Scenario = log.scenario_model
    fig = go.Figure()
    for t in _area_trace(
        s.infrastructure.corridor, "ROW/DOF corridor", LAYER_COLOURS[LayerKind.CORRIDOR], 0.25
    ):
        fig.add_trace(t)
    holes = coverage_holes(s)
    if holes is not None:
        for t in _area_trace(holes, "coverage hole", LAYER_COLOURS[LayerKind.COVERAGE_HOLE], 0.35):
            fig.add_trace(t)
    for zone in s.no_fly:
        for t in _area_trace(
            zone.polygon, f"no-fly: {plot_text(zone.name)}", LAYER_COLOURS[LayerKind.NO_FLY], 0.45
        ):
            fig.add_trace(t)
    line = np.asarray(s.infrastructure.line.coords)
    fig.add_trace(
        go.Scatter(
            x=line[:, 0],
            y=line[:, 1],
            mode="lines",
            name="infrastructure",
            line={"color": LAYER_COLOURS[LayerKind.INFRASTRUCTURE], "width": 3},
            hoverinfo="name",
        )
    )
    fig.add_trace(_km_ticks(s))
    route = planned_route(log.route, s.origin, str(log.path))
    if route is not None:
        alt = (
            route.alt_m
            if route.alt_m is not None
            else np.full(len(route.xy_m), s.mission.altitude_m)
        )
        fig.add_trace(
            go.Scatter(
                x=route.xy_m[:, 0],
                y=route.xy_m[:, 1],
                mode="lines+markers",
                name="planned route",
                line={"color": LAYER_COLOURS[LayerKind.ROUTE], "dash": "dash"},
                marker={"size": 6},
                customdata=alt,
                hovertemplate="waypoint, %{customdata:.0f} m<extra></extra>",
            )
        )
    for name, (x, y) in (("start", s.mission.start), ("goal", s.mission.goal)):
        fig.add_trace(
            go.Scatter(
                x=[x],
                y=[y],
                mode="markers+text",
                text=[name],
                name=name,
                textposition="top center",
                showlegend=False,
                marker={"size": 10, "symbol": "diamond", "color": "#333"},
            )
        )
    for trace in _sector_traces(s):
        fig.add_trace(trace)
    for b in s.base_stations:
        fig.add_trace(
            go.Scatter(
                x=[b.position[0]],
                y=[b.position[1]],
                mode="markers+text",
                text=[plot_text(b.name)],
                textposition="bottom center",
                showlegend=False,
                name=plot_text(b.name),
                marker={"size": 9, "symbol": "triangle-up", "color": "#555"},
            )
        )

    track = Track.from_log(log)
    if len(track.t_s):
        fill = _buffer_at(track, log.link) / s.storage.capacity_mb * 100.0
        km = chainage_m(s.infrastructure.line, track.x_m, track.y_m) / 1000.0
        k = stride(len(track.t_s), MAX_PLAN_POINTS)
        fig.add_trace(
            go.Scatter(
                x=track.x_m[k],
                y=track.y_m[k],
                mode="markers",
                name="flown track",
                marker={
                    "size": 4,
                    "color": fill[k],
                    "colorscale": "Viridis",
                    "cmin": 0,
                    "cmax": 100,
                    "colorbar": {"title": {"text": "buffer %"}, "x": 1.02},
                },
                customdata=np.column_stack([track.t_s[k], fill[k], km[k]]),
                hovertemplate="t=%{customdata[0]:.1f} s, km %{customdata[2]:.2f}"
                "<br>buffer %{customdata[1]:.0f}%<extra></extra>",
            )
        )
    for kind in ViolationKind:
        vs = [v for v in report.violations if v.kind is kind]
        if not vs:
            continue
        colour = colour_of(kind)
        # the violating stretches at full resolution, one trace (None between stretches)
        xs: list[float | None] = []
        ys: list[float | None] = []
        for v in vs[:MAX_MARKED_VIOLATIONS]:
            idx = violation_samples(v, track)
            idx = idx[stride(len(idx), MAX_VIOLATION_POINTS)]
            xs += [*track.x_m[idx].tolist(), None]
            ys += [*track.y_m[idx].tolist(), None]
        if len(xs) > len(vs):
            fig.add_trace(
                go.Scatter(
                    x=xs,
                    y=ys,
                    mode="lines",
                    name=f"{kind.value} stretch",
                    line={"color": colour, "width": 4},
                    hoverinfo="name",
                    legendgroup=kind.value,
                )
            )
        xy = np.array([violation_xy(v, s.origin) for v in vs])
        fig.add_trace(
            go.Scatter(
                x=xy[:, 0],
                y=xy[:, 1],
                mode="markers",
                name=kind.value,
                text=[plot_text(violation_line(v)) for v in vs],
                hoverinfo="text",
                legendgroup=kind.value,
                marker={
                    "size": 14,
                    "symbol": "x",
                    "color": colour,
                    "line": {"width": 1, "color": "white"},
                },
            )
        )
    fig.update_layout(
        title="Plan view (local frame; click a violation above to zoom to it)",
        xaxis_title="x east (m)",
        yaxis_title="y north (m)",
        yaxis={"scaleanchor": "x", "scaleratio": 1},
        height=750,
        legend={"orientation": "h", "y": -0.12},
        template="plotly_white",
    )
    return fig
