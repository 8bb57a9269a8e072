"""The flight-log writer and reader: round trip, interruption, truncation, garbage."""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from logs import (
    Compression,
    EventLevel,
    FlightLogWriter,
    LayerKind,
    LogError,
    check_log,
    foxglove_layout_path,
    map_layers,
    read_log,
    schemas,
)
from logs.synthetic import synthetic_flight, write_flight
from scenarios import load_scenario, parse_scenario, resolve_scenario
from scenarios.frame import local_to_lonlat

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(resolve_scenario("powerline"))


@pytest.fixture(scope="module")
def flight(scenario):
    return synthetic_flight(scenario, duration_s=60.0)


def test_the_synthetic_buffer_holds_each_rate_until_the_next_sample(scenario):
    """As the flight loop does: the interval before sample i carries sample i-1's rate."""
    flight = synthetic_flight(scenario, rate_hz=1.0)
    video, capacity = scenario.storage.video_mbps, scenario.storage.capacity_mb
    assert (flight.rate_mbps < video).any()  # the pass crosses a hole: the buffer moves
    change = np.diff(flight.buffer_mb)
    held = (video - flight.rate_mbps[:-1]) / 8.0 * np.diff(flight.t_s)
    unclamped = (flight.buffer_mb[1:] > 0) & (flight.buffer_mb[1:] < capacity)
    assert unclamped.sum() > 10
    assert np.allclose(change[unclamped], held[unclamped])


@pytest.mark.parametrize("compression", list(Compression))
def test_round_trip_reads_back_what_was_written(tmp_path, scenario, flight, compression):
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight, compression=compression)
    log = read_log(path)

    assert not log.truncated
    assert log.scenario == json.loads(json.dumps(scenario.to_dict()))
    assert log.route == json.loads(json.dumps(map_layers(scenario, flight.route_m)))
    state, link, fix = log.state, log.link, log.frame("/aircraft/fix")
    assert len(state) == len(link) == len(fix) == len(flight)
    np.testing.assert_array_equal(state["t_s"], flight.t_s)
    np.testing.assert_array_equal(state.index.to_numpy(), np.round(flight.t_s * 1e9) / 1e9)
    np.testing.assert_array_equal(state["x_m"], flight.x_m)
    np.testing.assert_array_equal(state["y_m"], flight.y_m)
    np.testing.assert_array_equal(state["heading_deg"], flight.heading_deg)
    np.testing.assert_array_equal(fix["latitude"], flight.lat_deg)
    np.testing.assert_array_equal(fix["longitude"], flight.lon_deg)
    assert list(link["station"]) == flight.station
    np.testing.assert_array_equal(link["snr_db"], flight.snr_db)  # NaN (no station) as null
    np.testing.assert_array_equal(link["buffer_mb"], flight.buffer_mb)
    np.testing.assert_array_equal(link["dropped_mb"], flight.dropped_mb)
    assert list(log.events["message"]) == ["start of flight", "end of flight"]
    assert list(log.events["level"]) == [int(EventLevel.INFO)] * 2
    assert not list(tmp_path.glob("f.mcap.*.tmp"))


def test_writer_logs_separation_for_plotting(tmp_path, scenario, flight):
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight)
    state = read_log(path).state
    expected = [
        scenario.infrastructure.separation_m(x, y)
        for x, y in zip(flight.x_m, flight.y_m, strict=True)
    ]
    np.testing.assert_allclose(
        state["separation_m"], expected, atol=1e-6
    )  # write_flight computes it as the flight loop does


def test_non_finite_values_are_written_as_null(tmp_path, scenario):
    path = tmp_path / "f.mcap"
    with FlightLogWriter(path) as log:
        log.write_scenario(scenario.to_dict())
        log.write_state(0.0, *scenario.mission.start, math.nan, math.inf, 30, 0, 0, 0, 0.5, 1, 0)
        log.write_link(0.0, None, math.nan, None, None, 0.0, 0.0, 0.0)
    raw = path.read_bytes()
    assert b"NaN" not in raw and b"Infinity" not in raw
    state = read_log(path).state
    assert math.isnan(state["alt_m"].iloc[0]) and math.isnan(state["airspeed_mps"].iloc[0])


def test_map_layers_has_every_kind_in_lonlat(scenario, flight):
    data = scenario.to_dict()
    # a zone 150 m beside the line's middle vertex, on the side away from the route
    x, y = np.asarray(scenario.infrastructure.line.coords)[2]
    lon, lat = local_to_lonlat(
        [x - 50, x + 50, x + 50, x - 50], [y + 100, y + 100, y + 200, y + 200], scenario.origin
    )
    data["no_fly"] = [{"name": "substation", "polygon": np.column_stack([lon, lat]).tolist()}]
    with_zone = parse_scenario(data)
    fc = map_layers(with_zone, flight.route_m)
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert set(kinds) == {k.value for k in LayerKind}
    assert kinds.count(LayerKind.ROUTE.value) == 1 and kinds.count(LayerKind.NO_FLY.value) == 1
    assert kinds.count(LayerKind.COVERAGE_HOLE.value) >= 1  # powerline has a 4 km hole
    lon0, lat0 = scenario.origin
    for feature in fc["features"]:
        coords = np.asarray(_all_coords(feature["geometry"]))
        assert np.all(np.abs(coords[:, 0] - lon0) < 1.0)
        assert np.all(np.abs(coords[:, 1] - lat0) < 1.0)
    route = next(f for f in fc["features"] if f["properties"]["kind"] == "route")
    assert len(route["geometry"]["coordinates"]) == len(flight.route_m)
    assert {c[2] for c in route["geometry"]["coordinates"]} == {scenario.mission.altitude_m}


def test_map_layers_without_a_route_has_no_route_feature(scenario):
    fc = map_layers(scenario, np.empty((0, 2)))
    assert "route" not in {f["properties"]["kind"] for f in fc["features"]}


def _all_coords(geom):
    c = geom["coordinates"]
    while isinstance(c[0][0], list | tuple):
        c = [p for part in c for p in part]
    return [p[:2] for p in c]


def test_an_exception_leaves_a_complete_log_that_says_why(tmp_path, scenario):
    path = tmp_path / "f.mcap"
    with pytest.raises(RuntimeError, match="boom"), FlightLogWriter(path) as log:
        log.write_scenario(scenario.to_dict())
        for i in range(50):
            log.write_state(i / 10, *scenario.mission.start, 150, 30, 30, 0, 0, 90, 0.5, 1, 0)
            log.write_link(i / 10, None, None, None, None, 0.0, 0.0, 0.0)
        raise RuntimeError("boom")
    flight = read_log(path)
    assert not flight.truncated
    assert len(flight.state) == 50
    last = flight.events.iloc[-1]
    assert last["level"] == EventLevel.ERROR and "RuntimeError: boom" in last["message"]
    assert last["t_s"] == pytest.approx(4.9)
    assert not list(tmp_path.glob("f.mcap.*.tmp"))


CHILD = textwrap.dedent(
    """
    import sys, time
    from logs import FlightLogWriter
    from scenarios import load_scenario, resolve_scenario

    scenario = load_scenario(resolve_scenario("powerline"))
    x, y = scenario.mission.start
    with FlightLogWriter(sys.argv[1]) as log:
        log.write_scenario(scenario.to_dict())
        i = 0
        while True:  # a flight loop that only a signal ends
            t = i / 10
            log.write_state(t, x + i, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0)
            log.write_link(t, None, None, None, None, 0.0, 0.0, 0.0)
            if i == 300:
                print("ready", flush=True)
            i += 1
            if i > 300:
                time.sleep(0.001)
    """
)


@pytest.fixture
def spawn():
    """spawn(path) -> a writer child that has written 30 s of flight; every child is killed at
    teardown, so a test that fails or times out leaves no process behind."""
    children: list[subprocess.Popen] = []

    def start(path: Path) -> subprocess.Popen:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )
        children.append(proc)
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "ready", proc.stderr.read() if proc.stderr else ""
        return proc

    yield start
    for proc in children:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


@pytest.mark.slow
def test_sigint_leaves_a_complete_log(tmp_path, spawn):
    path = tmp_path / "f.mcap"
    proc = spawn(path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert "KeyboardInterrupt" in err  # the interrupt still reaches the caller
    flight = read_log(path)
    assert not flight.truncated
    assert len(flight.state) >= 301
    np.testing.assert_array_equal(np.diff(flight.state["x_m"]), 1.0)  # nothing lost or reordered
    assert "KeyboardInterrupt" in flight.events.iloc[-1]["message"]
    assert not list(tmp_path.glob("f.mcap.*.tmp"))


@pytest.mark.slow
def test_sigkill_leaves_a_readable_truncated_tmp(tmp_path, spawn):
    path = tmp_path / "f.mcap"
    proc = spawn(path)
    proc.kill()
    proc.communicate(timeout=60)
    assert not path.exists()
    (tmp,) = tmp_path.glob("f.mcap.*.tmp")  # PATH.PID.tmp: unique per process
    flight = read_log(tmp)
    assert flight.truncated
    # chunks close every 5 s of sim time: at least 25 of the 30 s before the kill survive
    assert len(flight.state) >= 250
    assert check_log(flight).truncated


def _cut(src: Path, dst: Path, n_bytes: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n_bytes])
    return dst


def test_a_cut_log_reads_up_to_the_cut(tmp_path, scenario, flight):
    full = tmp_path / "f.mcap"
    write_flight(full, scenario, flight)
    size = full.stat().st_size
    counts = []
    for frac in (0.3, 0.6, 0.9, 0.999):
        log = read_log(_cut(full, tmp_path / "cut.mcap", int(size * frac)))
        assert log.truncated
        counts.append(len(log.state))
        np.testing.assert_array_equal(log.state["t_s"], flight.t_s[: len(log.state)])
    assert counts == sorted(counts) and counts[-1] > 0


def test_a_log_cut_before_its_scenario_is_an_error(tmp_path, scenario, flight):
    full = tmp_path / "f.mcap"
    write_flight(full, scenario, flight)
    with pytest.raises(LogError, match="no /scenario"):
        read_log(_cut(full, tmp_path / "cut.mcap", 40))


@pytest.mark.parametrize(
    "content",
    [b"", b"hello, not a log\n", os.urandom(4096), b"\x89MCAP0\r\n" + os.urandom(4096)],
    ids=["empty", "text", "random", "magic-then-garbage"],
)
def test_garbage_is_a_log_error(tmp_path, content):
    path = tmp_path / "g.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError, match=str(path)):
        read_log(path)


def test_missing_file_is_a_log_error(tmp_path):
    with pytest.raises(LogError, match="not found"):
        read_log(tmp_path / "none.mcap")


def test_the_writer_refuses_a_bad_scenario(tmp_path, scenario):
    data = scenario.to_dict()
    data["infrastructure"]["row_m"] = 1e6  # beyond dof_m: the corridor is empty
    with pytest.raises(LogError, match="row_m"), FlightLogWriter(tmp_path / "f.mcap") as log:
        log.write_scenario(data)


def test_negative_time_is_refused(tmp_path, scenario):
    with pytest.raises(LogError, match=">= 0"), FlightLogWriter(tmp_path / "f.mcap") as log:
        log.write_event(-1.0, EventLevel.INFO, "before the start")


FOXGLOVE_FIELDS = {
    "foxglove.LocationFix": {
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    },
    "foxglove.GeoJSON": {"geojson"},
    "foxglove.Log": {"timestamp", "level", "message", "name", "file", "line"},
}


def test_channels_use_foxglove_schemas_and_json(tmp_path, scenario, flight):
    from mcap.reader import make_reader

    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    by_topic = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
    assert set(by_topic) == {
        "/scenario",
        "/route",
        "/aircraft/fix",
        "/aircraft/state",
        "/link",
        "/events",
    }
    for topic, (channel, schema) in by_topic.items():
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
        doc = json.loads(schema.data)
        assert doc["title"] == schema.name
        if schema.name in FOXGLOVE_FIELDS:
            assert set(doc["properties"]) == FOXGLOVE_FIELDS[schema.name]
    assert by_topic["/aircraft/fix"][1].name == "foxglove.LocationFix"
    assert by_topic["/route"][1].name == "foxglove.GeoJSON"
    assert by_topic["/events"][1].name == "foxglove.Log"
    state_doc = json.loads(by_topic["/aircraft/state"][1].data)
    assert set(state_doc["properties"]) >= set(schemas.STATE_FIELDS)
    link_doc = json.loads(by_topic["/link"][1].data)
    assert set(link_doc["properties"]) == set(schemas.LINK_FIELDS)


def test_the_foxglove_layout_plots_fields_the_log_has(tmp_path, scenario, flight):
    layout = json.loads(foxglove_layout_path().read_text(encoding="utf-8"))
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight)
    log = read_log(path)
    plotted = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert len(plotted) >= 5
    for value in plotted:
        topic, _, field = value.rpartition(".")
        assert field in log.frame(topic).columns, value
        assert log.frame(topic)[field].notna().all(), value  # separation_m is filled in
    maps = [cfg for key, cfg in layout["configById"].items() if key.startswith("map!")]
    assert maps and maps[0]["followTopic"] == "/aircraft/fix"
    panels = set(re.findall(r'"([A-Za-z0-9]+![A-Za-z0-9]+)"', json.dumps(layout["layout"])))
    assert panels == set(layout["configById"])  # every panel placed, none missing


def test_ctrl_c_inside_a_write_waits_for_the_record_to_be_whole(tmp_path, scenario):
    writer = FlightLogWriter(tmp_path / "f.mcap").open()
    writer.write_scenario(scenario.to_dict())
    writer.write_state(0.0, *scenario.mission.start, 150, 30, 30, 0, 0, 90, 0.5, 1, 0)
    writer.write_link(0.0, None, None, None, None, 0.0, 0.0, 0.0)
    guard = writer._guard  # what _add does around mcap's add_message
    guard.hold()
    os.kill(os.getpid(), signal.SIGINT)
    total = sum(range(1000))  # bytecodes run: the handler has had its chance to fire
    with pytest.raises(KeyboardInterrupt):
        guard.done()
    assert total == 499500
    writer.close()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored
    assert not read_log(tmp_path / "f.mcap").truncated


@pytest.fixture(scope="module")
def small_log_bytes(tmp_path_factory, scenario):
    path = tmp_path_factory.mktemp("small") / "f.mcap"
    flight = synthetic_flight(scenario, duration_s=12.0)
    write_flight(path, scenario, flight)
    return path.read_bytes(), flight.t_s


@given(cut=st.integers(min_value=0, max_value=10**9))
@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_cut_reads_a_prefix_or_is_a_log_error(tmp_path, small_log_bytes, cut):
    data, t_s = small_log_bytes
    cut %= len(data) + 1
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    try:
        log = read_log(path)
    except LogError:
        return
    assert log.truncated == (cut < len(data))
    np.testing.assert_array_equal(log.state["t_s"], t_s[: len(log.state)])


@example(where=81, byte=128)  # once an OverflowError from inside mcap
@given(where=st.integers(min_value=0, max_value=10**9), byte=st.integers(0, 255))
@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_a_corrupted_byte_never_raises_anything_but_a_log_error(
    tmp_path, small_log_bytes, where, byte
):
    data, _ = small_log_bytes
    where %= len(data)
    path = tmp_path / "bad.mcap"
    path.write_bytes(data[:where] + bytes([byte]) + data[where + 1 :])
    try:
        log = read_log(path)
    except LogError:
        return
    check_log(log)  # whatever was readable checks


finite_or_null = st.none() | st.integers(-(10**6), 10**6) | st.floats(-1e6, 1e6)


@given(
    st.lists(
        st.fixed_dictionaries(
            {f: finite_or_null for f in schemas.STATE_FIELDS if f != "t_s"}
            | {"t_s": st.integers(0, 10**4) | st.floats(0, 1e4)}
        ),
        min_size=1,
        max_size=30,
    )
)
@settings(deadline=None)
def test_the_fast_decoding_reads_what_the_json_one_reads(bodies):
    from logs import fastdecode
    from logs.frames import typed_frame

    payloads = [json.dumps(b).encode() for b in bodies]
    times = list(range(len(bodies)))
    columns = fastdecode.columns(schemas.STATE.name, payloads)
    assert columns is not None
    fast = typed_frame(schemas.STATE.name, times, columns)
    slow = typed_frame(schemas.STATE.name, times, [json.loads(p) for p in payloads], check="t")
    fast = fast.drop(columns=["separation_m"])
    assert sorted(fast.columns) == sorted(slow.columns)
    for name in fast.columns:
        assert fast[name].equals(slow[name]), name


def test_what_the_fast_decoding_refuses_is_left_to_the_json_one():
    from logs import fastdecode

    good = {f: 1 for f in schemas.LINK_FIELDS} | {"station": None}
    for bad in ({**good, "rate_mbps": None}, {**good, "snr_db": True}, {**good, "t_s": "1"}):
        assert fastdecode.columns(schemas.LINK.name, [json.dumps(bad).encode()]) is None
    assert fastdecode.columns(schemas.LINK.name, [b'{"t_s": NaN}']) is None
    assert fastdecode.columns(schemas.LINK.name, [json.dumps(good).encode()]) is not None


FIX_FIELDS = ("latitude", "longitude", "altitude")
any_value = (
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=2)
)


a_number = st.integers(-(10**30), 10**30) | st.floats(allow_nan=False, allow_infinity=False)
a_fix = st.fixed_dictionaries(dict.fromkeys(FIX_FIELDS, a_number), optional={"x": any_value})


@given(
    st.lists(a_fix, max_size=12)
    | st.lists(a_fix | st.dictionaries(st.sampled_from([*FIX_FIELDS, "x"]), any_value))
)
@settings(deadline=None)
def test_a_foreign_logs_json_decodes_fast_as_json_itself_does(bodies):
    """A foreign log's positions (and attitude, airspeed) decoded by msgspec: the numbers
    ``json`` gives, or None (the message-by-message path then) where one is not a number."""
    from logs import fastdecode

    payloads = [json.dumps(b).encode() for b in bodies]
    decoded = [json.loads(p) for p in payloads]

    def number(v) -> bool:
        return type(v) in (int, float)

    fast = fastdecode.positions(payloads)
    if all(number(m.get(f)) for m in decoded for f in FIX_FIELDS):
        assert fast is not None
        assert fast.tolist() == [[float(m[f]) for f in FIX_FIELDS] for m in decoded]
    else:
        assert fast is None
    columns = fastdecode.numbers(payloads, FIX_FIELDS)
    if all(m.get(f) is None or number(m[f]) for m in decoded for f in FIX_FIELDS):
        assert columns is not None
        for f in FIX_FIELDS:
            want = [np.nan if m.get(f) is None else float(m[f]) for m in decoded]
            np.testing.assert_array_equal(columns[f], want)
    else:
        assert columns is None


def test_the_frames_of_the_columns_are_those_of_the_json_path(tmp_path, scenario, flight):
    """``FlightLog.frames`` is made from the numpy columns the checks read; every column of it
    is what decoding each message with ``json`` and typing it as SPEC.md says gives (the
    reader's JSON path, which pandas users had before the columns)."""
    import pandas as pd
    from mcap.reader import make_reader

    from logs.frames import typed_frame

    path = tmp_path / "flight.mcap"
    write_flight(path, scenario, flight)
    log = read_log(path)
    bodies: dict[str, list[tuple[int, dict]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            bodies.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data))
            )
    compared = 0
    for topic, frame in log.frames.items():
        msgs = sorted(bodies[topic], key=lambda m: m[0])
        t_s = np.array([m[0] for m in msgs], dtype=np.uint64) / 1e9
        slow = typed_frame(topic, t_s, [m[1] for m in msgs], check=str(path))
        assert len(frame) == len(slow) > 1, topic
        for name in frame.columns:
            pd.testing.assert_series_equal(frame[name], slow[name], check_names=False)
            compared += 1
    assert set(log.frames) == {"/aircraft/fix", "/aircraft/state", "/link", "/events"}
    again = pickle.loads(pickle.dumps(log))  # a log crosses processes as it did with frames
    assert again.table("/link")["station"].tolist() == log.table("/link")["station"].tolist()
    assert compared >= 3 + 13 + 8 + 4  # fix, state (with separation_m), link, events


def test_events_that_are_not_plain_take_the_pandas_path_and_read_alike():
    """fitl's own /events (int level, string texts) become columns without pandas; a foreign
    writer's float or string level, or a null text, goes through pandas' coercion, and both
    give the checks the same columns."""
    from logs.reader import _json_columns, _plain_events

    t = np.array([1.0, 2.0, 3.0])
    plain = [{"level": 5, "message": "engine out"}, {"level": 2, "name": "x"}, {}]
    foreign = [{"level": 5.0, "message": "engine out"}, {"level": "2", "name": "x"},
               {"message": None}]  # fmt: skip
    assert _plain_events(t, plain) is not None
    assert _plain_events(t, foreign) is None  # the fallback fires
    a, b = (_json_columns("log", "/events", t, bodies) for bodies in (plain, foreign))
    assert a["level"].tolist() == b["level"].tolist() == [5, 2, 0]
    assert a["message"].tolist() == b["message"].tolist() == ["engine out", "", ""]
    assert a["name"].tolist() == b["name"].tolist() == ["", "x", ""]
    assert a["t_s"].tolist() == b["t_s"].tolist() == t.tolist()
