"""The envelope page of a campaign (``DIR/report.html`` of ``fitl sweep``).

Offline like the flight report (:mod:`logs.report`): plotly.js inlined once, no network. One
page: the verdict counts, failures per violation kind, the worst case per metric, the flight
envelope (a polar plot, the wind's compass direction around, its speed out: one ring per
speed, each point coloured by the worst verdict flown there), the worst cross-track and the
smallest margins to ROW and DOF against wind direction (one line per wind speed), and the
cases, each failing one linked to its own report. Every string from the data is shown as
text, never as markup (escaped for HTML, and for plotly, which reads entities in its labels).
"""

from __future__ import annotations

import html
import urllib.parse
from pathlib import Path
from typing import Any

import pandas as pd
import plotly.colors
import plotly.graph_objects as go
import plotly.io as pio
from plotly.subplots import make_subplots

from scenarios.model import Scenario

from .outputs import atomic_output

VERDICT_COLOURS = {
    "pass": "#2ca02c",
    "fail": "#d62728",
    "not_flyable": "#7f7f7f",
    "error": "#000000",
}
VERDICT_ORDER = ("error", "fail", "not_flyable", "pass")  # the worst first
MAX_SPEED_LINES = 8  # more wind speeds than this (Monte Carlo draws) are drawn as points
MAX_TABLE_CASES = 500  # beyond this the table lists the cases that did not pass


def _text(value: Any) -> str:
    return html.escape(str(value))


def _worst_verdict(verdicts: pd.Series) -> str:
    present = set(verdicts)
    return next(v for v in VERDICT_ORDER if v in present)


def envelope_figure(frame: pd.DataFrame) -> go.Figure:
    """Wind direction (compass, FROM) around, wind speed out; the worst verdict at each."""
    fig = go.Figure()
    if frame.empty:
        return fig
    groups = frame.groupby(["wind_mps", "wind_from_deg"], sort=True)
    points = []
    for (speed, direction), cases in groups:
        verdict = _worst_verdict(cases["verdict"])
        counts = cases["verdict"].value_counts()
        tally = ", ".join(f"{n} {v}" for v, n in counts.items())
        worst = cases[cases["verdict"] == verdict].iloc[0]
        why = f"<br>{_text(worst['case'])}: {_text(worst['reason'])}" if worst["reason"] else ""
        label = f"{speed:g} m/s from {direction:g}°: {tally}{why}"
        points.append((speed, direction, verdict, label))
    table = pd.DataFrame(points, columns=["speed", "direction", "verdict", "text"])
    for verdict in VERDICT_ORDER[::-1]:
        part = table[table["verdict"] == verdict]
        if part.empty:
            continue
        fig.add_trace(
            go.Scatterpolar(
                r=part["speed"],
                theta=part["direction"],
                mode="markers",
                name=verdict,
                text=part["text"],
                hovertemplate="%{text}<extra></extra>",
                marker={"size": 11, "color": VERDICT_COLOURS[verdict], "line": {"width": 0.5}},
            )
        )
    fig.update_layout(
        title="Flight envelope: worst verdict by wind (direction it blows from, speed in m/s)",
        polar={
            "angularaxis": {"direction": "clockwise", "rotation": 90},
            "radialaxis": {"rangemode": "tozero", "title": {"text": "m/s"}},
        },
        height=560,
        template="plotly_white",
    )
    return fig


def direction_figure(frame: pd.DataFrame) -> go.Figure:
    """Worst cross-track, smallest ROW margin and smallest DOF margin against wind direction,
    per wind speed (negative margins are violations)."""
    panels = (
        ("max_crosstrack_m", "max", "worst cross-track (m)"),
        ("row_margin_m", "min", "smallest margin to ROW (m)"),
        ("dof_margin_m", "min", "smallest margin to DOF (m)"),
    )
    fig = make_subplots(
        rows=len(panels), cols=1, shared_xaxes=True, subplot_titles=[p[2] for p in panels]
    )
    flown = frame.dropna(subset=["max_crosstrack_m"])
    speeds = sorted(flown["wind_mps"].unique())
    as_lines = len(speeds) <= MAX_SPEED_LINES
    palette = plotly.colors.qualitative.Plotly  # one colour per speed, the same in every panel
    for row, (column, how, title) in enumerate(panels, start=1):
        if as_lines:
            for k, speed in enumerate(speeds):
                at_speed = flown[flown["wind_mps"] == speed]
                by_dir = at_speed.groupby("wind_from_deg")[column].agg(how).reset_index()
                fig.add_trace(
                    go.Scatter(
                        x=by_dir["wind_from_deg"],
                        y=by_dir[column],
                        mode="lines+markers",
                        line={"color": palette[k % len(palette)]},
                        name=f"{speed:g} m/s",
                        legendgroup=f"{speed:g}",
                        showlegend=row == 1,
                        hovertemplate=f"{speed:g} m/s from %{{x:g}}°: %{{y:.1f}} m<extra></extra>",
                    ),
                    row=row,
                    col=1,
                )
        else:
            fig.add_trace(
                go.Scatter(
                    x=flown["wind_from_deg"],
                    y=flown[column],
                    mode="markers",
                    name=title,
                    showlegend=False,
                    text=[_text(c) for c in flown["case"]],
                    hovertemplate="%{text}: %{y:.1f} m<extra></extra>",
                    marker={
                        "color": flown["wind_mps"],
                        "colorscale": "Viridis",
                        "showscale": row == 1,
                        "colorbar": {"title": {"text": "wind m/s"}},
                    },
                ),
                row=row,
                col=1,
            )
        if column != "max_crosstrack_m":
            fig.add_hline(y=0.0, line={"color": "#d62728", "dash": "dot"}, row=row, col=1)
        fig.update_yaxes(title_text="m", row=row, col=1)
    fig.update_xaxes(tick0=0, dtick=45)
    fig.update_xaxes(title_text="wind from (degrees)", row=len(panels), col=1)
    fig.update_layout(height=900, template="plotly_white", title="By wind direction")
    return fig


def _table(header: list[str], rows: list[list[str]]) -> str:
    """Cells are HTML already (escaped text, or a link built by :func:`_link`)."""
    head = "".join(f"<th>{_text(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _num(value: Any, fmt: str = ".1f") -> str:
    return "-" if value is None or pd.isna(value) else format(float(value), fmt)


def _link(path: str) -> str:
    if not path:
        return ""
    href = urllib.parse.quote(path)
    return f'<a href="{html.escape(href, quote=True)}">{_text(Path(path).name)}</a>'


def cases_table(frame: pd.DataFrame) -> tuple[str, str]:
    """(the table's HTML, a note on what it leaves out)."""
    shown = frame if len(frame) <= MAX_TABLE_CASES else frame[frame["verdict"] != "pass"]
    note = "" if shown is frame else (
        f"{len(frame) - len(shown)} passing cases are not listed; results.csv has every case."
    )  # fmt: skip
    shown = shown.head(MAX_TABLE_CASES)
    if len(shown) < len(frame) and not note:
        note = f"The first {MAX_TABLE_CASES} cases that did not pass; results.csv has them all."
    rows = [
        [
            _text(r["case"]),
            f"<span class='{_text(r['verdict'])}'>{_text(r['verdict'])}</span>",
            _num(r["max_crosstrack_m"]),
            _num(r["row_margin_m"]),
            _num(r["dof_margin_m"]),
            _num(r["max_buffer_mb"], ".0f"),
            _num(r["dropped_mb"], ".1f"),
            _text(r["reason"]),
            _link(r["report"]),
        ]
        for _, r in shown.iterrows()
    ]
    header = [
        "case",
        "verdict",
        "max cross-track (m)",
        "ROW margin (m)",
        "DOF margin (m)",
        "max buffer (MB)",
        "dropped (MB)",
        "reason",
        "report",
    ]
    return _table(header, rows), note


def campaign_html(scenario: Scenario, frame: pd.DataFrame, summary: dict[str, Any]) -> str:
    # fixed element ids: the same campaign gives the same page (plotly's default is a uuid4)
    envelope = pio.to_html(envelope_figure(frame), include_plotlyjs=True, full_html=False,
                           div_id="sweep-envelope")  # fmt: skip
    by_dir = pio.to_html(direction_figure(frame), include_plotlyjs=False, full_html=False,
                         div_id="sweep-by-direction")  # fmt: skip
    total, done = summary["cases"], summary["done"]
    head = (
        f"{summary['passed']} of {total} cases passed; {summary['failed']} failed,"
        f" {summary['not_flyable']} not flyable, {summary['errors']} errors"
    )
    interrupted = (
        f"<p class='warn'>Interrupted: {done} of {total} cases were finished; rerun the same"
        " command to fly the rest.</p>"
        if summary["interrupted"]
        else ""
    )
    kinds = summary["failed_by_kind"]
    by_kind = (
        _table(["violation kind", "cases"], [[_text(k), str(n)] for k, n in kinds.items()])
        if kinds
        else "<p>None.</p>"
    )
    worst_items = summary["worst"].items()
    worst = _table(
        ["metric", "worst", "case"],
        [[_text(m), _num(w["value"], ".2f"), _text(w["case"])] for m, w in worst_items],
    )
    table, note = cases_table(frame)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fitl sweep: {_text(scenario.name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
td:first-child, td:nth-last-child(2) {{ text-align: left; }}
th {{ background: #f3f3f3; }}
.pass {{ color: #2ca02c; }} .fail {{ color: #d62728; }} .warn {{ color: #b36b00; }}
.not_flyable {{ color: #7f7f7f; }} .error {{ font-weight: bold; }}
</style></head><body>
<h1>fitl sweep: {_text(scenario.name)}</h1>
<p>{_text(scenario.description)}</p>
<h2 class="{"pass" if summary["ok"] else "fail"}">{_text(head)}</h2>
{interrupted}
<h3>Cases failed, by violation kind</h3>
{by_kind}
<h3>Worst case per metric</h3>
{worst}
{envelope}
{by_dir}
<h3>Cases</h3>
<p>{_text(note)}</p>
{table}
</body></html>
"""


def write_campaign_report(
    scenario: Scenario, frame: pd.DataFrame, summary: dict[str, Any], path: Path
) -> None:
    """Write the page to ``path``, whole or not at all."""
    page = campaign_html(scenario, frame, summary)
    with atomic_output(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
