"""The streaming flight-log writer: MCAP, JSON messages, jsonschema schemas, zstd chunks.

The MCAP records are written by the Foxglove SDK's writer (``foxglove-sdk``: Rust, 2.6x
cheaper per message than the ``mcap`` package's pure-Python one, bench/logs.py), through an
explicit :class:`foxglove.Context` per log (no global state, no server, no threads).

A flight can end any way (goal, crash, exception, Ctrl-C); the log must stay a valid MCAP
file in every case, so the writer is a context manager that always finalizes, and it writes to
``PATH.PID.tmp`` (unique per process: concurrent flights never share one) and renames on close:
a reader never sees a half-written file under the final name. Chunks are also closed every
:data:`FLUSH_EVERY_S` of simulation time, so even a process killed outright (SIGKILL, power
loss) leaves a ``.tmp`` whose finished chunks read back (:func:`logs.reader.read_log` flags it
``truncated``).

The flight logs 10-50 samples a second, three messages each (fix, state, link): it hands
them over in batches (:meth:`FlightLogWriter.write_samples`), which msgspec writes byte for
byte as ``json.dumps`` would, with no per-message schema validation; every other message,
and a sample with a value msgspec would write otherwise, is ``json.dumps`` of a small dict.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from itertools import repeat
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

import msgspec
import numpy as np
from foxglove import Context, Schema, open_mcap
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter
from numpy.typing import NDArray

from scenarios import ScenarioError, parse_scenario

from . import schemas
from .errors import LogError
from .schemas import EventLevel, Topic

Floats = NDArray[np.float64]

FLUSH_EVERY_S = 5.0  # sim time between forced chunk ends: what a hard crash can lose at most
CHUNK_SIZE_BYTES = 512 * 1024
WRITER_NAME = "fitl"
# zstd's fastest level: on a log's JSON (a DEM's base64 grid in /scenario, the 10 Hz samples)
# several times faster than its default 3 at about the same size (bench/results/terrain.txt)
ZSTD_LEVEL = 1


class Compression(Enum):
    """Chunk compression; SPEC.md allows zstd or lz4 (none is for tests and other writers)."""

    ZSTD = MCAPCompression.Zstd
    LZ4 = MCAPCompression.Lz4
    NONE = None


def _ns(t_s: float) -> int:
    """Simulation seconds -> MCAP log time, integer nanoseconds from the flight's start."""
    if not t_s >= 0.0:  # also catches NaN
        raise LogError(f"log time must be a finite number >= 0 s, got {t_s}")
    return round(t_s * 1e9)


def _stamp(log_time_ns: int) -> dict[str, int]:
    sec, nsec = divmod(log_time_ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    return value


def _encode(message: dict[str, Any]) -> bytes:
    # JSON has no NaN/Infinity; Python would write them anyway and Foxglove would then reject
    # the message, so non-finite numbers become null. The encoder refusing them is cheaper
    # than testing every float of every message (and, unlike a scan of the text, is not set
    # off by a string holding "NaN": a base64 grid of heights has dozens).
    try:
        text = _ENCODER.encode(message)
    except ValueError:  # a float out of range: the one reason allow_nan=False raises
        text = _ENCODER.encode(_finite_or_none(message))
    return text.encode()


# one encoder for every message: json.dumps with options builds a new one per call
_ENCODER = json.JSONEncoder(separators=(",", ":"), check_circular=False, allow_nan=False)


def _fix_message(sec: Any, nsec: Any, lat_deg: Any, lon_deg: Any, alt_m: Any) -> dict[str, Any]:
    return {
        "timestamp": {"sec": sec, "nsec": nsec},
        "frame_id": FIX_FRAME_ID,
        "latitude": lat_deg,
        "longitude": lon_deg,
        "altitude": alt_m,
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,  # UNKNOWN: the simulator's truth, no estimate
    }


FIX_FRAME_ID = "aircraft"


def _fields_message(fields: tuple[str, ...]) -> Callable[..., dict[str, Any]]:
    """The dict builder of a message whose values are ``fields``, in that order."""
    return lambda *values: dict(zip(fields, values, strict=True))


_STATE_MESSAGE_FIELDS = (*schemas.STATE_FIELDS, "separation_m")
_state_message = _fields_message(_STATE_MESSAGE_FIELDS)
_link_message = _fields_message(schemas.LINK_FIELDS)

# -- the per-sample messages in bulk (FlightLogWriter.write_samples) ------------------------
#
# msgspec writes these messages, from Structs whose fields are the dict builders' keys in
# their order, byte for byte as json.dumps writes the dicts (tests/test_logs_writer.py) where
# every float is zero, non-finite (null, as the dict path writes it) or of magnitude 1e-4 <=
# |x| < 1e16: there both write Python's repr, the shortest digits that read back as the same
# float, positionally (50 million random doubles agree); outside it json writes "1e-05" and
# "1e+16" where msgspec writes "0.00001" and "1e16". A string is json's if it is ASCII without
# DEL (msgspec writes other characters as they are, json escapes them). A sample with any other
# value takes the dict path.
_JSON = msgspec.json.Encoder()
PLAIN_MIN, PLAIN_MAX = 1e-4, 1e16


class _Stamp(msgspec.Struct):
    sec: int
    nsec: int


class _Fix(msgspec.Struct):
    timestamp: _Stamp
    frame_id: str
    latitude: float
    longitude: float
    altitude: float
    position_covariance: msgspec.Raw
    position_covariance_type: int


_State = msgspec.defstruct("_State", [(name, Any) for name in _STATE_MESSAGE_FIELDS])
_Link = msgspec.defstruct("_Link", [(name, Any) for name in schemas.LINK_FIELDS])
_NO_COVARIANCE = msgspec.Raw(_JSON.encode([0.0] * 9))  # encoded once, not every fix
# the float columns of a sample after t_s, in write_samples' order
_SAMPLE_FLOATS = ("lat_deg", "lon_deg", "alt_m", "x_m", "y_m", "airspeed_mps", "groundspeed_mps",
                  "roll_deg", "pitch_deg", "heading_deg", "throttle", "crosstrack_m",
                  "separation_m", "distance_m", "pathloss_db", "snr_db", "rate_mbps", "buffer_mb",
                  "dropped_mb")  # fmt: skip


def _plain_rows(columns: list[Floats]) -> NDArray[np.bool_]:
    """Per row of ``columns``: every value one msgspec writes as json does (see above)."""
    a = np.abs(np.column_stack(columns))
    with np.errstate(invalid="ignore"):
        plain = (a == 0) | ((a >= PLAIN_MIN) & (a < PLAIN_MAX)) | ~np.isfinite(a)
    return plain.all(axis=1)


def _json_lines(messages: Iterable[msgspec.Struct]) -> list[bytes]:
    """Each of ``messages`` as msgspec's JSON, encoded in one call: as newline-delimited JSON,
    split at the newlines (JSON escapes one in a string, so each line is one message)."""
    return _JSON.encode_lines(messages).split(b"\n")[:-1]  # the last line ends with one too


def _plain_string(value: str | None) -> bool:
    return value is None or (value.isascii() and "\x7f" not in value)


@dataclass(frozen=True)
class Samples:
    """The per-sample messages of a flight, as columns of length n (SPEC.md "Flight log"):
    ``/aircraft/fix`` (``lat_deg, lon_deg, alt_m``), ``/aircraft/state`` (its fields and
    ``separation_m``) and ``/link`` (its fields) of each sample; NaN is written as null.
    ``station``: the serving station's name, None where there is none."""

    t_s: Floats
    lat_deg: Floats
    lon_deg: Floats
    alt_m: Floats
    x_m: Floats
    y_m: Floats
    airspeed_mps: Floats
    groundspeed_mps: Floats
    roll_deg: Floats
    pitch_deg: Floats
    heading_deg: Floats
    throttle: Floats
    waypoint: NDArray[np.int64]
    crosstrack_m: Floats
    separation_m: Floats
    station: list[str | None]
    distance_m: Floats
    pathloss_db: Floats
    snr_db: Floats
    rate_mbps: Floats
    buffer_mb: Floats
    dropped_mb: Floats

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name, value in vars(self).items():
            if len(value) != n:
                raise LogError(f"Samples.{name}: {len(value)} values for {n} samples")

    def __len__(self) -> int:
        return len(self.t_s)


IndexedEvent = tuple[int, float, EventLevel, str]  # (sample index, t_s, level, message)

_Log = Callable[[bytes, int], None]  # a channel's log(data, log_time_ns)


def _not_open(data: bytes, log_time_ns: int) -> None:
    raise AssertionError("unreachable: _put refuses a log that is not open")


def channel_log(topic: Topic, context: Context) -> _Log:
    """``topic``'s channel in ``context`` (its schema and encoding as SPEC.md has them), as its
    ``log(data, log_time_ns)``."""
    schema = Schema(
        name=topic.schema,
        encoding=schemas.SCHEMA_ENCODING,
        data=schemas.schema_bytes(topic.schema),
    )
    # not foxglove.Channel: it also files every channel in a module-level registry (for
    # foxglove.log by topic), which would keep each finished log's channels and schemas
    # for the life of the process (a sweep worker flies hundreds)
    channel = context._create_channel(
        topic.name, message_encoding=schemas.MESSAGE_ENCODING, schema=schema
    )
    # the SDK records a channel (and its schema) in the file with the channel's first
    # message; the sequence numbers are the SDK's (1, 2, ... per channel); publish_time
    # is the log time
    return channel.log


def _tee(log: _Log, mirror: Callable[[Topic], _Log], topic: Topic) -> _Log:
    """``log``, and the same message to ``mirror``'s log of ``topic``."""
    also = mirror(topic)

    def both(data: bytes, log_time_ns: int) -> None:
        log(data, log_time_ns)
        also(data, log_time_ns)

    return both


class _AppendOnlyFile:
    """The file under the SDK's writer (``disable_seeking``: it only appends, and asks where it
    is). An OSError (a full disk) is kept, not raised into the SDK, which would log it to
    stderr and carry on; :meth:`FlightLogWriter._call` raises it once the SDK returns. What
    is written after one is dropped: the file is lost by then."""

    def __init__(self, file: IO[bytes]) -> None:
        self._file = file
        self._position = 0
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        if self.error is None:
            try:
                self._file.write(data)
            except OSError as e:
                self.error = e
        self._position += len(data)
        return len(data)

    def flush(self) -> None:
        if self.error is None:
            try:
                self._file.flush()
            except OSError as e:
                self.error = e

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        # with disable_seeking the SDK only asks the position: seek(0, SEEK_CUR), or seeks to
        # where it already is
        if (offset, whence) not in ((0, os.SEEK_CUR), (self._position, os.SEEK_SET)):
            raise OSError(f"an append-only log cannot seek to {offset} ({whence})")
        return self._position

    def tell(self) -> int:
        return self._position

    def close(self) -> None:
        try:
            self._file.close()  # flushes what is buffered: a full disk shows here too
        except OSError as e:
            self.error = self.error or e
        if self.error is not None:
            raise self.error


class FlightLogWriter:
    """Write one flight to ``path`` (SPEC.md "Flight log"); use as a context manager.

    ``t_s`` arguments are simulation time in seconds from the flight's start (>= 0). Methods
    take plain floats; ``None`` is written as JSON null (and so are NaN and infinities).
    Leaving the ``with`` block by an exception (KeyboardInterrupt included) still finalizes
    the file, after logging an ERROR event naming the exception, and renames it into place.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: Compression = Compression.ZSTD,
        chunk_size_bytes: int = CHUNK_SIZE_BYTES,
    ) -> None:
        self.path = Path(path)
        self.tmp_path = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        self._compression = compression
        self._chunk_size = chunk_size_bytes
        self._file: _AppendOnlyFile | None = None
        self._mcap: MCAPWriter | None = None
        self._context: Context | None = None
        self._channels: dict[str, _Log] = {}  # topic -> its channel's log(data, log_time_ns)
        self._fix = self._state = self._link = _not_open  # the 10 Hz channels, once open
        self._last_ns = 0
        self._next_flush_ns = _ns(FLUSH_EVERY_S)
        self._closed = False
        self._guard = _InterruptGuard.inactive()

    # -- lifecycle ---------------------------------------------------------------------------

    def open(self, *, mirror: Callable[[Topic], _Log] | None = None) -> FlightLogWriter:
        """Open the log. ``mirror(topic)``: where every message of ``topic`` goes too, as it
        goes into the file (a live view's channel); the file is the same with or without."""
        if self._mcap is not None:
            return self
        try:
            self._file = _AppendOnlyFile(open(self.tmp_path, "wb"))  # noqa: SIM115 (closed in close())
        except OSError as e:
            raise LogError(f"{self.tmp_path}: cannot write: {e.strerror}") from None
        # the data-section and summary CRCs make any flipped bit outside the chunks' contents
        # detectable too: a checker must never pass a damaged log. One thread: compressing a
        # chunk is not worth a thread beside the flight (and a forked log child must not
        # inherit one).
        options = MCAPWriteOptions(
            compression=self._compression.value,
            profile="",
            chunk_size=self._chunk_size,
            disable_seeking=True,
            calculate_chunk_crcs=True,
            calculate_data_section_crc=True,
            calculate_summary_section_crc=True,
            compression_threads=0,
            compression_level=ZSTD_LEVEL if self._compression is Compression.ZSTD else 0,
        )
        context = self._context = Context()  # held: the channels close with it
        self._guard = _InterruptGuard()
        self._mcap = self._call(open_mcap, self._file, context=context, writer_options=options)
        for topic in schemas.TOPICS:
            log = channel_log(topic, context)
            self._channels[topic.name] = log if mirror is None else _tee(log, mirror, topic)
        self._fix = self._channels[schemas.FIX.name]
        self._state = self._channels[schemas.STATE.name]
        self._link = self._channels[schemas.LINK.name]
        return self

    def _call(self, backend: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """``backend(*args, **kwargs)``, a call into the SDK's writer, whole: a Ctrl-C waits
        for it (the SDK calls back into :class:`_AppendOnlyFile`'s Python, where one would
        land and tear a record); a file error inside it is raised once it returns."""
        guard = self._guard
        guard.hold()
        try:
            result = backend(*args, **kwargs)
        finally:
            guard.done()
        assert self._file is not None
        if self._file.error is not None:
            raise self._file.error
        return result

    def close(self) -> None:
        """Finalize the MCAP (summary, footer) and rename ``PATH.PID.tmp`` to ``PATH``."""
        if self._closed or self._mcap is None or self._file is None:
            return
        guard = self._guard
        guard.hold()
        try:
            self._closed = True
            try:
                self._call(self._mcap.close)
            finally:
                self._file.close()
            os.replace(self.tmp_path, self.path)
        finally:
            guard.restore()  # the handler goes first: a held Ctrl-C then raises as usual
            guard.done()

    def __enter__(self) -> FlightLogWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None and self._mcap is not None and not self._closed:
            # an interrupted flight says so in its own log, where a reviewer will look
            name = exc_type.__name__
            detail = f": {exc}" if str(exc) else ""
            message = f"log closed early by {name}{detail}"
            # if the writer itself failed (disk full), the original error is the one to see
            with contextlib.suppress(Exception):
                self._write(
                    schemas.EVENTS.name,
                    self._last_ns,
                    event_message(self._last_ns, EventLevel.ERROR, message),
                )
        self.close()

    # -- messages ----------------------------------------------------------------------------

    def _write(self, topic: str, log_time_ns: int, message: dict[str, Any]) -> None:
        self._put(self._channels.get(topic, _not_open), log_time_ns, _encode(message))

    def _put(self, log: _Log, log_time_ns: int, data: bytes) -> None:
        """One encoded message on a channel: every message's way into the file (the hot path:
        :meth:`_call`'s work, inline)."""
        if self._closed or self._mcap is None:
            raise LogError(f"{self.path}: the log is not open (use FlightLogWriter as `with`)")
        guard = self._guard
        guard.hold()
        try:
            log(data, log_time_ns)
        finally:
            guard.done()
        if self._file.error is not None:  # type: ignore[union-attr]
            raise self._file.error  # type: ignore[union-attr]
        if log_time_ns > self._last_ns:
            self._last_ns = log_time_ns
        if log_time_ns >= self._next_flush_ns:
            self._flush(log_time_ns)

    def _flush(self, log_time_ns: int) -> None:
        """End the chunk: what a hard crash can lose."""
        assert self._mcap is not None
        self._call(self._mcap.flush)
        self._next_flush_ns = log_time_ns + _ns(FLUSH_EVERY_S)

    def write_scenario(self, scenario_dict: dict[str, Any]) -> None:
        """``/scenario`` at t = 0: the resolved scenario, ``Scenario.to_dict()``; one the reader
        could not parse back is refused (LogError) rather than logged."""
        try:
            parse_scenario(scenario_dict, "/scenario")
        except ScenarioError as e:
            raise LogError(f"{self.path}: {e}") from None
        self._write(schemas.SCENARIO.name, 0, scenario_dict)

    def write_route(self, geojson_feature_collection: dict[str, Any]) -> None:
        """``/route`` at t = 0: the map layers (:func:`logs.layers.map_layers`), lon/lat."""
        payload = json.dumps(geojson_feature_collection, separators=(",", ":"))
        self._write(schemas.ROUTE.name, 0, {"geojson": payload})

    def write_message(self, topic: Topic, t_s: float, message: dict[str, Any]) -> None:
        """A message on a topic beside SPEC.md's (``fitl convert``'s ``/source``, attitude,
        airspeed), its JSON schema ``topic.schema`` from ``logs/data``; its channel is made
        with its first message."""
        log = self._channels.get(topic.name)
        if log is None and self._context is not None and not self._closed:
            log = self._channels[topic.name] = channel_log(topic, self._context)
        self._put(log or _not_open, _ns(t_s), _encode(message))

    def write_fix(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """``/aircraft/fix``: WGS84 position for Foxglove's Map panel; altitude above MSL."""
        ns = _ns(t_s)
        sec, nsec = divmod(ns, 1_000_000_000)
        values = (sec, nsec, lat_deg, lon_deg, alt_m)
        self._put(self._fix, ns, _encode(_fix_message(*values)))

    def write_state(
        self,
        t_s: float,
        x_m: float,
        y_m: float,
        alt_m: float,
        airspeed_mps: float,
        groundspeed_mps: float,
        roll_deg: float,
        pitch_deg: float,
        heading_deg: float,
        throttle: float,
        waypoint: int,
        crosstrack_m: float,
        separation_m: float | None = None,
    ) -> None:
        """``/aircraft/state``; ``x_m, y_m`` in the scenario's local frame.

        ``separation_m`` (beyond SPEC.md; the writer's caller computes it) is for Foxglove's
        Plot panel, which cannot compute a distance to the line; the checker recomputes it and
        never reads this field.
        """
        values = (t_s, x_m, y_m, alt_m, airspeed_mps, groundspeed_mps, roll_deg, pitch_deg,
                  heading_deg, throttle, waypoint, crosstrack_m, separation_m)  # fmt: skip
        self._put(self._state, _ns(t_s), _encode(_state_message(*values)))

    def write_link(
        self,
        t_s: float,
        station: str | None,
        distance_m: float | None,
        pathloss_db: float | None,
        snr_db: float | None,
        rate_mbps: float,
        buffer_mb: float,
        dropped_mb: float,
    ) -> None:
        """``/link``: serving station (None: none in range), link budget, buffer state."""
        values = (t_s, station, distance_m, pathloss_db, snr_db, rate_mbps, buffer_mb, dropped_mb)
        self._put(self._link, _ns(t_s), _encode(_link_message(*values)))

    def write_samples(
        self,
        samples: Samples,
        start: int = 0,
        stop: int | None = None,
        events: Sequence[IndexedEvent] = (),
    ) -> None:
        """``samples[start:stop]``, each as its ``/aircraft/fix``, ``/aircraft/state`` and
        ``/link`` (what :meth:`write_fix`, :meth:`write_state` and :meth:`write_link` write),
        in time order, and ``events`` among them: ``(i, t_s, level, message)`` is written
        (as :meth:`write_event`) just before sample ``i``, or after the last if ``i`` is
        ``stop``; in order of ``i``. A Ctrl-C waits for the batch (a few milliseconds a hundred
        samples)."""
        if self._closed or self._mcap is None:
            raise LogError(f"{self.path}: the log is not open (use FlightLogWriter as `with`)")
        start, stop, _ = slice(start, stop).indices(len(samples))
        before = [e[0] for e in events]
        if before != sorted(before) or not all(start <= i <= max(start, stop) for i in before):
            raise LogError(f"events out of order or outside samples {start}:{stop}: {before}")
        rows = slice(start, stop)
        t = samples.t_s[rows]
        if not len(t):
            for _, at_s, level, message in events:
                self.write_event(at_s, level, message)
            return
        if not np.all(t >= 0.0):  # also catches NaN
            bad = t[~(t >= 0.0)][0]
            raise LogError(f"log time must be a finite number >= 0 s, got {bad}")
        ns = np.round(t * 1e9).astype(np.int64)  # as _ns: round half to even
        sec, nsec = np.divmod(ns, 1_000_000_000)
        floats = [t] + [getattr(samples, name)[rows] for name in _SAMPLE_FLOATS]
        station = samples.station[rows]
        plain_station = {name: _plain_string(name) for name in set(station)}  # a few names
        plain = _plain_rows(floats) & np.array(list(map(plain_station.__getitem__, station)))
        (t_s, lat, lon, alt, x, y, air, ground, roll, pitch, heading, throttle, cross, sep, d_m,
         loss, snr, rate, buf, drop) = (c.tolist() for c in floats)  # fmt: skip
        waypoint = samples.waypoint[rows].tolist()
        # the Structs built by map, in C, each topic's encoded in one call: a Python loop
        # building and encoding them one by one was most of the batch's time
        stamps = map(_Stamp, sec.tolist(), nsec.tolist())
        fixes = _json_lines(map(_Fix, stamps, repeat(FIX_FRAME_ID), lat, lon, alt,
                                repeat(_NO_COVARIANCE), repeat(0)))  # fmt: skip
        states = _json_lines(map(_State, t_s, x, y, alt, air, ground, roll, pitch, heading,
                                 throttle, waypoint, cross, sep))  # fmt: skip
        links = _json_lines(map(_Link, t_s, station, d_m, loss, snr, rate, buf, drop))
        log_fix, log_state, log_link, file = self._fix, self._state, self._link, self._file
        assert file is not None
        guard = self._guard
        guard.hold()
        written_ns = self._last_ns
        pending = iter(events)
        event = next(pending, None)
        try:
            for i, (t_ns, fast, fix, state, link) in enumerate(
                zip(ns.tolist(), plain.tolist(), fixes, states, links, strict=True)
            ):
                while event is not None and event[0] == start + i:
                    self.write_event(*event[1:])
                    event = next(pending, None)
                if fast:
                    log_fix(fix, t_ns)
                    log_state(state, t_ns)
                    log_link(link, t_ns)
                    if t_ns >= self._next_flush_ns:
                        self._flush(t_ns)
                else:
                    ti = t_s[i]
                    self.write_fix(ti, lat[i], lon[i], alt[i])
                    self.write_state(ti, x[i], y[i], alt[i], air[i], ground[i], roll[i],
                                     pitch[i], heading[i], throttle[i], waypoint[i], cross[i],
                                     sep[i])  # fmt: skip
                    self.write_link(ti, station[i], d_m[i], loss[i], snr[i], rate[i], buf[i],
                                    drop[i])  # fmt: skip
                written_ns = t_ns
            for _, at_s, level, message in [] if event is None else [event, *pending]:
                self.write_event(at_s, level, message)  # after the last sample
        finally:
            # before a held Ctrl-C raises: the log's closing event is timed by it
            self._last_ns = max(self._last_ns, written_ns)
            guard.done()
        if file.error is not None:
            raise file.error

    def write_event(self, t_s: float, level: EventLevel, message: str) -> None:
        """``/events`` (foxglove.Log). A loss of control should say "loss of control" in
        ``message`` (or be FATAL): that is what the checker looks for."""
        ns = _ns(t_s)
        self._write(schemas.EVENTS.name, ns, event_message(ns, level, message))


def event_message(log_time_ns: int, level: EventLevel, message: str) -> dict[str, Any]:
    """An ``/events`` message (foxglove.Log) at ``log_time_ns``."""
    return {
        "timestamp": _stamp(log_time_ns),
        "level": int(level),
        "message": message,
        "name": WRITER_NAME,
        "file": "",
        "line": 0,
    }


def encode_message(message: dict[str, Any]) -> bytes:
    """``message`` as the log writes it: compact JSON, a non-finite number as null."""
    return _encode(message)


class _InterruptGuard:
    """Hold Ctrl-C while a record is half-written, then raise it once the record is whole.

    A KeyboardInterrupt lands between any two bytecodes, and the SDK's writer calls back into
    Python (:class:`_AppendOnlyFile`) as it writes: one landing there would leave a torn record
    and cost every message after it. Outside a write, Ctrl-C behaves exactly as before (the
    previous handler runs at once). Only the main thread may set signal handlers; elsewhere
    this does nothing.
    """

    @classmethod
    def inactive(cls) -> _InterruptGuard:
        return cls(install=False)

    def __init__(self, *, install: bool = True) -> None:
        self.active = install and threading.current_thread() is threading.main_thread()
        self._depth = 0  # writes in progress (close() nests message writes)
        self._pending: tuple[int, FrameType | None] | None = None
        self._previous: Any = signal.getsignal(signal.SIGINT) if self.active else None
        if self.active:
            signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self._depth:
            self._pending = (signum, frame)
        else:
            self._forward(signum, frame)

    def _forward(self, signum: int, frame: FrameType | None) -> None:
        if callable(self._previous):
            self._previous(signum, frame)
        elif self._previous != signal.SIG_IGN:
            raise KeyboardInterrupt

    def hold(self) -> None:
        """Start of a write: a Ctrl-C now waits for :meth:`done`."""
        self._depth += 1

    def done(self) -> None:
        """End of a write: raise a Ctrl-C that arrived during it."""
        self._depth -= 1
        if self._depth == 0 and self._pending is not None:
            pending, self._pending = self._pending, None
            self._forward(*pending)

    def restore(self) -> None:
        if self.active:
            self.active = False
            previous = self._previous if self._previous is not None else signal.SIG_DFL
            signal.signal(signal.SIGINT, previous)
