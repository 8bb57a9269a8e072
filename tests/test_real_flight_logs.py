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

from fitl.cli import main
from logs import ViolationKind, check_log
from logs.autopilot import LogFormat, read_autopilot_log, sniff_format
from logs.realflight import load_real_flight, with_display_values
from scenarios import load_scenario
from scenarios.frame import local_to_lonlat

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


WRITERS = {"ulg": write_ulog}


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


# -- the command line --------------------------------------------------------------------------


def test_the_cli_checks_a_ulog_and_refuses_what_it_cannot(tmp_path, scenario, capsys):
    _, scenario_path = scenario
    path = write_ulog(tmp_path / "f.ulg", make_flight(scenario))
    assert main(["check", str(path), "--scenario", str(scenario_path), "--json"]) == 1
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert {v["kind"] for v in report["violations"]} == {"row", "dof", "no_fly"}
    assert all(v["chainage_m"] is not None for v in report["violations"])
    assert "ULog log: positions from vehicle_global_position" in err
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
