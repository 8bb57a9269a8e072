"""The offline HTML report of a flight (``fitl report``): what a line inspector acts on.

Plotly draws it: it is already a dependency, it writes a figure as standalone HTML with its
JavaScript inlined (``include_plotlyjs=True``), so the page opens from a CI artifact with no
network, and the plots stay interactive. One page, top to bottom: the conditions of the flight
(aircraft, wind, turbulence, seed), the verdict, one line per violation where inspectors look
for it ("km 12.4-12.9: ROW 52 m < 60 m"; a click zooms the plan view and the time plots to it),
the violations and metrics as tables, a plan view in the local frame (line with km ticks,
corridor, no-fly zones, coverage holes, planned route, flown track coloured by buffer fill, the
violating stretches drawn in full), time plots (separation against ROW/DOF, altitude against
the route's and its tolerance, airspeed and ground speed, bank against its limit, throttle,
SNR, rate, buffer against capacity) and the events with their chainage.

Every string that comes from a scenario or a log is text, never markup: plotly reads HTML-ish
tags in names, titles and hover text (``<a href>`` becomes a live link), so they are escaped
(:func:`_text`), and the page's own HTML escapes them too.

What is drawn is decimated (a 4 h flight at 10 Hz is 144 000 samples), what is checked is not:
time plots keep each bucket's lowest and highest value, so a spike stays visible, and each
violating stretch of track is drawn at full resolution (up to a cap).
"""

from __future__ import annotations

import html
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import plotly.io as pio
import shapely
from plotly.subplots import make_subplots
from shapely.geometry import Polygon

from scenarios import Scenario
from scenarios.frame import lonlat_to_local, meridian_convergence_deg

from .chainage import chainage_m, km_span_text, tick_spacing_m
from .checks import CheckReport, Track, Violation, ViolationKind, separation_m
from .errors import LogError
from .layers import LAYER_COLOURS, LayerKind, coverage_holes
from .plannedroute import planned_route
from .reader import FlightLog

MAX_PLAN_POINTS = 2000  # one SVG marker each: the page opens fast; violations drawn in full
MAX_TIME_POINTS = 2400  # per trace, as min/max pairs: 1200 buckets, about one per pixel
MAX_VIOLATION_POINTS = 2000  # per violating stretch drawn on the plan view
MAX_MARKED_VIOLATIONS = 200  # shaded on the time plots (more would bury the plots)
ZOOM_MIN_HALF_M = 300.0  # the smallest plan box a zoom shows, half its side
ZOOM_MIN_PAD_S = 30.0
OTHER_COLOUR = "#e377c2"  # a violation kind this page has no colour of its own for
VIOLATION_COLOURS = {
    ViolationKind.ROW: "#d62728",
    ViolationKind.DOF: "#9467bd",
    ViolationKind.NO_FLY: "#8c564b",
    ViolationKind.STORAGE_OVERFLOW: "#ff7f0e",
    ViolationKind.LOSS_OF_CONTROL: "#000000",
    ViolationKind.INCOMPLETE: "#7f7f7f",
    ViolationKind.EVIDENCE: "#e377c2",
    ViolationKind.ALTITUDE: "#17becf",
}
SECTOR_MIN_LENGTH_M = 500.0  # drawn length of a sector's edges without a max_range_m ...
SECTOR_LENGTH_FRACTION = 0.1  # ... else this much of the line's extent, if longer


def _stride(n: int, cap: int) -> slice:
    return slice(None, None, max(1, -(-n // cap)))


def _text(value: object) -> str:
    """A string from a scenario or log, safe in plotly's pseudo-HTML (names, hover, titles):
    its tags become entities, which plotly shows as the characters they are."""
    return html.escape(str(value), quote=True)


def _colour(kind: ViolationKind) -> str:
    return VIOLATION_COLOURS.get(kind, OTHER_COLOUR)


def _minmax_indices(y: np.ndarray, cap: int) -> np.ndarray:
    """Indices of at most ~``cap`` samples of ``y`` that keep every bucket's lowest and highest
    value (NaN ignored), in order: a decimated line that still shows its spikes."""
    n = len(y)
    if n <= cap:
        return np.arange(n)
    size = -(-n // max(cap // 2, 1))
    buckets = -(-n // size)
    padded = np.full(buckets * size, np.nan)
    padded[:n] = y
    rows = padded.reshape(buckets, size)
    valid = np.isfinite(rows)
    low = np.where(valid, rows, np.inf).argmin(axis=1)
    high = np.where(valid, rows, -np.inf).argmax(axis=1)
    base = np.arange(buckets) * size
    idx = np.unique(np.concatenate([base + low, base + high]))
    return idx[idx < n]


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


def _violation_xy(v: Violation, origin: tuple[float, float]) -> tuple[float, float]:
    if v.lon is None or not np.isfinite(v.lon):
        return np.nan, np.nan
    x, y = lonlat_to_local(v.lon, v.lat, origin)
    return float(x), float(y)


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
        name = f"{_text(b.name)}: sector {b.azimuth_deg:g} deg, {b.beamwidth_deg:g} deg wide"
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


def _violation_samples(v: Violation, track: Track) -> np.ndarray:
    """Indices of the track samples from the violation's start to its end, finite positions."""
    t = track.t_s
    inside = (t >= v.t_start_s) & (t <= v.t_end_s)
    return np.flatnonzero(inside & track.known_xy)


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
            zone.polygon, f"no-fly: {_text(zone.name)}", LAYER_COLOURS[LayerKind.NO_FLY], 0.45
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
                text=[_text(b.name)],
                textposition="bottom center",
                showlegend=False,
                name=_text(b.name),
                marker={"size": 9, "symbol": "triangle-up", "color": "#555"},
            )
        )

    track = Track.from_log(log)
    if len(track.t_s):
        fill = _buffer_at(track, log.link) / s.storage.capacity_mb * 100.0
        km = chainage_m(s.infrastructure.line, track.x_m, track.y_m) / 1000.0
        k = _stride(len(track.t_s), MAX_PLAN_POINTS)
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
        colour = _colour(kind)
        # the violating stretches at full resolution, one trace (None between stretches)
        xs: list[float | None] = []
        ys: list[float | None] = []
        for v in vs[:MAX_MARKED_VIOLATIONS]:
            idx = _violation_samples(v, track)
            idx = idx[_stride(len(idx), MAX_VIOLATION_POINTS)]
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
        xy = np.array([_violation_xy(v, s.origin) for v in vs])
        fig.add_trace(
            go.Scatter(
                x=xy[:, 0],
                y=xy[:, 1],
                mode="markers",
                name=kind.value,
                text=[_text(violation_line(v)) for v in vs],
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


# one row per quantity, so each has an axis of its own units and range
TIME_ROWS = (
    ("separation", "Separation from the line", "m"),
    ("altitude", "Altitude against the route's", "m MSL"),
    ("speed", "Airspeed and ground speed", "m/s"),
    ("bank", "Bank against the autopilot's limit", "deg"),
    ("throttle", "Throttle", "0-1"),
    ("snr", "Link: SNR", "dB"),
    ("rate", "Link: achievable rate", "Mbit/s"),
    ("buffer", "On-board video buffer", "MB"),
)
ROW = {name: i + 1 for i, (name, _, _) in enumerate(TIME_ROWS)}
ROWS_OF_KIND = {
    "row": ("separation",),
    "dof": ("separation",),
    "no_fly": ("separation",),
    "altitude": ("altitude",),
    "storage_overflow": ("rate", "buffer"),
}


def _line(
    fig: go.Figure, row: str, t: np.ndarray, y: np.ndarray, name: str, colour: str, **line: Any
) -> None:
    """``y`` against ``t`` on ``row``, decimated to its extremes; nothing if it is all NaN. A
    value beyond float32 (the plot's type: a log's 1e300, Infinity) is a gap, as NaN is."""
    y = np.asarray(y, dtype=float)
    with np.errstate(invalid="ignore"):
        y = np.where(np.abs(y) <= np.finfo(np.float32).max, y, np.nan)
    if not np.isfinite(y).any():
        return
    k = _minmax_indices(y, MAX_TIME_POINTS)
    fig.add_trace(
        go.Scatter(
            x=t[k].astype(np.float32),
            y=y[k].astype(np.float32),
            name=name,
            line={"color": colour, **line},
            mode="lines",
        ),
        row=ROW[row],
        col=1,
    )


def _limit(fig: go.Figure, row: str, value: float, text: str, colour: str = "#d62728") -> None:
    fig.add_hline(
        y=value,
        line_dash="dash",
        line_color=colour,
        row=ROW[row],
        col=1,
        annotation_text=text,
        annotation_position="top left",
    )


def time_figure(log: FlightLog, report: CheckReport) -> go.Figure:
    """The time plots (see the module docstring), against log time."""
    s = log.scenario_model
    track = Track.from_log(log)
    st = track.state
    link = log.link
    fig = make_subplots(
        rows=len(TIME_ROWS),
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.025,
        subplot_titles=[title for _, title, _ in TIME_ROWS],
    )
    t = track.t_s
    sep = separation_m(s, track.x_m, track.y_m)
    _line(fig, "separation", t, sep, "separation (m)", "#1f77b4")
    _limit(fig, "separation", s.infrastructure.row_m, f"row_m {s.infrastructure.row_m:g}")
    _limit(fig, "separation", s.infrastructure.dof_m, f"dof_m {s.infrastructure.dof_m:g}")

    route = planned_route(log.route, s.origin, str(log.path))
    wanted = (
        route.altitude_at_m(track.points, s.mission.altitude_m)
        if route is not None
        else np.full(len(t), s.mission.altitude_m)
    )
    tol = s.mission.altitude_tol_m
    _line(fig, "altitude", t, wanted + tol, f"route +{tol:g} m", "#d62728", dash="dot", width=1)
    _line(fig, "altitude", t, wanted - tol, f"route -{tol:g} m", "#d62728", dash="dot", width=1)
    _line(fig, "altitude", t, wanted, "route altitude (m)", "#7f7f7f", dash="dash")
    _line(fig, "altitude", t, track.alt_m, "altitude (m)", "#1f77b4")

    _line(fig, "speed", t, st["airspeed_mps"], "airspeed (m/s)", "#1f77b4")
    _line(fig, "speed", t, st["groundspeed_mps"], "ground speed (m/s)", "#2ca02c")
    _limit(fig, "speed", s.mission.airspeed_mps, f"mission {s.mission.airspeed_mps:g} m/s",
           "#7f7f7f")  # fmt: skip

    _line(fig, "bank", t, st["roll_deg"], "bank (deg, right +)", "#1f77b4")
    bank = s.aircraft.max_bank_deg
    _limit(fig, "bank", bank, f"max_bank_deg {bank:g}")
    _limit(fig, "bank", -bank, f"-{bank:g}")

    _line(fig, "throttle", t, st["throttle"], "throttle", "#8c564b")

    video = s.storage.video_mbps
    rate_top = video
    if not link.empty:
        tl = link["t_s"].to_numpy(dtype=float)
        rate = link["rate_mbps"].to_numpy(dtype=float)
        if np.isfinite(rate).any():
            rate_top = max(rate_top, float(np.nanmax(rate)))
        _line(fig, "snr", tl, link["snr_db"], "SNR (dB)", "#2ca02c")
        _line(fig, "rate", tl, rate, "rate (Mbit/s)", "#ff7f0e")
        _line(fig, "buffer", tl, link["buffer_mb"], "buffer (MB)", "#9467bd")
        _line(fig, "buffer", tl, link["dropped_mb"], "dropped (MB)", "#d62728")
    _limit(fig, "snr", s.radio.min_snr_db, f"min_snr_db {s.radio.min_snr_db:g}", "#7f7f7f")
    _limit(fig, "rate", video, f"video {video:g} Mbit/s", "#ff7f0e")
    _limit(fig, "buffer", s.storage.capacity_mb, f"capacity {s.storage.capacity_mb:g} MB")

    for v in report.violations[:MAX_MARKED_VIOLATIONS]:
        rows = ROWS_OF_KIND.get(v.kind.value, tuple(ROW))
        for r in rows:
            if v.t_start_s == v.t_end_s:  # one instant (incomplete: where the log stops)
                fig.add_vline(x=v.t_end_s, line_dash="dot", line_color=_colour(v.kind),
                              row=ROW[r], col=1)  # fmt: skip
                continue
            fig.add_vrect(
                x0=v.t_start_s,
                x1=v.t_end_s,
                fillcolor=_colour(v.kind),
                opacity=0.2,
                line_width=0,
                row=ROW[r],
                col=1,
            )
    for name, _, unit in TIME_ROWS:
        fig.update_yaxes(title_text=unit, row=ROW[name], col=1)
    # a rate is never negative and 0 (no link) is its most telling value: the axis starts there
    fig.update_yaxes(range=[0.0, 1.1 * rate_top], row=ROW["rate"], col=1)
    fig.update_yaxes(rangemode="tozero", row=ROW["buffer"], col=1)
    fig.update_yaxes(range=[-0.05, 1.05], row=ROW["throttle"], col=1)
    fig.update_xaxes(title_text="log time (s)", row=len(TIME_ROWS), col=1)
    fig.update_layout(height=260 * len(TIME_ROWS), template="plotly_white",
                      legend={"orientation": "h", "y": -0.03})  # fmt: skip
    return fig


# -- the page ------------------------------------------------------------------------------------


def violation_line(v: Violation) -> str:
    """Where and what, as an inspector reads it: "km 12.4-12.9: ROW 52 m < 60 m"."""
    where = km_span_text(v.chainage_from_m, v.chainage_to_m)
    w, lim = v.worst, v.limit
    known = w is not None and lim is not None and math.isfinite(w)
    detail = f" ({v.detail})" if v.detail else ""
    kind = v.kind.value
    if kind == "row" and known:
        what = f"ROW {w:.0f} m < {lim:g} m"
    elif kind == "dof" and known:
        what = f"DOF {w:.0f} m > {lim:g} m"
    elif kind == "no_fly" and known:
        what = f"no-fly zone {v.detail}: {w:.0f} m inside"
        detail = ""
    elif kind == "storage_overflow" and known:
        what = f"storage: {w:.0f} MB of video lost, buffer {lim:g} MB full"
    elif kind == "altitude" and known:
        what = f"altitude {v.detail or f'{w:+.0f} m off the route'} (limit ±{lim:g} m)"
        detail = ""
    elif v.detail:  # loss of control, incomplete, evidence: the cause says it best
        what, detail = f"{kind.replace('_', ' ')}: {v.detail}", ""
    else:
        worst = "" if w is None or not math.isfinite(w) else f" worst {w:.1f}"
        what = kind.replace("_", " ") + worst
    return f"{where}: {what}{detail}"


def _zoom(v: Violation, track: Track, origin: tuple[float, float]) -> dict[str, list[float]]:
    """The plan box (m) and time window (s) that show ``v`` with some context."""
    idx = _violation_samples(v, track)
    if len(idx):
        xs, ys = track.x_m[idx], track.y_m[idx]
    else:
        x, y = _violation_xy(v, origin)
        xs, ys = np.array([x]), np.array([y])
    box: dict[str, list[float]] = {}
    if np.isfinite(xs).all() and np.isfinite(ys).all():
        cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
        half = max(ZOOM_MIN_HALF_M, 0.65 * max(np.ptp(xs), np.ptp(ys)))
        box = {"x": [cx - half, cx + half], "y": [cy - half, cy + half]}
    pad = max(ZOOM_MIN_PAD_S, 0.25 * (v.t_end_s - v.t_start_s))
    return {**box, "t": [v.t_start_s - pad, v.t_end_s + pad]}


def _table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _num(value: float | None, fmt: str = ".1f") -> str:
    if isinstance(value, int):
        return str(value)
    return "-" if value is None or not np.isfinite(value) else format(value, fmt)


def _km(value: float | None) -> str:
    return "-" if value is None or not np.isfinite(value) else f"{value / 1000:.2f}"


def _conditions(log: FlightLog) -> str:
    s = log.scenario_model
    sim, m = s.sim, s.mission
    positions_only = log.state["airspeed_mps"].isna().all() and len(log.state) > 0
    infra = s.infrastructure
    corridor = f"{infra.row_m:g}-{infra.dof_m:g} m from a {infra.line.length / 1000:.1f} km line"
    log_rate = f"{sim.log_rate_hz:g} Hz"
    if positions_only:
        log_rate += ": positions only (another tool's log; the link is the budget's)"
    rows = [
        ["aircraft", s.aircraft.model],
        ["wind", f"{sim.wind_mps:g} m/s from {sim.wind_from_deg:g} deg"],
        ["turbulence", sim.turbulence.value],
        ["seed", str(sim.seed)],
        ["mission", f"{m.airspeed_mps:g} m/s at {m.altitude_m:g} m MSL (±{m.altitude_tol_m:g} m)"],
        ["corridor", corridor],
        ["log", log_rate],
    ]
    return _table(["condition", "value"], rows)


def _events_table(report: CheckReport) -> str:
    if not report.events:
        return "<p>None logged.</p>"
    rows = [[_num(e["t_s"]), _km(e["chainage_m"]), e["level"], e["message"]] for e in report.events]
    return _table(["t (s)", "km", "level", "message"], rows)


def _where_list(report: CheckReport, track: Track, origin: tuple[float, float]) -> str:
    if not report.violations:
        return "<p>None.</p>"
    items = []
    for v in report.violations:
        zoom = html.escape(json.dumps(_zoom(v, track, origin)), quote=True)
        items.append(
            f"<li><button type='button' data-zoom=\"{zoom}\">{html.escape(violation_line(v))}"
            f"</button> <span class='t'>t={v.t_start_s:.1f}-{v.t_end_s:.1f} s</span></li>"
        )
    return (
        "<p><button type='button' id='zoom-reset'>show the whole flight</button></p>"
        f"<ol class='where'>{''.join(items)}</ol>"
    )


# Zoom: the plan view to the violation's box, every time axis to its window (the time plots
# share one x axis; each is set so it holds whatever plotly links).
_ZOOM_JS = """
<script>
(function () {
  function axes(div, range) {
    var out = {};
    Object.keys(div.layout).filter(function (k) { return /^xaxis\\d*$/.test(k); })
      .forEach(function (k) {
        if (range) { out[k + ".range"] = range; } else { out[k + ".autorange"] = true; }
      });
    return out;
  }
  var plan = document.getElementById("plan"), times = document.getElementById("times");
  document.querySelectorAll("button[data-zoom]").forEach(function (b) {
    b.addEventListener("click", function () {
      var z = JSON.parse(b.getAttribute("data-zoom"));
      if (z.x) { Plotly.relayout(plan, {"xaxis.range": z.x, "yaxis.range": z.y}); }
      Plotly.relayout(times, axes(times, z.t));
      plan.scrollIntoView({behavior: "smooth"});
    });
  });
  document.getElementById("zoom-reset").addEventListener("click", function () {
    Plotly.relayout(plan, {"xaxis.autorange": true, "yaxis.autorange": true});
    Plotly.relayout(times, axes(times, null));
  });
})();
</script>
"""


def report_html(log: FlightLog, report: CheckReport) -> str:
    """The whole page as a string (self-contained: plotly.js inlined once)."""
    s = log.scenario_model
    track = Track.from_log(log)
    plan = pio.to_html(plan_figure(log, report), include_plotlyjs=True, full_html=False,
                       div_id="plan")  # fmt: skip
    times = pio.to_html(time_figure(log, report), include_plotlyjs=False, full_html=False,
                        div_id="times")  # fmt: skip
    verdict = "OK: no violations" if report.ok else f"{len(report.violations)} violation(s)"
    violations = _table(
        ["kind", "km from", "km to", "start (s)", "end (s)", "worst", "limit", "lon", "lat",
         "detail"],
        [
            [
                v.kind.value,
                _km(v.chainage_from_m),
                _km(v.chainage_to_m),
                _num(v.t_start_s),
                _num(v.t_end_s),
                _num(v.worst, ".2f"),
                _num(v.limit, "g"),
                _num(v.lon, ".6f"),
                _num(v.lat, ".6f"),
                v.detail,
            ]
            for v in report.violations
        ],
    )  # fmt: skip
    metrics = _table(["metric", "value"], [[k, _num(v, ".2f")] for k, v in report.metrics.items()])
    warn = (
        "<p class='warn'>The log is truncated (the flight did not close it): this report covers "
        "its readable part.</p>"
        if log.truncated
        else ""
    )
    zoom_js = _ZOOM_JS if report.violations else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fitl report: {html.escape(s.name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
td:last-child {{ text-align: left; }}
th {{ background: #f3f3f3; }}
.ok {{ color: #2ca02c; }} .fail {{ color: #d62728; }} .warn {{ color: #b36b00; }}
ol.where button {{ font: inherit; cursor: pointer; background: #fff3f3;
  border: 1px solid #d62728; border-radius: 3px; padding: 0.1em 0.5em; margin: 0.1em 0; }}
.t {{ color: #666; }}
</style></head><body>
<h1>fitl flight report: {html.escape(s.name)}</h1>
<p>{html.escape(" · ".join(filter(None, (log.path.name, s.description))))}</p>
{_conditions(log)}
<h2 class="{"ok" if report.ok else "fail"}">{html.escape(verdict)}</h2>
{warn}
<h3>Where (a click zooms the plan view and the time plots)</h3>
{_where_list(report, track, s.origin)}
<h3>Violations</h3>
{violations if report.violations else "<p>None.</p>"}
<h3>Metrics</h3>
{metrics}
{plan}
{times}
<h3>Events</h3>
{_events_table(report)}
{zoom_js}
</body></html>
"""


def write_report_html(log: FlightLog, report: CheckReport, path: str | Path) -> None:
    """Write the report to ``path`` (via ``path.tmp`` and a rename: never a partial page)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(report_html(log, report), encoding="utf-8")
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{path}: cannot write the report: {e.strerror}") from None
