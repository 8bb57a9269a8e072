"""The flight report's terrain profile: along the infrastructure line's chainage, the ground
under the aircraft, the altitude flown, the least height allowed above the ground
(``aircraft.min_agl_m``) and the route's altitude; ``terrain`` violations shaded. Only for a
scenario with ``[terrain]``."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go

from .chainage import chainage_m
from .plannedroute import planned_route
from .reader import FlightLog
from .report_style import MAX_MARKED_VIOLATIONS, MAX_TIME_POINTS, colour_of
from .terrain_checks import ground_under_m, route_altitude_msl_m
from .track import Track
from .violations import CheckReport, ViolationKind


def profile_figure(log: FlightLog, report: CheckReport) -> go.Figure | None:
    """The profile (see the module docstring), or None without ``[terrain]``."""
    s = log.scenario_model
    if s.terrain is None:
        return None
    track = Track.from_log(log)
    along_km = chainage_m(s.infrastructure.line, track.x_m, track.y_m) / 1000.0
    ground = ground_under_m(track, s)
    route = planned_route(log.route, s.origin, str(log.path))
    wanted = route_altitude_msl_m(route, track, s)
    step = max(1, len(track.t_s) // MAX_TIME_POINTS)  # in flight order: a profile has no spikes
    k = slice(None, None, step)
    fig = go.Figure()

    def line(y: np.ndarray, name: str, colour: str, **style: object) -> None:
        fig.add_trace(go.Scatter(x=along_km[k], y=np.asarray(y, dtype=float)[k], name=name,
                                 mode="lines", line={"color": colour, **style}))  # fmt: skip

    line(ground, "ground (m MSL)", "#8c564b")
    fig.data[-1].update(fill="tozeroy", fillcolor="rgba(140, 86, 75, 0.15)")
    line(ground + s.aircraft.min_agl_m, f"min AGL {s.aircraft.min_agl_m:g} m", "#d62728",
         dash="dash", width=1)  # fmt: skip
    line(wanted, "route altitude (m MSL)", "#7f7f7f", dash="dot")
    line(track.alt_m, "altitude flown (m MSL)", "#1f77b4")
    terrain = [v for v in report.violations if v.kind is ViolationKind.TERRAIN]
    for v in terrain[:MAX_MARKED_VIOLATIONS]:
        if v.chainage_from_m is None or v.chainage_to_m is None:
            continue
        fig.add_vrect(x0=v.chainage_from_m / 1000.0, x1=v.chainage_to_m / 1000.0,
                      fillcolor=colour_of(v.kind), opacity=0.2, line_width=0)  # fmt: skip
    low = float(np.nanmin(ground)) if np.isfinite(ground).any() else 0.0
    fig.update_yaxes(title_text="m above mean sea level", range=[low - 20.0, None])
    fig.update_xaxes(title_text="km along the line")
    fig.update_layout(title="Terrain profile along the line", height=420,
                      template="plotly_white", legend={"orientation": "h", "y": -0.2})  # fmt: skip
    return fig
