"""The live view under both names of the Foxglove WebSocket protocol.

Why. foxglove-sdk's server accepts only a client that offers the subprotocol
``foxglove.sdk.v1``. The protocol's published name, the one SPEC.md gives and the one older
Foxglove clients and Lichtblick offer, is ``foxglove.websocket.v1``; the SDK's maintainers
describe the two as one protocol under two names. So the SDK serves on a loopback port of its
own and this relay listens where the user asked: it forwards each connection there, rewrites
the one header of the upgrade handshake that names the subprotocol (the request's, and the
answer's back), and from then on copies the bytes both ways unchanged. A client that offers
``foxglove.sdk.v1`` passes untouched.

Back-pressure is the SDK's: a client that stops reading blocks only its own copy to it, the
SDK's socket to the relay fills, and the SDK drops that client's oldest queued messages; the
flight never waits for a client.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time

SDK_SUBPROTOCOL = b"foxglove.sdk.v1"
PUBLISHED_SUBPROTOCOL = b"foxglove.websocket.v1"
_HEADER = b"sec-websocket-protocol:"
_END_OF_HEAD = b"\r\n\r\n"
MAX_HEAD_BYTES = 64 * 1024  # an upgrade request is a few hundred bytes; past this it is not one
DRAIN_TIMEOUT_S = 1.0  # how long stop() lets open connections copy their last bytes
HANDSHAKE_TIMEOUT_S = 10.0  # a connection that sends no whole request by then is dropped
_CHUNK = 64 * 1024


def _read_head(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """(the HTTP head up to and including its blank line, the bytes read after it), or None
    where the peer closed, stalled or sent no head within MAX_HEAD_BYTES."""
    data = b""
    while _END_OF_HEAD not in data:
        if len(data) > MAX_HEAD_BYTES:
            return None
        try:
            chunk = sock.recv(_CHUNK)
        except OSError:
            return None
        if not chunk:
            return None
        data += chunk
    end = data.index(_END_OF_HEAD) + len(_END_OF_HEAD)
    return data[:end], data[end:]


def _offered(head: bytes) -> list[bytes]:
    """The subprotocols a head names (every Sec-WebSocket-Protocol line, comma-separated)."""
    names = []
    for line in head.split(b"\r\n"):
        if line.lower().startswith(_HEADER):
            names += [n.strip() for n in line[len(_HEADER) :].split(b",")]
    return names


def request_for_sdk(head: bytes) -> tuple[bytes, bool]:
    """The upgrade request ``head`` as the SDK accepts it, and whether it was renamed: a request
    that offers the published name but not the SDK's asks for the SDK's instead."""
    offered = _offered(head)
    if SDK_SUBPROTOCOL in offered or PUBLISHED_SUBPROTOCOL not in offered:
        return head, False
    lines = [ln for ln in head.split(b"\r\n") if not ln.lower().startswith(_HEADER)]
    # the head ends in two empty lines (the blank line): the header goes before them
    lines.insert(len(lines) - 2, b"Sec-WebSocket-Protocol: " + SDK_SUBPROTOCOL)
    return b"\r\n".join(lines), True


def answer_for_client(head: bytes) -> bytes:
    """The SDK's answer to a renamed request, naming the subprotocol the client offered."""
    lines = [
        b"Sec-WebSocket-Protocol: " + PUBLISHED_SUBPROTOCOL
        if ln.lower().startswith(_HEADER)
        else ln
        for ln in head.split(b"\r\n")
    ]
    return b"\r\n".join(lines)


class SubprotocolRelay:
    """Listens at ``host``:``port`` (0: any free port, then :attr:`port`) and relays each
    connection to the SDK's server at 127.0.0.1:``upstream_port``; until :meth:`stop`.
    OSError where the address cannot be bound."""

    def __init__(self, host: str, port: int, upstream_port: int) -> None:
        family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
        self._listener = socket.create_server((host, port), family=family)
        self.port: int = self._listener.getsockname()[1]
        self._upstream_port = upstream_port
        self._lock = threading.Lock()  # guards the two sets below
        self._sockets: set[socket.socket] = set()
        self._threads: set[threading.Thread] = set()
        self._stopping = False
        self._start(self._accept, "fitl-live-accept")

    def _start(self, target, name: str, *args) -> None:
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        with self._lock:
            if self._stopping:
                return
            self._threads.add(thread)
        thread.start()

    def _keep(self, sock: socket.socket) -> bool:
        """Track ``sock`` to close at stop; False (and closed) when stopping already."""
        with self._lock:
            if not self._stopping:
                self._sockets.add(sock)
                return True
        sock.close()
        return False

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:  # the listener closed: stop() was called
                return
            if self._keep(client):
                self._start(self._relay, "fitl-live-relay", client)

    def _relay(self, client: socket.socket) -> None:
        client.settimeout(HANDSHAKE_TIMEOUT_S)
        got = _read_head(client)
        if got is None:
            self._drop(client)
            return
        head, rest = got
        request, renamed = request_for_sdk(head)
        try:
            upstream = socket.create_connection(("127.0.0.1", self._upstream_port))
        except OSError:
            self._drop(client)
            return
        if not self._keep(upstream):
            self._drop(client)
            return
        try:
            upstream.sendall(request + rest)
            upstream.settimeout(HANDSHAKE_TIMEOUT_S)
            answer = _read_head(upstream)
            if answer is None:
                raise OSError("the server sent no answer")
            reply, more = answer
            client.sendall((answer_for_client(reply) if renamed else reply) + more)
        except OSError:
            self._drop(client, upstream)
            return
        client.settimeout(None)
        upstream.settimeout(None)
        self._start(self._copy, "fitl-live-copy", upstream, client)
        self._copy(client, upstream)

    def _copy(self, source: socket.socket, sink: socket.socket) -> None:
        """Bytes from ``source`` to ``sink`` until either closes; then both are closed."""
        try:
            while chunk := source.recv(_CHUNK):
                sink.sendall(chunk)
        except OSError:
            pass
        self._drop(source, sink)

    def _drop(self, *socks: socket.socket) -> None:
        for sock in socks:
            with self._lock:
                self._sockets.discard(sock)
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()

    def stop(self) -> None:
        """Close the listener and every connection, and wait for the relay's threads."""
        with self._lock:
            self._stopping = True
            socks, threads = list(self._sockets), list(self._threads)
        with contextlib.suppress(OSError):  # wakes the blocked accept (close alone may not)
            self._listener.shutdown(socket.SHUT_RDWR)
        self._listener.close()
        me = threading.current_thread()
        # a connection whose server side has closed ends by itself once its last bytes are
        # copied: wait a moment for that, then close what is left
        deadline_s = time.monotonic() + DRAIN_TIMEOUT_S
        for thread in threads:
            if thread is not me:
                thread.join(timeout=max(0.0, deadline_s - time.monotonic()))
        with self._lock:
            socks = list(self._sockets)
        self._drop(*socks)
        for thread in threads:
            if thread is not me:
                thread.join(timeout=5.0)
