"""Logs from other tools: positions as foxglove.LocationFix, checked like fitl's own logs.

Each foreign log here is written by a small writer of its own (the mcap package and the
encodings' libraries, nothing of fitl's writer), from the same positions as a fitl log of the
same flight; the two must check alike.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from google.protobuf import descriptor_pb2
from mcap.writer import Writer

from fitl.cli import main
from logs import ViolationKind, check_log, read_log
from logs.foreign import load_flight, read_foreign_log
from logs.synthetic import synthetic_flight, write_flight
from scenarios import load_scenario, parse_scenario, resolve_scenario

EPOCH_NS = 1_765_000_000 * 10**9  # a real recorder logs wall-clock time, not time from t0


def _descriptor_set(message_class: type) -> bytes:
    """The FileDescriptorSet of a protobuf message: its file and every file it imports."""
    files: dict[str, descriptor_pb2.FileDescriptorProto] = {}

    def add(fd):
        if fd.name in files:
            return
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        files[fd.name] = proto

    add(message_class.DESCRIPTOR.file)
    return descriptor_pb2.FileDescriptorSet(file=list(files.values())).SerializeToString()


def write_protobuf_fixes(
    path: Path, t_s, lat, lon, alt, topic: str = "/gps", extra_topic: str | None = None
) -> None:
    """An MCAP of LocationFix messages only, protobuf-encoded, log times from EPOCH_NS."""
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="a test's own writer")
        schema = writer.register_schema(
            name="foxglove.LocationFix", encoding="protobuf", data=_descriptor_set(LocationFix)
        )
        channels = [writer.register_channel(topic, "protobuf", schema)]
        if extra_topic:
            channels.append(writer.register_channel(extra_topic, "protobuf", schema))
        for t, la, lo, al in zip(t_s, lat, lon, alt, strict=True):
            t_ns = EPOCH_NS + round(t * 1e9)
            fix = LocationFix(latitude=la, longitude=lo, altitude=al, frame_id="gps")
            fix.timestamp.FromNanoseconds(t_ns)
            for channel in channels:
                writer.add_message(channel, t_ns, fix.SerializeToString(), t_ns)
        writer.finish()


def write_json_fixes(
    path: Path, t_s, lat, lon, alt, topic: str = "/fix", chunk_size: int = 1024 * 1024
) -> None:
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size)
        writer.start()
        schema = writer.register_schema(
            name="foxglove.LocationFix",
            encoding="jsonschema",
            data=json.dumps({"type": "object"}).encode(),
        )
        channel = writer.register_channel(topic, "json", schema)
        for t, la, lo, al in zip(t_s, lat, lon, alt, strict=True):
            body = {"latitude": la, "longitude": lo, "altitude": al, "frame_id": "gps"}
            writer.add_message(channel, round(t * 1e9), json.dumps(body).encode(), 0)
        writer.finish()


ROS2_LOCATION_FIX = """\
builtin_interfaces/Time timestamp
string frame_id
float64 latitude
float64 longitude
float64 altitude
float64[9] position_covariance
uint8 position_covariance_type
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def write_ros2_fixes(path: Path, t_s, lat, lon, alt, topic: str = "/fix") -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    with open(path, "wb") as stream:
        writer = Ros2Writer(stream)
        schema = writer.register_msgdef("foxglove_msgs/msg/LocationFix", ROS2_LOCATION_FIX)
        for t, la, lo, al in zip(t_s, lat, lon, alt, strict=True):
            t_ns = EPOCH_NS + round(t * 1e9)
            message = {
                "timestamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9},
                "frame_id": "gps",
                "latitude": la,
                "longitude": lo,
                "altitude": al,
                "position_covariance": [0.0] * 9,
                "position_covariance_type": 0,
            }
            writer.write_message(topic, schema, message, log_time=t_ns, publish_time=t_ns)
        writer.finish()


@pytest.fixture(scope="module")
def holes():
    # the bundled "holes" scenario; 40 m off the line: inside the right of way as well as
    # overflowing the buffer in its two close holes
    scenario = load_scenario(resolve_scenario("holes"))
    return scenario, synthetic_flight(scenario, rate_hz=2.0, offset_m=40.0)


@pytest.fixture(scope="module")
def fitl_log(holes, tmp_path_factory):
    scenario, flight = holes
    path = tmp_path_factory.mktemp("fitl") / "flight.mcap"
    write_flight(path, scenario, flight)
    return path


def _signature(report):
    return [(v.kind, round(v.t_start_s, 3), round(v.t_end_s, 3)) for v in report.violations]


@pytest.mark.parametrize("writer", [write_protobuf_fixes, write_json_fixes, write_ros2_fixes])
def test_a_location_fix_log_checks_like_the_fitl_log_of_the_same_flight(
    tmp_path, holes, fitl_log, writer
):
    scenario, f = holes
    foreign = tmp_path / "foreign.mcap"
    writer(foreign, f.t_s, f.lat_deg, f.lon_deg, f.alt_m)
    ours = check_log(read_log(fitl_log))
    theirs = check_log(read_foreign_log(foreign, scenario).log)
    kinds = {v.kind for v in ours.violations}
    assert {ViolationKind.ROW, ViolationKind.STORAGE_OVERFLOW} <= kinds  # the test can fail
    assert _signature(theirs) == _signature(ours)
    for a, b in zip(ours.violations, theirs.violations, strict=True):
        assert b.worst == pytest.approx(a.worst, abs=1e-3)
        # (not chainage_m: at 40 m all along, the worst separation is a tie broken by
        # micrometres of projection round trip)
        assert b.chainage_from_m == pytest.approx(a.chainage_from_m, abs=1e-3)
        assert b.chainage_to_m == pytest.approx(a.chainage_to_m, abs=1e-3)
    for key in ("duration_s", "distance_m", "min_separation_m", "max_buffer_mb", "dropped_mb"):
        assert theirs.metrics[key] == pytest.approx(ours.metrics[key], abs=1e-3), key


@pytest.mark.slow
def test_the_cli_checks_a_foreign_log_against_a_scenario_and_says_what_it_used(
    tmp_path, holes, capsys
):
    _, f = holes
    foreign = tmp_path / "foreign.mcap"
    write_protobuf_fixes(foreign, f.t_s, f.lat_deg, f.lon_deg, f.alt_m)
    assert main(["check", str(foreign), "--scenario", "holes", "--json"]) == 1
    out, err = capsys.readouterr()
    kinds = {v["kind"] for v in json.loads(out)["violations"]}
    assert {"row", "storage_overflow"} <= kinds
    assert "positions from /gps" in err
    out_html = tmp_path / "r.html"
    assert main(["report", str(foreign), "--scenario", "holes", "-o", str(out_html)]) == 0
    assert "storage_overflow" in out_html.read_text(encoding="utf-8")


def test_scenario_flag_wins_over_the_logged_one_and_says_so(tmp_path, fitl_log, capsys):
    # the fitl log of "holes" checked against the same world with a narrower right of way
    # would be the same; checked against "powerline", another line entirely, it is all DOF
    assert main(["check", str(fitl_log), "--scenario", "powerline", "--json"]) == 1
    out, err = capsys.readouterr()
    assert "not the log's /scenario" in err and "powerline" in err
    assert "dof" in {v["kind"] for v in json.loads(out)["violations"]}


def test_what_cannot_be_checked_is_one_line_and_exit_2(tmp_path, holes, capsys):
    _, f = holes
    foreign = tmp_path / "foreign.mcap"
    write_protobuf_fixes(foreign, f.t_s, f.lat_deg, f.lon_deg, f.alt_m, extra_topic="/gps2")
    cases = [
        ([str(foreign)], "its positions on /gps, /gps2 can be checked with --scenario"),
        ([str(foreign), "--fix-topic", "/gps"], "no /scenario in the log: give the scenario"),
        ([str(foreign), "--scenario", "holes"], "several position topics (/gps, /gps2)"),
        ([str(foreign), "--scenario", "holes", "--fix-topic", "/nope"], "no such topic"),
    ]
    for argv, message in cases:
        assert main(["check", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert main(["check", str(foreign), "--scenario", "holes", "--fix-topic", "/gps2"]) == 1
    assert "positions from /gps2" in capsys.readouterr().err


def test_time_is_the_log_time_from_the_first_position(tmp_path, holes):
    scenario, f = holes
    foreign = tmp_path / "foreign.mcap"
    write_protobuf_fixes(foreign, f.t_s, f.lat_deg, f.lon_deg, f.alt_m)
    log = read_foreign_log(foreign, scenario).log
    np.testing.assert_allclose(log.state["t_s"].to_numpy(), f.t_s - f.t_s[0], atol=1e-9)
    # ground speed from the positions: the synthetic flight flies at the mission airspeed
    speed = log.state["groundspeed_mps"].to_numpy()[5:-5]
    assert np.median(speed) == pytest.approx(scenario.mission.airspeed_mps, rel=0.02)
    assert log.scenario_model.sim.log_rate_hz == pytest.approx(2.0)


def test_a_gap_in_the_positions_is_missing_evidence(tmp_path, holes):
    if not hasattr(ViolationKind, "EVIDENCE"):
        pytest.skip("the evidence check comes with issue 9 (trustworthy verdicts)")
    scenario, f = holes
    keep = (f.t_s < 100.0) | (f.t_s > 160.0)  # a minute without a fix
    foreign = tmp_path / "foreign.mcap"
    write_protobuf_fixes(foreign, f.t_s[keep], f.lat_deg[keep], f.lon_deg[keep], f.alt_m[keep])
    report = check_log(load_flight(foreign, scenario).log)
    (gap,) = [v for v in report.violations if v.kind is ViolationKind.EVIDENCE]
    assert gap.t_start_s <= 100.5 and gap.t_end_s >= 159.5
    assert gap.detail.startswith("/gps: a gap of 61.0 s")  # named as the log names it


@pytest.mark.slow
def test_the_positions_of_a_real_flight_check_like_the_flight(tmp_path, clean_flight):
    log = read_log(clean_flight / "flight.mcap")
    fix = log.frame("/aircraft/fix")
    foreign = tmp_path / "foreign.mcap"
    t = fix.index.to_numpy()
    write_protobuf_fixes(
        foreign, t, fix["latitude"].to_numpy(), fix["longitude"].to_numpy(), fix["altitude"]
    )
    ours, theirs = check_log(log), check_log(read_foreign_log(foreign, log.scenario_model).log)
    assert ours.ok and theirs.ok
    assert theirs.metrics["distance_m"] == pytest.approx(ours.metrics["distance_m"], rel=1e-6)


def test_a_damaged_chunk_of_a_foreign_log_is_evidence_and_the_rest_is_checked(tmp_path, holes):
    """The foreign log is read by fitl's own pass over the records: a chunk that fails its
    CRC is damage with its log times, and the positions of every other chunk are checked."""
    from mcap.reader import make_reader

    scenario, f = holes
    path = tmp_path / "foreign.mcap"
    write_json_fixes(path, f.t_s, f.lat_deg, f.lon_deg, f.alt_m, chunk_size=4096)
    with open(path, "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length - 20] ^= 0xFF
    path.write_bytes(bytes(data))
    log = load_flight(path, scenario).log
    report = check_log(log)
    (damage,) = [v for v in report.violations if v.detail.startswith("the chunk at byte")]
    assert f"the chunk at byte {bad.chunk_start_offset} " in damage.detail
    t0_s = f.t_s[0]
    assert damage.t_start_s == pytest.approx(bad.message_start_time / 1e9 - t0_s)
    assert damage.t_end_s == pytest.approx(bad.message_end_time / 1e9 - t0_s)
    t = log.state["t_s"].to_numpy()
    lost = (t >= damage.t_start_s) & (t <= damage.t_end_s)
    assert not lost.any() and len(t) > len(f.t_s) * 0.8
    assert t[0] == 0.0 and t[-1] == pytest.approx(f.t_s[-1] - t0_s)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda fix: setattr(fix, "latitude", 123.0), "latitude/longitude out of range"),
        (lambda fix: setattr(fix, "longitude", -200.0), "latitude/longitude out of range"),
        (None, "cannot decode the message"),
    ],
)
def test_a_bad_position_is_one_line_naming_topic_and_time(tmp_path, holes, capsys, damage, message):
    _, f = holes
    path = tmp_path / "bad.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema(
            name="foxglove.LocationFix", encoding="protobuf", data=_descriptor_set(LocationFix)
        )
        channel = writer.register_channel("/gps", "protobuf", schema)
        for i in range(20):
            fix = LocationFix(latitude=f.lat_deg[i], longitude=f.lon_deg[i], altitude=150.0)
            data = fix.SerializeToString()
            if i == 7:
                if damage is None:
                    data = b"\xff\xff\xff garbage"
                else:
                    damage(fix)
                    data = fix.SerializeToString()
            writer.add_message(channel, EPOCH_NS + i * 500_000_000, data, 0)
        writer.finish()
    out = tmp_path / "r.html"
    assert main(["report", str(path), "--scenario", "holes", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "/gps" in err and f"{(EPOCH_NS + 7 * 500_000_000) / 1e9:.3f}" in err
    assert err.count("\n") == 1 and not out.exists()


def test_a_scenario_about_another_origin_checks_the_flight_as_its_own_does(holes, fitl_log):
    # the same world, its local frame centred ~15 km away: /aircraft/state's x/y, in the log's
    # own frame, must be taken through WGS84, or every position is off by the shift
    scenario, _ = holes
    data = scenario.to_dict()
    lon0, lat0 = scenario.origin
    data["origin"] = [lon0 + 0.15, lat0 + 0.1]
    shifted = parse_scenario(data, "shifted")
    moved = shifted.infrastructure.line.coords[0][0] - scenario.infrastructure.line.coords[0][0]
    assert abs(moved) > 10_000.0  # the frames differ: the test can fail
    ours = check_log(read_log(fitl_log))
    theirs = check_log(load_flight(fitl_log, shifted).log)
    assert {ViolationKind.ROW, ViolationKind.STORAGE_OVERFLOW} <= {v.kind for v in ours.violations}
    assert _signature(theirs) == _signature(ours)
    for a, b in zip(ours.violations, theirs.violations, strict=True):
        assert b.worst == pytest.approx(a.worst, abs=0.02)  # m or MB: projection scale, ~cm
        # along a 53 km line the frames' scales differ by a few ppm
        assert b.chainage_from_m == pytest.approx(a.chainage_from_m, rel=1e-5, abs=0.05)
        assert b.chainage_to_m == pytest.approx(a.chainage_to_m, rel=1e-5, abs=0.05)
        if a.kind is not ViolationKind.ROW:  # (40 m all along: the worst place is a tie)
            assert (b.lon, b.lat) == pytest.approx((a.lon, a.lat), abs=1e-6), a.kind
    for key in ("duration_s", "min_separation_m", "max_separation_m", "max_buffer_mb"):
        assert theirs.metrics[key] == pytest.approx(ours.metrics[key], abs=0.02), key
    assert theirs.metrics["distance_m"] == pytest.approx(ours.metrics["distance_m"], rel=1e-5)


def test_a_far_away_scenario_puts_the_violations_where_the_flight_was(holes, fitl_log):
    _, f = holes
    far = load_scenario(resolve_scenario("powerline"))  # Bengaluru, not the holes' line
    report = check_log(load_flight(fitl_log, far).log)
    kinds = {v.kind for v in report.violations}
    assert ViolationKind.DOF in kinds and ViolationKind.INCOMPLETE in kinds
    # the logged /link agrees with the log's own /scenario, whatever it is checked against
    assert ViolationKind.EVIDENCE not in kinds
    for v in report.violations:
        assert f.lon_deg.min() - 1e-6 <= v.lon <= f.lon_deg.max() + 1e-6, v
        assert f.lat_deg.min() - 1e-6 <= v.lat <= f.lat_deg.max() + 1e-6, v
    end = next(v for v in report.violations if v.kind is ViolationKind.INCOMPLETE)
    assert (end.lon, end.lat) == pytest.approx((f.lon_deg[-1], f.lat_deg[-1]), abs=1e-7)


@pytest.mark.slow
def test_the_cli_checks_a_real_flight_against_its_scenario_moved_to_another_origin(
    tmp_path, clean_flight, capsys
):
    # the review's repro: the flown scenario's file with only an origin added, ~11 km off
    text = (clean_flight / "scenario.toml").read_text(encoding="utf-8")
    assert "origin" not in text
    moved = tmp_path / "moved.toml"
    moved.write_text(
        text.replace('crs = "EPSG:4326"\n', 'crs = "EPSG:4326"\norigin = [10.1, 50.08]\n'),
        encoding="utf-8",
    )
    flight = str(clean_flight / "flight.mcap")
    assert main(["check", flight, "--json"]) == 0
    own = json.loads(capsys.readouterr().out)
    assert main(["check", flight, "--scenario", str(moved), "--json"]) == 0
    out, err = capsys.readouterr()
    assert "not the log's /scenario" in err
    theirs = json.loads(out)
    assert theirs["violations"] == own["violations"] == []
    for key in ("min_separation_m", "max_separation_m", "max_buffer_mb", "dropped_mb"):
        assert theirs["metrics"][key] == pytest.approx(own["metrics"][key], abs=0.01), key
    page = tmp_path / "moved.html"
    assert main(["report", flight, "--scenario", str(moved), "-o", str(page)]) == 0
    assert "OK: no violations" in page.read_text(encoding="utf-8")
