"""The live view: a flight served over the Foxglove WebSocket protocol while it is flown.

A :class:`LiveServer` is a foxglove-sdk WebSocket server on a :class:`foxglove.Context` of its
own. The log writer hands it every message as it writes it (``FlightLogWriter.open(mirror=)``),
so a watcher gets the log's topics, schemas and encodings, message for message; nothing sent
to the server's context can reach the file, which is the same with or without a watcher.

Besides the log's channels the server has ``/violations`` (``fitl.Violation``), the running
check's violations as they start (:class:`logs.incremental.RunningCheck`), each also told as a
``foxglove.Log`` on ``/events``, where the layout's log panel shows it ("DOF exceeded at km
3.9: ..."): only watchers see those; the log's verdict is ``fitl check``'s.

A late watcher still gets the scenario's layers: the latest ``/scenario`` and ``/route`` and
the violations so far are sent again whenever a client subscribes to them (latched, as ROS
says). A watcher never slows the flight: the SDK queues at most :data:`BACKLOG_MESSAGES`
messages per client and drops the oldest for a client that does not keep up.
"""

from __future__ import annotations

import ipaddress
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import foxglove
import numpy as np
from foxglove import Context
from numpy.typing import NDArray

from logs import EventLevel, Samples
from logs.incremental import Event, RunningCheck, StartedViolation
from logs.schemas import EVENTS, ROUTE, SCENARIO, VIOLATIONS, Topic
from logs.writer import channel_log, encode_message, event_message
from scenarios.model import Scenario

from .errors import LiveError
from .live_relay import SubprotocolRelay

LOOPBACK = "127.0.0.1"
DEFAULT_HOST = LOOPBACK  # this machine only, unless the user names another address
DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
BACKLOG_MESSAGES = 4096  # per client: some 2 minutes of a 10 Hz flight's three sample topics
LATCHED = (SCENARIO.name, ROUTE.name)

_Log = Callable[[bytes, int], None]
SDK_THREAD = "tokio-rt-worker"  # what foxglove-sdk's runtime names its threads (on Linux)


def runtime_here() -> bool:
    """Whether foxglove-sdk's runtime runs in this process (a server was started here): its
    threads outlive every server, and a forked child gets the runtime's state without them,
    where a server binds its port and never answers. False where threads cannot be listed."""
    tasks = Path("/proc/self/task")
    try:
        return any((t / "comm").read_text().strip() == SDK_THREAD for t in tasks.iterdir())
    except OSError:  # no /proc, or a thread gone while listed: ask again
        return False


@dataclass(frozen=True)
class LiveAddress:
    """Where the live view is served: ``host`` (an IP address or a name of this machine) and
    ``port`` (0: any free one, reported once the server is up)."""

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    starts_server: ClassVar[bool] = True  # the flight serves it (flightsim.live_hub's do not)

    def serve(self, scenario: Scenario, waypoints_m: NDArray[np.float64]) -> LiveServer:
        """The live view of a flight of ``scenario`` along ``waypoints_m``, served here."""
        return LiveServer(self, scenario, waypoints_m)

    def __post_init__(self) -> None:
        if not self.host or any(c.isspace() for c in self.host):
            raise ValueError(f"host {self.host!r} is not an address")
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port {self.port} is not in 0-65535")

    @staticmethod
    def parse(text: str) -> LiveAddress:
        """``[HOST:]PORT`` (``[::1]:8765`` for an IPv6 host); ValueError says what is wrong."""
        host, sep, port_text = text.strip().rpartition(":")
        if host.startswith("[") and host.endswith("]"):
            host = host[1:-1]
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(f"{text!r} is not [HOST:]PORT (PORT: a number)") from None
        return LiveAddress(host if sep else DEFAULT_HOST, port)

    def url(self, port: int | None = None) -> str:
        """The ws:// URL a Foxglove client opens (``port``: the one actually bound)."""
        host = self.host
        try:
            if ipaddress.ip_address(host).version == 6:
                host = f"[{host}]"
        except ValueError:
            pass  # a host name
        return f"ws://{host}:{self.port if port is None else port}"


class Server:
    """A foxglove-sdk WebSocket server on a loopback port, behind the relay that serves the
    user's ``address`` under both of the protocol's subprotocol names (flightsim.live_relay
    says why), named ``name`` to clients; :attr:`url` is where a client connects.
    :class:`LiveError` if it cannot serve there."""

    def __init__(self, address: LiveAddress, name: str, context: Context, listener: Any):
        self._sdk = foxglove.start_server(
            name=name,
            host=LOOPBACK,
            port=0,
            context=context,
            server_listener=listener,
            message_backlog_size=BACKLOG_MESSAGES,
        )
        try:
            self._relay = SubprotocolRelay(address.host, address.port, self._sdk.port)
        except OSError as e:  # a taken port, an address not of this machine, a bad name
            self._sdk.stop()
            where = f"{address.host}:{address.port}"
            raise LiveError(f"--live {where}: cannot serve there: {e.strerror or e}") from None
        self.url = address.url(self._relay.port)

    def stop(self) -> None:
        # the server first: its connections close after what it sent, and the relay then
        # forwards those last bytes before it closes its side (the other order cut them)
        self._sdk.stop()
        self._relay.stop()


def violation_messages(started: Sequence[StartedViolation]) -> list[tuple[Topic, bytes, int]]:
    """What the live view publishes of violations as they start: each on ``/violations`` and
    as a ``foxglove.Log`` on ``/events`` ("DOF exceeded at km 3.9: ..."), at its start time."""
    out = []
    for s in started:
        v = s.violation
        t_ns = round(v.t_start_s * 1e9)
        told = encode_message(
            {**v.to_dict(), "chainage_m": s.chainage_m, "detail": v.detail, "message": s.message}
        )
        out.append((VIOLATIONS, told, t_ns))
        out.append((EVENTS, encode_message(event_message(t_ns, EventLevel.ERROR, s.message)), t_ns))
    return out


class Latch:
    """The server's listener: a subscription to a latched topic gets its last message again
    (``resend(topic)`` of a :class:`LiveServer`, or of a sweep's hub). Called on the server's
    threads; ``resend`` must not hold a lock while it logs (see LiveServer)."""

    def __init__(self, server: Any) -> None:
        self._server = server

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._server.resend(channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        pass


class LiveServer:
    """The live view of one flight of ``scenario`` along ``waypoints_m`` (n x 3, local m), at
    ``address``; serving once made (:class:`LiveError` if it cannot), until :meth:`stop`."""

    def __init__(
        self, address: LiveAddress, scenario: Scenario, waypoints_m: NDArray[np.float64]
    ) -> None:
        self._context = Context()
        self._lock = threading.Lock()  # guards the messages to send again, never a log call
        self._latest: dict[str, tuple[_Log, bytes, int]] = {}
        self._told: list[tuple[bytes, int]] = []  # the /violations so far, encoded
        self._violations = channel_log(VIOLATIONS, self._context)
        self._events: _Log | None = None
        self._check = RunningCheck(scenario, waypoints_m)
        self._server = Server(address, f"fitl: {scenario.name}", self._context, Latch(self))
        self.url = self._server.url
        self._stopped = False

    def mirror(self, topic: Topic) -> _Log:
        """The live channel of the log's ``topic``: ``log(data, log_time_ns)``."""
        log = channel_log(topic, self._context)
        if topic.name == EVENTS.name:
            self._events = log
        if topic.name not in LATCHED:
            return log

        def latched(data: bytes, log_time_ns: int) -> None:
            with self._lock:
                self._latest[topic.name] = (log, data, log_time_ns)
            log(data, log_time_ns)

        return latched

    def resend(self, topic: str) -> None:
        """Send ``topic``'s latched messages again (to every client subscribed to it)."""
        with self._lock:
            if topic == VIOLATIONS.name:
                again = [(self._violations, data, t_ns) for data, t_ns in self._told]
            else:
                again = [self._latest[topic]] if topic in self._latest else []
        for log, data, t_ns in again:
            log(data, t_ns)

    def publish(self, samples: Samples, events: Sequence[Event]) -> list[StartedViolation]:
        """Run the check over the next batch of the log (``events``: the flight's during it)
        and publish the violations that start in it; they are returned."""
        started = self._check.update(samples, events)
        for topic, data, t_ns in violation_messages(started):
            if topic is VIOLATIONS:
                with self._lock:
                    self._told.append((data, t_ns))
                self._violations(data, t_ns)
            elif self._events is not None:
                self._events(data, t_ns)
        return started

    def stop(self) -> None:
        """Close every connection and stop serving (again: nothing)."""
        if not self._stopped:
            self._stopped = True
            self._server.stop()
