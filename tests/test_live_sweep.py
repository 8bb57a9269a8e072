"""The live view of a sweep (flightsim.live_hub, `fitl sweep --live`): one server for every case,
one case shown at a time on the log's own topics, watched with a real WebSocket client."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from fitl.cli import main
from flightsim.errors import LiveError
from flightsim.live import LiveAddress
from flightsim.live_hub import HubLink, LiveHub
from logs.schemas import EVENTS, SCENARIO, STATE
from scenarios import parse_scenario

from .conftest import FLYABLE_TOML
from .foxglove_client import LiveClient, close_all
from .test_live import LIVE_TOPICS, _fitl, _in_order_within, _left_in_session, _live_url, _mcap
from .test_sweep import DOC

WAYPOINTS_M = np.array([[100.0, -150.0, 150.0], [4900.0, -150.0, 150.0]])


@pytest.fixture(autouse=True)
def _clients_closed():
    yield
    close_all()


def _text(message: str) -> bytes:
    return json.dumps({"message": message}).encode()


def _said(client: LiveClient) -> list[str]:
    return [m["message"] for m in client.got.payloads("/events")]


def _wait_for(client: LiveClient, text: str, timeout_s: float = 20.0) -> None:
    """Read until an /events message holding ``text`` has come."""
    deadline = time.monotonic() + timeout_s
    while not any(text in m for m in _said(client)):
        assert time.monotonic() < deadline, (text, _said(client))
        client.read_for(0.05)


def test_the_hub_shows_one_case_at_a_time_and_the_next_when_it_ends():
    """Cases a, b, c feed the hub; a (the first) is shown, then b (the latest started when a
    ends) with its own /scenario; a case's messages reach a watcher only while it is shown, and
    a watcher that comes late gets the shown case's /scenario and which case it is."""
    scenario = parse_scenario(DOC)
    with LiveHub(LiveAddress(port=0), "hub") as hub:
        client = LiveClient(hub.url)
        client.read_until_advertised(LIVE_TOPICS)  # every channel, before any case flies
        client.subscribe_all()
        a = hub.link.for_case("a").serve(scenario, WAYPOINTS_M)
        a.mirror(SCENARIO)(_text("scenario of a"), 0)
        _wait_for(client, "now showing case a (the 1st to start)")
        b = hub.link.for_case("b").serve(scenario, WAYPOINTS_M)
        b.mirror(SCENARIO)(_text("scenario of b"), 0)
        b.mirror(EVENTS)(_text("b, not shown"), 1)
        a.mirror(EVENTS)(_text("a, shown"), 2)
        a.mirror(STATE)(_text("state of a"), 2)
        _wait_for(client, "a, shown")
        a.stop()  # a's flight is over: b is shown
        _wait_for(client, "now showing case b (the 2nd to start)")
        b.mirror(EVENTS)(_text("b, shown"), 3)
        _wait_for(client, "b, shown")
        said = _said(client)
        shown_b = said.index("sweep: now showing case b (the 2nd to start)")
        assert "a, shown" in said[:shown_b]
        assert "b, not shown" not in said[:shown_b]  # nothing of b's before b is shown
        assert client.got.payloads("/scenario")[-1] == {"message": "scenario of b"}
        assert client.got.payloads("/aircraft/state") == [{"message": "state of a"}]
        late = LiveClient(hub.url)
        late.read_until_advertised(LIVE_TOPICS)
        late.subscribe_all()
        late.read_until("/scenario", 1)
        _wait_for(late, "now showing case b")
        assert late.got.payloads("/scenario") == [{"message": "scenario of b"}]
        c = hub.link.for_case("c").serve(scenario, WAYPOINTS_M)
        b.stop()
        _wait_for(client, "now showing case c (the 3rd to start)")
        c.stop()
    assert client.read_for(10.0)  # the hub's end closes every watcher's connection


def test_a_feed_without_its_hub_flies_on_and_sends_nothing(tmp_path):
    feed = HubLink(str(tmp_path / "no-hub"), b"key", "a").serve(parse_scenario(DOC), WAYPOINTS_M)
    feed.mirror(STATE)(b"{}", 0)  # nothing to send to, and no error
    feed.stop()


@pytest.mark.slow
def test_a_taken_address_refuses_the_sweep_with_nothing_written(write_scenario, tmp_path, capsys):
    scenario = write_scenario(FLYABLE_TOML)
    route = tmp_path / "r.geojson"
    assert main(["plan", str(scenario), "-o", str(route)]) == 0
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        capsys.readouterr()
        out = tmp_path / "sweep"
        argv = ["sweep", str(scenario), "--route", str(route), "-o", str(out), "--live", str(port)]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"fitl sweep: --live 127.0.0.1:{port}: cannot serve there")
        assert err.count("\n") == 1 and not out.exists()
    with pytest.raises(LiveError, match="cannot serve there"):
        LiveHub(LiveAddress("no.such.host.invalid", 0), "x")


def _case_logs(folder: Path) -> dict[str, list[bytes]]:
    """Each kept case's /aircraft/state messages, by case."""
    return {d.name: _mcap(d / "flight.mcap")[1]["/aircraft/state"] for d in folder.iterdir()}


@pytest.mark.slow
def test_fitl_sweep_live_serves_each_case_flown_and_the_logs_are_a_plain_sweeps(tmp_path):
    """`fitl sweep --live 0` with two workers: the watcher sees runs of cases, each in order
    from its own log, one case after another (never back to one), with a note naming it; the
    sweep's logs and rows are those of the same sweep unpaced and unwatched; nothing is left."""
    scenario = tmp_path / "s.toml"
    scenario.write_text(FLYABLE_TOML, encoding="utf-8")
    route = tmp_path / "r.geojson"
    assert main(["plan", str(scenario), "-o", str(route)]) == 0
    sweep = ["sweep", str(scenario), "--route", str(route), "--wind", "3,6@0,90", "--keep-all"]
    proc = _fitl(*sweep, "--workers", "2", "-o", str(tmp_path / "live"), "--live", "0",
                 "--realtime", "40")  # fmt: skip
    client = LiveClient(_live_url(proc))
    client.read_until_advertised(LIVE_TOPICS)
    client.subscribe_all()
    assert client.read_for(120.0)  # until the sweep ends and its hub closes the connection
    assert proc.wait(timeout=60) == 0, proc.stderr.read()  # type: ignore[union-attr]
    assert _left_in_session(proc.pid) == []
    assert main([*sweep, "-o", str(tmp_path / "plain")]) == 0
    logs = _case_logs(tmp_path / "live" / "cases")
    assert logs == _case_logs(tmp_path / "plain" / "cases") and len(logs) == 4
    notes = [m for m in _said(client) if m.startswith("sweep: now showing case ")]
    shown = [m.removeprefix("sweep: now showing case ").split(" (")[0] for m in notes]
    assert len(shown) >= 2 and len(set(shown)) == len(shown) and set(shown) <= set(logs)
    # the served states, split into runs of one case each: in the order the notes name them,
    # never back to a case
    case_of = {data: case for case, states in logs.items() for data in states}
    assert len(case_of) == sum(map(len, logs.values()))  # no state is two cases' (no calm)
    runs: list[tuple[str, list[bytes]]] = []
    for _, data in client.got.messages["/aircraft/state"]:
        case = case_of[data]  # every state served is one a case logged
        if not runs or runs[-1][0] != case:
            runs.append((case, []))
        runs[-1][1].append(data)
    # (a case shown as it ends, beside another of the same length, may send no more states)
    names = [case for case, _ in runs]
    assert len(names) >= 2 and len(set(names)) == len(names)
    assert _in_order_within(names, shown)  # type: ignore[arg-type]
    for case, states in runs:
        assert _in_order_within(states, logs[case])
    rows = {
        name: json.loads((tmp_path / name / "summary.json").read_text())["worst"]
        for name in ("live", "plain")
    }
    assert rows["live"] == rows["plain"]
