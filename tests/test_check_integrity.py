"""`fitl check` never crashes on a log's values, nor says OK on evidence it did not check
(SPEC.md "Check report"): non-finite and absurd positions, a gap of exactly two log periods,
a track that crosses a no-fly zone between two samples, every /link field and /link's t_s,
/aircraft/fix against /aircraft/state, an empty file. Logs are synthetic flights
(logs.synthetic, real MCAP through fitl's writer) of a 3 km line, edited message by message."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from fitl.cli import main
from logs import LogError, ViolationKind, check_log, read_log
from logs.columns import Columns
from logs.evidence import gaps
from logs.flight_checks import check_no_fly
from logs.foreign import load_flight
from logs.logfile import open_mcap
from logs.report import report_html
from logs.synthetic import SyntheticFlight, synthetic_flight, write_flight
from logs.track import Track
from scenarios import Scenario, parse_scenario
from scenarios.frame import local_to_lonlat

from .test_check_evidence import SCENARIO as EVIDENCE_SCENARIO

# test_check_evidence's 3 km line, one mast covering the middle of the pass
SCENARIO = {**EVIDENCE_SCENARIO, "name": "integrity"}
RATE_HZ = 10  # the synthetic flight: 30 m/s along y = 175 m, x = 3 m per sample, t = 0..100 s


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "integrity", None)


@pytest.fixture(scope="module")
def flight(scenario: Scenario) -> SyntheticFlight:
    return synthetic_flight(scenario, rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def clean(tmp_path_factory, scenario: Scenario, flight: SyntheticFlight) -> Path:
    path = tmp_path_factory.mktemp("clean") / "clean.mcap"
    write_flight(path, scenario, flight)
    return path


Edit = Callable[[str, int, dict[str, Any]], dict[str, Any] | None]


def rewrite(src: Path, dst: Path, edit: Edit) -> Path:
    """``src`` copied to ``dst`` with each JSON message through ``edit(topic, i, message)``
    (i: the message's index in its topic; None leaves it out). Written by Python's json, so
    NaN and Infinity are JSON's NaN/Infinity tokens, as another writer may write them."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start()
        channels: dict[str, int] = {}
        count: dict[str, int] = {}
        for schema, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if topic not in channels:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                channels[topic] = w.register_channel(topic, channel.message_encoding, sid)
            i = count[topic] = count.get(topic, -1) + 1
            body = edit(topic, i, json.loads(message.data))
            if body is not None:
                t = message.log_time
                w.add_message(channels[topic], t, json.dumps(body).encode(), t)
        w.finish()
    return dst


def setting(topic: str, i: int, **values: Any) -> Edit:
    """The ``i``-th message of ``topic`` with ``values`` set."""

    def edit(t: str, j: int, body: dict[str, Any]) -> dict[str, Any]:
        return {**body, **values} if (t, j) == (topic, i) else body

    return edit


def kinds(path: Path) -> list[tuple[str, str]]:
    return [(v.kind.value, v.detail) for v in check_log(read_log(path)).violations]


# -- 2: a non-finite or absurd position is judged, on every path ---------------------------------

BAD_VALUES = [None, float("nan"), float("inf"), float("-inf"), 1e300]


def test_every_kind_of_bad_position_is_a_loss_of_control_not_a_crash(tmp_path, clean):
    bad = {300: ("x_m", None), 400: ("y_m", float("nan")), 500: ("alt_m", float("inf")),
           600: ("x_m", 1e300), 700: ("alt_m", -1e300), 800: ("y_m", float("-inf"))}  # fmt: skip

    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        return {**body, bad[i][0]: bad[i][1]} if topic == "/aircraft/state" and i in bad else body

    report = check_log(read_log(rewrite(clean, tmp_path / "bad.mcap", edit)))
    assert [(v.kind.value, v.t_start_s, v.t_end_s, v.detail) for v in report.violations] == [
        ("loss_of_control", i / RATE_HZ, i / RATE_HZ, "diverged") for i in sorted(bad)
    ]


@pytest.mark.slow  # the cases of the test above one by one: ~2.5 s
@pytest.mark.parametrize("value", BAD_VALUES, ids=["null", "nan", "inf", "-inf", "1e300"])
@pytest.mark.parametrize("name", ["x_m", "y_m", "alt_m"])
def test_a_bad_position_is_a_loss_of_control_not_a_crash(tmp_path, clean, name, value):
    path = rewrite(clean, tmp_path / "bad.mcap", setting("/aircraft/state", 450, **{name: value}))
    report = check_log(read_log(path))  # with /route: the altitude check stands on the track
    lost = [v for v in report.violations if v.kind is ViolationKind.LOSS_OF_CONTROL]
    assert [(v.t_start_s, v.t_end_s, v.detail) for v in lost] == [(45.0, 45.0, "diverged")]
    assert np.isfinite([lost[0].lon, lost[0].lat]).all()  # the last place known before it


# slow: a whole report page (0.7-1.3 s); the quick tests above judge the same log on every
# check path, and test_report.py's quick pages hold the report itself
@pytest.mark.slow
def test_a_bad_position_renders_a_report_and_exits_1(tmp_path, clean, capsys):
    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        if topic != "/aircraft/state":
            return body
        return {**body, "x_m": 1e300} if i == 450 else {**body, "airspeed_mps": 1e300}

    path = rewrite(
        clean, tmp_path / "bad.mcap", lambda t, i, b: edit(t, i, b) if i in (450, 600) else b
    )
    log = read_log(path)
    page = report_html(log, check_log(log))  # the plots: 1e300 is past float32
    assert "loss_of_control" in page and "airspeed_mps is null or not a number" in page
    assert main(["check", str(path)]) == 1
    assert "diverged" in capsys.readouterr().out


@pytest.mark.slow  # the report's plots of a second scenario: ~1 s
def test_a_bad_position_is_judged_against_another_scenario(tmp_path, clean):
    other = {**SCENARIO, "origin": [10.001, 50.0]}  # positions go through WGS84
    path = rewrite(clean, tmp_path / "bad.mcap", setting("/aircraft/state", 450, y_m=None))
    log = load_flight(path, parse_scenario(other, "other", None)).log
    report = check_log(log)
    assert "diverged" in [v.detail for v in report.violations]
    assert "loss_of_control" in report_html(log, report)


STATE_VALUES = ["airspeed_mps", "groundspeed_mps", "roll_deg", "pitch_deg", "heading_deg",
                "throttle", "waypoint", "crosstrack_m"]  # fmt: skip


def test_a_bad_state_value_is_judged_not_a_crash(tmp_path, clean):
    # each at its own sample: a null, NaN, Infinity or 1e300 where a flight gives a number
    bad = dict(zip(range(100, 900, 100), STATE_VALUES, strict=False))
    values = [None, float("nan"), float("inf"), float("-inf"), 1e300, -1e300, None, 1e300]

    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        if topic != "/aircraft/state" or i not in bad:
            return body
        return {**body, bad[i]: values[i // 100 - 1]}

    report = check_log(read_log(rewrite(clean, tmp_path / "bad.mcap", edit)))
    judged = {round(v.t_start_s * RATE_HZ) for v in report.violations}
    assert judged == set(bad), report.violations


@pytest.mark.slow  # 48 logs: ~8 s
@pytest.mark.parametrize("value", [None, float("nan"), float("inf"), float("-inf"), 1e300, -1e300])
@pytest.mark.parametrize("name", STATE_VALUES)
def test_each_bad_state_value_is_judged(tmp_path, clean, name, value):
    path = rewrite(clean, tmp_path / "bad.mcap", setting("/aircraft/state", 450, **{name: value}))
    found = check_log(read_log(path)).violations
    assert {(v.t_start_s, v.t_end_s) for v in found} == {(45.0, 45.0)}
    missing = [v.detail for v in found if v.kind is ViolationKind.EVIDENCE]
    assert [d.split(" (")[0] for d in missing] == [
        f"/aircraft/state: {name} is null or not a number a flight gives"
    ]
    # and what the value says, if it says anything: a stall (-inf m/s), an upset (1e300 deg)
    assert {v.kind for v in found} - {ViolationKind.EVIDENCE} <= {ViolationKind.LOSS_OF_CONTROL}


def test_an_infinite_link_value_where_there_is_no_station_is_evidence(tmp_path, clean):
    # t = 0, 1, 2 s: outside the mast's reach, where SPEC.md has null
    at = {0: "distance_m", 10: "pathloss_db", 20: "snr_db"}

    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        return {**body, at[i]: float("inf")} if topic == "/link" and i in at else body

    found = check_log(read_log(rewrite(clean, tmp_path / "inf.mcap", edit))).violations
    assert [(v.t_start_s, v.detail.split(" disagrees")[0]) for v in found] == [
        (i / RATE_HZ, f"/link {name}") for i, name in at.items()
    ]


# -- 3: a gap of exactly two log periods is not a gap ---------------------------------------------


def test_one_message_missing_is_a_gap_of_two_periods_which_passes(tmp_path, clean):
    def drop(at: set[int]) -> Edit:
        return lambda topic, i, body: None if topic == "/aircraft/state" and i in at else body

    one = rewrite(clean, tmp_path / "one.mcap", drop({450}))  # t = 44.9 -> 45.1 s
    assert kinds(one) == []
    two = rewrite(clean, tmp_path / "two.mcap", drop({450, 451}))
    assert kinds(two) == [("evidence", "/aircraft/state: a gap of 0.3 s between t=44.9 and 45.2 s")]


@settings(max_examples=50, deadline=None)
@given(rate_hz=st.sampled_from([1, 3, 7, 10, 30, 50, 120]), at=st.integers(1, 10_000))
def test_gaps_are_measured_in_whole_periods(rate_hz, at):
    # integer-nanosecond log times, as the MCAP has them, at any rate and any time of the day
    n = at + 5
    times_ns = np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
    period = 1.0 / rate_hz
    span = (times_ns[0] / 1e9, times_ns[-1] / 1e9)
    assert gaps(np.delete(times_ns, at) / 1e9, span, period) == []
    (gap,) = gaps(np.delete(times_ns, [at, at + 1]) / 1e9, span, period)
    assert gap.longest_s == pytest.approx(3 * period)


# -- 7: a no-fly zone crossed between two samples -------------------------------------------------


def strip(x_from_m: float, x_to_m: float) -> dict[str, Any]:
    """A no-fly strip across the flight's y = 175 m, from x_from_m to x_to_m."""
    ring = [[x_from_m, 100], [x_to_m, 100], [x_to_m, 250], [x_from_m, 250]]
    return {"name": "strip", "polygon": ring}


def track_of(flight: SyntheticFlight) -> Track:
    fields = {"t_s": flight.t_s, "x_m": flight.x_m, "y_m": flight.y_m, "alt_m": flight.alt_m}
    return Track(flight.t_s, flight.x_m, flight.y_m, flight.alt_m, Columns(flight.t_s, fields))


@pytest.mark.parametrize(
    ("rate_hz", "zone", "t_s", "worst_m"),
    [
        (10, (1501.0, 1502.5), (50.0, 50.1), 0.75),  # samples at x = 1500 and 1503 m
        (1, (1505.0, 1513.0), (50.0, 51.0), 4.0),  # 1 Hz, as a GPS log: x = 1500 and 1530 m
    ],
)
def test_a_zone_crossed_between_two_samples_is_a_violation(tmp_path, rate_hz, zone, t_s, worst_m):
    s = parse_scenario({**SCENARIO, "no_fly": [strip(*zone)]}, "strip", None)
    path = tmp_path / "strip.mcap"
    write_flight(path, s, synthetic_flight(s, rate_hz=rate_hz))
    report = check_log(read_log(path))
    (v,) = report.violations
    assert (v.kind, v.detail) == (ViolationKind.NO_FLY, "strip, crossed between two samples")
    assert (v.t_start_s, v.t_end_s, v.limit) == (*t_s, 0.0)
    assert v.worst == pytest.approx(worst_m, abs=0.01)  # the middle of the strip, ...
    lon, lat = local_to_lonlat(sum(zone) / 2, 175.0, s.origin)  # ... placed there
    assert (v.lon, v.lat) == (pytest.approx(float(lon)), pytest.approx(float(lat)))
    assert main(["check", str(path)]) == 1


def test_a_zone_with_samples_inside_keeps_its_one_violation(scenario, flight):
    # the segments into and out of the zone enter it too: they add nothing to the samples' run
    s = parse_scenario({**SCENARIO, "no_fly": [strip(1490.0, 1520.0)]}, "strip", None)
    (v,) = check_no_fly(track_of(synthetic_flight(s)), s)
    assert (v.t_start_s, v.t_end_s, v.detail) == (49.7, 50.6, "strip")  # x = 1491 .. 1518 m
    assert v.worst == pytest.approx(14.0)  # at x = 1506 m


@settings(max_examples=30, deadline=None)
@given(
    x_from_m=st.floats(300.0, 2700.0),
    width_m=st.floats(0.01, 40.0),
    rate_hz=st.sampled_from([0.5, 1.0, 2.0, 10.0]),
)
def test_a_track_through_a_zone_is_caught_at_any_log_rate(scenario, x_from_m, width_m, rate_hz):
    s = parse_scenario({**SCENARIO, "no_fly": [strip(x_from_m, x_from_m + width_m)]}, "strip", None)
    found = check_no_fly(track_of(synthetic_flight(s, rate_hz=rate_hz)), s)
    assert len(found) == 1  # inside at samples, or crossed between two: once
    (v,) = found
    if v.detail == "strip":  # samples inside: their depth, as before
        assert 0.0 <= v.worst <= width_m / 2 + 1e-6
        assert x_from_m / 30.0 - 1e-9 <= v.t_start_s <= v.t_end_s <= (x_from_m + width_m) / 30.0
    else:  # crossed: the strip's half width is the deepest point of the segment
        assert v.worst == pytest.approx(width_m / 2, abs=width_m / 64 + 1e-6)
        assert v.t_start_s < (x_from_m + width_m / 2) / 30.0 < v.t_end_s


# -- 8: every /link field is held to the link budget, and its t_s to its log time --------------

IN_RANGE = slice(400, 600)  # t = 40..60 s: within the mast's 1 km


def linked(flight: SyntheticFlight, **changes: Callable[[np.ndarray], np.ndarray]) -> Any:
    return dataclasses.replace(
        flight, **{name: change(getattr(flight, name).copy()) for name, change in changes.items()}
    )


def plus(at: slice, delta: float) -> Callable[[np.ndarray], np.ndarray]:
    def change(values: np.ndarray) -> np.ndarray:
        values[at] += delta
        return values

    return change


def set_to(at: slice, value: float) -> Callable[[np.ndarray], np.ndarray]:
    def change(values: np.ndarray) -> np.ndarray:
        values[at] = value
        return values

    return change


@pytest.mark.parametrize(
    ("name", "change", "expected"),
    [
        ("distance_m", plus(IN_RANGE, 500.0), "/link distance_m disagrees"),
        ("pathloss_db", plus(IN_RANGE, 10.0), "/link pathloss_db disagrees"),
        ("rate_mbps", set_to(IN_RANGE, 0.0), "/link rate_mbps disagrees"),
        ("rate_mbps", lambda r: r * 1.02, "/link rate_mbps disagrees"),  # 2 %, where > 0
    ],
)
def test_a_tampered_link_field_is_evidence(tmp_path, scenario, flight, name, change, expected):
    path = tmp_path / "tampered.mcap"
    write_flight(path, scenario, linked(flight, **{name: change}))
    (v,) = check_log(read_log(path)).violations
    assert v.kind is ViolationKind.EVIDENCE and v.detail.startswith(expected)
    rated = np.flatnonzero(flight.rate_mbps > 0) / RATE_HZ  # the mast's reach: within 40..60 s
    assert rated[0] <= v.t_start_s <= v.t_end_s <= rated[-1] + 1e-9


def test_a_link_field_within_its_tolerance_passes(tmp_path, scenario, flight):
    path = tmp_path / "close.mcap"
    nudged = linked(
        flight,
        distance_m=plus(IN_RANGE, 0.9),
        pathloss_db=plus(IN_RANGE, 0.09),
        rate_mbps=lambda r: r * 1.009,
    )
    write_flight(path, scenario, nudged)
    assert kinds(path) == []


def test_a_station_the_budget_would_not_choose_is_evidence(tmp_path, scenario, flight):
    renamed = [("other" if s is not None else None) for s in flight.station]
    path = tmp_path / "renamed.mcap"
    write_flight(path, scenario, dataclasses.replace(flight, station=renamed))
    found = kinds(path)
    assert found[0] == (
        "evidence",
        "/link station is 'other', where the link budget recomputed from the track chooses"
        f" 'mast' at t={np.flatnonzero(flight.snr_db == flight.snr_db)[0] / RATE_HZ:.1f} s",
    )
    assert found[1:] == []


def test_a_station_that_ties_with_the_best_passes(tmp_path, scenario, flight):
    # two masts in the same place: either is the best one, whichever a writer picks
    twin = {**SCENARIO["base_station"][0], "name": "twin"}
    s = parse_scenario({**SCENARIO, "base_station": [*SCENARIO["base_station"], twin]}, "t", None)
    named = [("twin" if n is not None else None) for n in synthetic_flight(s).station]
    assert "twin" in named
    path = tmp_path / "twin.mcap"
    write_flight(path, s, dataclasses.replace(synthetic_flight(s), station=named))
    assert kinds(path) == []


def test_link_content_from_later_is_evidence(tmp_path, clean):
    # each /link message's content (t_s too) taken from 0.3 s later, as lg3_link_shifted.mcap
    with open(clean, "rb") as f:
        links = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/link"])]

    def shifted(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        return links[min(i + 3, len(links) - 1)] if topic == "/link" else body

    found = kinds(rewrite(clean, tmp_path / "shifted.mcap", shifted))
    assert ("evidence", "/link: t_s differs from its message's log time by over 0.1 s") in found


# -- 9: /aircraft/fix agrees with /aircraft/state ------------------------------------------------


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ({"latitude": "+0.002"}, "/aircraft/fix is 222.5 m from /aircraft/state's position"),
        ({"latitude": float("nan")}, "/aircraft/fix: latitude null, longitude 10.0"),
        ({"latitude": 200.0}, "/aircraft/fix: latitude 200, longitude 10.0"),
        (
            {"longitude": -180.5},
            "/aircraft/fix: latitude 50.0016, longitude -180.5, altitude 150 is not",
        ),
    ],
)
def test_a_fix_off_the_state_or_off_the_earth_is_evidence(tmp_path, clean, values, expected):
    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any]:
        if (topic, i) != ("/aircraft/fix", 450):
            return body
        shifted = {k: body[k] + float(v) for k, v in values.items() if isinstance(v, str)}
        return {**body, **values, **shifted}

    path = rewrite(clean, tmp_path / "fix.mcap", edit)
    (v,) = check_log(read_log(path)).violations
    assert v.kind is ViolationKind.EVIDENCE and v.detail.startswith(expected), v.detail
    assert (v.t_start_s, v.t_end_s) == (45.0, 45.0)


def test_a_fix_between_two_states_is_held_to_the_track_between_them(tmp_path, clean):
    # a fix at 45.05 s, where no state is: 1.5 m along the track from both neighbours
    with open(clean, "rb") as f:
        fixes = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(["/aircraft/fix"])]
    mid = {k: (fixes[450][k] + fixes[451][k]) / 2 for k in ("latitude", "longitude")}
    path = tmp_path / "between.mcap"
    with open(clean, "rb") as f, open(path, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start()
        ids: dict[str, int] = {}
        for schema, channel, m in make_reader(f).iter_messages():
            if channel.topic not in ids:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = w.register_channel(channel.topic, "json", sid)
            w.add_message(ids[channel.topic], m.log_time, m.data, m.log_time)
            if channel.topic == "/aircraft/fix" and m.log_time == 45_000_000_000:
                for shift_m, name in ((0.0, "on"), (5.0, "off")):
                    body = {**fixes[450], **mid, "latitude": mid["latitude"] + shift_m / 111_200}
                    at = 45_050_000_000 + (name == "off")
                    w.add_message(ids[channel.topic], at, json.dumps(body).encode(), at)
        w.finish()
    (v,) = check_log(read_log(path)).violations
    assert v.detail.startswith("/aircraft/fix is 5.0 m from /aircraft/state's position at t=45.1")


def test_a_positions_only_log_holds_its_fixes_to_the_earth_alone(tmp_path, clean):
    # without /aircraft/state (logs.foreign) the fixes are the track: a shifted one is a place
    def edit(topic: str, i: int, body: dict[str, Any]) -> dict[str, Any] | None:
        if topic in ("/aircraft/state", "/link"):
            return None
        return {**body, "latitude": body["latitude"] + 2e-6} if topic == "/aircraft/fix" else body

    log = load_flight(rewrite(clean, tmp_path / "fixes.mcap", edit)).log
    assert check_log(log).ok
    on_the_moon = dataclasses.replace(
        log.tables["/aircraft/fix"], fields={**log.tables["/aircraft/fix"].fields}
    )
    on_the_moon.fields["latitude"][450] = 95.0  # (the adapter refuses such a file: LogError)
    tables = {**log.tables, "/aircraft/fix": on_the_moon}
    found = check_log(dataclasses.replace(log, tables=tables)).violations
    assert (
        "/aircraft/fix: latitude 95, longitude 10.0188, altitude 150 is not a place on Earth at"
        " t=45.0 s"
    ) in [v.detail for v in found]


# -- an empty file ------------------------------------------------------------------------------


def test_an_empty_file_says_it_is_empty_and_no_hint_points_at_it(tmp_path, capsys):
    empty = tmp_path / "grp.mcap.4242.tmp"  # a flight killed before its first chunk
    empty.write_bytes(b"")
    with pytest.raises(LogError, match=r"grp\.mcap\.4242\.tmp: the file is empty \(0 bytes\)"):
        open_mcap(empty).close()
    assert main(["check", str(empty)]) == 2
    assert "the file is empty (0 bytes): nothing was logged" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "grp.mcap")]) == 2
    err = capsys.readouterr().err
    assert "grp.mcap.4242.tmp, which is empty: it logged nothing" in err
    assert "read back" not in err
