"""The HTML report: self-contained (works offline), shows the verdict, violations and plots."""

from __future__ import annotations

import dataclasses
import html
import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pyproj import Geod

from fitl.cli import main
from logs import check_log, map_layers, read_log, write_report_html
from logs.chainage import km_span_text
from logs.synthetic import synthetic_flight, write_flight
from scenarios import load_scenario, parse_scenario, resolve_scenario
from scenarios.frame import local_to_lonlat, lonlat_to_local


@pytest.fixture(scope="module")
def overflowing_log(tmp_path_factory):
    # the bundled "holes" scenario: two short holes close together overflow the buffer (logged
    # at 2 Hz: its 1,330 s at 10 Hz took a second to write, read and check)
    scenario = load_scenario(resolve_scenario("holes"))
    path = tmp_path_factory.mktemp("report") / "flight.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, rate_hz=2.0))
    return read_log(path)


@pytest.fixture(scope="module")
def overflowing_page(tmp_path_factory, overflowing_log) -> tuple[Path, str]:
    """The overflowing log's page, written once (the plots take a second): (path, text)."""
    out = tmp_path_factory.mktemp("report-page") / "r.html"
    write_report_html(overflowing_log, check_log(overflowing_log), out)
    return out, out.read_text(encoding="utf-8")


def test_the_page_is_self_contained_and_shows_the_violations(overflowing_log, overflowing_page):
    report = check_log(overflowing_log)
    assert [v.kind.value for v in report.violations] == ["storage_overflow"]
    out, page = overflowing_page
    # no network: no external script, stylesheet, image or font
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)\s*=\s*[\"']?(https?:)?//", page)
    assert not re.search(r"@import|url\(\s*[\"']?https?://", page)
    assert page.count("<script") >= 3 and "Plotly.newPlot" in page  # plotly.js inlined once
    assert len(page) > 1_000_000
    assert "storage_overflow" in page and "1 violation(s)" in page
    for title in ("Plan view", "Separation from the line", "Link", "On-board video buffer"):
        assert title in page
    for legend in (
        "DOF corridor",  # plotly writes "/" as "\\/"
        "coverage hole",
        "infrastructure",
        "planned route",
        "flown track",
        "buffer %",
    ):
        assert legend in page
    assert not out.with_name("r.html.tmp").exists()


@pytest.mark.slow
def test_fitl_report_writes_beside_the_log_by_default(tmp_path, overflowing_log, capsys):
    flight = tmp_path / "flight.mcap"
    flight.write_bytes(overflowing_log.path.read_bytes())
    assert main(["report", str(flight)]) == 0
    assert "storage_overflow" in (tmp_path / "flight.html").read_text(encoding="utf-8")


@pytest.mark.slow
def test_a_report_into_a_missing_folder_is_refused_before_any_work(
    tmp_path, overflowing_log, capsys
):
    target = tmp_path / "missing-dir" / "r.html"
    assert main(["report", str(overflowing_log.path), "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert err == f"fitl report: -o: folder not found: {target.parent}\n"
    assert not target.parent.exists()


def test_a_log_without_samples_is_bad_input(tmp_path, capsys):
    from logs import FlightLogWriter

    scenario = load_scenario(resolve_scenario("powerline"))
    with FlightLogWriter(tmp_path / "f.mcap") as log:
        log.write_scenario(scenario.to_dict())
    assert main(["report", str(tmp_path / "f.mcap"), "-o", str(tmp_path / "r.html")]) == 2
    assert "no /aircraft/state messages" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()


@pytest.mark.slow
def test_rate_has_its_own_axis_from_zero_and_sectors_show_their_beam(tmp_path):
    from logs.report import plan_figure, time_figure

    scenario = load_scenario(resolve_scenario("rail"))  # sector antennas
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, rate_hz=1.0, duration_s=300.0))
    log = read_log(path)
    report = check_log(log)
    fig = time_figure(log, report)
    rate = next(t for t in fig.data if t.name == "rate (Mbit/s)")
    snr = next(t for t in fig.data if t.name == "SNR (dB)")
    assert rate.yaxis != snr.yaxis  # not overlaid on the SNR axis
    axis = fig.layout[rate.yaxis.replace("y", "yaxis")]
    low, high = axis.range
    assert low == 0 and high >= max(max(rate.y), scenario.storage.video_mbps)
    beams = [t for t in plan_figure(log, report).data if "sector" in (t.name or "")]
    sectors = [b for b in scenario.base_stations if b.azimuth_deg is not None]
    assert len(beams) == 2 * len(sectors)  # edges and boresight per sector antenna
    b = sectors[0]
    bore = next(t for t in beams if t.name.startswith(b.name) and t.line.dash == "dot")
    # drawn on the local grid, the boresight points at the azimuth from true north
    lon, lat = local_to_lonlat(np.asarray(bore.x), np.asarray(bore.y), scenario.origin)
    bearing = Geod(ellps="WGS84").inv(lon[0], lat[0], lon[1], lat[1])[0] % 360
    assert (bearing - b.azimuth_deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-3)


@pytest.mark.slow
def test_an_incomplete_flight_is_reported(tmp_path):
    scenario = load_scenario(resolve_scenario("powerline"))
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, rate_hz=1.0, duration_s=100.0))
    log = read_log(path)
    report = check_log(log)
    assert [v.kind.value for v in report.violations] == ["incomplete"]
    write_report_html(log, report, tmp_path / "r.html")
    page = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "incomplete" in page and "m from the goal" in page


def _signed_area(ring: list[list[float]]) -> float:
    """Shoelace: positive for a counter-clockwise ring (lon east, lat north)."""
    c = np.asarray(ring, dtype=float)[:, :2]
    return 0.5 * float(np.sum(c[:-1, 0] * c[1:, 1] - c[1:, 0] * c[:-1, 1]))


def test_route_polygons_are_wound_as_rfc_7946_says():
    scenario = load_scenario(resolve_scenario("powerline"))
    # a no-fly zone written clockwise, as a user may well draw it
    x0, y0 = scenario.mission.start
    cw = [[x0 + 500, y0 + 800], [x0 + 900, y0 + 800], [x0 + 900, y0 + 400], [x0 + 500, y0 + 400]]
    data = scenario.to_dict()
    lon, lat = local_to_lonlat(np.array([p[0] for p in cw]), np.array([p[1] for p in cw]),
                               scenario.origin)  # fmt: skip
    data["no_fly"] = [{"name": "cw", "polygon": np.column_stack([lon, lat]).tolist()}]
    fc = map_layers(
        parse_scenario(data), np.asarray([scenario.mission.start, scenario.mission.goal])
    )
    rings = 0
    for feature in fc["features"]:
        geom = feature["geometry"]
        polygons = {"Polygon": [geom["coordinates"]], "MultiPolygon": geom["coordinates"]}.get(
            geom["type"], []
        )
        for exterior, *holes in polygons:
            assert _signed_area(exterior) > 0, feature["properties"]["kind"]
            assert all(_signed_area(h) < 0 for h in holes)
            rings += 1 + len(holes)
    assert rings >= 3  # the corridor (with its hole about the line) and the zone


HOSTILE = '<a href="https://example.org">x</a>'


@pytest.mark.slow
def test_every_string_from_the_scenario_is_text_not_markup(tmp_path):
    scenario = load_scenario(resolve_scenario("rail"))  # base stations, sectors
    data = scenario.to_dict()
    data["name"] = "rail " + HOSTILE
    data["description"] = "about " + HOSTILE
    data["base_station"][0]["name"] = "tower " + HOSTILE
    x0, y0 = scenario.mission.start
    ring = [[x0 + 100, y0 - 2000], [x0 + 400, y0 - 2000], [x0 + 400, y0 - 1700]]
    lon, lat = local_to_lonlat(np.array([p[0] for p in ring]), np.array([p[1] for p in ring]),
                               scenario.origin)  # fmt: skip
    data["no_fly"] = [{"name": "zone " + HOSTILE, "polygon": np.column_stack([lon, lat]).tolist()}]
    hostile = parse_scenario(data)
    path = tmp_path / "f.mcap"
    write_flight(path, hostile, synthetic_flight(hostile, rate_hz=1.0, duration_s=200.0))
    log = read_log(path)
    out = tmp_path / "r.html"
    write_report_html(log, check_log(log), out)
    page = out.read_text(encoding="utf-8")
    # the figures' JSON escapes "<", ">" and "/" as \u003c, \u003e, \u002f (or "\/"): undo
    # that, and every occurrence (title, heading, description, legend, sector and station
    # labels, hover) must be the escaped text, in the HTML and in the figures alike
    for code, char in (("\\u003c", "<"), ("\\u003e", ">"), ("\\u002f", "/"), ("\\/", "/"),
                       ('\\"', '"')):  # fmt: skip
        page = page.replace(code, char)
    assert page.count("example.org") >= 7
    assert page.count(html.escape(HOSTILE, quote=True)) == page.count("example.org")


def test_a_click_on_a_violation_zooms_to_it(overflowing_log, overflowing_page):
    report = check_log(overflowing_log)
    _, page = overflowing_page
    (v,) = report.violations
    line = re.search(r"<button type='button' data-zoom=\"([^\"]+)\">([^<]+)</button>", page)
    assert line is not None
    where = km_span_text(v.chainage_from_m, v.chainage_to_m)
    assert where.startswith("km ") and v.chainage_from_m < v.chainage_to_m
    assert line.group(2) == f"{where}: storage: {v.worst:.0f} MB of video lost, buffer 250 MB full"
    zoom = json.loads(html.unescape(line.group(1)))
    x, y = lonlat_to_local(v.lon, v.lat, overflowing_log.scenario_model.origin)
    assert zoom["x"][0] < x < zoom["x"][1] and zoom["y"][0] < y < zoom["y"][1]
    assert zoom["t"][0] < v.t_start_s <= v.t_end_s < zoom["t"][1]
    assert 'getElementById("plan")' in page and "zoom-reset" in page


def test_violation_lines_say_where_and_what():
    from logs.report import violation_line
    from logs.violations import Violation, ViolationKind

    row = Violation(ViolationKind.ROW, 1.0, 2.0, 52.3, 60.0, 0.0, 0.0, "", 12_500.0, 12_420.0,
                    12_930.0)  # fmt: skip
    assert violation_line(row) == "km 12.4-12.9: ROW 52 m < 60 m"
    dof = Violation(ViolationKind.DOF, 1.0, 2.0, 340.0, 300.0, 0.0, 0.0, "", 500.0, 500.0, 520.0)
    assert violation_line(dof) == "km 0.5: DOF 340 m > 300 m"
    # a metre that would read as the limit: a decimetre, rounded away from it
    near = dataclasses.replace(row, worst=59.7)
    assert violation_line(near) == "km 12.4-12.9: ROW 59.7 m < 60 m"
    assert violation_line(dataclasses.replace(dof, worst=300.02)) == "km 0.5: DOF 300.1 m > 300 m"
    low = Violation(ViolationKind.TERRAIN, 1.0, 2.0, -0.3, 50.0, 0.0, 0.0, "", 500.0, 500.0, 520.0)
    assert violation_line(low) == "km 0.5: terrain: -0.3 m above the ground < 50 m"
    zone = Violation(ViolationKind.NO_FLY, 1.0, 2.0, 12.0, 0.0, 0.0, 0.0, "substation", 1.0, 1.0,
                     1.0)  # fmt: skip
    assert violation_line(zone) == "km 0.0: no-fly zone substation: 12 m inside"
    lost = Violation(ViolationKind.LOSS_OF_CONTROL, 1.0, 2.0, -5.0, 0.0, 0.0, 0.0,
                     "hit the ground", 27_960.0, 27_960.0, 40_400.0)  # fmt: skip
    assert violation_line(lost) == "km 28.0-40.4: loss of control: hit the ground"


def test_the_time_plots_show_each_quantity_against_its_limit(tmp_path):
    from logs.report_time import TIME_ROWS, time_figure

    scenario = load_scenario(resolve_scenario("powerline"))
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, synthetic_flight(scenario, rate_hz=1.0, duration_s=300.0))
    log = read_log(path)
    fig = time_figure(log, check_log(log))
    titles = {a.text for a in fig.layout.annotations}
    assert {title for _, title, _ in TIME_ROWS} <= titles
    names = {t.name for t in fig.data}
    for name in ("separation (m)", "altitude (m)", "route altitude (m)", "airspeed (m/s)",
                 "ground speed (m/s)", "bank (deg, right +)", "throttle", "SNR (dB)",
                 "rate (Mbit/s)", "buffer (MB)"):  # fmt: skip
        assert name in names
    tol = scenario.mission.altitude_tol_m
    band = next(t for t in fig.data if t.name == f"route +{tol:g} m")
    assert np.allclose(band.y, scenario.mission.altitude_m + tol)
    limits = {a.text for a in fig.layout.annotations}
    assert f"max_bank_deg {scenario.aircraft.max_bank_deg:g}" in limits
    assert f"capacity {scenario.storage.capacity_mb:g} MB" in limits


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=3000), st.integers(4, 500))
def test_decimation_keeps_the_extremes(values, cap):
    from logs.report_style import minmax_indices

    y = np.asarray(values)
    idx = minmax_indices(y, cap)
    assert np.all(np.diff(idx) > 0) and len(idx) <= max(cap, 2) + 2
    assert y[idx].max() == y.max() and y[idx].min() == y.min()


@pytest.mark.slow
def test_a_four_hour_flight_makes_a_page_under_10_mb(tmp_path):
    scenario = load_scenario(resolve_scenario("powerline"))
    path = tmp_path / "f.mcap"
    flight = synthetic_flight(scenario, rate_hz=10.0, duration_s=4 * 3600.0)
    write_flight(path, scenario, flight)
    log = read_log(path)
    assert len(log.state) == 4 * 3600 * 10 + 1
    write_report_html(log, check_log(log), tmp_path / "r.html")
    assert (tmp_path / "r.html").stat().st_size < 10_000_000
