"""The checker against SPEC.md alone: logs written here directly with the `mcap` package (not
through `logs`'s writer, its schemas or the scenario model), with violations planted at known
times. Lz4 chunks, ints where floats are expected, extra fields, no /route and no /events:
everything SPEC.md allows a foreign writer to do."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from pyproj import Transformer

from flightsim.cli import main
from logs import check_log, read_log

ORIGIN = (10.0, 50.0)
# SPEC.md "The local frame", spelled out here rather than imported
TMERC = f"+proj=tmerc +lat_0={ORIGIN[1]} +lon_0={ORIGIN[0]} +k=1 +x_0=0 +y_0=0 +ellps=WGS84"
TO_LONLAT = Transformer.from_crs(TMERC, "EPSG:4326", always_xy=True)

# a scenario as a user would write it (TOML layout), coordinates in the local frame
SCENARIO = {
    "name": "contract",
    "crs": "local",
    "origin": list(ORIGIN),
    "infrastructure": {"line": [[0, 0], [2000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [100, 250], "goal": [1900, 250], "altitude_m": 150, "airspeed_mps": 8},
    "aircraft": {"model": "c172x"},
    "no_fly": [
        {"name": "substation", "polygon": [[800, 100], [1000, 100], [1000, 200], [800, 200]]}
    ],
    "storage": {"capacity_mb": 100, "video_mbps": 8},
}
RATE_HZ = 10
N = 2001  # t = 0 .. 200 s


def clean_track() -> dict[str, np.ndarray]:
    t = np.arange(N) / RATE_HZ
    return {
        "t": t,
        "x": 100 + 8 * t,  # east along the line at 8 m/s, 250 m north of it
        "y": np.full(N, 250.0),
        "alt": np.full(N, 150.0),
        "roll": np.zeros(N),
        "airspeed": np.full(N, 8.0),
        "dropped": np.zeros(N),
        "buffer": np.full(N, 10.0),
    }


def at(t_from: float, t_to: float) -> slice:
    """Samples with t_from <= t <= t_to."""
    return slice(round(t_from * RATE_HZ), round(t_to * RATE_HZ) + 1)


def planted_track() -> dict[str, np.ndarray]:
    tr = clean_track()
    tr["y"][at(20.0, 24.9)] = 30.0  # row: 30 m < 50 m
    tr["y"][at(40.0, 45.0)] = 350.0  # dof ...
    tr["y"][at(42.0, 42.0)] = 400.0  # ... worst 400 m at t = 42.0
    tr["y"][at(90.0, 95.0)] = 150.0  # no-fly: x = 820..860, 50 m deep at most
    tr["buffer"][at(119.0, 131.0)] = 100.0
    tr["dropped"][at(120.0, 129.9)] = 0.1 * np.arange(1, 101)  # 10 MB lost over 120.0-129.9
    tr["dropped"][at(130.0, 200.0)] = 10.0
    tr["dropped"][at(150.0, 150.5)] = 10.0 + 0.4 * np.arange(1, 7)  # another 2.4 MB
    tr["dropped"][at(150.6, 200.0)] = 12.4
    tr["alt"][at(195.0, 198.9)] = 80.0
    tr["alt"][at(199.0, 200.0)] = -1.0  # into the ground
    return tr


EXPECTED = [  # kind, t_start_s, t_end_s, worst, limit
    ("row", 20.0, 24.9, 30.0, 50.0),
    ("dof", 40.0, 45.0, 400.0, 300.0),
    ("no_fly", 90.0, 95.0, 50.0, 0.0),
    ("storage_overflow", 120.0, 129.9, 10.0, 100.0),
    ("storage_overflow", 150.0, 150.5, 2.4, 100.0),
    ("loss_of_control", 199.0, 200.0, -1.0, 0.0),
]


def _num(v: float) -> float | int:
    return int(v) if float(v).is_integer() else float(v)  # ints where the value allows


def write_foreign_log(
    path: Path, tr: dict[str, np.ndarray], *, events: list[tuple[float, int, str]] = ()
) -> Path:
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.LZ4, chunk_size=64 * 1024)
        w.start(profile="", library="contract-test")
        schema = {}
        for name in (
            "fitl.Scenario",
            "foxglove.LocationFix",
            "fitl.AircraftState",
            "fitl.LinkState",
            "foxglove.Log",
        ):
            schema[name] = w.register_schema(name, "jsonschema", b'{"type": "object"}')
        ch = {
            topic: w.register_channel(topic, "json", schema[s])
            for topic, s in (
                ("/scenario", "fitl.Scenario"),
                ("/aircraft/fix", "foxglove.LocationFix"),
                ("/aircraft/state", "fitl.AircraftState"),
                ("/link", "fitl.LinkState"),
                ("/events", "foxglove.Log"),
            )
        }

        def put(topic: str, t: float, msg: dict) -> None:
            ns = round(t * 1e9)
            w.add_message(ch[topic], ns, json.dumps(msg).encode(), ns)

        put("/scenario", 0.0, SCENARIO)
        lon, lat = TO_LONLAT.transform(tr["x"], tr["y"])
        for i, t in enumerate(tr["t"]):
            sec, nsec = divmod(round(t * 1e9), 10**9)
            put(
                "/aircraft/fix",
                t,
                {
                    "timestamp": {"sec": sec, "nsec": nsec},
                    "frame_id": "uav",
                    "latitude": lat[i],
                    "longitude": lon[i],
                    "altitude": tr["alt"][i],
                },
            )
            put(
                "/aircraft/state",
                t,
                {
                    "t_s": _num(t),
                    "x_m": _num(tr["x"][i]),
                    "y_m": _num(tr["y"][i]),
                    "alt_m": _num(tr["alt"][i]),
                    "airspeed_mps": _num(tr["airspeed"][i]),
                    "groundspeed_mps": 8,
                    "roll_deg": _num(tr["roll"][i]),
                    "pitch_deg": 0,
                    "heading_deg": 90,
                    "throttle": 0.5,
                    "waypoint": 1,
                    "crosstrack_m": 0,
                    "vendor_field": "ignored",
                },
            )
            put(
                "/link",
                t,
                {
                    "t_s": _num(t),
                    "station": None,
                    "distance_m": None,
                    "pathloss_db": None,
                    "snr_db": None,
                    "rate_mbps": 0,
                    "buffer_mb": _num(tr["buffer"][i]),
                    "dropped_mb": float(tr["dropped"][i]),
                },
            )
        for t, level, message in events:
            sec, nsec = divmod(round(t * 1e9), 10**9)
            put(
                "/events",
                t,
                {
                    "timestamp": {"sec": sec, "nsec": nsec},
                    "level": level,
                    "message": message,
                    "name": "other",
                    "file": "",
                    "line": 0,
                },
            )
        w.finish()
    return path


def kinds_and_times(report) -> list[tuple[str, float, float]]:
    return [(v.kind.value, v.t_start_s, v.t_end_s) for v in report.violations]


def test_a_clean_foreign_log_has_no_violations(tmp_path):
    report = check_log(read_log(write_foreign_log(tmp_path / "clean.mcap", clean_track())))
    assert report.ok and report.violations == ()
    m = report.metrics
    assert m["duration_s"] == pytest.approx(200.0)
    assert m["distance_m"] == pytest.approx(1600.0)
    assert m["min_separation_m"] == pytest.approx(250.0)
    assert m["max_separation_m"] == pytest.approx(250.0)
    assert m["max_buffer_mb"] == pytest.approx(10.0)
    assert m["dropped_mb"] == 0.0
    assert m["max_crosstrack_m"] == 0.0


def test_every_planted_violation_is_found_once(tmp_path):
    report = check_log(read_log(write_foreign_log(tmp_path / "bad.mcap", planted_track())))
    assert not report.ok
    found = [(v.kind.value, v.t_start_s, v.t_end_s, v.worst, v.limit) for v in report.violations]
    assert len(found) == len(EXPECTED)
    for got, want in zip(found, EXPECTED, strict=True):
        assert got[0] == want[0]
        assert got[1:] == pytest.approx(want[1:], abs=1e-6), got


def test_worst_is_placed_where_it_happened(tmp_path):
    tr = planted_track()
    report = check_log(read_log(write_foreign_log(tmp_path / "bad.mcap", tr)))
    dof = next(v for v in report.violations if v.kind.value == "dof")
    lon, lat = TO_LONLAT.transform(100 + 8 * 42.0, 400.0)
    assert (dof.lon, dof.lat) == pytest.approx((lon, lat), abs=1e-7)
    zone = next(v for v in report.violations if v.kind.value == "no_fly")
    assert zone.detail == "substation"
    lon, lat = TO_LONLAT.transform(100 + 8 * 93.8, 150.0)  # first sample 50 m inside
    assert (zone.lon, zone.lat) == pytest.approx((lon, lat), abs=1e-7)


def test_the_json_report_follows_spec(tmp_path, capsys):
    path = write_foreign_log(tmp_path / "bad.mcap", planted_track())
    assert main(["check", str(path), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False
    assert set(report["metrics"]) >= {
        "duration_s",
        "distance_m",
        "min_separation_m",
        "max_separation_m",
        "max_buffer_mb",
        "dropped_mb",
        "max_crosstrack_m",
    }
    for v in report["violations"]:
        assert set(v) >= {"kind", "t_start_s", "t_end_s", "worst", "limit", "lon", "lat"}
    assert [v["kind"] for v in report["violations"]] == [e[0] for e in EXPECTED]
    assert main(["check", str(write_foreign_log(tmp_path / "ok.mcap", clean_track()))]) == 0


def test_loss_of_control_from_events_and_attitude(tmp_path):
    tr = clean_track()
    tr["roll"][at(60.0, 61.0)] = 80.0  # rolled past the upset limit
    tr["airspeed"][at(70.0, 70.4)] = 2.0  # stalled
    events = [(30.05, 2, "waypoint 1 reached"), (100.0, 4, "Loss of control: NaN in the EOM")]
    report = check_log(read_log(write_foreign_log(tmp_path / "f.mcap", tr, events=events)))
    got = [(v.kind.value, v.t_start_s, v.t_end_s, v.detail) for v in report.violations]
    assert got == [
        ("loss_of_control", pytest.approx(60.0), pytest.approx(61.0), "upset"),
        ("loss_of_control", pytest.approx(70.0), pytest.approx(70.4), "stalled"),
        ("loss_of_control", pytest.approx(100.0), pytest.approx(100.0), "reported"),
    ]
    assert report.violations[0].worst == 80.0
    assert report.violations[1].worst == 2.0


def test_a_diverged_state_is_a_loss_of_control(tmp_path):
    tr = clean_track()
    tr["x"][at(150.0, 200.0)] = np.nan  # written as JSON NaN, which Python's json reads
    report = check_log(read_log(write_foreign_log(tmp_path / "f.mcap", tr)))
    (v,) = report.violations
    assert (v.kind.value, v.t_start_s, v.t_end_s) == ("loss_of_control", 150.0, 200.0)
    assert v.detail == "diverged" and v.worst is None
    lon, lat = TO_LONLAT.transform(100 + 8 * 149.9, 250.0)  # the last place it was known
    assert (v.lon, v.lat) == pytest.approx((lon, lat), abs=1e-7)


def test_a_log_with_only_fixes_still_checks_the_geometry(tmp_path):
    tr = planted_track()
    path = tmp_path / "fix-only.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        ids = {
            t: w.register_channel(t, "json", w.register_schema(s, "jsonschema", b"{}"))
            for t, s in (("/scenario", "fitl.Scenario"), ("/aircraft/fix", "foxglove.LocationFix"))
        }
        w.add_message(ids["/scenario"], 0, json.dumps(SCENARIO).encode(), 0)
        lon, lat = TO_LONLAT.transform(tr["x"], tr["y"])
        for i, t in enumerate(tr["t"]):
            ns = round(t * 1e9)
            msg = {"latitude": lat[i], "longitude": lon[i], "altitude": tr["alt"][i]}
            w.add_message(ids["/aircraft/fix"], ns, json.dumps(msg).encode(), ns)
        w.finish()
    report = check_log(read_log(path))
    got = [(v.kind.value, v.t_start_s, v.t_end_s) for v in report.violations]
    expected = [e[:3] for e in EXPECTED if e[0] in ("row", "dof", "no_fly", "loss_of_control")]
    assert [g[0] for g in got] == [e[0] for e in expected]
    flat = [x for g in got for x in g[1:]]
    assert flat == pytest.approx([x for e in expected for x in e[1:]], abs=1e-6)


def test_a_log_without_scenario_is_bad_input(tmp_path, capsys):
    path = tmp_path / "f.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "no /scenario" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_log_with_an_invalid_scenario_is_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(
        SCENARIO, "infrastructure", {"line": [[0, 0], [2000, 0]], "row_m": 400, "dof_m": 300}
    )
    path = write_foreign_log(tmp_path / "f.mcap", clean_track())
    assert main(["check", str(path)]) == 2
    assert "row_m" in capsys.readouterr().err


@pytest.mark.parametrize("keep", [0.5, 0.95])
def test_a_truncated_foreign_log_checks_what_it_has(tmp_path, capsys, keep):
    full = write_foreign_log(tmp_path / "bad.mcap", planted_track())
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: int(full.stat().st_size * keep)])
    log = read_log(cut)
    assert log.truncated
    report = check_log(log)
    last_t = log.state["t_s"].iloc[-1]
    expected = [e[:3] for e in EXPECTED if e[1] <= last_t]
    got = kinds_and_times(report)
    assert [g[:2] for g in got] == [e[:2] for e in expected]  # the last one may be cut short
    code = main(["check", str(cut)])
    assert code == (1 if expected else 0)
    assert "truncated" in capsys.readouterr().out


@pytest.mark.parametrize("content", [b"", b"not a log", b"\x89MCAP0\r\n\x01garbage"])
def test_garbage_exits_2_without_traceback(tmp_path, capsys, content):
    path = tmp_path / "g.mcap"
    path.write_bytes(content)
    assert main(["check", str(path)]) == 2
    assert main(["report", str(path), "-o", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(path) in err
    assert not (tmp_path / "r.html").exists()
