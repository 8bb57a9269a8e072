"""The live view (flightsim.live, flightsim.pacing, logs.incremental, `fitl fly --live`).

A real Foxglove WebSocket client (tests/foxglove_client.py, on the ``websockets`` package)
against the real foxglove-sdk server; real JSBSim flights through the command line for the
end-to-end tests (a 3 km route, paced fast)."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader

from flightsim.live import LiveAddress, LiveServer
from flightsim.pacing import Pacer, hand_over, paced_batch
from logs import FlightLogWriter, Samples
from logs.columns import Columns
from logs.incremental import RunningCheck, sample_violations
from logs.layers import map_layers
from logs.link_recompute import LinkRecomputed
from logs.plannedroute import PlannedRoute
from logs.synthetic import synthetic_flight
from logs.track import Track
from scenarios import parse_scenario

from .foxglove_client import LiveClient, close_all
from .planner_cases import CONCAVE

LOG_TOPICS = {"/scenario", "/route", "/aircraft/fix", "/aircraft/state", "/link", "/events"}
LIVE_TOPICS = LOG_TOPICS | {"/violations"}
LOG_BATCH = 200  # flightsim.loop's


@pytest.fixture(autouse=True)
def _clients_closed():
    yield
    close_all()


def concave():
    return parse_scenario(tomllib.loads(CONCAVE))


def _mcap(path: Path) -> tuple[dict[str, tuple[str, str, bytes]], dict[str, list[bytes]]]:
    """A log's channels (topic -> encoding, schema name, schema) and messages by topic."""
    channels, messages = {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            channels[channel.topic] = (channel.message_encoding, schema.name, schema.data)
            messages.setdefault(channel.topic, []).append(message.data)
    return channels, messages


def _in_order_within(part: list[bytes], whole: list[bytes]) -> bool:
    """Every item of ``part`` is in ``whole``, in the same order (a subsequence)."""
    rest = iter(whole)
    return bool(part) and all(any(item == w for w in rest) for item in part)


# -- pacing ------------------------------------------------------------------------------------


def _batches(total: int, batch: int) -> list[int]:
    """The batch sizes a flight of ``total`` samples hands over (the last: what fly() writes
    after the loop, the end sample with what is left)."""
    sizes, handed, pending = [], 0, 0
    for _ in range(total - 1):
        pending += 1
        n = hand_over(handed, pending, batch, LOG_BATCH)
        if n:
            sizes.append(n)
            handed, pending = handed + n, pending - n
    return [*sizes, pending + 1]


@given(st.integers(1, 1500), st.integers(2, 250))
def test_a_paced_flight_hands_a_single_sample_over_only_where_an_unpaced_one_does(total, batch):
    unpaced, paced = _batches(total, LOG_BATCH), _batches(total, batch)
    assert sum(paced) == sum(unpaced) == total
    assert unpaced[:-1] == [LOG_BATCH] * (len(unpaced) - 1)  # the rule unpaced is the old one
    assert all(n >= 2 for n in paced[:-1])
    assert (paced[-1] == 1) == (unpaced[-1] == 1)
    if batch < LOG_BATCH:
        assert max(paced[:-1], default=0) <= batch + 1


def test_paced_batches_are_a_fifth_of_a_wall_second():
    assert paced_batch(10.0, 1.0, LOG_BATCH) == 2
    assert paced_batch(10.0, 20.0, LOG_BATCH) == 40
    assert paced_batch(10.0, 1e6, LOG_BATCH) == LOG_BATCH


def test_the_pacer_waits_for_the_wall_clock_to_reach_simulated_time():
    now = [100.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    pacer = Pacer(4.0, clock=lambda: now[0], sleep=sleep)
    pacer.wait_for(2.0)  # due at 100.5
    now[0] += 1.0  # the flight fell behind: no wait
    pacer.wait_for(4.0)
    pacer.wait_for(8.0)  # due at 102
    assert slept == pytest.approx([0.5, 0.5])
    with pytest.raises(ValueError):
        Pacer(0.0)


# -- the address -------------------------------------------------------------------------------


def test_live_addresses_parse_as_host_and_port():
    assert LiveAddress.parse("8765") == LiveAddress("127.0.0.1", 8765)
    assert LiveAddress.parse("0.0.0.0:9000") == LiveAddress("0.0.0.0", 9000)
    assert LiveAddress.parse("[::1]:0").url(4242) == "ws://[::1]:4242"
    for bad in ("", "host", "host:", "70000", "1.2.3.4:-1", "a b:80"):
        with pytest.raises(ValueError):
            LiveAddress.parse(bad)


# -- the running check -------------------------------------------------------------------------


def _samples(scenario, t, x, y, alt, airspeed, roll, dropped) -> Samples:
    n = len(t)
    z = np.zeros(n)
    return Samples(
        t_s=t, lat_deg=z, lon_deg=z, alt_m=alt, x_m=x, y_m=y, airspeed_mps=airspeed,
        groundspeed_mps=airspeed, roll_deg=roll, pitch_deg=z, heading_deg=z, throttle=z,
        waypoint=np.ones(n, dtype=np.int64), crosstrack_m=z, separation_m=np.abs(y),
        station=[None] * n, distance_m=z, pathloss_db=z, snr_db=z, rate_mbps=z, buffer_mb=z,
        dropped_mb=dropped,
    )  # fmt: skip


def _whole(scenario, samples: Samples, wp) -> set[tuple[str, str, float]]:
    """The violations fitl check's functions find over the whole flight: (kind, zone, start)."""
    t = samples.t_s
    track = Track(t, samples.x_m, samples.y_m, samples.alt_m,
                  state=_state(samples))  # fmt: skip
    n = len(t)
    link = LinkRecomputed(np.full(n, np.nan), z := np.zeros(n), z, samples.dropped_mb,
                          np.ones(n, dtype=bool))  # fmt: skip
    route_alt = PlannedRoute(wp[:, :2], wp[:, 2]).altitude_at_m(track.points, 150.0)
    none = Columns(np.empty(0), {"t_s": np.empty(0), "level": np.empty(0, dtype=int),
                                 "message": np.empty(0, dtype=object)})  # fmt: skip
    found = sample_violations(track, link, none, route_alt, scenario)
    return {(v.kind.value, v.detail if v.kind.value == "no_fly" else "", v.t_start_s)
            for v in found}  # fmt: skip


def _state(samples: Samples) -> Columns:
    return Columns(samples.t_s, {"airspeed_mps": samples.airspeed_mps,
                                 "roll_deg": samples.roll_deg,
                                 "pitch_deg": samples.pitch_deg})  # fmt: skip


@given(
    st.lists(st.floats(-60.0, 60.0), min_size=30, max_size=300),
    st.lists(st.integers(1, 40), min_size=1, max_size=50),
    st.integers(0, 2**32 - 1),
)
def test_the_running_check_tells_each_violation_the_whole_log_check_finds(steps, cuts, seed):
    """Over any split of a flight into batches, the violations the running check tells as they
    start are those the checks find over the whole flight, with the same start times."""
    scenario = concave()
    rng = np.random.default_rng(seed)
    n = len(steps)
    t = np.arange(n) * 0.1
    x = np.linspace(100.0, 2900.0, n)
    y = np.clip(175.0 + np.cumsum(steps) * 3.0, -100.0, 450.0)  # across ROW, DOF, the zone
    alt = 150.0 + rng.choice([0.0, 0.0, 0.0, 80.0], n)
    airspeed = np.where(rng.random(n) < 0.05, 5.0, 30.0)
    roll = np.where(rng.random(n) < 0.05, 80.0, 0.0)
    dropped = np.cumsum(np.where(rng.random(n) < 0.1, 1.0, 0.0))
    samples = _samples(scenario, t, x, y, alt, airspeed, roll, dropped)
    wp = np.array([[100.0, 175.0, 150.0], [2900.0, 175.0, 150.0]])
    check = RunningCheck(scenario, wp)
    told, start = [], 0
    for cut in [*cuts, n]:
        stop = min(n, start + cut)
        if stop > start:
            rows = slice(start, stop)
            batch = Samples(**{k: v[rows] for k, v in vars(samples).items()})
            told += check.update(batch)
        start = stop
    key = {(s.violation.kind.value, s.violation.detail if s.violation.kind.value == "no_fly"
            else "", s.violation.t_start_s) for s in told}  # fmt: skip
    assert len(key) == len(told)  # each told once
    assert key == _whole(scenario, samples, wp)


def test_a_violation_is_told_with_where_it_starts_along_the_line():
    scenario = concave()
    n = 50
    t = np.arange(n) * 0.1
    y = np.where((t > 2.0) & (t < 3.0), 350.0, 175.0)  # beyond the 300 m DOF for a second
    x = np.linspace(1000.0, 1100.0, n)
    s = _samples(scenario, t, x, y, np.full(n, 150.0), np.full(n, 30.0), np.zeros(n),
                 np.zeros(n))  # fmt: skip
    (told,) = RunningCheck(scenario, np.array([[0, 175, 150.0], [3000, 175, 150.0]])).update(s)
    assert told.violation.kind.value == "dof"
    assert told.violation.t_start_s == pytest.approx(2.1)
    assert told.message.startswith("DOF exceeded at km 1.0: 350 m from the line")


# -- the server, in this process ----------------------------------------------------------------


@pytest.mark.slow
def test_a_mirrored_log_is_served_and_the_file_is_the_same(tmp_path):
    """The writer's mirror: every message to the server as it is written; late clients get
    the static layers again; one that stops reading holds nothing up; the file is the one
    written without a server."""
    scenario = concave()
    # 1000 samples, 3000 messages in one burst: within the server's queue of 4096 per client
    flight = synthetic_flight(scenario, duration_s=100.0)
    server = LiveServer(LiveAddress(port=0), scenario, np.column_stack(
        [flight.route_m, np.full(len(flight.route_m), 150.0)]))  # fmt: skip
    try:
        early = LiveClient(server.url)
        early.read_until_advertised({"/violations"})
        stuck = LiveClient(server.url, receive_buffer_bytes=4096)
        with FlightLogWriter(tmp_path / "live.mcap").open(mirror=server.mirror) as log:
            early.read_until_advertised(LOG_TOPICS)
            early.subscribe_all()
            stuck.read_until_advertised(LOG_TOPICS)
            stuck.subscribe_all()  # and never reads again
            time.sleep(0.2)  # the subscriptions reach the server
            log.write_scenario(scenario.to_dict())
            log.write_route(map_layers(scenario, flight.route_m))
            late = LiveClient(server.url)
            late.read_until_advertised(LOG_TOPICS)
            late.subscribe_all()
            late.read_until("/route", 1)
            write_flight_samples(log, flight)
            early.read_until("/aircraft/fix", len(flight))
        assert early.got.server_info["op"] == "serverInfo"
        assert {c["topic"] for c in early.got.channels.values()} == LIVE_TOPICS
        late.read_for(0.5)
    finally:
        server.stop()
    assert early.read_for(5.0)  # the server closed the connection
    assert (tmp_path / "live.mcap").read_bytes() == _plain_bytes(tmp_path, scenario, flight)
    channels, messages = _mcap(tmp_path / "live.mcap")
    for c in early.got.channels.values():
        if c["topic"] in channels:
            encoding, schema_name, schema = channels[c["topic"]]
            assert (c["encoding"], c["schemaName"], c["schema"].encode()) == (
                encoding, schema_name, schema)  # fmt: skip
    for topic in ("/aircraft/fix", "/aircraft/state", "/link"):
        assert [d for _, d in early.got.messages[topic]] == messages[topic]
    assert [d for _, d in late.got.messages["/scenario"]] == messages["/scenario"]
    assert [d for _, d in late.got.messages["/route"]][-1:] == messages["/route"]


def write_flight_samples(log: FlightLogWriter, flight) -> None:
    n = len(flight)
    z = np.zeros(n)
    log.write_samples(Samples(
        t_s=flight.t_s, lat_deg=flight.lat_deg, lon_deg=flight.lon_deg, alt_m=flight.alt_m,
        x_m=flight.x_m, y_m=flight.y_m, airspeed_mps=z + 30, groundspeed_mps=z + 30,
        roll_deg=z, pitch_deg=z, heading_deg=flight.heading_deg, throttle=z,
        waypoint=np.ones(n, dtype=np.int64), crosstrack_m=z, separation_m=z,
        station=flight.station, distance_m=flight.distance_m, pathloss_db=flight.pathloss_db,
        snr_db=flight.snr_db, rate_mbps=flight.rate_mbps, buffer_mb=flight.buffer_mb,
        dropped_mb=flight.dropped_mb,
    ))  # fmt: skip


def _plain_bytes(tmp_path: Path, scenario, flight) -> bytes:
    path = tmp_path / "plain2.mcap"
    with FlightLogWriter(path) as log:
        log.write_scenario(scenario.to_dict())
        log.write_route(map_layers(scenario, flight.route_m))
        write_flight_samples(log, flight)
    return path.read_bytes()


def test_a_taken_address_is_a_clear_error():
    scenario = concave()
    wp = np.array([[0, 175, 150.0], [3000, 175, 150.0]])
    first = LiveServer(LiveAddress(port=0), scenario, wp)
    try:
        port = int(first.url.rsplit(":", 1)[1])
        from flightsim.errors import LiveError

        with pytest.raises(LiveError, match=f"--live 127.0.0.1:{port}: cannot serve there"):
            LiveServer(LiveAddress(port=port), scenario, wp)
    finally:
        first.stop()


# -- the command line, real flights ------------------------------------------------------------


def _fitl(*args: str) -> subprocess.Popen[str]:
    """`fitl ARGS` in a session of its own (so that what it leaves behind can be counted)."""
    return subprocess.Popen(
        [sys.executable, "-m", "fitl", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _live_url(proc: subprocess.Popen[str]) -> str:
    assert proc.stderr is not None
    for line in proc.stderr:
        found = re.search(r"live view: (ws://127\.0\.0\.1:\d+)", line)
        if found:
            return found.group(1)
    raise AssertionError(f"no live view announced; exit {proc.wait()}")


def _left_in_session(sid: int) -> list[int]:
    """Processes still in session ``sid``."""
    left = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[3]) == sid:  # after ")": state, ppid, pgrp, session
                left.append(int(entry.name))
    return left


@pytest.mark.slow
def test_fly_live_serves_every_channel_and_logs_what_an_unpaced_flight_logs(tmp_path, clean_flight):
    """A client from the start, a late one, one that stops reading: each gets what it should,
    the flight is not held up, the log is byte for byte the unpaced one, nothing is left."""
    out = tmp_path / "live.mcap"
    proc = _fitl("fly", str(clean_flight / "scenario.toml"), "--route",
                 str(clean_flight / "route.geojson"), "-o", str(out), "--live", "0",
                 "--realtime", "25")  # fmt: skip
    url = _live_url(proc)
    stuck = LiveClient(url, receive_buffer_bytes=4096)
    stuck.read_until_advertised(LOG_TOPICS)
    stuck.subscribe_all()  # and never reads again
    first = LiveClient(url)
    first.read_until_advertised(LIVE_TOPICS)
    first.subscribe_all()
    first.read_until("/aircraft/fix", 100)
    dropped = LiveClient(url)  # goes away without a word
    dropped.read_until_advertised(LOG_TOPICS)
    dropped.subscribe_all()
    dropped.ws.socket.close()
    late = LiveClient(url)
    late.read_until_advertised(LIVE_TOPICS)
    late.subscribe_all()
    assert first.read_for(60.0)  # until the server closes it: the flight is over
    assert late.read_for(10.0)
    assert proc.wait(timeout=60) == 0, proc.stderr.read()  # type: ignore[union-attr]
    assert _left_in_session(proc.pid) == []
    reference = clean_flight / "flight.mcap"
    assert out.read_bytes() == reference.read_bytes()
    channels, messages = _mcap(reference)
    advertised = {c["topic"]: c for c in first.got.channels.values()}
    assert set(advertised) == LIVE_TOPICS
    for topic, (encoding, schema_name, schema) in channels.items():
        c = advertised[topic]
        assert (c["encoding"], c["schemaName"], c["schema"].encode()) == (
            encoding, schema_name, schema)  # fmt: skip
    for client in (first, late):
        assert [d for _, d in client.got.messages["/scenario"]][-1:] == messages["/scenario"]
        assert [d for _, d in client.got.messages["/route"]][-1:] == messages["/route"]
        for topic in ("/aircraft/fix", "/aircraft/state", "/link"):
            got = [d for _, d in client.got.messages[topic]]
            # the log's messages from where it joined, in order, up to the last; a client the
            # machine's load holds back past the server's queue loses the oldest it queued
            assert _in_order_within(got, messages[topic])
            assert got[-1] == messages[topic][-1]
    assert len(late.got.messages["/aircraft/state"]) < len(first.got.messages["/aircraft/state"])
    assert first.got.messages["/events"][-1][1] == messages["/events"][-1]  # the end of flight


SWING = """{"type": "FeatureCollection", "features": [{"type": "Feature",
 "properties": {"kind": "route"}, "geometry": {"type": "LineString", "coordinates": [
 [10.002, 49.9985, 150.0], [10.012, 49.9985, 150.0], [10.02, 49.9955, 150.0],
 [10.03, 49.9955, 150.0], [10.038, 49.9985, 150.0], [10.048, 49.9985, 150.0]]}}]}"""


@pytest.mark.slow
def test_a_violation_is_published_live_when_it_starts(tmp_path, clean_flight):
    """A route that swings 500 m from the line, past the 300 m DOF: the watcher is told on
    /violations and /events, at the start fitl check finds on the log afterwards."""
    route = tmp_path / "swing.geojson"
    route.write_text(SWING, encoding="utf-8")
    out = tmp_path / "swing.mcap"
    proc = _fitl("fly", str(clean_flight / "scenario.toml"), "--route", str(route),
                 "-o", str(out), "--live", "127.0.0.1:0", "--realtime", "25")  # fmt: skip
    client = LiveClient(_live_url(proc))
    client.read_until_advertised(LIVE_TOPICS)
    client.subscribe_all()
    assert client.read_for(60.0)
    assert proc.wait(timeout=60) == 0
    (told,) = client.got.payloads("/violations")
    check = subprocess.run([sys.executable, "-m", "fitl", "check", str(out), "--json"],
                           capture_output=True, text=True, check=False)  # fmt: skip
    (found,) = json.loads(check.stdout)["violations"]
    assert told["kind"] == found["kind"] == "dof"
    assert told["t_start_s"] == found["t_start_s"]
    assert told["t_end_s"] < found["t_end_s"]  # told as it started, not at its end
    assert math.isclose(told["chainage_m"], found["chainage_from_m"], abs_tol=50.0)
    logged = [e["message"] for e in client.got.payloads("/events")]
    assert any(m.startswith("DOF exceeded at km ") for m in logged)
    _, messages = _mcap(out)
    assert not any(b"DOF exceeded" in m for m in messages["/events"])  # watchers' only


@pytest.mark.slow
def test_ctrl_c_ends_a_live_flight_and_its_server_cleanly(tmp_path, clean_flight):
    out = tmp_path / "stopped.mcap"
    proc = _fitl("fly", str(clean_flight / "scenario.toml"), "--route",
                 str(clean_flight / "route.geojson"), "-o", str(out), "--live", "0")  # fmt: skip
    client = LiveClient(_live_url(proc))
    client.read_until_advertised(LOG_TOPICS)
    client.subscribe_all()
    client.read_until("/aircraft/fix", 10)  # realtime: 10 s of flight take 10 s
    os.kill(proc.pid, signal.SIGINT)
    assert client.read_for(10.0)  # the server went with the flight
    assert proc.wait(timeout=30) == 130
    assert "interrupted" in proc.stderr.read()  # type: ignore[union-attr]
    assert _left_in_session(proc.pid) == []
    _, messages = _mcap(out)  # finalized under its own name
    assert b"log closed early by KeyboardInterrupt" in messages["/events"][-1]
    assert not list(tmp_path.glob("*.tmp"))


IN_PROCESS = """
import os, sys, threading
import numpy as np
from flightsim.live import LiveAddress, LiveServer, runtime_here
from flightsim.loop import fly
from routes.files import read_route
from scenarios import load_scenario
from tests.foxglove_client import LiveClient

base = sys.argv[1]
scenario = load_scenario(base + "/scenario.toml")
waypoints = read_route(base + "/route.geojson", scenario)


def threads():
    return len(os.listdir("/proc/self/task"))


def watched_flight(out):
    got, readers = [], []

    def watch(url):
        def read():
            client = LiveClient(url)
            client.read_until_advertised({"/aircraft/state"})
            client.subscribe_all()
            client.read_for(30.0)
            got.append(len(client.got.messages.get("/aircraft/state", [])))
            client.close()

        readers.append(threading.Thread(target=read))
        readers[-1].start()

    fly(scenario, waypoints, out, live=LiveAddress(port=0), on_live=watch,
        realtime_factor=25.0, log_in_child=False)
    for reader in readers:
        reader.join(timeout=30)
    return got[0] if got else 0


before = threads()
first = watched_flight(base + "/out1.mcap")
print("first", first, before, threads(), runtime_here())
LiveServer(LiveAddress(port=0), scenario, np.asarray(waypoints)).stop()  # the runtime: here
second = watched_flight(base + "/out2.mcap")
print("second", second, runtime_here())
"""


@pytest.mark.slow
def test_a_live_flight_leaves_no_thread_in_the_flying_process(tmp_path, clean_flight):
    """fly(live=...) in a fresh process, even where the log would be written there: the server
    (and the SDK's threads, which outlive a server) live in the log writer's forked child. Where
    the SDK's runtime already runs (a server was started there), the flight is served there,
    as a child forked from it could not."""
    base = tmp_path / "base"
    base.mkdir()
    for name in ("scenario.toml", "route.geojson"):
        (base / name).write_bytes((clean_flight / name).read_bytes())
    run = subprocess.run([sys.executable, "-c", IN_PROCESS, str(base)], capture_output=True,
                         text=True, timeout=120, check=False)  # fmt: skip
    assert run.returncode == 0, run.stderr
    first, second = (line.split() for line in run.stdout.splitlines()[-2:])
    assert first[0] == "first" and int(first[1]) > 100
    assert first[3] == "1"  # the main thread alone after the flight
    assert first[4] == "False"  # nor the SDK's runtime
    assert second[0] == "second" and int(second[1]) > 100 and second[2] == "True"
    reference = (clean_flight / "flight.mcap").read_bytes()
    assert (base / "out1.mcap").read_bytes() == (base / "out2.mcap").read_bytes() == reference


@pytest.mark.slow
def test_a_taken_port_refuses_the_flight_with_nothing_written(tmp_path, clean_flight):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = tmp_path / "busy.mcap"
        proc = _fitl("fly", str(clean_flight / "scenario.toml"), "--route",
                     str(clean_flight / "route.geojson"), "-o", str(out), "--live",
                     str(port))  # fmt: skip
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert f"--live 127.0.0.1:{port}: cannot serve there" in stderr
    assert "Traceback" not in stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (["--live", "abc"], "is not [HOST:]PORT"),
        (["--live", "127.0.0.1:70000"], "port 70000 is not in 0-65535"),
        (["--realtime", "-1"], "expected a factor from 0"),
        (["--realtime", "nan"], "expected a factor from 0"),
    ],
)
def test_bad_live_flags_are_usage_errors(flags, said, capsys):
    from fitl.cli import main

    with pytest.raises(SystemExit) as stopped:  # argparse's exit, refused before anything loads
        main(["fly", "x.toml", "--route", "r.geojson", *flags])
    assert stopped.value.code == 2
    assert said in capsys.readouterr().err
