"""Chainage (distance along the line) against hand computations, and on every violation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from shapely.geometry import LineString

from logs import check_log, read_log
from logs.chainage import chainage_m, km_span_text, km_text, tick_spacing_m
from logs.synthetic import synthetic_flight, write_flight
from scenarios import parse_scenario
from scenarios.frame import lonlat_to_local

# a line bent twice: 3 km east, then 4 km along (0.6, 0.8) (53.13 deg left), then 2 km north
# (36.87 deg left again); 9 km in all
BENT = LineString([(0, 0), (3000, 0), (5400, 3200), (5400, 5200)])
U = np.array([0.6, 0.8])  # the second leg's direction
N = np.array([-0.8, 0.6])  # its left normal


@pytest.mark.parametrize(
    ("point", "expected_m"),
    [
        ((1234.0, 80.0), 1234.0),  # abeam the first leg: its x
        ((1234.0, -250.0), 1234.0),  # either side of the line
        (tuple(np.array([3000, 0]) + 2000 * U + 100 * N), 3000 + 2000),  # abeam the second leg
        (tuple(np.array([3000, 0]) + 1500 * U - 90 * N), 3000 + 1500),
        ((5500.0, 4200.0), 3000 + 4000 + 1000),  # abeam the third leg, 100 m east of it
        ((3100.0, -200.0), 3000.0),  # outside the first bend: nearest is its vertex
        ((-300.0, 40.0), 0.0),  # before the start: the start
        ((5400.0, 6000.0), 9000.0),  # past the end: the end
    ],
)
def test_chainage_of_points_by_hand_on_a_bent_line(point, expected_m):
    got = chainage_m(BENT, [point[0]], [point[1]])
    assert got[0] == pytest.approx(expected_m, abs=1e-6)


def test_a_position_that_is_not_known_has_no_chainage():
    got = chainage_m(BENT, [np.nan, 10.0, np.inf], [0.0, 5.0, 0.0])
    assert np.isnan(got[0]) and np.isnan(got[2]) and got[1] == pytest.approx(10.0)


@given(st.floats(0.0, 9000.0), st.floats(-50.0, 50.0))
def test_a_point_beside_the_line_has_the_chainage_of_its_foot(d_m, offset_m):
    # only where the foot is not within |offset| of a bend (there a vertex may be nearer)
    bends = np.array([3000.0, 7000.0])
    if np.min(np.abs(bends - d_m)) < 2 * abs(offset_m) + 1:
        return
    foot = BENT.interpolate(d_m)
    ahead = BENT.interpolate(min(d_m + 0.5, 9000.0))
    behind = BENT.interpolate(max(d_m - 0.5, 0.0))
    t = np.array([ahead.x - behind.x, ahead.y - behind.y])
    n = np.array([-t[1], t[0]]) / np.hypot(*t)
    got = chainage_m(BENT, [foot.x + offset_m * n[0]], [foot.y + offset_m * n[1]])
    assert got[0] == pytest.approx(d_m, abs=1e-6)


def test_km_texts():
    assert km_text(12_449.0) == "km 12.4"
    assert km_span_text(12_400.0, 12_930.0) == "km 12.4-12.9"
    assert km_span_text(500.0, 520.0) == "km 0.5"
    assert km_text(None) == "km ?"
    assert tick_spacing_m(40_000.0) == 2000.0
    assert tick_spacing_m(3_000.0) == 200.0
    assert tick_spacing_m(100.0) == 100.0


def test_every_violation_carries_its_chainage(tmp_path):
    scenario = parse_scenario(
        {
            "name": "bent",
            "crs": "local",
            "origin": [10.0, 50.0],
            "infrastructure": {"line": [list(c) for c in BENT.coords], "row_m": 60, "dof_m": 300},
            "mission": {"start": [0, 150], "goal": [5250, 5200]},
            "aircraft": {"model": "c172x"},
        }
    )
    path = tmp_path / "f.mcap"
    # 40 m off the line: inside the right of way all along, a ROW violation from end to end
    write_flight(path, scenario, synthetic_flight(scenario, rate_hz=1.0, offset_m=40.0))
    report = check_log(read_log(path))
    row = [v for v in report.violations if v.kind.value == "row"]
    assert len(row) == 1
    v = row[0]
    assert v.chainage_from_m == pytest.approx(0.0, abs=60.0)
    assert v.chainage_to_m == pytest.approx(9000.0, abs=60.0)
    x, y = lonlat_to_local(v.lon, v.lat, scenario.origin)
    assert v.chainage_m == pytest.approx(float(chainage_m(BENT, x, y)), abs=1e-6)
    d = v.to_dict()
    assert {"chainage_m", "chainage_from_m", "chainage_to_m"} <= d.keys()
    assert "km 0.0-9.0" in "\n".join(report.summary_lines())
    # and every event, at the last position logged at or before it
    events = report.to_dict()["events"]
    assert [e["message"] for e in events] == ["start of flight", "end of flight"]
    assert events[0]["chainage_m"] == pytest.approx(0.0, abs=60.0)
    assert events[-1]["chainage_m"] == pytest.approx(9000.0, abs=60.0)
    assert events[0]["level"] == "info"
