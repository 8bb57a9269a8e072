"""The flight report's time plots against log time, one row per quantity: separation against
ROW/DOF, altitude against the route's and its tolerance, airspeed and ground speed, bank
against its limit, throttle, SNR, rate, buffer against capacity; violations shaded."""

from __future__ import annotations

from typing import Any

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from .plannedroute import planned_route
from .reader import FlightLog
from .report_style import MAX_MARKED_VIOLATIONS, MAX_TIME_POINTS, colour_of, minmax_indices
from .terrain_checks import route_altitude_msl_m
from .track import Track, separation_m
from .violations import CheckReport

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
    "terrain": ("altitude",),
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
    k = minmax_indices(y, MAX_TIME_POINTS)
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
    wanted = route_altitude_msl_m(route, track, s)  # "agl": above the ground under it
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
                fig.add_vline(x=v.t_end_s, line_dash="dot", line_color=colour_of(v.kind),
                              row=ROW[r], col=1)  # fmt: skip
                continue
            fig.add_vrect(
                x0=v.t_start_s,
                x1=v.t_end_s,
                fillcolor=colour_of(v.kind),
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
