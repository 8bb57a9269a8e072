"""The streaming flight-log writer: MCAP, JSON messages, jsonschema schemas, zstd chunks.

The MCAP records are written by the Foxglove SDK's writer (``foxglove-sdk``: Rust, ~10x
cheaper per message than the ``mcap`` package's pure-Python one), through an explicit
:class:`foxglove.Context` per log (no global state, no server, no threads).

A flight can end any way (goal, crash, exception, Ctrl-C); the log must stay a valid MCAP
file in every case, so the writer is a context manager that always finalizes, and it writes to
``PATH.PID.tmp`` (unique per process: concurrent flights never share one) and renames on close:
a reader never sees a half-written file under the final name. Chunks are also closed every
:data:`FLUSH_EVERY_S` of simulation time, so even a process killed outright (SIGKILL, power
loss) leaves a ``.tmp`` whose finished chunks read back (:func:`logs.reader.read_log` flags it
``truncated``).

The flight loop calls this at 10-50 Hz, three messages a sample: the fixed-shape ones (fix,
state, link) are one ``%``-format each (:class:`_Template`), byte for byte what ``json.dumps``
writes, with no per-message schema validation; the rest are ``json.dumps`` of a small dict.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import threading
from collections.abc import Callable
from enum import Enum
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from foxglove import Channel, Context, Schema, open_mcap
from foxglove.mcap import MCAPCompression, MCAPWriteOptions, MCAPWriter

from scenarios import ScenarioError, parse_scenario

from . import schemas
from .errors import LogError
from .schemas import EventLevel, Topic

FLUSH_EVERY_S = 5.0  # sim time between forced chunk ends: what a hard crash can lose at most
CHUNK_SIZE_BYTES = 512 * 1024
WRITER_NAME = "fitl"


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
    # the message, so non-finite numbers become null. The scan of the text is cheaper than
    # testing every float of every message.
    text = _ENCODER.encode(message)
    if "NaN" in text or "Infinity" in text:
        text = _ENCODER.encode(_finite_or_none(message))
    return text.encode()


# one encoder for every message: json.dumps with options builds a new one per call
_ENCODER = json.JSONEncoder(separators=(",", ":"), check_circular=False)

# what str() makes of a Python int or a finite float (its repr, which is also json's text of it),
# or the null a template's caller puts for None
_NUMBER_TEXT = r"(?:-?[0-9][-+.0-9e]*|null)"
_STRING_TEXT = r'(?:null|"[^"\\]*(?:\\.[^"\\]*)*")'  # a JSON string, as json encodes one


class _Template:
    """A message of fixed shape as one ``%``-format: the bytes ``json.dumps`` (compact
    separators) writes for its dict, at a fraction of the cost.

    Made by :meth:`of` from the function that builds the message's dict, so the two cannot
    drift apart. ``kinds``: per value, ``"number"`` (``str()`` of an int or a finite float is
    json's text of it) or ``"string"`` (the caller passes it JSON-encoded, :func:`_json_text`).
    A caller passes ``"null"`` for a None it means. A value whose text is not that (NaN, an
    infinity, None, any other type) fails the pattern and :meth:`render` returns None: the
    caller then takes the dict path, which writes nulls for what JSON cannot hold."""

    def __init__(self, format: str, kinds: tuple[str, ...]) -> None:
        literals = format.split("%s")
        if len(literals) != len(kinds) + 1:
            raise ValueError("one kind per %s")
        slots = {"number": _NUMBER_TEXT, "string": _STRING_TEXT}
        pattern = re.escape(literals[0].replace("%%", "%"))
        for kind, literal in zip(kinds, literals[1:], strict=True):
            pattern += slots[kind] + re.escape(literal.replace("%%", "%"))
        self.format = format
        self._pattern = re.compile(pattern)

    @classmethod
    def of(cls, message: Callable[..., dict[str, Any]], kinds: tuple[str, ...]) -> _Template:
        """The template of ``message(*values)``: its JSON with a marker string per value."""
        marks = [f"\x00{i}\x00" for i in range(len(kinds))]
        text = _ENCODER.encode(message(*marks)).replace("%", "%%")
        for mark in marks:
            text = text.replace(_json_text(mark), "%s")
        return cls(text, kinds)

    def render(self, values: tuple[Any, ...]) -> bytes | None:
        text = self.format % values
        return text.encode() if self._pattern.fullmatch(text) else None


def _json_text(value: str | None) -> str:
    """A string value's JSON text, as the encoder writes it (``null`` for None)."""
    return "null" if value is None else json.encoder.encode_basestring_ascii(value)


def _null(value: Any) -> Any:
    """A nullable number for a :class:`_Template`: ``null`` for None."""
    return "null" if value is None else value


def _fix_message(sec: Any, nsec: Any, lat_deg: Any, lon_deg: Any, alt_m: Any) -> dict[str, Any]:
    return {
        "timestamp": {"sec": sec, "nsec": nsec},
        "frame_id": "aircraft",
        "latitude": lat_deg,
        "longitude": lon_deg,
        "altitude": alt_m,
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,  # UNKNOWN: the simulator's truth, no estimate
    }


def _fields_message(fields: tuple[str, ...]) -> Callable[..., dict[str, Any]]:
    """The dict builder of a message whose values are ``fields``, in that order."""
    return lambda *values: dict(zip(fields, values, strict=True))


_STATE_MESSAGE_FIELDS = (*schemas.STATE_FIELDS, "separation_m")
_state_message = _fields_message(_STATE_MESSAGE_FIELDS)
_link_message = _fields_message(schemas.LINK_FIELDS)
_FIX_TEMPLATE = _Template.of(_fix_message, ("number",) * 5)
_STATE_TEMPLATE = _Template.of(_state_message, ("number",) * len(_STATE_MESSAGE_FIELDS))
_LINK_TEMPLATE = _Template.of(
    _link_message,
    tuple("string" if name == "station" else "number" for name in schemas.LINK_FIELDS),
)


_Log = Callable[[bytes, int], None]  # a channel's log(data, log_time_ns)


def _not_open(data: bytes, log_time_ns: int) -> None:
    raise AssertionError("unreachable: _put refuses a log that is not open")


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

    def open(self) -> FlightLogWriter:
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
        )
        context = self._context = Context()  # held: the channels close with it
        self._guard = _InterruptGuard()
        self._mcap = self._call(open_mcap, self._file, context=context, writer_options=options)
        for topic in schemas.TOPICS:
            self._channels[topic.name] = self._channel(topic, context)
        self._fix = self._channels[schemas.FIX.name]
        self._state = self._channels[schemas.STATE.name]
        self._link = self._channels[schemas.LINK.name]
        return self

    @staticmethod
    def _channel(topic: Topic, context: Context) -> _Log:
        schema = Schema(
            name=topic.schema,
            encoding=schemas.SCHEMA_ENCODING,
            data=schemas.schema_bytes(topic.schema),
        )
        channel = Channel(
            topic.name, schema=schema, message_encoding=schemas.MESSAGE_ENCODING, context=context
        )
        # the SDK records a channel (and its schema) in the file with the channel's first
        # message; the sequence numbers are the SDK's (1, 2, ... per channel); publish_time
        # is the log time
        return channel.base.log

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
                    self._event(self._last_ns, EventLevel.ERROR, message),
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
            self._call(self._mcap.flush)  # ends the chunk: what a hard crash can lose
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

    def write_fix(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """``/aircraft/fix``: WGS84 position for Foxglove's Map panel; altitude above MSL."""
        ns = _ns(t_s)
        sec, nsec = divmod(ns, 1_000_000_000)
        values = (sec, nsec, lat_deg, lon_deg, alt_m)
        self._put(self._fix, ns, _FIX_TEMPLATE.render(values) or _encode(_fix_message(*values)))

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
        data = _STATE_TEMPLATE.render((*values[:-1], _null(separation_m)))
        self._put(self._state, _ns(t_s), data or _encode(_state_message(*values)))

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
        data = _LINK_TEMPLATE.render((t_s, _json_text(station), _null(distance_m),
                                      _null(pathloss_db), _null(snr_db), rate_mbps, buffer_mb,
                                      dropped_mb))  # fmt: skip
        self._put(self._link, _ns(t_s), data or _encode(_link_message(*values)))

    def write_event(self, t_s: float, level: EventLevel, message: str) -> None:
        """``/events`` (foxglove.Log). A loss of control should say "loss of control" in
        ``message`` (or be FATAL): that is what the checker looks for."""
        ns = _ns(t_s)
        self._write(schemas.EVENTS.name, ns, self._event(ns, level, message))

    @staticmethod
    def _event(log_time_ns: int, level: EventLevel, message: str) -> dict[str, Any]:
        return {
            "timestamp": _stamp(log_time_ns),
            "level": int(level),
            "message": message,
            "name": WRITER_NAME,
            "file": "",
            "line": 0,
        }


class _InterruptGuard:
    """Hold Ctrl-C while a record is half-written, then raise it once the record is whole.

    A KeyboardInterrupt lands between any two bytecodes, and mcap's writer is pure Python: one
    landing inside ``add_message`` or ``finish`` would leave a torn record and cost every
    message after it. Outside a write, Ctrl-C behaves exactly as before (the previous handler
    runs at once). Only the main thread may set signal handlers; elsewhere this does nothing.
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
