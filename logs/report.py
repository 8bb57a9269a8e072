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
import os
from pathlib import Path

import numpy as np
import plotly.io as pio

from .errors import LogError
from .reader import FlightLog
from .report_plan import plan_figure
from .report_profile import profile_figure
from .report_style import violation_line, violation_samples, violation_xy
from .report_time import time_figure
from .track import Track
from .violations import CheckReport, Violation

__all__ = ["plan_figure", "report_html", "time_figure", "violation_line", "write_report_html"]

ZOOM_MIN_HALF_M = 300.0  # the smallest plan box a zoom shows, half its side
ZOOM_MIN_PAD_S = 30.0


def _zoom(v: Violation, track: Track, origin: tuple[float, float]) -> dict[str, list[float]]:
    """The plan box (m) and time window (s) that show ``v`` with some context."""
    idx = violation_samples(v, track)
    if len(idx):
        xs, ys = track.x_m[idx], track.y_m[idx]
    else:
        x, y = violation_xy(v, origin)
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
    ground = profile_figure(log, report)
    profile = (
        ""
        if ground is None
        else pio.to_html(ground, include_plotlyjs=False, full_html=False, div_id="profile")
    )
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
{profile}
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
