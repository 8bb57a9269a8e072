"""A Foxglove WebSocket client for the live-view tests: the protocol's JSON ops and binary
message frames, read with the ``websockets`` package (an independent implementation of the
WebSocket side; the server is foxglove-sdk's)."""

from __future__ import annotations

import json
import socket
import struct
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

# the protocol's published name, the one SPEC.md gives (the SDK's own name,
# foxglove.sdk.v1, is tested by tests/test_live_relay.py)
SUBPROTOCOLS = ["foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # binary opcode: subscription id (u32), log time (u64 ns), payload


OPEN: list[LiveClient] = []  # every client made, for close_all


def close_all() -> None:
    """Drop every client's connection (a test's teardown): a client that stopped reading
    keeps its reading thread until its socket goes."""
    while OPEN:
        client = OPEN.pop()
        client.ws.socket.close()
        client.ws.close()


@dataclass
class Received:
    """What a client got: ``server_info``, the advertised ``channels`` by id, and per topic
    the messages as (log_time_ns, payload bytes), in arrival order."""

    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)

    def payloads(self, topic: str) -> list[dict[str, Any]]:
        return [json.loads(data) for _, data in self.messages.get(topic, [])]


class LiveClient:
    """One connection to ``url``; ``receive_buffer_bytes``: a small socket buffer makes a
    client that stops reading push back on the server at once."""

    def __init__(self, url: str, receive_buffer_bytes: int | None = None) -> None:
        host, port = url.removeprefix("ws://").rsplit(":", 1)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if receive_buffer_bytes is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
        sock.settimeout(10)
        sock.connect((host, int(port)))
        max_queue = 1 if receive_buffer_bytes is not None else 16
        # entered by hand: the connection lives across calls (a `with` in the test, per client,
        # would nest four deep)
        self.ws: ClientConnection = connect(
            url, sock=sock, subprotocols=SUBPROTOCOLS, close_timeout=0.5, max_queue=max_queue,
            max_size=None, ping_interval=None,  # no keepalive thread: a test's client is brief
        ).__enter__()  # fmt: skip
        OPEN.append(self)
        self.got = Received()
        self._subscribed: dict[int, str] = {}  # subscription id -> topic

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, bytes):
            if frame[0] == MESSAGE_DATA:
                sub, log_time_ns = struct.unpack_from("<IQ", frame, 1)
                topic = self._subscribed[sub]
                self.got.messages.setdefault(topic, []).append((log_time_ns, frame[13:]))
            return
        op = json.loads(frame)
        if op["op"] == "serverInfo":
            self.got.server_info = op
        elif op["op"] == "advertise":
            for channel in op["channels"]:
                self.got.channels[channel["id"]] = channel

    def read_until_advertised(self, topics: set[str], timeout_s: float = 10.0) -> None:
        while not topics <= {c["topic"] for c in self.got.channels.values()}:
            self._handle(self.ws.recv(timeout=timeout_s))

    def subscribe_all(self) -> None:
        subs = []
        for sub_id, (channel_id, channel) in enumerate(sorted(self.got.channels.items())):
            self._subscribed[sub_id] = channel["topic"]
            subs.append({"id": sub_id, "channelId": channel_id})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def read_for(self, timeout_s: float) -> bool:
        """Read until the server closes the connection (True) or ``timeout_s`` passes with
        nothing to read (False)."""
        try:
            while True:
                self._handle(self.ws.recv(timeout=timeout_s))
        except TimeoutError:
            return False
        except ConnectionClosed:
            return True

    def read_until(self, topic: str, count: int, timeout_s: float = 30.0) -> None:
        while len(self.got.messages.get(topic, [])) < count:
            self._handle(self.ws.recv(timeout=timeout_s))

    def close(self) -> None:
        self.ws.close()
