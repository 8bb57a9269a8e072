"""The writing side of a flight: log samples in, MCAP out, in-process or in a forked child.

The loop hands over batches of samples (:func:`sample_row`) and events. A batch is written at
once: positions are projected, separation and the link budget evaluated for the whole batch
(vectorized), then the buffer integrated, the track's length summed and the radio's events
found, and the messages written in time order in one call, so they are those of a
sample-by-sample loop: the same file however the samples are batched (tests/test_logsession.py),
but that the link budget of a batch of one sample is scalar math, which can differ from numpy's
in the last bits. The link rate of a sample holds until the next sample (the buffer is
integrated exactly for that piecewise-constant rate).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import itertools
import math
import multiprocessing
import operator
import os
import signal
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString

from logs import EventLevel, FlightLogWriter, Samples, map_layers
from scenarios.buffer import BufferSteps, VideoBuffer
from scenarios.frame import lonlat_to_local
from scenarios.link import link_at, station_name
from scenarios.model import Scenario

from .errors import FlightError
from .processes import detach_stdio, held_signals, release_signals
from .sim import AircraftState

if TYPE_CHECKING:
    from .live import LiveAddress, LiveServer
    from .live_hub import HubFeed, HubLink


def sample_row(t_s: float, s: AircraftState, throttle: float, leg: int) -> tuple[float, ...]:
    """What a log sample keeps of the state at flight time ``t_s`` (cheap: the loop builds one
    per log tick); ``leg`` is the active leg's index."""
    return (
        t_s,
        s.lat_rad,
        s.lon_rad,
        s.alt_m,
        s.airspeed_mps,
        math.hypot(s.v_north_mps, s.v_east_mps),
        s.roll_rad,
        s.pitch_rad,
        s.yaw_rad,
        throttle,
        float(leg),
    )


SAMPLE_ROW_LENGTH = 11  # sample_row's values
Event = tuple[float, EventLevel, str]


class _Recorder:
    """Log samples and events pending a batch write; owns the buffer and the track sums."""

    def __init__(
        self,
        log: FlightLogWriter,
        scenario: Scenario,
        wp: NDArray[np.float64],
        on_batch: Callable[[Samples, list[Event]], Any] | None = None,
    ):
        self.log = log
        self.on_batch = on_batch  # each batch once logged, with the loop's events in it
        self.scenario = scenario
        self._a = wp[:-1]
        d = np.diff(wp, axis=0)
        self._t = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        self._route = LineString(wp)
        self._line = scenario.infrastructure.line
        self._names = [station_name(scenario, k) for k in range(len(scenario.base_stations))]
        self.buffer = VideoBuffer(scenario.storage.capacity_mb, scenario.storage.video_mbps)
        self.samples: list[tuple[float, ...]] = []
        self.events: list[Event] = []
        self.distance_m = 0.0
        self._last_xy: tuple[float, float] | None = None
        self._last_t_s: float | None = None
        self._last_rate = 0.0
        self._covered: bool | None = None
        self._overflowing = False

    def flush(self) -> None:
        if not self.samples:
            for t_s, level, message in self.events:
                self.log.write_event(t_s, level, message)
            self.events = []
            return
        # half np.array's cost for a list of tuples of floats; a row not of sample_row's
        # length fails the reshape
        a = np.fromiter(itertools.chain.from_iterable(self.samples), float)
        a = a.reshape(len(self.samples), SAMPLE_ROW_LENGTH)
        self.samples = []
        t, lat, lon, alt = a[:, 0], np.degrees(a[:, 1]), np.degrees(a[:, 2]), a[:, 3]
        finite = np.isfinite(lat) & np.isfinite(lon)
        x = np.full(len(a), np.nan)
        y = np.full(len(a), np.nan)
        if finite.any():
            x[finite], y[finite] = lonlat_to_local(lon[finite], lat[finite], self.scenario.origin)
        leg = a[:, 10].astype(int)
        rel_x, rel_y = x - self._a[leg, 0], y - self._a[leg, 1]
        side = np.sign(rel_x * self._t[leg, 1] - rel_y * self._t[leg, 0])  # right of track: +
        # the distance to the route polyline, not to the active leg's line: that one jumps at
        # every fly-by switch, while the route itself is what the aircraft should be on
        points = shapely.points(x, y)
        with np.errstate(invalid="ignore"):  # a non-finite position gives NaN, logged as null
            cross = np.where(side < 0, -1.0, 1.0) * shapely.distance(points, self._route)
            # for Foxglove's plots only (beyond SPEC.md): the checker recomputes it from x, y
            separation = shapely.distance(self._line, points)
        link = link_at(self.scenario, np.nan_to_num(x), np.nan_to_num(y), np.nan_to_num(alt))
        self._extend_track(x[finite], y[finite])
        # the buffer at each sample: the rate of the sample before held until it (at the
        # flight's first sample, a step of 0 s from the empty buffer, which changes nothing)
        held_t_s = np.concatenate([[t[0] if self._last_t_s is None else self._last_t_s], t[:-1]])
        held_rate = np.concatenate([[self._last_rate], link.rate_mbps[:-1]])
        buffer = self.buffer.steps(held_rate, t - held_t_s)
        self._last_t_s, self._last_rate = float(t[-1]), float(link.rate_mbps[-1])
        radio = self._radio_events(t, link.rate_mbps, buffer)
        deg = np.degrees(a[:, 6:9])  # the state's angles in degrees, as the log has them
        deg[:, 2] %= 360.0
        names = self._names
        samples = Samples(
            t_s=t, lat_deg=lat, lon_deg=lon, alt_m=alt, x_m=x, y_m=y, airspeed_mps=a[:, 4],
            groundspeed_mps=a[:, 5], roll_deg=deg[:, 0], pitch_deg=deg[:, 1],
            heading_deg=deg[:, 2], throttle=a[:, 9], waypoint=leg + 1, crosstrack_m=cross,
            separation_m=separation,
            station=[names[j] if j >= 0 else None for j in link.station_index.tolist()],
            distance_m=link.distance_m, pathloss_db=link.pathloss_db, snr_db=link.snr_db,
            rate_mbps=link.rate_mbps, buffer_mb=np.array(buffer.buffer_mb),
            dropped_mb=np.array(buffer.dropped_mb),
        )  # fmt: skip
        # the loop's events go before the first sample at or after their time, and there
        # before the radio's (each written just before the sample it happens at)
        before = np.searchsorted(t, [t_s for t_s, _, _ in self.events], side="left").tolist()
        in_order = sorted(
            [(i, 0, j, e) for j, (i, e) in enumerate(zip(before, self.events, strict=True))]
            + [(i, 1, j, e) for j, (i, e) in enumerate(radio)]
        )
        loop_events, self.events = self.events, []
        self.log.write_samples(samples, events=[(i, *e) for i, _, _, e in in_order])
        if self.on_batch is not None:
            self.on_batch(samples, loop_events)

    def _extend_track(self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]) -> None:
        """Add the known positions ``x_m, y_m`` (in time order) to the track's length."""
        if not len(x_m):
            return
        if self._last_xy is not None:
            x_m, y_m = np.insert(x_m, 0, self._last_xy[0]), np.insert(y_m, 0, self._last_xy[1])
        # summed one by one, in order, as math.hypot gives them (np.hypot, or a pairwise or
        # compensated sum, would differ in the last bits: the log's closing event shows them)
        steps_m = map(math.hypot, np.diff(x_m).tolist(), np.diff(y_m).tolist())
        self.distance_m = functools.reduce(operator.add, steps_m, self.distance_m)
        self._last_xy = (float(x_m[-1]), float(y_m[-1]))

    def _radio_events(
        self, t_s: NDArray[np.float64], rate_mbps: NDArray[np.float64], buffer: BufferSteps
    ) -> list[tuple[int, Event]]:
        """The events by the index of the sample they happen at, in order: coverage lost or
        regained, then overflow start or end."""
        video = self.scenario.storage.video_mbps
        covered = (rate_mbps >= video).tolist()
        events: list[tuple[int, int, Event]] = []
        for i in _changes(self._covered, covered):
            t, rate = float(t_s[i]), float(rate_mbps[i])
            if covered[i]:
                msg = f"coverage regained: link {rate:.1f} Mbit/s carries the video"
                events.append((i, 0, (t, EventLevel.INFO, msg)))
            else:
                msg = f"coverage lost: link {rate:.1f} Mbit/s below video {video:g} Mbit/s"
                events.append((i, 0, (t, EventLevel.WARNING, msg)))
        self._covered = covered[-1]
        for i in _changes(self._overflowing, buffer.overflowing):
            t, lost = float(t_s[i]), buffer.dropped_mb[i]
            if buffer.overflowing[i]:
                msg = f"buffer overflow start: buffer full, video lost ({lost:.1f} MB so far)"
                events.append((i, 1, (t, EventLevel.ERROR, msg)))
            else:
                msg = f"buffer overflow end: {lost:.1f} MB of video lost"
                events.append((i, 1, (t, EventLevel.WARNING, msg)))
        self._overflowing = buffer.overflowing[-1]
        return [(i, event) for i, _, event in sorted(events, key=lambda e: e[:2])]


def _changes(before: bool | None, values: list[bool]) -> list[int]:
    """The indices where ``values`` differs from the value before it (``before`` at index 0;
    None: no change there)."""
    v = np.array(values)
    changed = np.flatnonzero(v[1:] != v[:-1]) + 1
    if before is not None and values and values[0] != before:
        changed = np.insert(changed, 0, 0)
    return changed.tolist()


class LogSession:
    """The writing side of a flight: the MCAP writer and the recorder, fed batches."""

    def __init__(
        self,
        out_path: str | Path,
        scenario: Scenario,
        wp: NDArray[np.float64],
        live: LiveAddress | HubLink | None = None,
    ):
        self._writer = FlightLogWriter(out_path)
        self._scenario = scenario
        self._wp = wp
        self._rec: _Recorder | None = None
        self._live_address = live
        self._live: LiveServer | HubFeed | None = None
        self.live_url: str | None = None  # once open, where the live view is served

    def open(self) -> None:
        if self._live_address is not None:  # before the log: a taken address writes nothing
            self._live = self._live_address.serve(self._scenario, self._wp)
            self.live_url = self._live.url
        live = self._live
        try:
            log = self._writer.open(mirror=None if live is None else live.mirror)
            log.write_scenario(self._scenario.to_dict())
            log.write_route(map_layers(self._scenario, self._wp))
        except BaseException:
            self._stop_live()
            raise
        self._rec = _Recorder(log, self._scenario, self._wp[:, :2],  # horizontal cross-track
                              None if live is None else live.publish)  # fmt: skip

    def _stop_live(self) -> None:
        if self._live is not None:
            self._live.stop()

    def write(self, samples: list[tuple[float, ...]], events: list[Event]) -> None:
        """Log a batch. The lists are emptied once the log has them (see ChildLog.write)."""
        rec = self._rec
        assert rec is not None
        with held_signals():
            rec.samples.extend(samples)
            rec.events.extend(events)
            samples.clear()
            events.clear()
        rec.flush()

    def finish(self, t_end_s: float, level: EventLevel, outcome: str) -> tuple[float, float, float]:
        """Write the closing event, ``outcome`` (how the flight ended, in words) at ``level``
        with the track's totals, and close the log: (distance_m, max_buffer_mb, dropped_mb)."""
        rec = self._rec
        assert rec is not None
        rec.flush()
        buf = rec.buffer
        rec.log.write_event(
            t_end_s,
            level,
            f"end of flight: {outcome}; {t_end_s:.1f} s, "
            f"{rec.distance_m / 1000:.2f} km, max buffer {buf.peak_mb:.1f} MB",
        )
        try:
            self._writer.close()
        finally:
            self._stop_live()  # the flight is over: so is its live view
        return rec.distance_m, buf.peak_mb, buf.dropped_mb

    def abort(self, exc: BaseException) -> None:
        """Finalize the log after a failure (the writer records why). A log that cannot be
        finalized (the disk is full) is removed, not left half-written."""
        try:
            self._writer.__exit__(type(exc), exc, None)
        except OSError as e:
            self._writer.tmp_path.unlink(missing_ok=True)
            raise self.failed(e) from None
        finally:
            self._stop_live()

    def failed(self, exc: BaseException) -> BaseException:
        """``exc`` naming the log if it is an OS error without a file (a full disk)."""
        if isinstance(exc, OSError) and exc.filename is None:
            return OSError(exc.errno, exc.strerror, str(self._writer.path))
        return exc


class _ParentGone(Exception):
    """The flight process died before the writer started: nothing to finalize."""


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


PARENT_GONE_GRACE_S = 10.0  # after the parent's death, time to finalize the log, then exit


def _die_with_parent(parent_pid: int) -> None:
    """Make this (forked) process end when ``parent_pid`` does, however that one dies.

    The pipe to the parent reaches EOF when the parent dies (its end is closed here, see
    :func:`_serve`): the writer then finalizes the log and exits. As a second net, should
    something else hold the pipe open, Linux delivers SIGTERM when the parent exits (prctl
    PR_SET_PDEATHSIG), and the writer exits at the latest :data:`PARENT_GONE_GRACE_S` later.
    The handler raises nothing, so it cannot tear the finalization. A SIGTERM sent to the
    whole process group while the parent lives is the parent's to handle: it then tells us to
    finalize.
    """

    def on_term(signum: int, frame: object) -> None:
        if os.getppid() != parent_pid:
            timer = threading.Timer(PARENT_GONE_GRACE_S, os._exit, args=(1,))
            timer.daemon = True  # a writer done before it does not wait for it
            timer.start()

    signal.signal(signal.SIGTERM, on_term)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        raise _ParentGone


def _serve(conn: Connection, parent_end: Connection, parent_pid: int, session: LogSession) -> None:
    """The log-writer process: runs ``session`` on what the flight sends."""
    # the flight handles Ctrl-C, SIGTERM and SIGHUP sent to the process group and says so
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    release_signals()  # forked with them held (ChildLog), so no handler of the flight's ran here
    parent_end.close()  # else our own copy of it would keep the pipe open after the parent dies
    detach_stdio()
    try:
        _die_with_parent(parent_pid)
        session.open()
    except _ParentGone:
        return
    except BaseException as e:
        conn.send(("error", e))
        return
    try:
        conn.send(("ok", session.live_url))
    except (BrokenPipeError, ConnectionResetError):  # the parent died while the log opened
        session.abort(RuntimeError("the flight process went away"))
        return
    try:
        while True:
            msg = conn.recv()
            if msg[0] == "write":
                session.write(msg[1], msg[2])
            elif msg[0] == "finish":
                conn.send(("ok", session.finish(*msg[1:])))
                return
            else:
                session.abort(msg[1])
                return
    except EOFError:
        session.abort(RuntimeError("the flight process went away"))
    except BaseException as e:
        with contextlib.suppress(Exception):  # the error to report is the first one
            session.abort(e)
        with contextlib.suppress(OSError):
            conn.send(("error", session.failed(e)))


class ChildLog:
    """A :class:`LogSession` in a forked process, so that encoding and compressing the log
    (about a tenth of the JSBSim steps it records, bench/logs.py) runs beside the flight on a
    second core.
    The messages are the same as written in-process: the child only ever sees the batches."""

    def __init__(self, session: LogSession) -> None:
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve, args=(child, self._conn, os.getpid(), session), daemon=True
        )
        with held_signals():
            self._proc.start()
        child.close()
        self._broken = False
        # the child opens the log while the flight flies on (its "ok" or error is read at the
        # next batch, or at the end): opening takes a few tens of milliseconds
        self._opened = False
        self.live_url: str | None = None
        if session._live_address is not None:  # the flight says where before it flies on
            self._check_open(wait=True)

    def _recv(self) -> tuple[str, Any]:
        try:
            return self._conn.recv()
        except EOFError:
            return "error", FlightError("the log writer process died")

    def _check_open(self, *, wait: bool) -> None:
        """Raise the child's error if opening the log failed; ``wait``: for its answer."""
        if self._opened or not (wait or self._conn.poll()):
            return
        status, value = self._recv()
        self._opened = True  # the answer is in
        if status == "error":
            self._broken = True
            self._proc.join()
            raise value
        self.live_url = value

    def open(self) -> None:
        pass  # the child opens it as it starts

    def write(self, samples: list[tuple[float, ...]], events: list[Event]) -> None:
        """Send a batch; the lists are emptied once it is sent. A stop signal held over the
        send is raised right after it: the flight's error path then logs what it still holds,
        and must not send this batch again (the child would see time run backwards)."""
        self._check_open(wait=False)
        if not self._broken:
            try:
                with held_signals():  # a Ctrl-C mid-message would leave the child garbage
                    self._conn.send(("write", samples, events))
                    samples.clear()
                    events.clear()
            except OSError:
                self._broken = True  # the child failed; finish() will say why

    def finish(self, t_end_s: float, level: EventLevel, outcome: str) -> tuple[float, float, float]:
        self._check_open(wait=True)
        if not self._broken:
            with contextlib.suppress(OSError), held_signals():
                self._conn.send(("finish", t_end_s, level, outcome))
        status, value = self._recv()
        if status == "error":
            self._proc.join()
            raise value
        # the log is closed and in place: what is left of the child is its exit, the kernel
        # tearing down its copy of this process (5-10 ms here), which the flight need not
        # wait for; multiprocessing reaps it (at its next start of a process, or at exit)
        return value

    def abort(self, exc: BaseException) -> None:
        try:
            with held_signals():
                self._conn.send(("abort", exc))
        except Exception:  # unpicklable or a closed pipe: still finalize the log
            with contextlib.suppress(OSError), held_signals():
                self._conn.send(("abort", RuntimeError(f"{type(exc).__name__}: {exc}")))
        self._proc.join(timeout=60)


def open_log(
    out_path: str | Path,
    scenario: Scenario,
    wp: NDArray[np.float64],
    *,
    in_child: bool,
    live: LiveAddress | HubLink | None = None,
) -> LogSession | ChildLog:
    """An open log of ``scenario`` flown along ``wp``, written here or in a forked child (and
    served live at ``live``, by the process that writes it)."""
    session = LogSession(out_path, scenario, wp, live)
    if in_child:
        return ChildLog(session)
    session.open()
    return session
