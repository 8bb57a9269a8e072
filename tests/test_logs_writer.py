"""The writer's /aircraft/state: what the caller gives is what is logged, in call order."""

from __future__ import annotations

import errno
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from logs import Compression, FlightLogWriter, read_log
from logs.schemas import LINK_FIELDS, STATE_FIELDS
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
