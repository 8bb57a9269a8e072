"""The page of a repair (``DIR/report.html`` of ``fitl run --repair``).

Offline like the sweep's page (plotly.js inlined, no network), and the same for the same
rounds (the figures' element ids are fixed). The verdict and the reasons per remaining
failure; the plan view (local metres: the line, the ROW and DOF edges on both sides, every
round's route, the kept one bold); the worst ROW/DOF margin per round; the rounds' table
with the bounds each added and the findings they came from; a link to the last sweep's page.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
import shapely

from scenarios.model import Scenario

from .outputs import atomic_output

if TYPE_CHECKING:
    from .repair_loop import RepairRound

ROUND_COLOURS = ("#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def _text(value: object) -> str:
    return html.escape(str(value))


def _edges(scenario: Scenario) -> list[np.ndarray]:
    """The corridor's edges (ROW and DOF offsets of the line on both sides), as polylines."""
    infra = scenario.infrastructure
    out = []
    for d in (infra.row_m, infra.dof_m):
        for side in (d, -d):
            edge = shapely.offset_curve(infra.line, side)
            for part in getattr(edge, "geoms", [edge]):
                out.append(np.asarray(part.coords)[:, :2])
    return out


def plan_figure(scenario: Scenario, rounds: list[RepairRound], best: int) -> go.Figure:
    fig = go.Figure()
    line = np.asarray(scenario.infrastructure.line.coords)[:, :2]
    fig.add_scatter(x=line[:, 0], y=line[:, 1], mode="lines", name="line",
                    line={"color": "#333", "width": 2})  # fmt: skip
    for i, edge in enumerate(_edges(scenario)):
        fig.add_scatter(x=edge[:, 0], y=edge[:, 1], mode="lines", showlegend=i == 0,
                        name="ROW / DOF edges", legendgroup="edges",
                        line={"color": "#aaa", "width": 1, "dash": "dot"})  # fmt: skip
    for r in rounds:
        colour = ROUND_COLOURS[(r.index - 1) % len(ROUND_COLOURS)]
        kept = r.index == best
        label = f"round {r.index}: {r.failed} of {len(r.rows)} failed" + (" (kept)" if kept else "")
        w = r.waypoints_m
        fig.add_scatter(x=w[:, 0], y=w[:, 1], mode="lines+markers", name=label,
                        line={"color": "#2ca02c" if kept else colour, "width": 3 if kept else 1.5},
                        marker={"size": 5})  # fmt: skip
    fig.update_layout(template="plotly_white", height=600, title="Routes of each round",
                      xaxis_title="east (m)", yaxis_title="north (m)")  # fmt: skip
    fig.update_yaxes(scaleanchor="x", scaleratio=1)
    return fig


def margin_figure(rounds: list[RepairRound]) -> go.Figure:
    fig = go.Figure()
    xs = [r.index for r in rounds]
    ys = [r.worst_margin_m for r in rounds]
    colours = ["#2ca02c" if (y is not None and y >= 0) else "#d62728" for y in ys]
    fig.add_bar(x=xs, y=[0.0 if y is None else y for y in ys], marker_color=colours)
    fig.update_layout(template="plotly_white", height=320,
                      title="Worst ROW/DOF margin of any case, per round (m; below 0: outside)",
                      xaxis_title="round", yaxis_title="margin (m)")  # fmt: skip
    fig.update_xaxes(dtick=1)
    return fig


def repair_html(
    scenario: Scenario, rounds: list[RepairRound], best: int, reasons: list[str]
) -> str:
    ok = bool(rounds) and rounds[best - 1].ok
    if not rounds:
        head = "No round was flown"
    elif ok:
        head = f"Every case clean after {len(rounds)} round{'s' * (len(rounds) > 1)}"
    else:
        head = f"Not repaired in {len(rounds)} rounds: round {best}'s route is kept"
    plan = pio.to_html(plan_figure(scenario, rounds, best), include_plotlyjs=True,
                       full_html=False, div_id="repair-plan")  # fmt: skip
    margins = pio.to_html(margin_figure(rounds), include_plotlyjs=False, full_html=False,
                          div_id="repair-margins")  # fmt: skip
    why = "".join(f"<li>{_text(x)}</li>" for x in reasons)
    rows = []
    for r in rounds:
        kinds = ", ".join(f"{k} {n}" for k, n in r.failed_by_kind().items() if n) or "-"
        worst = r.worst_margin_m
        found = "".join(f"<li>{_text(f.line())}</li>" for f in r.findings)
        rows.append(
            "<tr>"
            f"<td>{r.index}</td><td>{r.failed} of {len(r.rows)}</td><td>{_text(kinds)}</td>"
            f"<td>{'-' if worst is None else f'{worst:.2f}'}</td>"
            f"<td>{r.length_m / 1000:.3f}</td><td>{len(r.waypoints_m)}</td>"
            f"<td>{r.max_turn_deg:g}</td>"
            f"<td><ul>{found}</ul></td>"
            f"<td><a href='rounds/{r.index:02d}/report.html'>sweep</a></td>"
            "</tr>"
        )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fitl repair: {_text(scenario.name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; vertical-align: top; }}
th {{ background: #f3f3f3; }} td ul {{ margin: 0; padding-left: 1.2em; text-align: left; }}
.pass {{ color: #2ca02c; }} .fail {{ color: #d62728; }}
</style></head><body>
<h1>fitl repair: {_text(scenario.name)}</h1>
<p>{_text(scenario.description)}</p>
<h2 class="{"pass" if ok else "fail"}">{_text(head)}</h2>
{f"<h3>Why</h3><ul>{why}</ul>" if why else ""}
{plan}
{margins}
<h3>Rounds</h3>
<table><thead><tr><th>round</th><th>cases failed</th><th>by kind</th>
<th>worst margin (m)</th><th>length (km)</th><th>waypoints</th><th>turn limit (deg)</th>
<th>findings and the bounds they added</th><th>sweep</th></tr></thead>
<tbody>{"".join(rows)}</tbody></table>
<p>The last round's sweep: <a href="sweep/report.html">sweep/report.html</a>
(results in sweep/results.csv).</p>
</body></html>
"""


def write_repair_report(
    scenario: Scenario, rounds: list[RepairRound], best: int, reasons: list[str], path: Path
) -> None:
    """Write the page to ``path``, whole or not at all."""
    page = repair_html(scenario, rounds, best, reasons)
    with atomic_output(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
