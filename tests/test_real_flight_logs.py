"""Real flight logs (PX4 ULog, MAVLink tlog, ArduPilot DataFlash) checked against a scenario.

Every log here is written by a writer independent of fitl's readers: the tests' own minimal
ULog writer (tests/ulog_writer.py) and DataFlash writer (tests/dataflash_writer.py), each
checked by its format's library (pyulog, pymavlink) reading it back, and pymavlink packing the
MAVLink messages of a tlog. One flight with planted ROW, DOF and no-fly excursions, a GPS
dropout, a position glitch, and a cut file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fitl.cli import main
from logs import LogError, ViolationKind, check_log
from logs.foreign import load_flight
from logs.logformat import LogFormat, sniff_format
from logs.realflight import load_real_flight, read_autopilot_log, with_display_values
from scenarios import load_scenario
from scenarios.frame import local_to_lonlat

from . import dataflash_writer as dfw
from . import ulog_writer as ulw
from .conftest import BASE_TOML

# BASE_TOML (a 3.6 km east-west line, corridor 50-300 m south of it) with a no-fly box
# 220-280 m south of the line, between 1.4 and 1.6 km along it
SCENARIO_TOML = (
    BASE_TOML
    + """
[[no_fly]]
name = "box"
polygon = [[10.0195, 49.99748], [10.0223, 49.99748], [10.0223, 49.99802], [10.0195, 49.99802]]
"""
)
BOOT_S = 12.5  # the first position comes this long after boot: verdict times start there
RATE_HZ = 10.0
SPEED_MPS = 30.0
MID_M = 175.0  # mid-corridor

# planted excursions: (t from, t to) in seconds from the first position, and the offset there
ROW_AT, ROW_M = (20.0, 24.0), 20.0
NO_FLY_AT, NO_FLY_M = (48.0, 52.0), 250.0
DOF_AT, DOF_M = (90.0, 94.0), 400.0
RAMP_S = 8.0  # lateral ramps at ~20 m/s: nothing faster than the aircraft flies
DROPOUT_AT = (65.0, 72.0)
GLITCH_AT = (80.0, 80.5)  # the fix jumps 900 m north (across the line) and back


@dataclass(frozen=True)
class Flight:
    """Samples of one flight, seconds from the first position, WGS84 and MSL."""

    t_s: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    yaw_deg: np.ndarray
    airspeed_mps: np.ndarray

    def only(self, keep: np.ndarray) -> Flight:
        return Flight(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))

    @property
    def boot_us(self) -> np.ndarray:
        return np.round((self.t_s + BOOT_S) * 1e6).astype(np.int64)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("scenario") / "s.toml"
    path.write_text(SCENARIO_TOML, encoding="utf-8")
    return load_scenario(path), path


def _offset_profile(planted: bool) -> tuple[list[float], list[float]]:
    knots_t, knots_m = [0.0], [MID_M]
    if planted:
        for (a, b), m in ((ROW_AT, ROW_M), (NO_FLY_AT, NO_FLY_M), (DOF_AT, DOF_M)):
            knots_t += [a - RAMP_S, a, b, b + RAMP_S]
            knots_m += [MID_M, m, m, MID_M]
    return [*knots_t, 1e6], [*knots_m, MID_M]


def make_flight(scenario, planted: bool = True) -> Flight:
    """A flight along the line at SPEED_MPS, 10 Hz, to just past the goal."""
    s, _ = scenario
    line = s.infrastructure.line
    (x0, y0), (x1, y1) = line.coords[0], line.coords[-1]
    ux, uy = (x1 - x0) / line.length, (y1 - y0) / line.length  # along the line; right: south
    t = np.arange(0.0, (line.length - 50.0) / SPEED_MPS, 1.0 / RATE_HZ)
    offset = np.interp(t, *_offset_profile(planted))
    along = 50.0 + SPEED_MPS * t
    x, y = x0 + ux * along + uy * offset, y0 + uy * along - ux * offset
    lon, lat = local_to_lonlat(x, y, s.origin)
    roll = 10.0 * np.sin(t / 7.0)
    pitch = 2.0 + 0 * t
    yaw = 90.0 + 0 * t
    airspeed = SPEED_MPS + 0.5 * np.sin(t)
    return Flight(t, lat, lon, np.full_like(t, s.mission.altitude_m), roll, pitch, yaw, airspeed)


def with_dropout_and_glitch(f: Flight) -> Flight:
    keep = ~((f.t_s > DROPOUT_AT[0]) & (f.t_s < DROPOUT_AT[1]))
    glitch = (f.t_s >= GLITCH_AT[0]) & (f.t_s <= GLITCH_AT[1])
    lat = np.where(glitch, f.lat + 900.0 / 111_200.0, f.lat)
    moved = Flight(f.t_s, lat, *(getattr(f, k) for k in list(f.__dataclass_fields__)[2:]))
    return moved.only(keep)


# -- the writers ---------------------------------------------------------------------------------


def write_ulog(path: Path, f: Flight, *, gps_only: bool = False) -> Path:
    us = f.boot_us
    if gps_only:
        fix_type = np.full(len(us), 3)
        position = (
            ulw.GPS_POSITION,
            (
                us,
                [
                    np.round(f.lat * 1e7).astype(np.int64),
                    np.round(f.lon * 1e7).astype(np.int64),
                    np.round(f.alt * 1e3).astype(np.int64),
                    fix_type,
                ],
            ),
        )
    else:
        position = (ulw.GLOBAL_POSITION, (us, [f.lat, f.lon, f.alt]))
    streams = dict([position])
    # attitude and airspeed at their own rate and times (5 Hz, offset)
    ta = us[::2] + 3000
    q = ulw.quaternion(f.roll_deg[::2], f.pitch_deg[::2], f.yaw_deg[::2])
    streams[ulw.ATTITUDE] = (ta, [q])
    streams[ulw.AIRSPEED] = (ta, [f.airspeed_mps[::2] * 0.95, f.airspeed_mps[::2]])
    ulw.write_ulog(path, streams)
    return path


TLOG_EPOCH_US = 1_765_000_000 * 10**6  # a ground station stamps wall-clock time


def write_tlog(path: Path, f: Flight, *, gps_only: bool = False) -> Path:
    """pymavlink packs each message (MAVLink 2, system 1); the tlog's 8-byte receive time in
    front of each, as ground stations write it. A heartbeat a second, a GCS's own too."""
    from pymavlink.dialects.v20 import common as mavlink

    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    ms = np.round((f.t_s + BOOT_S) * 1000).astype(np.int64)
    items = []
    for i, t in enumerate(ms):
        at = TLOG_EPOCH_US + int(t) * 1000
        lat, lon = round(f.lat[i] * 1e7), round(f.lon[i] * 1e7)
        alt = round(f.alt[i] * 1000)
        if gps_only:
            msg = mavlink.MAVLink_gps_raw_int_message(
                int(t) * 1000, 3, lat, lon, alt, 100, 100, 3000, 9000, 12
            )
        else:
            msg = mavlink.MAVLink_global_position_int_message(
                int(t), lat, lon, alt, alt - 100_000, 3000, 0, 0, 9000
            )
        items.append((at, vehicle, msg))
        if i % 2 == 0:  # attitude and airspeed at 5 Hz, heard a little later
            r, p, y = (np.radians(v[i]) for v in (f.roll_deg, f.pitch_deg, f.yaw_deg))
            items.append((at + 3000, vehicle, mavlink.MAVLink_attitude_message(
                int(t), r, p, y, 0.0, 0.0, 0.0)))  # fmt: skip
            items.append((at + 4000, vehicle, mavlink.MAVLink_vfr_hud_message(
                float(f.airspeed_mps[i]), 30.0, 90, 50, float(f.alt[i]), 0.0)))  # fmt: skip
        if i % 10 == 0:
            hb = mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
            items.append((at + 5000, vehicle, hb))
            items.append((at + 6000, gcs, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))
    with open(path, "wb") as out:
        for at, sender, msg in sorted(items, key=lambda item: item[0]):
            out.write(at.to_bytes(8, "big") + msg.pack(sender))
    return path


def write_bin(path: Path, f: Flight, *, gps_only: bool = False) -> Path:
    us = f.boot_us
    streams = {}
    if gps_only:
        streams[dfw.GPS] = [us, np.full(len(us), 3), f.lat, f.lon, f.alt]
    else:
        streams[dfw.POS] = [us, f.lat, f.lon, f.alt]
    ta = us[::2] + 3000
    zero = np.zeros(len(ta))
    streams[dfw.ATT_YAW] = [ta, zero, f.roll_deg[::2], zero, f.pitch_deg[::2], zero,
                            f.yaw_deg[::2]]  # fmt: skip
    streams[dfw.ARSP] = [ta, f.airspeed_mps[::2], zero]
    dfw.write_dataflash(path, streams)
    return path


WRITERS = {"ulg": write_ulog, "tlog": write_tlog, "bin": write_bin}


def _kinds(report) -> dict[ViolationKind, list]:
    out: dict[ViolationKind, list] = {}
    for v in report.violations:
        out.setdefault(v.kind, []).append(v)
    return out


# -- the writers checked by an independent reader ------------------------------------------------


def test_the_ulog_writer_is_read_back_by_pyulog(tmp_path, scenario):
    from pyulog import ULog

    f = make_flight(scenario)
    path = write_ulog(tmp_path / "f.ulg", f)
    ulog = ULog(str(path))
    assert not ulog.file_corruption
    pos = ulog.get_dataset("vehicle_global_position").data
    np.testing.assert_array_equal(pos["timestamp"], f.boot_us)
    np.testing.assert_array_equal(pos["lat"], f.lat)
    np.testing.assert_allclose(pos["alt"], f.alt, atol=1e-3)
    att = ulog.get_dataset("vehicle_attitude").data
    assert len(att["q[0]"]) == len(f.t_s[::2])
    norm = sum(att[f"q[{i}]"].astype(float) ** 2 for i in range(4))
    np.testing.assert_allclose(norm, 1.0, atol=1e-6)


def test_the_tlog_writer_is_read_back_by_pymavlink(tmp_path, scenario):
    from pymavlink import mavutil

    f = make_flight(scenario)
    path = write_tlog(tmp_path / "f.tlog", f)
    mlog = mavutil.mavlink_connection(str(path))
    lat, stamps = [], []
    while (m := mlog.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        lat.append(m.lat * 1e-7)
        stamps.append(m._timestamp)
    np.testing.assert_allclose(lat, f.lat, atol=1e-7)
    np.testing.assert_allclose(np.diff(stamps), np.diff(f.t_s), atol=1e-3)


def test_the_dataflash_writer_is_read_back_by_pymavlink(tmp_path, scenario):
    from pymavlink import mavutil

    f = make_flight(scenario)
    path = write_bin(tmp_path / "f.bin", f)
    mlog = mavutil.mavlink_connection(str(path))
    rows = []
    while (m := mlog.recv_match(type=["POS", "ATT"])) is not None:
        rows.append(m)
    pos = [m for m in rows if m.get_type() == "POS"]
    att = [m for m in rows if m.get_type() == "ATT"]
    np.testing.assert_array_equal([m.TimeUS for m in pos], f.boot_us)
    np.testing.assert_allclose([m.Lng for m in pos], f.lon, atol=1e-7)
    np.testing.assert_allclose([m.Roll for m in att], f.roll_deg[::2], atol=0.006)


# -- checks ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_a_clean_flight_checks_clean(tmp_path, scenario, fmt):
    path = WRITERS[fmt](tmp_path / f"clean.{fmt}", make_flight(scenario, planted=False))
    report = check_log(load_real_flight(path, scenario[0]).log)
    assert report.ok, report.summary_lines()
    assert report.metrics["distance_m"] == pytest.approx(3550.0, rel=0.02)


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_planted_row_dof_and_no_fly_are_found_where_and_when_they_were(tmp_path, scenario, fmt):
    s, _ = scenario
    path = WRITERS[fmt](tmp_path / f"planted.{fmt}", make_flight(scenario))
    report = check_log(load_real_flight(path, s).log)
    kinds = _kinds(report)
    assert set(kinds) == {ViolationKind.ROW, ViolationKind.DOF, ViolationKind.NO_FLY}
    for kind, (a, b), worst in (
        (ViolationKind.ROW, ROW_AT, ROW_M),
        (ViolationKind.DOF, DOF_AT, DOF_M),
    ):
        (v,) = kinds[kind]
        # times are seconds from the first position, not the autopilot's boot clock
        assert a - RAMP_S < v.t_start_s <= a and b <= v.t_end_s < b + RAMP_S
        assert v.worst == pytest.approx(worst, abs=0.5)
        # chainage: 50 m in, SPEED_MPS along
        mid_along = 50.0 + SPEED_MPS * (a + b) / 2
        assert v.chainage_from_m < mid_along < v.chainage_to_m
        assert v.chainage_m == pytest.approx(mid_along, abs=SPEED_MPS * (b - a) / 2 + 1)
    (zone,) = kinds[ViolationKind.NO_FLY]
    assert NO_FLY_AT[0] - RAMP_S < zone.t_start_s and zone.t_end_s < NO_FLY_AT[1] + RAMP_S
    assert zone.chainage_m is not None and 1400 < zone.chainage_m < 1650


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_a_dropout_is_a_gap_and_a_jump_is_not_trusted(tmp_path, scenario, fmt):
    s, _ = scenario
    f = with_dropout_and_glitch(make_flight(scenario, planted=False))
    path = WRITERS[fmt](tmp_path / f"gaps.{fmt}", f)
    loaded = load_real_flight(path, s).log
    report = check_log(loaded)
    kinds = _kinds(report)
    # the glitch crosses the line (900 m north): trusted, it would be a ROW and a DOF
    assert set(kinds) == {ViolationKind.EVIDENCE}, report.summary_lines()
    gap, jump = sorted(kinds[ViolationKind.EVIDENCE], key=lambda v: v.t_start_s)
    assert gap.t_start_s == pytest.approx(DROPOUT_AT[0], abs=0.11)
    assert gap.t_end_s == pytest.approx(DROPOUT_AT[1], abs=0.11)
    assert "a gap of 7.0 s" in gap.detail
    # no position invented inside the gap
    t = loaded.state["t_s"].to_numpy()
    assert not ((t > DROPOUT_AT[0] + 0.01) & (t < DROPOUT_AT[1] - 0.01)).any()
    assert "jumps 900 m" in jump.detail and "6 positions" in jump.detail
    assert jump.t_start_s == pytest.approx(GLITCH_AT[0] - 0.1, abs=0.01)
    assert jump.t_end_s == pytest.approx(GLITCH_AT[1], abs=0.01)
    assert not ((t >= GLITCH_AT[0]) & (t <= GLITCH_AT[1])).any()  # the glitch left out


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_a_cut_file_is_never_clean(tmp_path, scenario, fmt):
    s, _ = scenario
    path = WRITERS[fmt](tmp_path / f"whole.{fmt}", make_flight(scenario, planted=False))
    data = path.read_bytes()
    cut = tmp_path / f"cut.{fmt}"
    cut.write_bytes(data[: len(data) // 2 + 5])  # inside a message
    report = check_log(load_real_flight(cut, s).log)
    assert not report.ok and report.truncated
    kinds = _kinds(report)
    assert ViolationKind.EVIDENCE in kinds and ViolationKind.INCOMPLETE in kinds
    assert any("cut short" in v.detail for v in kinds[ViolationKind.EVIDENCE])


@pytest.fixture(scope="module")
def whole_logs(scenario, tmp_path_factory):
    folder = tmp_path_factory.mktemp("whole")
    f = make_flight(scenario, planted=False)
    return {fmt: write(folder / f"f.{fmt}", f).read_bytes() for fmt, write in WRITERS.items()}


@pytest.mark.slow
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(sorted(WRITERS)), where=st.floats(0.0, 0.98))
def test_a_log_cut_anywhere_is_refused_or_not_clean(tmp_path_factory, scenario, whole_logs,
                                                     fmt, where):  # fmt: skip
    data = whole_logs[fmt]
    cut_at = int(len(data) * where)
    # a cut between two messages after the goal is a whole log of a shorter flight
    assume(cut_at not in message_starts(fmt, data))
    path = tmp_path_factory.mktemp("cut") / f"cut.{fmt}"
    path.write_bytes(data[:cut_at])
    try:
        log = load_real_flight(path, scenario[0]).log
    except LogError:
        return  # nothing left to check: exit 2
    assert not check_log(log).ok


def message_starts(fmt: str, data: bytes) -> set[int]:
    """Where each message of a whole log starts, from the formats' framing alone."""
    out, i = set(), 0
    if fmt == "ulg":
        i = 16
        while i < len(data):
            out.add(i)
            i += 3 + int.from_bytes(data[i : i + 2], "little")
    elif fmt == "tlog":
        while i < len(data):
            out.add(i)
            v2 = data[i + 8] == 0xFD
            i += 8 + data[i + 9] + (12 if v2 else 8)
    else:
        lengths = {0x80: 89}
        while i < len(data):
            out.add(i)
            if data[i + 2] == 0x80:
                lengths[data[i + 3]] = data[i + 4]
            i += lengths[data[i + 2]]
    return out


@pytest.mark.slow
@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(sorted(WRITERS)), seed=st.integers(0, 2**32 - 1))
def test_a_corrupt_log_ends_in_a_verdict_or_a_log_error(tmp_path_factory, scenario, whole_logs,
                                                        fmt, seed):  # fmt: skip
    data = bytearray(whole_logs[fmt])
    rng = np.random.default_rng(seed)
    start = int(rng.integers(0, len(data) - 64))
    data[start : start + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
    path = tmp_path_factory.mktemp("corrupt") / f"bad.{fmt}"
    path.write_bytes(bytes(data))
    try:
        report = check_log(load_real_flight(path, scenario[0]).log)
    except LogError:
        return
    assert isinstance(report.ok, bool)


def _corrupt(fmt: str, data: bytes) -> bytes:
    """The whole log with damage its format can see, in the middle of the flight."""
    out = bytearray(data)
    if fmt == "tlog":  # a flipped bit in a message: it fails its checksum
        starts = sorted(message_starts(fmt, data))
        out[starts[len(starts) // 2] + 8 + 12] ^= 0x10
        return bytes(out)
    mid = sorted(message_starts(fmt, data))[len(message_starts(fmt, data)) // 2]
    if fmt == "ulg":  # a message header of type 0, which is none
        return bytes(out[:mid] + b"\x00\x00\x00" + out[mid:])
    return bytes(out[:mid] + b"\x00" * 40 + out[mid:])  # bytes that are no DataFlash message


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_corrupt_data_is_evidence_never_clean(tmp_path, scenario, fmt):
    s, _ = scenario
    path = WRITERS[fmt](tmp_path / f"f.{fmt}", make_flight(scenario, planted=False))
    path.write_bytes(_corrupt(fmt, path.read_bytes()))
    report = check_log(load_real_flight(path, s).log)
    assert not report.ok
    (v,) = report.violations
    assert v.kind is ViolationKind.EVIDENCE
    assert "corrupt" in v.detail


def test_a_ulog_cut_between_messages_still_ends_short_of_the_goal(tmp_path, scenario):
    s, _ = scenario
    f = make_flight(scenario, planted=False)
    path = write_ulog(tmp_path / "f.ulg", f.only(f.t_s < 60.0))
    report = check_log(load_real_flight(path, s).log)
    assert [v.kind for v in report.violations] == [ViolationKind.INCOMPLETE]


def test_ulog_positions_from_the_receiver_when_there_is_no_estimate(tmp_path, scenario):
    s, _ = scenario
    f = make_flight(scenario, planted=False)
    path = write_ulog(tmp_path / "gps.ulg", f, gps_only=True)
    log = read_autopilot_log(path)
    assert log.source == "vehicle_gps_position"
    np.testing.assert_allclose(log.lat_deg, f.lat, atol=1e-7)
    assert check_log(load_real_flight(path, s).log).ok


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_the_format_is_told_by_content_not_by_name(tmp_path, scenario, fmt):
    path = WRITERS[fmt](tmp_path / f"f.{fmt}", make_flight(scenario, planted=False))
    renamed = tmp_path / "flight.log"
    renamed.write_bytes(path.read_bytes())
    expected = {"ulg": LogFormat.ULOG, "tlog": LogFormat.TLOG, "bin": LogFormat.DATAFLASH}[fmt]
    assert sniff_format(renamed) is expected
    assert check_log(load_real_flight(renamed, scenario[0]).log).ok


@pytest.mark.parametrize("fmt", list(WRITERS))
def test_attitude_and_airspeed_reach_the_report_not_the_checks(tmp_path, scenario, fmt):
    s, _ = scenario
    f = make_flight(scenario, planted=False)
    path = WRITERS[fmt](tmp_path / f"f.{fmt}", f)
    log = load_real_flight(path, s).log
    assert log.state["airspeed_mps"].isna().all()  # the checks see positions only
    shown = with_display_values(log).state
    i = len(f.t_s) // 2
    assert shown["airspeed_mps"].iloc[i] == pytest.approx(f.airspeed_mps[i], abs=0.6)
    assert shown["roll_deg"].iloc[i] == pytest.approx(f.roll_deg[i], abs=1.5)


# -- fitl convert --------------------------------------------------------------------------------


def _verdict(report) -> list[tuple]:
    return [
        (v.kind, round(v.t_start_s, 6), round(v.t_end_s, 6), v.worst and round(v.worst, 3))
        for v in report.violations
    ]


@pytest.mark.parametrize("fmt", list(WRITERS))
@pytest.mark.parametrize(  # the quick subset converts a log with gaps below, too
    "case", ["planted", *(pytest.param(c, marks=pytest.mark.slow) for c in ("gaps", "cut"))]
)
def test_a_converted_log_checks_as_the_original(tmp_path, scenario, fmt, case):
    s, _ = scenario
    f = make_flight(scenario, planted=case == "planted")
    if case == "gaps":
        f = with_dropout_and_glitch(f)
    path = WRITERS[fmt](tmp_path / f"f.{fmt}", f)
    if case == "cut":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) * 2 // 3 + 7])
    out = tmp_path / "flight.mcap"
    assert main(["convert", str(path), "-o", str(out)]) == 0
    original = check_log(load_real_flight(path, s).log)
    converted = check_log(load_flight(out, s).log)
    assert not original.ok  # the test can fail
    assert _verdict(converted) == _verdict(original)
    assert converted.truncated == original.truncated
    assert converted.metrics == pytest.approx(original.metrics)
    # the display values travel too
    shown = with_display_values(load_flight(out, s).log).state
    assert shown["airspeed_mps"].notna().mean() > 0.9


def _read_by_the_mcap_package(path: Path, scenario):
    """The converted log as the mcap package's own indexed reader sees it, each message
    decoded with ``json``, made a flight log by the same builder (an independent reader)."""
    from mcap.reader import make_reader

    from logs.autopilot import SERIES_FIELDS, source_record
    from logs.columns import Columns
    from logs.foreign import positions_log

    with open(path, "rb") as stream:
        by_topic: dict[str, list] = {}
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    for rows in by_topic.values():
        rows.sort(key=lambda m: m[0])  # stable: equal times keep the file's order
    fixes = [(t, json.loads(d)) for t, d in by_topic["/aircraft/fix"]]
    fixes = [(t, [m["latitude"], m["longitude"], m["altitude"]]) for t, m in fixes]
    fixes = [(t, row) for t, row in fixes if np.isfinite(row).all()]
    source = source_record(json.loads(by_topic["/source"][-1][1]))
    series = {}
    for topic, fields in SERIES_FIELDS.items():
        rows = [(t, json.loads(d)) for t, d in by_topic.get(topic, [])]
        if rows:
            values = {f: np.array([float(m.get(f, np.nan)) for _, m in rows]) for f in fields}
            series[topic] = Columns(np.array([t for t, _ in rows]) / 1e9, values)
    return positions_log(
        path,
        scenario,
        "/aircraft/fix",
        np.array([t for t, _ in fixes], dtype=np.int64),
        np.array([row for _, row in fixes], dtype=float),
        complete=source.complete,
        damage=source.damage,
        series=series,
    )


@pytest.mark.parametrize("fmt", list(WRITERS))
@pytest.mark.parametrize("case", ["gaps", pytest.param("cut", marks=pytest.mark.slow)])
def test_a_converted_log_reads_as_the_mcap_package_reads_it(
    tmp_path, scenario, fmt, case, monkeypatch
):
    """fitl's reader of a foreign MCAP (one pass over the records, the JSON decoded in C)
    gives the frames, damage and completeness of the mcap package's reader and ``json``."""
    import pandas as pd

    from logs import fastdecode

    fast = []  # the quick decoders took every message: the path measured in the bench is this
    for name in ("positions", "numbers"):
        decode = getattr(fastdecode, name)
        monkeypatch.setattr(
            fastdecode, name, lambda *a, decode=decode: fast.append(decode(*a)) or fast[-1]
        )
    s, _ = scenario
    path = WRITERS[fmt](tmp_path / f"f.{fmt}", with_dropout_and_glitch(make_flight(scenario)))
    if case == "cut":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) * 2 // 3 + 7])
    out = tmp_path / "flight.mcap"
    assert main(["convert", str(path), "-o", str(out)]) == 0
    ours, theirs = load_flight(out, s).log, _read_by_the_mcap_package(out, s)
    assert sorted(ours.frames) == sorted(theirs.frames)
    assert {"/aircraft/attitude", "/aircraft/airspeed", "/aircraft/state"} <= set(ours.frames)
    for topic, frame in theirs.frames.items():
        pd.testing.assert_frame_equal(ours.frames[topic], frame, check_exact=True, obj=topic)
    assert ours.damage == theirs.damage and ours.damage  # the glitch, and the cut if cut
    assert ours.truncated == theirs.truncated == (case == "cut")
    assert len(fast) == 3 and all(v is not None for v in fast)


def test_the_converted_mcap_has_the_foxglove_schemas(tmp_path, scenario):
    from mcap.reader import make_reader

    f = make_flight(scenario)
    path = write_ulog(tmp_path / "f.ulg", f)
    out = tmp_path / "f.mcap"
    assert main(["convert", str(path), "-o", str(out)]) == 0
    with open(out, "rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        fixes = [json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/aircraft/fix"])]
    assert topics["/aircraft/fix"] == "foxglove.LocationFix"
    assert topics["/aircraft/attitude"] == "fitl.Attitude"
    assert topics["/source"] == "fitl.Source"
    np.testing.assert_allclose([m["latitude"] for m in fixes], f.lat, atol=1e-12)


def test_convert_refuses_what_it_cannot_and_writes_nothing(tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("not a log\n", encoding="utf-8")
    out = tmp_path / "out.mcap"
    for argv in ([str(text), "-o", str(out)], [str(tmp_path / "missing.ulg")]):
        assert main(["convert", *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == [text]


# -- the command line --------------------------------------------------------------------------


def test_the_cli_checks_a_ulog_and_refuses_what_it_cannot(tmp_path, scenario, capsys):
    _, scenario_path = scenario
    path = write_ulog(tmp_path / "f.ulg", make_flight(scenario))
    assert main(["check", str(path), "--scenario", str(scenario_path), "--json"]) == 1
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert {v["kind"] for v in report["violations"]} == {"row", "dof", "no_fly"}
    assert all(v["chainage_m"] is not None for v in report["violations"])
    assert "ULog: positions from vehicle_global_position" in err
    cases = [
        ([str(path)], "has no scenario: give the one to check it against with --scenario"),
        ([str(path), "--scenario", str(scenario_path), "--fix-topic", "/x"], "for MCAP logs"),
    ]
    garbage = tmp_path / "bad.ulg"
    garbage.write_bytes(ulw.MAGIC + b"\x01" + bytes(8) + b"\xff" * 40)
    cases.append(([str(garbage), "--scenario", str(scenario_path)], "bad.ulg"))
    for argv, message in cases:
        assert main(["check", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err


# (format, how many bytes are kept, the name it gets, what the one line must say)
TOO_SHORT = [
    ("ulg", 5, "f.ulg", "a truncated ULog file: 5 bytes, shorter than the 7 bytes"),
    ("ulg", 12, "f.ulg", "a truncated or corrupt ULog: the file ends inside its 16-byte header"),
    (
        "ulg",
        19,
        "f.ulg",
        "a truncated or corrupt ULog: the file ends inside the message at byte 16",
    ),
    ("ulg", 60, "f.ulg", "of its definitions (the file is 60 bytes)"),
    ("tlog", 5, "f.tlog", "a truncated MAVLink telemetry log (tlog): 5 bytes, too short for one"),
    ("tlog", 5, "noname", "a truncated MAVLink telemetry log (tlog): 5 bytes"),  # by content
    ("tlog", 40, "f.tlog", "a truncated MAVLink telemetry log: the file ends inside a message"),
    ("bin", 2, "f.bin", "a truncated DataFlash file: 2 bytes, shorter than the 3 bytes"),
    ("bin", 40, "f.bin", "a truncated DataFlash log: the file ends inside its last message"),
]


@pytest.mark.parametrize(("fmt", "kept", "name", "said"), TOO_SHORT)
def test_a_log_cut_before_its_first_position_says_it_is_truncated(
    tmp_path, scenario, capsys, fmt, kept, name, said
):
    """A log cut short before any position is exit 2 in one line naming the file and saying
    it is a truncated log of its format (by its bytes, or by its name when they are too few),
    for `fitl check` and `fitl convert` alike; nothing is written."""
    _, scenario_path = scenario
    whole = WRITERS[fmt](tmp_path / f"whole.{fmt}", make_flight(scenario))
    path = tmp_path / name
    path.write_bytes(whole.read_bytes()[:kept])
    out = tmp_path / "out.mcap"
    for argv in (
        ["check", str(path), "--scenario", str(scenario_path)],
        ["convert", str(path), "-o", str(out)],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"fitl {argv[0]}: {path}: ") and err.count("\n") == 1, err
        assert said in err and "Traceback" not in err, err
    assert not out.exists()


def test_the_api_checks_a_real_flight_against_a_scenario_as_the_cli_does(tmp_path, scenario):
    import fitl

    s, scenario_path = scenario
    path = write_ulog(tmp_path / "f.ulg", make_flight(scenario))
    cli = check_log(load_real_flight(path, s).log)
    for against in (s, scenario_path):
        result = fitl.check(path, against)
        assert not result.ok and _verdict(result.report) == _verdict(cli)
    with pytest.raises(fitl.UsageError, match="has no scenario"):
        fitl.check(path)
    out = tmp_path / "f.mcap"
    assert main(["convert", str(path), "-o", str(out)]) == 0
    assert _verdict(fitl.check(out, s, fix_topic="/aircraft/fix").report) == _verdict(cli)
    page = fitl.report(out, tmp_path / "r.html", s)
    assert "no_fly" in page.read_text(encoding="utf-8")


def test_what_fitl_check_took_is_a_note_not_an_error(tmp_path, scenario, capsys):
    _, scenario_path = scenario
    path = write_ulog(tmp_path / "f.ulg", make_flight(scenario))
    assert main(["check", str(path), "--scenario", str(scenario_path)]) == 1
    assert capsys.readouterr().err == "note: ULog: positions from vehicle_global_position\n"
    out = tmp_path / "f.mcap"
    assert main(["convert", str(path), "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", str(out), "--scenario", str(scenario_path)]) == 1
    assert capsys.readouterr().err == "note: positions from /aircraft/fix\n"


@pytest.mark.slow
def test_the_report_of_a_real_log_plots_its_attitude_and_airspeed(tmp_path, scenario):
    from logs.report_time import time_figure

    s, scenario_path = scenario
    f = make_flight(scenario)
    path = write_tlog(tmp_path / "f.tlog", f)
    page = tmp_path / "f.html"
    argv = ["report", str(path), "--scenario", str(scenario_path), "-o", str(page)]
    assert main(argv) == 0 and page.stat().st_size > 0
    log = with_display_values(load_real_flight(path, s).log)
    traces = {t.name: t for t in time_figure(log, check_log(log)).data}
    airspeed = np.asarray(traces["airspeed (m/s)"].y, dtype=float)
    assert np.nanmedian(airspeed) == pytest.approx(SPEED_MPS, abs=0.6)
    bank = np.asarray(traces["bank (deg, right +)"].y, dtype=float)
    assert np.nanmax(bank) == pytest.approx(10.0, abs=0.5)
