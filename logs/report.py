"""The offline HTML report of a flight (``fitl report``).

Plotly draws it: it is already a dependency, it writes a figure as standalone HTML with its
JavaScript inlined (``include_plotlyjs=True``), so the page opens from a CI artifact with no
network, and the plots stay interactive (zoom into a violation, hover for values). One page:
verdict, metrics, violations, a plan view in the local frame (line, corridor, no-fly zones,
coverage holes, planned route, flown track coloured by buffer fill, violations marked) and
time plots (separation against ROW/DOF, SNR and rate, buffer against capacity).
"""

from __future__ import annotations

import html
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

from .checks import CheckReport, Track, Violation, ViolationKind, separation_m
from .errors import LogError
from .layers import LAYER_COLOURS, LayerKind, coverage_holes
from .reader import FlightLog

MAX_PLAN_POINTS = 4000  # SVG stays responsive; violations are drawn from the full data
MAX_TIME_POINTS = 8000
VIOLATION_COLOURS = {
    ViolationKind.ROW: "#d62728",
    ViolationKind.DOF: "#9467bd",
    ViolationKind.NO_FLY: "#8c564b",
    ViolationKind.STORAGE_OVERFLOW: "#ff7f0e",
    ViolationKind.LOSS_OF_CONTROL: "#000000",
    ViolationKind.INCOMPLETE: "#7f7f7f",
}
SECTOR_MIN_LENGTH_M = 500.0  # drawn length of a sector's edges without a max_range_m ...
SECTOR_LENGTH_FRACTION = 0.1  # ... else this much of the line's extent, if longer


def _stride(n: int, cap: int) -> slice:
    return slice(None, None, max(1, -(-n // cap)))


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


def _planned_route_local(log: FlightLog) -> np.ndarray | None:
    for feature in (log.route or {}).get("features", []):
        props = feature.get("properties") or {}
        geom = feature.get("geometry") or {}
        if props.get("kind") == LayerKind.ROUTE.value and geom.get("type") == "LineString":
            c = np.asarray([p[:2] for p in geom["coordinates"]], dtype=float)
            x, y = lonlat_to_local(c[:, 0], c[:, 1], log.scenario_model.origin)
            return np.column_stack([x, y])
    return None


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
        name = f"{b.name}: sector {b.azimuth_deg:g} deg, {b.beamwidth_deg:g} deg wide"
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
            zone.polygon, f"no-fly: {zone.name}", LAYER_COLOURS[LayerKind.NO_FLY], 0.45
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
        )
    )
    route = _planned_route_local(log)
    if route is not None:
        fig.add_trace(
            go.Scatter(
                x=route[:, 0],
                y=route[:, 1],
                mode="lines+markers",
                name="planned route",
                line={"color": LAYER_COLOURS[LayerKind.ROUTE], "dash": "dash"},
                marker={"size": 6},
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
                text=[b.name],
                textposition="bottom center",
                showlegend=False,
                name=b.name,
                marker={"size": 9, "symbol": "triangle-up", "color": "#555"},
            )
        )

    track = Track.from_log(log)
    if len(track.t_s):
        fill = _buffer_at(track, log.link) / s.storage.capacity_mb * 100.0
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
                customdata=np.column_stack([track.t_s[k], fill[k]]),
                hovertemplate="t=%{customdata[0]:.1f} s<br>buffer %{customdata[1]:.0f}%"
                "<extra></extra>",
            )
        )
    for kind in ViolationKind:
        vs = [v for v in report.violations if v.kind is kind]
        if not vs:
            continue
        xy = np.array([_violation_xy(v, s.origin) for v in vs])
        text = [f"{v.kind.value} {v.t_start_s:.1f}-{v.t_end_s:.1f} s, worst {v.worst}" for v in vs]
        fig.add_trace(
            go.Scatter(
                x=xy[:, 0],
                y=xy[:, 1],
                mode="markers",
                name=f"{kind.value}",
                text=text,
                hoverinfo="text",
                marker={
                    "size": 14,
                    "symbol": "x",
                    "color": VIOLATION_COLOURS[kind],
                    "line": {"width": 1, "color": "white"},
                },
            )
        )
    fig.update_layout(
        title="Plan view (local frame)",
        xaxis_title="x east (m)",
        yaxis_title="y north (m)",
        yaxis={"scaleanchor": "x", "scaleratio": 1},
        height=700,
        legend={"orientation": "h", "y": -0.12},
        template="plotly_white",
    )
    return fig


def time_figure(log: FlightLog, report: CheckReport) -> go.Figure:
    """Separation vs ROW/DOF, SNR, rate vs the video bitrate, buffer vs capacity, against sim
    time; one row each, so every quantity has an axis of its own units and range."""
    s = log.scenario_model
    track = Track.from_log(log)
    link = log.link
    fig = make_subplots(
        rows=4,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.05,
        subplot_titles=(
            "Separation from the line",
            "Link: SNR",
            "Link: achievable rate",
            "On-board video buffer",
        ),
    )
    k = _stride(len(track.t_s), MAX_TIME_POINTS)
    sep = separation_m(s, track.x_m, track.y_m)
    fig.add_trace(
        go.Scatter(x=track.t_s[k], y=sep[k], name="separation (m)", line={"color": "#1f77b4"}),
        row=1,
        col=1,
    )
    for value, name in ((s.infrastructure.row_m, "row_m"), (s.infrastructure.dof_m, "dof_m")):
        fig.add_hline(
            y=value,
            line_dash="dash",
            line_color="#d62728",
            row=1,
            col=1,
            annotation_text=f"{name} {value:g}",
            annotation_position="top left",
        )
    video = s.storage.video_mbps
    rate_top = video
    if not link.empty:
        j = _stride(len(link), MAX_TIME_POINTS)
        t = link["t_s"].to_numpy(dtype=float)[j]
        rate = link["rate_mbps"].to_numpy(dtype=float)
        if np.isfinite(rate).any():
            rate_top = max(rate_top, float(np.nanmax(rate)))
        fig.add_trace(
            go.Scatter(
                x=t,
                y=link["snr_db"].to_numpy(dtype=float)[j],
                name="SNR (dB)",
                line={"color": "#2ca02c"},
            ),
            row=2,
            col=1,
        )
        fig.add_trace(
            go.Scatter(x=t, y=rate[j], name="rate (Mbit/s)", line={"color": "#ff7f0e"}),
            row=3,
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=t,
                y=link["buffer_mb"].to_numpy(dtype=float)[j],
                name="buffer (MB)",
                line={"color": "#9467bd"},
            ),
            row=4,
            col=1,
        )
        fig.add_trace(
            go.Scatter(
                x=t,
                y=link["dropped_mb"].to_numpy(dtype=float)[j],
                name="dropped (MB)",
                line={"color": "#d62728"},
            ),
            row=4,
            col=1,
        )
    fig.add_hline(
        y=video,
        line_dash="dot",
        line_color="#ff7f0e",
        row=3,
        col=1,
        annotation_text=f"video {video:g} Mbit/s",
        annotation_position="top left",
    )
    fig.add_hline(
        y=s.storage.capacity_mb,
        line_dash="dash",
        line_color="#d62728",
        row=4,
        col=1,
        annotation_text=f"capacity {s.storage.capacity_mb:g} MB",
        annotation_position="top left",
    )
    rows_of = {
        ViolationKind.ROW: [1],
        ViolationKind.DOF: [1],
        ViolationKind.STORAGE_OVERFLOW: [4],
    }
    for v in report.violations:
        for r in rows_of.get(v.kind, [1, 2, 3, 4]):
            if v.kind is ViolationKind.INCOMPLETE:  # one instant: where the log stops short
                fig.add_vline(
                    x=v.t_end_s,
                    line_dash="dot",
                    line_color=VIOLATION_COLOURS[v.kind],
                    row=r,
                    col=1,
                )
                continue
            fig.add_vrect(
                x0=v.t_start_s,
                x1=max(v.t_end_s, v.t_start_s + 0.1),
                fillcolor=VIOLATION_COLOURS[v.kind],
                opacity=0.2,
                line_width=0,
                row=r,
                col=1,
            )
    fig.update_yaxes(title_text="m", row=1, col=1)
    fig.update_yaxes(title_text="dB", row=2, col=1)
    # a rate is never negative and 0 (no link) is its most telling value: the axis starts there
    fig.update_yaxes(title_text="Mbit/s", range=[0.0, 1.1 * rate_top], row=3, col=1)
    fig.update_yaxes(title_text="MB", rangemode="tozero", row=4, col=1)
    fig.update_xaxes(title_text="simulation time (s)", row=4, col=1)
    fig.update_layout(height=1100, template="plotly_white", legend={"orientation": "h", "y": -0.06})
    return fig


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


def report_html(log: FlightLog, report: CheckReport) -> str:
    """The whole page as a string (self-contained: plotly.js inlined once)."""
    s = log.scenario_model
    plan = pio.to_html(plan_figure(log, report), include_plotlyjs=True, full_html=False)
    times = pio.to_html(time_figure(log, report), include_plotlyjs=False, full_html=False)
    verdict = "OK: no violations" if report.ok else f"{len(report.violations)} violation(s)"
    violations = _table(
        ["kind", "start (s)", "end (s)", "worst", "limit", "lon", "lat", "detail"],
        [
            [
                v.kind.value,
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
    )
    metrics = _table(["metric", "value"], [[k, _num(v, ".2f")] for k, v in report.metrics.items()])
    warn = (
        "<p class='warn'>The log is truncated (the flight did not close it): this report covers "
        "its readable part.</p>"
        if log.truncated
        else ""
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fitl report: {html.escape(s.name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
th {{ background: #f3f3f3; }}
.ok {{ color: #2ca02c; }} .fail {{ color: #d62728; }} .warn {{ color: #b36b00; }}
</style></head><body>
<h1>fitl flight report: {html.escape(s.name)}</h1>
<p>{html.escape(str(log.path.name))} &middot; {html.escape(s.description)}</p>
<h2 class="{"ok" if report.ok else "fail"}">{html.escape(verdict)}</h2>
{warn}
<h3>Violations</h3>
{violations if report.violations else "<p>None.</p>"}
<h3>Metrics</h3>
{metrics}
{plan}
{times}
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
