"""The writer's /aircraft/state: what the caller gives is what is logged, in call order."""

from __future__ import annotations

import dataclasses
import errno
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from logs import Compression, FlightLogWriter, LogError, read_log
from logs import writer as writer_module
from logs.schemas import LINK_FIELDS, STATE_FIELDS, EventLevel
from logs.writer import Samples
from scenarios import load_scenario, resolve_scenario


def test_state_separation_is_the_callers_and_written_at_once(tmp_path) -> None:
    scenario = load_scenario(resolve_scenario(None))
    x, y = scenario.mission.start
    path = tmp_path / "w.mcap"
    with FlightLogWriter(path) as log:
        log.write_scenario(scenario.to_dict())
        log.write_state(0.0, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0, separation_m=123.25)
        log.write_link(0.0, None, None, None, None, 0.0, 0.0, 0.0)
        log.write_state(0.1, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0)  # none given
        log.write_state(0.2, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0, separation_m=math.nan)
    state = read_log(path).state
    assert state["separation_m"].iloc[0] == 123.25  # as given: the writer computes nothing
    assert state["separation_m"].iloc[1:].isna().all()  # omitted or NaN: null
    with open(path, "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages(log_time_order=False)]
    # no state is held back for later: the file has the messages in the order written
    assert topics == [
        "/scenario",
        "/aircraft/state",
        "/link",
        "/aircraft/state",
        "/aircraft/state",
    ]


_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.sampled_from([0.0, -0.0, 1e16, 1e-7, 123456789.0, 0.1, -1e300]),
)


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    states=st.lists(
        st.tuples(*[_NUMBERS] * 11, st.one_of(st.none(), _NUMBERS)), min_size=1, max_size=20
    ),
    links=st.lists(
        st.tuples(
            st.one_of(st.none(), st.text(max_size=12)),
            *[st.one_of(st.none(), _NUMBERS)] * 3,
            *[_NUMBERS] * 3,
        ),
        min_size=1,
        max_size=20,
    ),
    fixes=st.lists(st.tuples(*[_NUMBERS] * 3), min_size=1, max_size=20),
)
def test_messages_are_what_json_dumps_writes_of_their_fields(
    tmp_path, states: list, links: list, fixes: list
) -> None:
    # the writer formats its 10 Hz messages itself: byte for byte json.dumps's, non-finite
    # numbers as null, whatever the values
    path = tmp_path / "j.mcap"
    expected = []
    with FlightLogWriter(path) as log:
        for i, values in enumerate(states):
            log.write_state(float(i), *values)
            expected.append(
                dict(zip((*STATE_FIELDS, "separation_m"), (float(i), *values), strict=True))
            )
        for i, values in enumerate(links):
            log.write_link(float(i), *values)
            expected.append(dict(zip(LINK_FIELDS, (float(i), *values), strict=True)))
        for i, (lat, lon, alt) in enumerate(fixes):
            log.write_fix(float(i), lat, lon, alt)
            stamp = {"sec": i, "nsec": 0}
            expected.append({"timestamp": stamp, "frame_id": "aircraft", "latitude": lat,
                             "longitude": lon, "altitude": alt,
                             "position_covariance": [0.0] * 9,
                             "position_covariance_type": 0})  # fmt: skip
    with open(path, "rb") as f:
        got = [m.data for _, _, m in make_reader(f).iter_messages(log_time_order=False)]

    def finite(v):
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        return None if isinstance(v, float) and not math.isfinite(v) else v

    assert got == [json.dumps(finite(e), separators=(",", ":")).encode() for e in expected]


def test_a_full_disk_is_the_writers_oserror_and_nothing_on_stderr(tmp_path, capfd, caplog) -> None:
    # /dev/full fails every write with ENOSPC. A chunk ends inside a message's write (small
    # uncompressed chunks, well within the first forced chunk end): the SDK must not meet the
    # error there, where it would log it and go on; the writer raises it, and the final name
    # never appears
    scenario = load_scenario(resolve_scenario(None))
    writer = FlightLogWriter(tmp_path / "f.mcap", compression=Compression.NONE,
                             chunk_size_bytes=4096)  # fmt: skip
    writer.tmp_path.symlink_to("/dev/full")
    with pytest.raises(OSError) as raised, writer as log:
        log.write_scenario(scenario.to_dict())
        for i in range(1000):
            log.write_link(i * 0.001, None, None, None, None, 0.0, 0.0, 0.0)
    assert raised.value.errno == errno.ENOSPC
    assert not (tmp_path / "f.mcap").exists()
    assert capfd.readouterr().err == ""
    assert [r.getMessage() for r in caplog.records] == []  # the SDK logs through `logging`


# floats where msgspec's text and json's part ways (1e-4, 1e16), the two zeros, non-finite
_EDGE_FLOATS = [1e-4, 9.999999999999999e-05, 1e-5, -3.2e-05, 1e16, 9999999999999998.0, 1e300,
                -0.0, 0.0, 5e-324, math.nan, math.inf, -math.inf, 150.00001, 0.1]  # fmt: skip
_SAMPLE_FLOAT = st.one_of(st.floats(), st.sampled_from(_EDGE_FLOATS))
_STATIONS = st.one_of(
    st.none(), st.text(max_size=8), st.sampled_from(["tower-1", "Tøwer", "a\x7f"])
)


def _samples(rows: list[tuple], stations: list[str | None]) -> Samples:
    cols = np.array([r[:-1] for r in rows], dtype=float).reshape(len(rows), -1)
    names = [f.name for f in dataclasses.fields(Samples)]
    floats = [n for n in names if n not in ("waypoint", "station")]
    columns = dict(zip(floats, cols.T, strict=True))
    columns["t_s"] = np.arange(len(rows)) * 0.1  # log times: increasing, >= 0
    waypoint = np.array([r[-1] for r in rows], dtype=np.int64)
    return Samples(**columns, waypoint=waypoint, station=stations)


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    data=st.lists(
        st.tuples(
            st.tuples(*[_SAMPLE_FLOAT] * 20, st.integers(min_value=0, max_value=10**6)),
            _STATIONS,
        ),
        min_size=1,
        max_size=12,
    ),
    cut=st.integers(min_value=0, max_value=12),
)
def test_write_samples_writes_what_the_per_message_writes_do(tmp_path, data, cut) -> None:
    # the batch path (msgspec, where it writes as json does) against the dict path, message
    # by message, bytes, log times and order; also a batch written in two slices
    samples = _samples([row for row, _ in data], [station for _, station in data])
    batch, single = tmp_path / "batch.mcap", tmp_path / "single.mcap"
    with FlightLogWriter(batch) as log:
        log.write_samples(samples, 0, cut)
        log.write_samples(samples, cut)
    with FlightLogWriter(single) as log:
        for i in range(len(samples)):
            v = {f.name: getattr(samples, f.name)[i] for f in dataclasses.fields(Samples)}
            t = float(v["t_s"])
            log.write_fix(t, float(v["lat_deg"]), float(v["lon_deg"]), float(v["alt_m"]))
            log.write_state(*(float(v[n]) if n != "waypoint" else int(v[n])
                              for n in (*STATE_FIELDS, "separation_m")))  # fmt: skip
            log.write_link(*(v[n] if n == "station" else float(v[n]) for n in LINK_FIELDS))
    assert _messages(batch) == _messages(single)


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(min_value=1, max_value=12),
    before=st.lists(st.integers(min_value=0, max_value=12), max_size=6),
)
def test_events_among_the_samples_are_where_separate_writes_put_them(tmp_path, n, before):
    # write_samples with events, against the samples written in slices with write_event
    # between them; forced chunk ends every few samples, so they are compared too
    samples = _samples([(12.5,) * 20 + (3,)] * n, ["tower-1"] * n)
    samples.t_s[:] = np.arange(n) * 2.5  # FLUSH_EVERY_S = 5: a chunk ends every 2 samples
    before = sorted(min(i, n) for i in before)
    events = [(i, 2.5 * i - 0.5 * (k % 2), EventLevel.INFO, f"e{k}") for k, i in enumerate(before)]
    events = [(i, max(t, 0.0), level, m) for i, t, level, m in events]
    together, apart = tmp_path / "together.mcap", tmp_path / "apart.mcap"
    with FlightLogWriter(together) as log:
        log.write_samples(samples, events=events)
    with FlightLogWriter(apart) as log:
        start = 0
        for i, t_s, level, message in events:
            log.write_samples(samples, start, i)
            log.write_event(t_s, level, message)
            start = i
        log.write_samples(samples, start)
    assert _messages(together) == _messages(apart)
    assert sum(topic == "/events" for topic, *_ in _messages(together)) == len(events)
    assert together.read_bytes() == apart.read_bytes()  # the same chunks too


def test_events_out_of_order_or_outside_the_samples_are_refused(tmp_path) -> None:
    samples = _samples([(12.5,) * 20 + (3,)] * 4, [None] * 4)
    with FlightLogWriter(tmp_path / "r.mcap") as log:
        for events in ([(2, 0.2, EventLevel.INFO, "b"), (1, 0.1, EventLevel.INFO, "a")],
                       [(4, 0.4, EventLevel.INFO, "after the slice")]):  # fmt: skip
            with pytest.raises(LogError, match="events out of order or outside samples"):
                log.write_samples(samples, 0, 3, events=events)


def _messages(path) -> list[tuple[str, int, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.publish_time, m.data)
                for _, c, m in make_reader(f).iter_messages(log_time_order=False)]  # fmt: skip


def test_write_samples_takes_the_dict_path_only_where_msgspec_would_differ(tmp_path) -> None:
    # one row per reason, and a plain one: each message as json.dumps writes it, and the
    # count of rows msgspec wrote (a row not plain would differ: its bytes prove the path)
    rows = [(12.5,) * 20 + (3,)] * 6
    stations: list[str | None] = ["tower-1", "tower-1", "Tøwer", "a\x7f", None, "tower-1"]
    samples = _samples(rows, stations)
    samples.x_m[1] = 3.2e-05  # json: 3.2e-05, msgspec: 0.000032
    samples.pathloss_db[4] = 1e16  # json: 1e+16, msgspec: 1e16
    samples.alt_m[5] = math.nan  # null both ways: plain
    path = tmp_path / "s.mcap"
    with FlightLogWriter(path) as log:
        log.write_samples(samples)
    states = [m for t, _, _, m in _messages(path) if t == "/aircraft/state"]
    links = [m for t, _, _, m in _messages(path) if t == "/link"]
    assert b'"x_m":3.2e-05' in states[1]
    assert b'"pathloss_db":1e+16' in links[4]
    assert b'"station":"T\\u00f8wer"' in links[2]
    assert b'"station":"a\\u007f"' in links[3]  # json escapes DEL, msgspec would not
    assert b'"alt_m":null' in states[5]
    assert json.loads(states[0])["x_m"] == 12.5
    plain = writer_module._plain_rows([samples.x_m, samples.pathloss_db, samples.alt_m])
    assert plain.tolist() == [True, False, True, True, False, True]


def test_a_finished_log_leaves_nothing_in_the_sdks_registry(tmp_path) -> None:
    # foxglove.Channel files each channel, with its schema, in a module-level registry for
    # the life of the process; a sweep worker writing hundreds of logs would keep them all
    import foxglove.channel

    before = len(foxglove.channel._channels_by_id)
    for k in range(3):
        with FlightLogWriter(tmp_path / f"{k}.mcap") as log:
            log.write_event(0.0, EventLevel.INFO, "start")
    assert len(foxglove.channel._channels_by_id) == before


def test_only_a_non_finite_number_makes_a_message_be_encoded_again(monkeypatch):
    from logs import writer

    again = []
    real = writer._finite_or_none
    monkeypatch.setattr(writer, "_finite_or_none", lambda v: again.append(1) or real(v))
    # a string holding "NaN" (a base64 grid of heights has dozens) is text, encoded once
    text = {"grid": "xNaNyInfinity", "x": 1.5}
    assert writer._encode(text) == b'{"grid":"xNaNyInfinity","x":1.5}' and again == []
    assert writer._encode({"a": [1.0, math.nan], "b": {"c": -math.inf}, "s": "NaN"}) == (
        b'{"a":[1.0,null],"b":{"c":null},"s":"NaN"}'
    )
    assert again  # (the sanitizer walked it)
