"""The live view's relay: the SDK's server reached under both subprotocol names, the bytes
after the handshake untouched, and nothing left running once it stops."""

from __future__ import annotations

import json
import socket
import threading

import foxglove
import pytest
from foxglove import Context
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from flightsim.live_relay import SubprotocolRelay, answer_for_client, request_for_sdk

REQUEST = (
    b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n"
    b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
)


@pytest.fixture
def relay():
    server = foxglove.start_server(host="127.0.0.1", port=0, context=Context())
    relay = SubprotocolRelay("127.0.0.1", 0, server.port)
    yield relay
    relay.stop()
    server.stop()


def test_a_request_for_the_published_name_asks_the_sdk_for_its_own():
    head, renamed = request_for_sdk(REQUEST)
    assert renamed
    assert b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n" in head
    assert b"websocket.v1" not in head
    assert head.startswith(b"GET / HTTP/1.1\r\nHost: x\r\n") and head.endswith(b"\r\n\r\n")
    answer = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n" in answer_for_client(answer)


@pytest.mark.parametrize(
    "offered",
    [b"foxglove.sdk.v1", b"foxglove.sdk.v1, foxglove.websocket.v1", b"other.v2"],
)
def test_a_request_the_sdk_takes_or_refuses_itself_passes_untouched(offered):
    head = REQUEST.replace(b"foxglove.websocket.v1", offered)
    assert request_for_sdk(head) == (head, False)


@pytest.mark.parametrize(
    ("offered", "agreed"),
    [
        (["foxglove.websocket.v1"], "foxglove.websocket.v1"),
        (["foxglove.sdk.v1"], "foxglove.sdk.v1"),
        (["foxglove.websocket.v1", "foxglove.sdk.v1"], "foxglove.sdk.v1"),
    ],
)
def test_either_name_gets_the_server_info(relay, offered, agreed):
    with connect(f"ws://127.0.0.1:{relay.port}", subprotocols=offered) as ws:
        assert ws.subprotocol == agreed
        assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"


def test_a_client_offering_neither_name_is_refused_by_the_server(relay):
    with (
        pytest.raises(InvalidStatus),
        connect(f"ws://127.0.0.1:{relay.port}", subprotocols=["other.v2"]),
    ):
        pass


def test_a_peer_that_is_no_websocket_client_is_dropped(relay):
    with socket.create_connection(("127.0.0.1", relay.port), timeout=10) as sock:
        sock.sendall(b"x" * 70_000)  # no head, past the bound
        assert sock.recv(100) == b""  # closed by the relay
    with connect(f"ws://127.0.0.1:{relay.port}", subprotocols=["foxglove.websocket.v1"]) as ws:
        assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"  # still serving


def test_stopping_closes_every_connection_and_leaves_no_thread():
    server = foxglove.start_server(host="127.0.0.1", port=0, context=Context())
    relay = SubprotocolRelay("127.0.0.1", 0, server.port)
    url = f"ws://127.0.0.1:{relay.port}"
    ws = connect(url, subprotocols=["foxglove.websocket.v1"]).__enter__()  # closed below
    ws.recv(timeout=10)
    assert [t for t in threading.enumerate() if t.name.startswith("fitl-live")]
    relay.stop()
    server.stop()
    with pytest.raises(ConnectionClosed):
        while True:
            ws.recv(timeout=10)
    ws.close()
    assert [t for t in threading.enumerate() if t.name.startswith("fitl-live")] == []
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", relay.port), timeout=2)


def test_a_taken_port_is_an_os_error(relay):
    with pytest.raises(OSError):
        SubprotocolRelay("127.0.0.1", relay.port, relay.port)
