"""The live view of a sweep: one server for all its cases, showing the case flown now.

A sweep flies its cases in worker processes, several at a time, each a flight of its own. A
watcher wants one connection for the whole sweep, and the log's own topics, so that fitl's
Foxglove layout shows a case as it shows a single flight. So the sweep starts a :class:`LiveHub`:
a process of its own (forked before any worker: neither the sweep's process nor its workers
then hold foxglove-sdk's runtime, whose threads a fork does not copy) serving one Foxglove
WebSocket server at the user's address until the sweep ends.

Each case's flight feeds the hub every message of its log, and its running check's violations,
over a local connection of its own (:class:`HubFeed`, which the log session takes in place of
a server: ``LogSession(live=HubLink)``). The hub shows one case at a time on the log's topics:
the first to start; when the shown case ends, the most recently started of those still flying
(the one with the most of its flight still to see). On each switch it sends the case's
``/scenario`` and ``/route`` (its wind, its layers) and the violations it has had, and says on
``/events`` which case it now shows. The other cases' messages are read and dropped: a watcher
sees one flight at a time, whole from when it is shown, never two interleaved.

A watcher never slows the sweep: the server drops the oldest of a slow client's queue, as for
one flight, and the hub reads every feed as it comes; a feed whose hub has gone sends nothing
more (the case flies on). The logs and verdicts are those of a sweep without ``--live``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import secrets
import shutil
import signal
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Client, Connection, Listener, wait
from typing import Any, ClassVar

import numpy as np
from foxglove import Context
from numpy.typing import NDArray

from logs import EventLevel, Samples
from logs.incremental import Event, RunningCheck, StartedViolation
from logs.schemas import EVENTS, TOPICS, VIOLATIONS, Topic
from logs.writer import channel_log, encode_message, event_message
from scenarios.model import Scenario

from .errors import LiveError
from .live import LATCHED, Latch, LiveAddress, Server, runtime_here, violation_messages
from .processes import detach_stdio, held_signals, release_signals

HUB_START_S = 30.0  # the hub reports its server up (or why not) within this
STOP_WAIT_S = 5.0
_TOPICS = {t.name: t for t in (*TOPICS, VIOLATIONS)}
_Log = Any  # a channel's log(data, log_time_ns)


@dataclass(frozen=True)
class HubLink:
    """Where a case's flight feeds the sweep's live view: the hub's local socket, the key it
    asks for, and the case's name (:meth:`for_case`)."""

    address: str
    authkey: bytes = field(repr=False)
    case: str = ""
    starts_server: ClassVar[bool] = False  # the hub serves: the flight needs no process for it

    def for_case(self, case: str) -> HubLink:
        return dataclasses.replace(self, case=case)

    def serve(self, scenario: Scenario, waypoints_m: NDArray[np.float64]) -> HubFeed:
        return HubFeed(self, scenario, waypoints_m)


class HubFeed:
    """One case's flight to the hub: what a :class:`~flightsim.live.LiveServer` is to its
    log session (``mirror``, ``publish``, ``stop``), over a connection. A send that fails
    (the hub gone) ends the feed, never the flight."""

    url: str | None = None  # the hub's, said once by the sweep: not each case's to say

    def __init__(self, link: HubLink, scenario: Scenario, waypoints_m: NDArray[np.float64]):
        self._check = RunningCheck(scenario, waypoints_m)
        self._conn: Connection | None = None
        with contextlib.suppress(OSError, EOFError, multiprocessing.AuthenticationError):
            self._conn = Client(link.address, family="AF_UNIX", authkey=link.authkey)
        self._send(("case", link.case))

    def _send(self, message: tuple) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send(message)
        except (OSError, EOFError):
            self.stop()

    def mirror(self, topic: Topic) -> _Log:
        name = topic.name

        def log(data: bytes, log_time_ns: int) -> None:
            self._send((name, data, log_time_ns))

        return log

    def publish(self, samples: Samples, events: Sequence[Event]) -> list[StartedViolation]:
        started = self._check.update(samples, events)
        for topic, data, t_ns in violation_messages(started):
            self._send((topic.name, data, t_ns))
        return started

    def stop(self) -> None:
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.close()
            self._conn = None


@dataclass
class _Feed:
    """A case flying, as the hub holds it: its latched messages and its violations so far."""

    case: str
    order: int  # the how-manieth case to start
    latched: dict[str, tuple[bytes, int]] = field(default_factory=dict)
    told: list[tuple[bytes, int]] = field(default_factory=list)
    last_ns: int = 0


class _Hub:
    """The hub process's state: the server, the channels by topic, the feeds, the shown one.
    The feeds are read on the main thread; the server's threads only ask for latched messages
    again. No lock is held while a message is logged (the SDK may call back)."""

    def __init__(self, address: LiveAddress, title: str) -> None:
        self._context = Context()
        self._lock = threading.Lock()
        self._feeds: dict[Connection, _Feed] = {}
        self._shown: _Feed | None = None
        self._note: tuple[bytes, int] | None = None  # which case is shown, for late watchers
        self._started = 0
        # every channel from the start: a watcher sees the layout's topics before any case
        self._channels = {name: channel_log(t, self._context) for name, t in _TOPICS.items()}
        self.server = Server(address, f"fitl sweep: {title}", self._context, Latch(self))

    def _send(self, messages: list[tuple[str, bytes, int]]) -> None:
        for name, data, t_ns in messages:
            log = self._channels.get(name)
            if log is not None:
                log(data, t_ns)

    def receive(self, conn: Connection, message: tuple) -> None:
        if message[0] == "case":
            self._started += 1
            feed = _Feed(str(message[1]), self._started)
            with self._lock:
                self._feeds[conn] = feed
            if self._shown is None:
                self._show(feed)
            return
        name, data, t_ns = message
        feed = self._feeds.get(conn)
        if feed is None:  # a feed that did not say its case: not one of ours
            return
        with self._lock:
            if name in LATCHED:
                feed.latched[name] = (data, t_ns)
            elif name == VIOLATIONS.name:
                feed.told.append((data, t_ns))
            feed.last_ns = max(feed.last_ns, t_ns)
            shown = feed is self._shown
        if shown:
            self._send([(name, data, t_ns)])

    def ended(self, conn: Connection) -> None:
        with self._lock:
            feed = self._feeds.pop(conn, None)
            after = max(self._feeds.values(), key=lambda f: f.order, default=None)
        if feed is not None and feed is self._shown:
            self._shown = None
            if after is not None:
                self._show(after)

    def _show(self, feed: _Feed) -> None:
        with self._lock:
            self._shown = feed
            again = [(n, *feed.latched[n]) for n in LATCHED if n in feed.latched]
            again += [(VIOLATIONS.name, d, t) for d, t in feed.told]
        note = f"sweep: now showing case {feed.case} (the {_ordinal(feed.order)} to start)"
        told = encode_message(event_message(feed.last_ns, EventLevel.INFO, note))
        with self._lock:
            self._note = (told, feed.last_ns)
        self._send([*again, (EVENTS.name, told, feed.last_ns)])

    def resend(self, topic: str) -> None:
        with self._lock:
            feed = self._shown
            if feed is None:
                return
            if topic == VIOLATIONS.name:
                again = [(topic, d, t) for d, t in feed.told]
            elif topic == EVENTS.name:
                again = [] if self._note is None else [(topic, *self._note)]
            else:
                again = [(topic, *feed.latched[topic])] if topic in feed.latched else []
        self._send(again)


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _accept(listener: Listener, arrived: list[Connection], lock: threading.Lock) -> None:
    while True:
        try:
            conn = listener.accept()
        except multiprocessing.AuthenticationError:
            continue  # not a feed of this sweep's
        except OSError:  # the listener closed: the hub is ending
            return
        with lock:
            arrived.append(conn)


def _hub_main(
    control: Connection, parent_end: Connection, address: LiveAddress, title: str, link: HubLink
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's: it stops the hub
    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_DFL)
    release_signals()  # forked with them held
    parent_end.close()  # the sweep's end: its EOF here is the sweep gone
    detach_stdio()  # a caller reading the sweep's output is not kept waiting by the hub
    try:
        # a backlog for every worker's case starting at once
        listener = Listener(link.address, family="AF_UNIX", backlog=64, authkey=link.authkey)
        hub = _Hub(address, title)
    except (LiveError, OSError) as e:
        control.send(("error", str(e)))
        return
    control.send(("ok", hub.server.url))
    arrived: list[Connection] = []
    lock = threading.Lock()
    threading.Thread(target=_accept, args=(listener, arrived, lock), daemon=True).start()
    feeds: list[Connection] = []
    try:
        while True:
            with lock:
                feeds += arrived
                arrived.clear()
            for conn in wait([control, *feeds], timeout=0.1):
                if conn is control:
                    return  # told to stop, or the sweep is gone (EOF)
                try:
                    message = conn.recv()
                except (EOFError, OSError):  # the case's flight ended
                    feeds.remove(conn)
                    hub.ended(conn)
                    conn.close()
                    continue
                hub.receive(conn, message)
    finally:
        listener.close()
        hub.server.stop()


class LiveHub:
    """The live view of a sweep at ``address``, served by a process of its own from now until
    :meth:`stop` (or the ``with`` block's end); :attr:`link` is what each case's flight
    feeds (``fly(live=link.for_case(ID))``). :class:`LiveError` if it cannot serve there."""

    def __init__(self, address: LiveAddress, title: str) -> None:
        # forked where the SDK's runtime does not run here yet (a forked child of a process
        # that has it binds its port and never answers), else a fresh interpreter
        methods = multiprocessing.get_all_start_methods()
        fork = "fork" in methods and not runtime_here()
        ctx = multiprocessing.get_context("fork" if fork else "spawn")
        self._folder = tempfile.mkdtemp(prefix="fitl-live-")
        self.link = HubLink(os.path.join(self._folder, "hub"), secrets.token_bytes(16))
        self._control, child_end = ctx.Pipe()
        self._process = ctx.Process(
            target=_hub_main,
            args=(child_end, self._control, address, title, self.link),
            name="fitl-live-hub",
            daemon=True,
        )
        with held_signals():
            self._process.start()
        child_end.close()
        try:
            if not self._control.poll(HUB_START_S):
                raise LiveError(f"--live: the live view did not start within {HUB_START_S:g} s")
            status, value = self._control.recv()
        except (EOFError, OSError):
            status, value = "error", "--live: the live view's process ended as it started"
        except LiveError:
            self.stop()
            raise
        if status != "ok":
            self.stop()
            raise LiveError(value)
        self.url: str = value

    def stop(self) -> None:
        """Stop serving (every watcher's connection closes) and end the hub's process."""
        with contextlib.suppress(OSError):
            self._control.send("stop")
        self._process.join(STOP_WAIT_S)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(STOP_WAIT_S)
        self._control.close()
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> LiveHub:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
