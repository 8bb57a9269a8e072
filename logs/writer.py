"""The streaming flight-log writer: MCAP, JSON messages, jsonschema schemas, zstd chunks.

A flight can end any way (goal, crash, exception, Ctrl-C); the log must stay a valid MCAP
file in every case, so the writer is a context manager that always finalizes, and it writes to
``PATH.PID.tmp`` (unique per process: concurrent flights never share one) and renames on close:
a reader never sees a half-written file under the final name. Chunks are also closed every
:data:`FLUSH_EVERY_S` of simulation time, so even a process killed outright (SIGKILL, power
loss) leaves a ``.tmp`` whose finished chunks read back (:func:`logs.reader.read_log` flags it
``truncated``).

The flight loop calls this at 10-50 Hz: a message is one ``json.dumps`` of a small dict, with no
per-message schema validation.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
from enum import Enum
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from scenarios import ScenarioError, parse_scenario

from . import schemas
from .errors import LogError
from .schemas import EventLevel, Topic

FLUSH_EVERY_S = 5.0  # sim time between forced chunk ends: what a hard crash can lose at most
CHUNK_SIZE_BYTES = 512 * 1024
WRITER_NAME = "fitl"


class Compression(Enum):
    """Chunk compression; SPEC.md allows zstd or lz4 (none is for tests and other writers)."""

    ZSTD = CompressionType.ZSTD
    LZ4 = CompressionType.LZ4
    NONE = CompressionType.NONE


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
        self._stream: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._last_ns = 0
        self._next_flush_ns = _ns(FLUSH_EVERY_S)
        self._closed = False
        self._guard = _InterruptGuard.inactive()

    # -- lifecycle ---------------------------------------------------------------------------

    def open(self) -> FlightLogWriter:
        if self._mcap is not None:
            return self
        try:
            self._stream = open(self.tmp_path, "wb")  # noqa: SIM115 (closed in close())
        except OSError as e:
            raise LogError(f"{self.tmp_path}: cannot write: {e.strerror}") from None
        # the data-section CRC (off by default in mcap) makes any flipped bit outside the
        # chunks' contents detectable too: a checker must never pass a damaged log
        self._mcap = Writer(
            self._stream,
            chunk_size=self._chunk_size,
            compression=self._compression.value,
            enable_data_crcs=True,
        )
        self._guard = _InterruptGuard()
        self._mcap.start(profile="", library=WRITER_NAME)
        for topic in schemas.TOPICS:
            self._channels[topic.name] = self._register(topic)
        return self

    def _register(self, topic: Topic) -> int:
        assert self._mcap is not None
        schema_id = self._mcap.register_schema(
            name=topic.schema,
            encoding=schemas.SCHEMA_ENCODING,
            data=schemas.schema_bytes(topic.schema),
        )
        channel_id = self._mcap.register_channel(
            topic=topic.name, message_encoding=schemas.MESSAGE_ENCODING, schema_id=schema_id
        )
        self._sequence[channel_id] = 0
        return channel_id

    def close(self) -> None:
        """Finalize the MCAP (summary, footer) and rename ``PATH.PID.tmp`` to ``PATH``."""
        if self._closed or self._mcap is None or self._stream is None:
            return
        guard = self._guard
        guard.hold()
        try:
            self._closed = True
            try:
                self._mcap.finish()
            finally:
                self._stream.close()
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
        if self._mcap is None or self._closed:
            raise LogError(f"{self.path}: the log is not open (use FlightLogWriter as `with`)")
        self._add(self._channels[topic], log_time_ns, message)
        self._maybe_flush(log_time_ns)

    def _maybe_flush(self, log_time_ns: int) -> None:
        if log_time_ns >= self._next_flush_ns:
            assert self._mcap is not None
            self._guard.hold()
            try:
                self._mcap.flush()
            finally:
                self._guard.done()
            self._next_flush_ns = log_time_ns + _ns(FLUSH_EVERY_S)

    def _add(self, channel_id: int, log_time_ns: int, message: dict[str, Any]) -> None:
        assert self._mcap is not None
        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + 1
        data = _encode(message)
        self._guard.hold()
        try:
            self._mcap.add_message(channel_id, log_time_ns, data, log_time_ns, seq)
        finally:
            self._guard.done()
        if log_time_ns > self._last_ns:
            self._last_ns = log_time_ns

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
        self._write(
            schemas.FIX.name,
            ns,
            {
                "timestamp": _stamp(ns),
                "frame_id": "aircraft",
                "latitude": lat_deg,
                "longitude": lon_deg,
                "altitude": alt_m,
                "position_covariance": [0.0] * 9,
                "position_covariance_type": 0,  # UNKNOWN: the simulator's truth, no estimate
            },
        )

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
        self._write(
            schemas.STATE.name,
            _ns(t_s),
            {
                "t_s": t_s,
                "x_m": x_m,
                "y_m": y_m,
                "alt_m": alt_m,
                "airspeed_mps": airspeed_mps,
                "groundspeed_mps": groundspeed_mps,
                "roll_deg": roll_deg,
                "pitch_deg": pitch_deg,
                "heading_deg": heading_deg,
                "throttle": throttle,
                "waypoint": waypoint,
                "crosstrack_m": crosstrack_m,
                "separation_m": separation_m,
            },
        )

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
        self._write(
            schemas.LINK.name,
            _ns(t_s),
            {
                "t_s": t_s,
                "station": station,
                "distance_m": distance_m,
                "pathloss_db": pathloss_db,
                "snr_db": snr_db,
                "rate_mbps": rate_mbps,
                "buffer_mb": buffer_mb,
                "dropped_mb": dropped_mb,
            },
        )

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
