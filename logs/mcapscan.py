"""One pass over an MCAP file's records: the messages of each topic, and every sign of damage.

A verdict is only as good as its evidence (SPEC.md "Check report": ``evidence``), so the pass
verifies everything the format lets it verify, and says where: each chunk's CRC (and its
declared size), the data section's CRC (``DataEnd``), the footer, the summary section's CRC,
the chunk indexes and statistics against the chunks actually read, and that the file ends with
its footer and closing magic. What it cannot read whole is a :class:`Damage`, with the log-time
range it costs when that is known; the messages it could read are kept, so a damaged log is
still checked for what it shows.

Why not :class:`mcap.stream_reader.StreamReader`: it parses every record in pure Python (the
message index records too, which a checker never needs), ~5x slower than this walk over the
framing, and it stops at the first bad chunk. Record bodies other than messages are still
parsed by the ``mcap`` package's own record classes; a message's fixed header (MCAP spec:
channel_id u16, sequence u32, log_time u64, publish_time u64, then the data) is read here
because that loop is the reader's hot path.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, DataEnd, Footer, Schema, Statistics

from .errors import LogError, LogLimitError

MAGIC = b"\x89MCAP0\r\n"
# Bounds on what one file may make the reader hold (hostile logs): fitl's own chunks are
# 512 KiB, and two million messages is a 10 Hz flight of over 18 hours.
MAX_CHUNK_BYTES = 64 * 1024 * 1024
MAX_MESSAGES = 2_000_000

_RECORD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_RECORD_AND_MESSAGE = struct.Struct("<BQHIQQ")
_FOOTER_FIELDS_BYTES = 8 + 8  # summary_start, summary_offset_start: inside the summary CRC


@dataclass(frozen=True)
class Damage:
    """A part of the file that could not be read whole: ``what`` says what and where (bytes);
    ``t_start_s``/``t_end_s`` the log times it costs, None where the file does not say.
    ``lost_s``: the seconds of log time whose messages are all lost (a chunk that could not be
    read at all), None where that is not known (a cut file's rest, a chunk read in part)."""

    what: str
    t_start_s: float | None = None
    t_end_s: float | None = None
    lost_s: float | None = None


@dataclass
class TopicMessages:
    """The messages of one topic, in file order: log times (ns) and, if kept, the payloads.
    ``schema``: the schema record of its (first) channel, None for schema id 0 or one never
    declared; what a protobuf or ROS 2 decoder is made from."""

    topic: str
    schema_name: str
    encoding: str
    times_ns: list[int] = field(default_factory=list)
    payloads: list[bytes] | None = None
    schema: Schema | None = None


@dataclass(frozen=True)
class Scan:
    topics: dict[str, TopicMessages]
    damage: tuple[Damage, ...]
    complete: bool  # the footer and the closing magic were read
    message_count: int


@dataclass(frozen=True)
class _ChunkSeen:
    length: int  # the whole record, opcode and length prefix included
    start_ns: int
    end_ns: int
    compressed_bytes: int


class _Walk:
    """The state of one pass: channels, per-topic sinks, damage, what the summary must match."""

    def __init__(self, label: str, keep_payloads: Callable[[str], bool]) -> None:
        self.label = label
        self.keep_payloads = keep_payloads
        self.schemas: dict[int, Schema] = {}  # a channel's schema id 0: none (MCAP allows it)
        # channel id -> the appends of its topic's times and payloads (None: not kept)
        self.sinks: dict[int, tuple[Callable[[int], None], Callable[[bytes], None] | None]] = {}
        self.topics: dict[str, TopicMessages] = {}
        self.damage: list[Damage] = []
        self.chunks: dict[int, _ChunkSeen] = {}
        self.count = 0
        self.orphans = 0  # messages of a channel never declared

    @property
    def last_ns(self) -> int | None:
        """The latest log time read (ns), None before any message."""
        return max((max(t.times_ns) for t in self.topics.values() if t.times_ns), default=None)

    def schema(self, record: Schema) -> None:
        self.schemas[record.id] = record

    def channel(self, record: Channel) -> None:
        sink = self.topics.get(record.topic)
        if sink is None:
            keep = self.keep_payloads(record.topic)
            schema = self.schemas.get(record.schema_id)
            unnamed = "" if record.schema_id == 0 else "?"
            sink = TopicMessages(
                record.topic,
                unnamed if schema is None else schema.name,
                record.message_encoding,
                payloads=[] if keep else None,
                schema=schema,
            )
            self.topics[record.topic] = sink
        payloads = sink.payloads.append if sink.payloads is not None else None
        self.sinks[record.id] = (sink.times_ns.append, payloads)

    def records(self, data: Any, start: int, end: int, where: str) -> str | None:
        """Walk the records in ``data[start:end]``; None, or why the walk had to stop there.

        The hot loop of the reader: a message's record header and fixed fields are one
        unpack, each channel's appends are looked up once per message, and the opcodes are
        plain ints (comparing an int with an IntEnum member is several times slower)."""
        unpack_message, unpack_record = _RECORD_AND_MESSAGE.unpack_from, _RECORD.unpack_from
        sinks = self.sinks
        message, head, shortest = int(Opcode.MESSAGE), _RECORD.size + _MESSAGE.size, _MESSAGE.size
        count, orphans = 0, 0
        pos = start
        problem = None
        while pos < end:
            if pos + head <= end:
                op, length, channel_id, _, log_time, _ = unpack_message(data, pos)
            elif pos + 9 <= end:
                op, length = unpack_record(data, pos)
            else:
                problem = f"{where}: a record header is cut at byte {pos}"
                break
            nxt = pos + 9 + length
            if nxt > end:
                problem = f"{where}: the record at byte {pos} runs past the end ({length} bytes)"
                break
            if op == message:
                if length < shortest:
                    problem = f"{where}: the message at byte {pos} is too short"
                    break
                count += 1
                sink = sinks.get(channel_id)
                if sink is None:
                    orphans += 1
                else:
                    add_time, add_payload = sink
                    add_time(log_time)
                    if add_payload is not None:
                        add_payload(data[pos + head : nxt])  # bytes: a slice of bytes or mmap
            elif op == Opcode.CHANNEL:
                self.channel(Channel.read(_stream(data, pos + 9, nxt)))
            elif op == Opcode.SCHEMA:
                self.schema(Schema.read(_stream(data, pos + 9, nxt)))
            elif op == 0:
                problem = f"{where}: byte {pos} does not start an MCAP record (opcode 0)"
                break
            pos = nxt
        self.count += count
        self.orphans += orphans
        # checked per chunk (at most MAX_CHUNK_BYTES): memory stays bounded all the same
        if self.count > MAX_MESSAGES:
            raise LogLimitError(
                f"{self.label}: more than {MAX_MESSAGES} messages: larger than fitl"
                " checks (a 10 Hz flight of over 18 hours)"
            )
        return problem

    def chunk(self, data: Any, pos: int, nxt: int) -> None:
        chunk = Chunk.read(_stream(data, pos + 9, nxt))
        self.chunks[pos] = _ChunkSeen(
            nxt - pos, chunk.message_start_time, chunk.message_end_time, len(chunk.data)
        )
        lost = (chunk.message_start_time / 1e9, chunk.message_end_time / 1e9)
        times = f"messages of log time {lost[0]:.1f}-{lost[1]:.1f} s lost"
        try:
            inner = _decompress(chunk)
        except _BadChunk as e:
            what = f"the chunk at byte {pos} {e}: {times}"
            self.damage.append(Damage(what, *lost, max(lost[1] - lost[0], 0.0)))
            return
        if chunk.uncompressed_crc != 0 and zlib.crc32(inner) != chunk.uncompressed_crc:
            what = f"the chunk at byte {pos} fails its CRC: {times}"
            self.damage.append(Damage(what, *lost, max(lost[1] - lost[0], 0.0)))
            return
        problem = self.records(inner, 0, len(inner), f"the chunk at byte {pos}")
        if problem:
            self.damage.append(Damage(f"{problem}: {times}", *lost))


class _BadChunk(Exception):
    pass


def _stream(data: Any, start: int, end: int) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(data[start:end]))


def _decompress(chunk: Chunk) -> bytes:
    size = chunk.uncompressed_size
    if size > MAX_CHUNK_BYTES:
        raise _BadChunk(f"declares {size} bytes uncompressed (more than {MAX_CHUNK_BYTES})")
    try:
        if chunk.compression == "zstd":
            out = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=size)
        elif chunk.compression == "lz4":
            out = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size)
        elif chunk.compression == "":
            out = chunk.data
        else:
            raise _BadChunk(f"uses compression {chunk.compression!r} (SPEC.md: zstd or lz4)")
    except (zstandard.ZstdError, RuntimeError, ValueError) as e:
        raise _BadChunk(f"does not decompress ({e})") from None
    if len(out) != size:
        raise _BadChunk(f"decompresses to {len(out)} bytes, not the {size} it declares")
    return out


def scan(data: Any, label: str, keep_payloads: Callable[[str], bool]) -> Scan:
    """Walk the MCAP file held in ``data`` (bytes or an mmap; magic already checked).

    ``keep_payloads(topic)`` says which topics' message payloads to keep (the others keep
    their log times only). Raises :class:`LogError` past :data:`MAX_MESSAGES` messages.
    """
    walk = _Walk(label, keep_payloads)
    size = len(data)
    pos = len(MAGIC)
    summary_at: int | None = None  # where the summary section starts: right after DataEnd
    footer: tuple[int, Footer] | None = None
    chunk_indexes: list[ChunkIndex] = []
    statistics: Statistics | None = None
    stop: str | None = None
    while pos < size:
        if pos + 9 > size:
            stop = f"the file ends inside a record header at byte {pos}"
            break
        op, length = _RECORD.unpack_from(data, pos)
        nxt = pos + 9 + length
        if nxt > size:
            stop = f"the file ends inside the record at byte {pos} ({length} bytes declared)"
            break
        try:
            if op == Opcode.CHUNK:
                walk.chunk(data, pos, nxt)
            elif op == Opcode.FOOTER:
                footer = (pos, Footer.read(_stream(data, pos + 9, nxt)))
                pos = nxt
                break
            elif op == Opcode.DATA_END:
                summary_at = nxt
                crc = DataEnd.read(_stream(data, pos + 9, nxt)).data_section_crc
                if crc != 0 and zlib.crc32(memoryview(data)[:pos]) != crc:
                    walk.damage.append(Damage(f"the data section fails its CRC (bytes 0-{pos})"))
            elif op == Opcode.CHUNK_INDEX:
                chunk_indexes.append(ChunkIndex.read(_stream(data, pos + 9, nxt)))
            elif op == Opcode.STATISTICS:
                statistics = Statistics.read(_stream(data, pos + 9, nxt))
            elif op in (Opcode.MESSAGE, Opcode.CHANNEL, Opcode.SCHEMA) or op == 0:
                stop = walk.records(data, pos, nxt, "the data section")
                if stop:
                    break
        except LogError:
            raise
        except Exception as e:  # a body that does not parse (a flipped length inside it)
            what = (
                f"the record at byte {pos} (opcode 0x{op:02x}) is unreadable ({type(e).__name__})"
            )
            walk.damage.append(Damage(what))
        pos = nxt

    complete = footer is not None and bytes(data[pos : pos + len(MAGIC)]) == MAGIC
    if footer is not None and not complete:
        walk.damage.append(Damage(f"no closing magic after the footer at byte {footer[0]}"))
    if footer is None:
        last_ns = walk.last_ns
        t = None if last_ns is None else last_ns / 1e9
        last = "" if t is None else f"; the last message read is at log time {t:.1f} s"
        reason = stop or f"the file ends at byte {size}"
        what = f"{reason}, before its footer: the rest of the log is lost{last}"
        walk.damage.append(Damage(what, t, t))
    else:
        walk.damage += _summary_damage(
            data, footer, summary_at, chunk_indexes, statistics, walk.chunks, walk.count
        )
    if walk.orphans:
        walk.damage.append(Damage(f"{walk.orphans} messages on channels never declared"))
    return Scan(walk.topics, tuple(walk.damage), complete, walk.count)


def _summary_damage(
    data: Any,
    footer: tuple[int, Footer],
    summary_at: int | None,
    indexes: list[ChunkIndex],
    statistics: Statistics | None,
    chunks: dict[int, _ChunkSeen],
    count: int,
) -> list[Damage]:
    """What an indexed reader (Foxglove's) would trip on: the footer, the summary's CRC, chunk
    indexes that point at no chunk or disagree with it, statistics that miscount."""
    at, f = footer
    out = []
    if summary_at is None:
        out.append(Damage("no DataEnd record before the footer"))
    if f.summary_start != 0:
        if f.summary_start != summary_at or f.summary_start > at:
            return [*out, Damage(f"the footer's summary_start ({f.summary_start}) is wrong")]
        if f.summary_crc != 0:
            end = at + 9 + _FOOTER_FIELDS_BYTES
            if zlib.crc32(memoryview(data)[f.summary_start : end]) != f.summary_crc:
                what = f"the summary section (bytes {f.summary_start}-{at}) fails its CRC"
                out.append(Damage(what))
        if f.summary_offset_start != 0 and not f.summary_start <= f.summary_offset_start <= at:
            what = f"the footer's summary_offset_start ({f.summary_offset_start}) is wrong"
            out.append(Damage(what))
    elif f.summary_offset_start != 0 or f.summary_crc != 0:
        out.append(Damage("the footer declares a summary offset or CRC but no summary"))
    for ix in indexes:
        seen = chunks.get(ix.chunk_start_offset)
        if seen is None or (seen.length, seen.start_ns, seen.end_ns, seen.compressed_bytes) != (
            ix.chunk_length,
            ix.message_start_time,
            ix.message_end_time,
            ix.compressed_size,
        ):
            out.append(
                Damage(
                    f"the chunk index of byte {ix.chunk_start_offset} does not match a chunk",
                    ix.message_start_time / 1e9,
                    max(ix.message_start_time, ix.message_end_time) / 1e9,
                )
            )
    if indexes and len(indexes) != len(chunks):
        out.append(Damage(f"the summary indexes {len(indexes)} chunks, the file has {len(chunks)}"))
    if statistics is not None and (
        statistics.message_count != count or statistics.chunk_count != len(chunks)
    ):
        out.append(
            Damage(
                f"the statistics count {statistics.message_count} messages in"
                f" {statistics.chunk_count} chunks; the file holds {count} in {len(chunks)}"
            )
        )
    return out
