"""The checks as pure functions: properties against a sample-by-sample reading of SPEC.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from logs.columns import Columns
from logs.flight_checks import (
    check_dof,
    check_incomplete,
    check_loss_of_control,
    check_row,
    check_storage_overflow,
)
from logs.link_recompute import LinkRecomputed
from logs.track import Track
from logs.violations import CheckReport, Violation, ViolationKind
from scenarios import Scenario, parse_scenario
from scenarios.frame import local_to_lonlat
from scenarios.runs import runs

SCENARIO = parse_scenario(
    {
        "name": "units",
        "crs": "local",
        "origin": [10.0, 50.0],
        "infrastructure": {"line": [[-1e5, 0], [1e5, 0]], "row_m": 50, "dof_m": 300},
        "mission": {"start": [0, 100], "goal": [1000, 100]},
        "aircraft": {"model": "c172x"},
        "storage": {"capacity_mb": 100, "video_mbps": 8},
    }
)


def track_of(y: list[float]) -> Track:
    n = len(y)
    t = np.arange(n) / 10.0
    x = np.linspace(0.0, 1000.0, n)
    level = {"alt_m": 150.0, "airspeed_mps": 30.0, "roll_deg": 0.0, "pitch_deg": 0.0}
    state = Columns(
        t,
        {"t_s": t, "x_m": x, "y_m": np.asarray(y, dtype=float), "crosstrack_m": np.zeros(n)}
        | {name: np.full(n, value) for name, value in level.items()},
    )
    return Track(t_s=t, x_m=x, y_m=np.asarray(y, dtype=float), alt_m=np.full(n, 150.0), state=state)


def naive_runs(flags: list[bool]) -> list[tuple[int, int]]:
    out, start = [], None
    for i, f in enumerate([*flags, False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append((start, i - 1))
            start = None
    return out


@given(st.lists(st.booleans(), max_size=200))
def test_runs_are_the_contiguous_stretches(flags):
    assert runs(np.array(flags, dtype=bool)) == naive_runs(flags)


separations = st.lists(st.floats(-400, 400, allow_nan=False), min_size=1, max_size=300)


@given(separations)
@settings(deadline=None)
def test_row_and_dof_match_a_sample_by_sample_reading(y):
    track = track_of(y)
    sep = [abs(v) for v in y]  # the line runs along the x axis, far past both ends
    for check, bad, pick, limit in (
        (check_row, lambda s: s < 50, min, 50.0),
        (check_dof, lambda s: s > 300, max, 300.0),
    ):
        found = check(track, SCENARIO)
        expected = naive_runs([bad(s) for s in sep])
        assert [(v.t_start_s, v.t_end_s) for v in found] == [
            (track.t_s[a], track.t_s[b]) for a, b in expected
        ]
        for v, (a, b) in zip(found, expected, strict=True):
            assert v.worst == pytest.approx(pick(sep[a : b + 1]), abs=1e-9)
            assert v.limit == limit
            assert math.isfinite(v.lon) and math.isfinite(v.lat)


@given(st.lists(st.just(0.0) | st.floats(0.01, 5), min_size=1, max_size=300))
@settings(deadline=None)
def test_overflow_runs_add_up_to_all_video_lost(increments):
    dropped = np.cumsum(increments)
    n = len(dropped)
    full = np.full(n, 100.0)
    link = LinkRecomputed(full, full, full, dropped, np.ones(n, dtype=bool))
    found = check_storage_overflow(link, track_of([100.0] * n), SCENARIO)
    assert sum(v.worst for v in found) == pytest.approx(dropped[-1], abs=1e-6)
    assert len(found) == len(naive_runs([d > 1e-9 for d in increments]))
    ends = [v.t_end_s for v in found]
    starts = [v.t_start_s for v in found]
    assert all(e < s for e, s in zip(ends, starts[1:], strict=False))  # separate runs


@given(st.lists(st.just(0.0) | st.floats(0.01, 5), min_size=1, max_size=300))
@settings(deadline=None)
def test_overflow_is_placed_where_the_most_video_was_lost(increments):
    # SPEC.md: lon/lat are where the worst was; the worst (MB lost in the run) accrues over the
    # whole run, so the place is the sample that lost the most, the first of equals
    n = len(increments)
    full = np.full(n, 100.0)
    link = LinkRecomputed(full, full, full, np.cumsum(increments), np.ones(n, dtype=bool))
    track = track_of([100.0] * n)
    found = check_storage_overflow(link, track, SCENARIO)
    runs_found = naive_runs([d > 1e-9 for d in increments])
    assert len(found) == len(runs_found)
    for v, (a, b) in zip(found, runs_found, strict=True):
        most = max(increments[a : b + 1])
        i = next(k for k in range(a, b + 1) if increments[k] >= most - 1e-9)
        assert (v.lon, v.lat) == pytest.approx(track.lonlat(i, SCENARIO.origin), abs=1e-9)


def test_report_verdict_json_and_summary():
    v = Violation(ViolationKind.ROW, 1.0, 2.5, 41.0, 50.0, 10.0, 50.0)
    bad = CheckReport((v,), {"duration_s": 3.0, "min_separation_m": math.nan})
    assert not bad.ok
    d = bad.to_dict()
    assert d["violations"] == [
        {
            "kind": "row",
            "t_start_s": 1.0,
            "t_end_s": 2.5,
            "worst": 41.0,
            "limit": 50.0,
            "lon": 10.0,
            "lat": 50.0,
            "chainage_m": None,  # check_log places it (tests/test_chainage.py)
            "chainage_from_m": None,
            "chainage_to_m": None,
        }
    ]
    assert d["metrics"]["min_separation_m"] is None  # NaN is not JSON
    lines = bad.summary_lines()
    assert lines[0].startswith("FAIL: 1 violation") and "row" in lines[1] and "41.0" in lines[1]
    assert CheckReport((), {}).ok and CheckReport((), {}).summary_lines()[0].startswith("OK")
    with pytest.raises(ValueError):
        Violation(ViolationKind.ROW, 2.0, 1.0, 0.0, 50.0, 0.0, 0.0)


GOAL = (1000.0, 100.0)  # SCENARIO's mission goal; 3 s at 30 m/s: radius 90 m

points = st.tuples(st.floats(-3000, 3000), st.floats(-3000, 3000))


def track_through(xy: list[tuple[float, float]]) -> Track:
    n = len(xy)
    t = np.arange(n) / 10.0
    x, y = (np.array(c, dtype=float) for c in zip(*xy, strict=True))
    state = Columns(t, {"t_s": t, "x_m": x, "y_m": y, "alt_m": np.full(n, 150.0)})
    return Track(t_s=t, x_m=x, y_m=y, alt_m=np.full(n, 150.0), state=state)


@given(st.lists(points, min_size=1, max_size=200))
@settings(deadline=None)
def test_incomplete_iff_no_sample_comes_within_the_goal_radius(xy):
    found = check_incomplete(track_through(xy), SCENARIO)
    to_goal = [math.dist(p, GOAL) for p in xy]
    assert bool(found) == (min(to_goal) > 90.0)
    if found:
        (v,) = found
        last_t = (len(xy) - 1) / 10.0
        assert (v.kind, v.t_start_s, v.t_end_s) == (ViolationKind.INCOMPLETE, last_t, last_t)
        assert v.worst == pytest.approx(to_goal[-1]) and v.limit == 90.0
        assert math.isfinite(v.lon) and math.isfinite(v.lat)


def test_incomplete_is_placed_at_the_last_known_position():
    xy = [(0.0, 100.0), (200.0, 100.0), (math.nan, math.nan)]  # diverged at the end
    (v,) = check_incomplete(track_through(xy), SCENARIO)
    assert v.t_end_s == pytest.approx(0.2) and v.worst == pytest.approx(800.0)
    assert v.detail == "ended 800 m from the goal"
    lon, lat = local_to_lonlat(200.0, 100.0, SCENARIO.origin)
    assert (v.lon, v.lat) == pytest.approx((float(lon), float(lat)))
    (lost,) = check_incomplete(track_through([(math.nan, math.nan)] * 3), SCENARIO)
    assert lost.worst is None and math.isnan(lost.lon) and lost.detail == "no position logged"
    away = [(0.0, 100.0), (600.0, 100.0), (0.0, 100.0)]  # turned back 400 m short
    (v,) = check_incomplete(track_through(away), SCENARIO)
    assert v.detail == "ended 1000 m from the goal, closest 400 m at t=0.1 s"


def test_the_goal_radius_is_three_seconds_of_airspeed_and_at_least_30_m():
    def at(airspeed_mps: float) -> Scenario:
        mission = {"start": [0, 100], "goal": [1000, 100], "airspeed_mps": airspeed_mps}
        return parse_scenario({**SCENARIO.to_dict(), "mission": mission})

    fast, slow = at(100.0), at(5.0)
    # 3 s at 100 m/s = 300 m: a sample 290 m short has reached the goal, one 310 m short not
    assert check_incomplete(track_through([(0.0, 100.0), (710.0, 100.0)]), fast) == []
    assert check_incomplete(track_through([(0.0, 100.0), (690.0, 100.0)]), fast)
    # 3 s at 5 m/s is 15 m: the floor of 30 m holds
    assert check_incomplete(track_through([(0.0, 100.0), (975.0, 100.0)]), slow) == []
    (v,) = check_incomplete(track_through([(0.0, 100.0), (965.0, 100.0)]), slow)
    assert v.limit == 30.0


def test_slow_flight_is_named_for_the_airspeed_criterion():
    track = track_of([100.0] * 20)
    track.state["airspeed_mps"][5:10] = 14.0  # mission airspeed: the default
    half = SCENARIO.mission.airspeed_mps / 2
    (v,) = check_loss_of_control(track, Columns.empty("/events"), SCENARIO)
    assert v.detail == "airspeed below 50% of the mission airspeed" and "stall" not in v.detail
    assert (v.worst, v.limit) == (14.0, half)
