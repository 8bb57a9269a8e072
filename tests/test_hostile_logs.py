"""Hostile flight logs (issue 9, "verdicts that cannot be fooled"): one real clean flight cut,
bit-flipped, thinned, or rewritten with hostile content, then `fitl check` in a child process.

A log that lost data must never pass: every case exits 1 (evidence of the loss) or 2 (nothing
left to check, one line on stderr), never 0 and never a traceback. ``CASES`` is the table
(tests/hostile.py's format) that bench/hostile.py tallies; the in-process sweep below runs the
same cuts and flips on a synthetic log, fast, and asserts the ``evidence`` finding itself.
"""

from __future__ import annotations

import json
import shutil
import struct
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.writer import CompressionType, Writer

from logs import ViolationKind, check_log, read_log
from logs.mcapscan import MAX_MESSAGES
from logs.synthetic import synthetic_flight, write_flight
from scenarios import parse_scenario
from tests.hostile import HostileCase, assert_clean

LOG = "flight.mcap"
N_CUTS, N_FLIPS = 10, 20
MAGIC = b"\x89MCAP0\r\n"


# -- the structure of a log: where its chunks, summary and footer are --------------------------


def records(data: bytes, start: int, end: int) -> Iterator[tuple[int, int, int]]:
    """(offset, opcode, record length) of each record in ``data[start:end]``."""
    pos = start
    while pos + 9 <= end:
        op, length = struct.unpack_from("<BQ", data, pos)
        yield pos, op, 9 + length
        pos += 9 + length


def layout(data: bytes) -> dict[str, int]:
    """Byte offsets in a whole fitl log: the end of its first chunk (the one holding /scenario),
    the summary's start, its first chunk index, the footer."""
    footer = len(data) - len(MAGIC) - 29  # opcode, length, 8 + 8 + 4 bytes of fields
    summary = struct.unpack_from("<Q", data, footer + 9)[0]
    chunks = [(pos, n) for pos, op, n in records(data, len(MAGIC), summary) if op == 0x06]
    index = next(pos for pos, op, _ in records(data, summary, footer) if op == 0x08)
    return {"first_chunk_end": chunks[0][0] + chunks[0][1], "summary": summary,
            "chunk_index": index, "footer": footer}  # fmt: skip


def cut_points(data: bytes) -> list[int]:
    """N_CUTS lengths to cut to: through the chunks after the first, and into the summary,
    the footer and the closing magic."""
    where = layout(data)
    spread = [
        where["first_chunk_end"] + (where["summary"] - where["first_chunk_end"]) * k // 6
        for k in range(1, 6)
    ]
    return [*spread, where["summary"], where["chunk_index"] + 5, where["footer"] + 12,
            len(data) - 8, len(data) - 1]  # fmt: skip


def flip_points(data: bytes) -> list[tuple[int, int]]:
    """N_FLIPS (byte, bit) pairs: spread over everything after the first chunk, plus the
    footer's summary_start, a chunk index and the statistics."""
    where = layout(data)
    start, n = where["first_chunk_end"], N_FLIPS - 3
    spread = [(start + (len(data) - 8 - start) * (2 * k + 1) // (2 * n), k % 8) for k in range(n)]
    return [*spread, (where["footer"] + 9, 0), (where["chunk_index"] + 12, 3),
            (where["summary"] + 20, 5)]  # fmt: skip


def cut(data: bytes, k: int) -> bytes:
    return data[: cut_points(data)[k]]


def flip(data: bytes, k: int) -> bytes:
    at, bit = flip_points(data)[k]
    out = bytearray(data)
    out[at] ^= 1 << bit
    return bytes(out)


# -- rewriting a log ---------------------------------------------------------------------------

# (topic, i, log_time_ns, data) of a topic's i-th message -> the (log_time_ns, data) to write
Rewrite = Callable[[str, int, int, bytes], list[tuple[int, bytes]]]


def rewrite(src: Path, dst: Path, edit: Rewrite, schema_of: dict[str, str] | None = None,
            encoding_of: dict[str, str] | None = None) -> None:  # fmt: skip
    """Copy the log ``src`` to ``dst`` message by message through ``edit`` (which returns the
    (log_time_ns, data) messages to write for the i-th message of a topic); ``schema_of`` /
    ``encoding_of`` rename a topic's schema or message encoding."""
    schema_of, encoding_of = schema_of or {}, encoding_of or {}
    with open(src, "rb") as f, open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start()
        channels: dict[str, int] = {}
        count: dict[str, int] = {}
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            if topic not in channels:
                sid = w.register_schema(schema_of.get(topic, schema.name), schema.encoding,
                                        schema.data)  # fmt: skip
                channels[topic] = w.register_channel(
                    topic, encoding_of.get(topic, channel.message_encoding), sid
                )
            i = count[topic] = count.get(topic, -1) + 1
            for t_ns, data in edit(topic, i, message.log_time, message.data):
                w.add_message(channels[topic], t_ns, data, t_ns)
        w.finish()


def keep_every(topic: str, n: int) -> Rewrite:
    """Only every n-th message of ``topic`` (n = 0: none)."""

    def edit(t: str, i: int, t_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        return [] if t == topic and (n == 0 or i % n) else [(t_ns, data)]

    return edit


def replacing(topic: str, i_at: int, payload: bytes) -> Rewrite:
    def edit(t: str, i: int, t_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        return [(t_ns, payload if t == topic and i == i_at else data)]

    return edit


def copied_to(topic: str, at_ns: int) -> Rewrite:
    """``topic``'s first message again, at log time ``at_ns``."""

    def edit(t: str, i: int, t_ns: int, data: bytes) -> list[tuple[int, bytes]]:
        return [(t_ns, data), (at_ns, data)] if t == topic and i == 0 else [(t_ns, data)]

    return edit


def nested(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def flooded(path: Path, base: Path, messages: int) -> None:
    """The clean log's /scenario, then ``messages`` tiny messages in identical zstd chunks on
    an extra topic: a small file that asks for a lot of reading."""
    with open(base, "rb") as f:
        scenario = next(m.data for _, c, m in make_reader(f).iter_messages() if c.topic ==
                        "/scenario")  # fmt: skip
    per_chunk = 100_000
    with open(path, "wb") as out:
        w = Writer(out, use_chunking=False)
        w.start()
        sid = w.register_schema("fitl.Scenario", "jsonschema", b"{}")
        w.add_message(w.register_channel("/scenario", "json", sid), 0, scenario, 0)
        spam = w.register_channel("/spam", "json", 0)
        w.finish()
    body = bytearray()
    for i in range(per_chunk):
        rec = bytearray()
        Message(channel_id=spam, sequence=i, log_time=i, publish_time=i, data=b"{}").write(
            _Builder(rec)
        )
        body += rec
    data = bytes(body)
    chunk = Chunk(compression="zstd", data=zstandard.compress(data), message_start_time=0,
                  message_end_time=per_chunk - 1, uncompressed_size=len(data),
                  uncompressed_crc=zlib.crc32(data))  # fmt: skip
    rec = bytearray()
    chunk.write(_Builder(rec))
    head = path.read_bytes()
    # the chunks go where the data section ends (before DataEnd); the log stays unfinished
    data_end = head.rindex(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00")
    path.write_bytes(head[:data_end] + bytes(rec) * (messages // per_chunk))


class _Builder:
    """The record builder interface mcap's records write to, into a bytearray."""

    def __init__(self, out: bytearray) -> None:
        self.out = out
        self._start = 0

    def start_record(self, opcode: int) -> None:
        self.out += bytes([opcode]) + b"\0" * 8
        self._start = len(self.out)

    def finish_record(self) -> None:
        struct.pack_into("<Q", self.out, self._start - 8, len(self.out) - self._start)

    def write(self, data: bytes) -> None:
        self.out += data

    def write1(self, v: int) -> None:
        self.out += struct.pack("<B", v)

    def write2(self, v: int) -> None:
        self.out += struct.pack("<H", v)

    def write4(self, v: int) -> None:
        self.out += struct.pack("<I", v)

    def write8(self, v: int) -> None:
        self.out += struct.pack("<Q", v)

    def write_prefixed_string(self, s: str) -> None:
        b = s.encode()
        self.write4(len(b))
        self.out += b


# -- the cases ---------------------------------------------------------------------------------


def damaged(transform: Callable[[bytes], bytes]) -> Callable[[Path, Path], list[str]]:
    def setup(work: Path, base: Path) -> list[str]:
        (work / LOG).write_bytes(transform((base / LOG).read_bytes()))
        return ["check", LOG]

    return setup


def rewritten(edit: Rewrite, **renames: dict[str, str]) -> Callable[[Path, Path], list[str]]:
    def setup(work: Path, base: Path) -> list[str]:
        rewrite(base / LOG, work / LOG, edit, **renames)
        return ["check", LOG]

    return setup


def flood(messages: int) -> Callable[[Path, Path], list[str]]:
    def setup(work: Path, base: Path) -> list[str]:
        flooded(work / LOG, base / LOG, messages)
        return ["check", LOG]

    return setup


def untouched(work: Path, base: Path) -> list[str]:
    shutil.copy(base / LOG, work / LOG)
    return ["check", LOG]


def one_line(pattern: str) -> str:
    """``pattern`` on the one line stderr holds."""
    return rf"^[^\n]*{pattern}[^\n]*\n?$"


SAME = keep_every("/none", 1)
CASES = [
    HostileCase("log-clean", untouched, 0, ""),
    *[HostileCase(f"log-cut-{k}", damaged(lambda d, k=k: cut(d, k)), 1, "") for k in range(N_CUTS)],
    *[
        HostileCase(f"log-flip-{k}", damaged(lambda d, k=k: flip(d, k)), 1, "")
        for k in range(N_FLIPS)
    ],
    HostileCase(
        "log-flip-magic",
        damaged(lambda d: bytes([d[0] ^ 1]) + d[1:]),
        2,
        one_line("not an MCAP file"),
    ),
    HostileCase(
        "log-cut-in-scenario-chunk", damaged(lambda d: d[:300]), 2, one_line("no /scenario message")
    ),
    HostileCase("log-thin-link", rewritten(keep_every("/link", 100)), 1, ""),
    HostileCase("log-thin-state", rewritten(keep_every("/aircraft/state", 100)), 1, ""),
    HostileCase("log-single-state", rewritten(keep_every("/aircraft/state", 10**9)), 1, ""),
    HostileCase(
        "log-no-scenario",
        rewritten(keep_every("/scenario", 0)),
        2,
        one_line("no /scenario message"),
    ),
    HostileCase(
        "log-nested-link",
        rewritten(replacing("/link", 5, nested(100_000))),
        2,
        one_line(r"/link: not valid JSON \(message at log time"),
    ),
    HostileCase(
        "log-nested-scenario",
        rewritten(replacing("/scenario", 0, b'{"name":' + nested(100_000) + b"}")),
        2,
        one_line("/scenario"),
    ),
    HostileCase(
        "log-nested-route",
        rewritten(
            replacing("/route", 0, json.dumps({"geojson": nested(50_000).decode()}).encode())
        ),
        2,
        one_line("/route: geojson is not valid JSON"),
    ),
    HostileCase("log-state-at-2^63-ns", rewritten(copied_to("/aircraft/state", 2**63)), 1, ""),
    HostileCase("log-link-at-2^64-1-ns", rewritten(copied_to("/link", 2**64 - 1)), 1, ""),
    HostileCase(
        "log-wrong-schema-name",
        rewritten(SAME, schema_of={"/link": "fitl.Link"}),
        2,
        one_line(r"/link: schema 'fitl\.Link', where SPEC\.md"),
    ),
    HostileCase(
        "log-wrong-encoding",
        rewritten(SAME, encoding_of={"/aircraft/state": "protobuf"}),
        2,
        one_line("/aircraft/state: message encoding 'protobuf'"),
    ),
    HostileCase(
        "log-10^7-messages",
        flood(10**7),
        2,
        one_line(f"more than {MAX_MESSAGES} messages"),
        timeout_s=120.0,
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_a_hostile_log_is_refused_or_fails_cleanly(case, tmp_path, clean_flight):
    assert_clean(case, tmp_path, clean_flight)


# -- the same cuts and flips in-process, on a synthetic log: the finding itself -----------------

SCENARIO = {
    "name": "hostile-logs",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[0, 0], [3000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [0, 175], "goal": [3000, 175], "airspeed_mps": 30},
    "aircraft": {"model": "c172x"},
    "base_station": [{"name": "mast", "position": [1500, 175], "max_range_m": 1000}],
}


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory) -> bytes:
    scenario = parse_scenario(SCENARIO)
    path = tmp_path_factory.mktemp("hostile") / LOG
    write_flight(path, scenario, synthetic_flight(scenario))
    assert check_log(read_log(path)).ok
    return path.read_bytes()


@pytest.mark.parametrize("how", ["cut", pytest.param("flip", marks=pytest.mark.slow)])
def test_every_cut_and_flip_is_an_evidence_finding(tmp_path, synthetic_log, how):
    n = N_CUTS if how == "cut" else N_FLIPS
    damage = cut if how == "cut" else flip
    for k in range(n):
        path = tmp_path / f"{how}-{k}.mcap"
        path.write_bytes(damage(synthetic_log, k))
        report = check_log(read_log(path))
        found = [v for v in report.violations if v.kind is ViolationKind.EVIDENCE]
        assert found, f"{how} {k} passed: {report.violations}"
        assert all(v.detail for v in found)
