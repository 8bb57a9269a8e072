"""The report page of a long flight: its size and how long a browser takes to open it.

Run from the repository root: ``python -m bench.report [-o bench/results/report.txt]``.
Targets (issue 14): a 4 h flight at 10 Hz (144 001 samples) makes a page under 10 MB that opens
in under 3 s. "Opens" is measured with headless Chromium (Debian's ``chromium`` package):
the wall time of a screenshot of the page (the load event comes after plotly has drawn, since
the figures are drawn by inline scripts) less that of an empty page in the same run, which is
the browser's own start-up; and, to tell what is ours from what any plotly page costs, the
same for a page with plotly.js inlined and one empty figure. Best of N; the machine is shared,
so the figures to trust are the differences and the ratio within one run. Without Chromium the
page is still measured for size.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import plotly
import plotly.graph_objects as go
import plotly.io as pio

# run as a script, sys.path[0] is bench/; the repository root is what it must import from
sys.path[0] = str(Path(__file__).resolve().parent.parent)

from bench._common import best_time_s, emit  # noqa: E402
from logs import check_log, read_log, write_report_html  # noqa: E402
from logs.synthetic import synthetic_flight, write_flight  # noqa: E402
from scenarios import bundled_scenarios, load_scenario  # noqa: E402

SIZE_TARGET_MB = 10.0
OPEN_TARGET_S = 3.0
BROWSERS = ("chromium", "chromium-browser", "google-chrome")
BROWSER_TIMEOUT_S = 120.0


def _browser() -> str | None:
    return next((b for b in map(shutil.which, BROWSERS) if b), None)


def _screenshot(browser: str, page: Path, png: Path) -> None:
    subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--window-size=1400,4200", f"--screenshot={png}", page.as_uri()],
        check=True, capture_output=True, timeout=BROWSER_TIMEOUT_S,
    )  # fmt: skip


def run(duration_s: float, repeats: int, scenario_name: str) -> list[str]:
    scenario = load_scenario(bundled_scenarios()[scenario_name])
    flight = synthetic_flight(scenario, rate_hz=10.0, duration_s=duration_s)
    browser = _browser()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight.mcap"
        write_flight(path, scenario, flight)
        log = read_log(path)
        report = check_log(log)
        html = Path(tmp) / "report.html"
        report_s = best_time_s(lambda: write_report_html(log, report, html), repeats)
        size_mb = html.stat().st_size / 1e6
        opened = "not measured (no chromium on PATH)"
        open_s = None
        if browser:
            blank = Path(tmp) / "blank.html"
            blank.write_text("<!DOCTYPE html><title>blank</title>", encoding="utf-8")
            png = Path(tmp) / "shot.png"
            bare = Path(tmp) / "plotly.html"
            bare.write_text(pio.to_html(go.Figure(), include_plotlyjs=True), encoding="utf-8")
            blank_s = best_time_s(lambda: _screenshot(browser, blank, png), repeats)
            bare_s = best_time_s(lambda: _screenshot(browser, bare, png), repeats)
            page_s = best_time_s(lambda: _screenshot(browser, html, png), repeats)
            open_s = page_s - blank_s
            ok = "ok" if open_s < OPEN_TARGET_S else "ABOVE TARGET"
            opened = (
                f"{open_s:6.2f} s  target < {OPEN_TARGET_S:g} s  {ok}"
                f"  (screenshot {page_s:.2f} s less an empty page's {blank_s:.2f} s)\n"
                f"  of which plotly.js itself {bare_s - blank_s:.2f} s (a page with one empty"
                f" figure), the report's figures {page_s - bare_s:.2f} s;"
                f" open / plotly.js alone = {open_s / max(bare_s - blank_s, 1e-3):.1f}x"
            )
    ok = "ok" if size_mb < SIZE_TARGET_MB else "ABOVE TARGET"
    return [
        f"# bench/report.py  python {platform.python_version()}  plotly {plotly.__version__}"
        f"  {platform.machine()}  {os.cpu_count()} cpus (shared; best of {repeats};"
        f" load {os.getloadavg()[0]:.1f})",
        f"# synthetic flight on {scenario_name}: {duration_s:g} s at 10 Hz = {len(flight)}"
        f" samples, {len(report.violations)} violations",
        f"write      {report_s:6.2f} s  (check done; the page only)",
        f"page       {size_mb:6.2f} MB  target < {SIZE_TARGET_MB:g} MB  {ok}",
        f"open       {opened}",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, help="also write the results to this file")
    ap.add_argument("-d", "--duration", type=float, default=4 * 3600.0, help="flight seconds")
    ap.add_argument("-r", "--repeats", type=int, default=3)
    ap.add_argument("-s", "--scenario", default="holes", help="a bundled scenario")
    args = ap.parse_args()
    emit(run(args.duration, args.repeats, args.scenario), args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
