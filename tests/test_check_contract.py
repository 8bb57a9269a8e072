"""The checker against SPEC.md alone: logs written here directly with the `mcap` package (not
through `logs`'s writer, its schemas or the scenario model), with violations planted at known
times, and the link budget and buffer computed here by hand from SPEC.md's formulas. Lz4
chunks, ints where floats are expected, extra fields, no /route and no /events: everything
SPEC.md allows a foreign writer to do."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from pyproj import Transformer

from fitl.cli import main
from logs import LogError, check_log, read_log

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
    "mission": {"start": [100, 250], "goal": [1700, 250], "altitude_m": 150, "airspeed_mps": 8},
    "aircraft": {"model": "c172x"},
    "no_fly": [
        {"name": "substation", "polygon": [[800, 100], [1000, 100], [1000, 200], [800, 200]]}
    ],
    # one tower covering x <= 1000 m of the track (t <= 112.5 s): then the buffer fills
    "base_station": [
        {
            "name": "tower",
            "position": [500, 250],
            "height_m": 30,
            "gain_dbi": 15,
            "max_range_m": 500,
        }
    ],
    "radio": {
        "model": "log-distance",
        "frequency_mhz": 2400,
        "bandwidth_mhz": 10,
        "tx_power_dbm": 23,
        "tx_gain_dbi": 2,
        "noise_figure_db": 5,
        "pathloss_exponent": 2.2,
        "min_snr_db": -5,
        "shannon_alpha": 0.6,
        "max_spectral_eff": 4.4,
    },
    "storage": {"capacity_mb": 100, "video_mbps": 8},
}
# the planted log's scenario: a buffer too small for the 87.4 s out of coverage
SMALL_BUFFER_MB = 49.95
RATE_HZ = 10
N = 2001  # t = 0 .. 200 s


def clean_track(n: int = N) -> dict[str, np.ndarray]:
    t = np.arange(n) / RATE_HZ
    return {
        "t": t,
        "x": 100 + 8 * t,  # east along the line at 8 m/s, 250 m north of it
        "y": np.full(n, 250.0),
        "alt": np.full(n, 150.0),
        "roll": np.zeros(n),
        "airspeed": np.full(n, 8.0),
    }


def spec_link(tr: dict[str, np.ndarray], scenario: dict) -> list[dict]:
    """SPEC.md "Link budget" and the buffer of "What a route must satisfy", sample by sample,
    for the one station of ``scenario``: the /link messages a correct writer logs."""
    (st,) = scenario["base_station"]
    radio, storage = scenario["radio"], scenario["storage"]
    noise_dbm = -174 + 10 * math.log10(radio["bandwidth_mhz"] * 1e6) + radio["noise_figure_db"]
    out, level, dropped, rate_before = [], 0.0, 0.0, 0.0
    for i, t in enumerate(tr["t"]):
        if i:  # the rate of the previous sample held until this one
            level += (storage["video_mbps"] - rate_before) / 8 * (t - tr["t"][i - 1])
            if level > storage["capacity_mb"]:
                dropped += level - storage["capacity_mb"]
                level = storage["capacity_mb"]
            level = max(level, 0.0)
        dx, dy = tr["x"][i] - st["position"][0], tr["y"][i] - st["position"][1]
        msg = {"t_s": _num(t), "station": None, "distance_m": None, "pathloss_db": None,
               "snr_db": None, "rate_mbps": 0}  # fmt: skip
        if math.hypot(dx, dy) <= st["max_range_m"]:
            d = math.sqrt(dx * dx + dy * dy + (tr["alt"][i] - st["height_m"]) ** 2)
            loss = (
                20 * math.log10(radio["frequency_mhz"])
                - 27.55
                + (10 * radio["pathloss_exponent"] * math.log10(d))
            )
            snr = radio["tx_power_dbm"] + radio["tx_gain_dbi"] + st["gain_dbi"] - loss - noise_dbm
            rate = 0.0
            if snr >= radio["min_snr_db"]:
                eff = radio["shannon_alpha"] * math.log2(1 + 10 ** (snr / 10))
                rate = radio["bandwidth_mhz"] * min(eff, radio["max_spectral_eff"])
            msg |= {"station": st["name"], "distance_m": d, "pathloss_db": loss, "snr_db": snr,
                    "rate_mbps": rate}  # fmt: skip
        out.append(msg | {"buffer_mb": level, "dropped_mb": dropped})
        rate_before = msg["rate_mbps"]
    return out


def at(t_from: float, t_to: float) -> slice:
    """Samples with t_from <= t <= t_to."""
    return slice(round(t_from * RATE_HZ), round(t_to * RATE_HZ) + 1)


def planted_track() -> dict[str, np.ndarray]:
    tr = clean_track()
    tr["y"][at(20.0, 24.9)] = 30.0  # row: 30 m < 50 m
    tr["y"][at(40.0, 45.0)] = 350.0  # dof ...
    tr["y"][at(42.0, 42.0)] = 400.0  # ... worst 400 m at t = 42.0
    tr["y"][at(90.0, 95.0)] = 150.0  # no-fly: x = 820..860, 50 m deep at most
    tr["alt"][at(195.0, 198.9)] = 80.0  # 70 m below the mission altitude ...
    tr["alt"][at(199.0, 200.0)] = -1.0  # ... then into the ground
    return tr


PLANTED_SCENARIO = {**SCENARIO, "storage": {"capacity_mb": SMALL_BUFFER_MB, "video_mbps": 8}}
EXPECTED = [  # kind, t_start_s, t_end_s, worst, limit
    ("row", 20.0, 24.9, 30.0, 50.0),
    ("dof", 40.0, 45.0, 400.0, 300.0),
    ("no_fly", 90.0, 95.0, 50.0, 0.0),
    # out of range from t = 112.6 s (x = 1000.8 m), filling at 1 MB/s: full at 162.6 s, and
    # 87.4 MB filled by 200 s of which 49.95 fit
    ("storage_overflow", 162.6, 200.0, 87.4 - SMALL_BUFFER_MB, SMALL_BUFFER_MB),
    ("altitude", 195.0, 200.0, -151.0, 30.0),
    ("loss_of_control", 199.0, 200.0, -1.0, 0.0),
]


def _num(v: float) -> float | int:
    return int(v) if float(v).is_integer() else float(v)  # ints where the value allows


Edit = Callable[[dict], dict]


def write_foreign_log(
    path: Path,
    tr: dict[str, np.ndarray],
    *,
    events: list[tuple[float, int, str]] = (),
    skip: tuple[str, ...] = (),
    edit: dict[str, Edit] | None = None,
    scenario: dict | None = None,
) -> Path:
    """``skip``: topics left out; ``edit``: topic -> a rewrite of each of its messages."""
    edit = edit or {}
    scenario = SCENARIO if scenario is None else scenario
    links = spec_link(tr, scenario)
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
            if topic in skip:
                return
            msg = edit[topic](msg) if topic in edit else msg
            ns = round(t * 1e9)
            data = msg if isinstance(msg, bytes) else json.dumps(msg).encode()  # bytes: as is
            w.add_message(ch[topic], ns, data, ns)

        put("/scenario", 0.0, scenario)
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
            put("/link", t, links[i])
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
    assert m["max_buffer_mb"] == pytest.approx(87.4)  # from t = 112.6 s at 1 MB/s
    assert m["dropped_mb"] == 0.0
    assert m["max_crosstrack_m"] == 0.0


@pytest.fixture(scope="module")
def planted(tmp_path_factory) -> Path:
    """The planted log, written once for the tests that only read it."""
    path = tmp_path_factory.mktemp("planted") / "bad.mcap"
    return write_foreign_log(path, planted_track(), scenario=PLANTED_SCENARIO)


def test_every_planted_violation_is_found_once(planted):
    report = check_log(read_log(planted))
    assert not report.ok
    found = [(v.kind.value, v.t_start_s, v.t_end_s, v.worst, v.limit) for v in report.violations]
    assert len(found) == len(EXPECTED)
    for got, want in zip(found, EXPECTED, strict=True):
        assert got[0] == want[0]
        assert got[1:] == pytest.approx(want[1:], abs=1e-6), got


def test_worst_is_placed_where_it_happened(planted):
    report = check_log(read_log(planted))
    dof = next(v for v in report.violations if v.kind.value == "dof")
    lon, lat = TO_LONLAT.transform(100 + 8 * 42.0, 400.0)
    assert (dof.lon, dof.lat) == pytest.approx((lon, lat), abs=1e-7)
    zone = next(v for v in report.violations if v.kind.value == "no_fly")
    assert zone.detail == "substation"
    lon, lat = TO_LONLAT.transform(100 + 8 * 93.8, 150.0)  # first sample 50 m inside
    assert (zone.lon, zone.lat) == pytest.approx((lon, lat), abs=1e-7)


def test_the_json_report_follows_spec(tmp_path, planted, capsys):
    path = planted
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
        (
            "loss_of_control",
            pytest.approx(70.0),
            pytest.approx(70.4),
            "airspeed below 50% of the mission airspeed",
        ),
        ("loss_of_control", pytest.approx(100.0), pytest.approx(100.0), "reported"),
    ]
    assert report.violations[0].worst == 80.0
    assert report.violations[1].worst == 2.0


def test_a_diverged_state_is_a_loss_of_control(tmp_path):
    tr = clean_track()
    tr["x"][at(150.0, 200.0)] = np.nan  # written as JSON NaN, which Python's json reads
    report = check_log(read_log(write_foreign_log(tmp_path / "f.mcap", tr)))
    v, short = report.violations
    assert (v.kind.value, v.t_start_s, v.t_end_s) == ("loss_of_control", 150.0, 200.0)
    assert v.detail == "diverged" and v.worst is None
    lon, lat = TO_LONLAT.transform(100 + 8 * 149.9, 250.0)  # the last place it was known
    assert (v.lon, v.lat) == pytest.approx((lon, lat), abs=1e-7)
    # nor did it get to the goal: 1700 - 1299.2 m short where it was last known
    assert (short.kind.value, short.t_start_s, short.t_end_s) == ("incomplete", 200.0, 200.0)
    assert short.worst == pytest.approx(400.8) and (short.lon, short.lat) == (v.lon, v.lat)


def test_a_log_with_only_fixes_is_bad_input(tmp_path, capsys):
    path = write_foreign_log(tmp_path / "fix-only.mcap", planted_track(), skip=STATE_AND_LINK)
    with pytest.raises(LogError, match="no /aircraft/state messages"):
        read_log(path)
    assert main(["check", str(path)]) == 2


STATE_AND_LINK = ("/aircraft/state", "/link")


def without(field: str) -> Edit:
    return lambda msg: {k: v for k, v in msg.items() if k != field}


def setting(field: str, value: object) -> Edit:
    return lambda msg: {**msg, field: value}


BROKEN = {  # what is wrong -> (skip, edit, what the error must name)
    "no /aircraft/state": (("/aircraft/state",), {}, ["/aircraft/state"]),
    "buffer_mb a string": ((), {"/link": setting("buffer_mb", "x")}, ["/link", "buffer_mb"]),
    "x_m removed": ((), {"/aircraft/state": without("x_m")}, ["/aircraft/state", "x_m"]),
    "station removed": ((), {"/link": without("station")}, ["/link", "station"]),
    "rate_mbps null": ((), {"/link": setting("rate_mbps", None)}, ["/link", "rate_mbps"]),
    "t_s null": ((), {"/aircraft/state": setting("t_s", None)}, ["/aircraft/state", "t_s"]),
    "a boolean roll": ((), {"/aircraft/state": setting("roll_deg", True)}, ["roll_deg"]),
    "a list for alt": ((), {"/aircraft/state": setting("alt_m", [150])}, ["alt_m"]),
    "a number for station": ((), {"/link": setting("station", 3)}, ["/link", "station"]),
    "state not an object": ((), {"/aircraft/state": lambda m: [m["x_m"]]}, ["/aircraft/state"]),
}


@pytest.mark.parametrize("case", BROKEN, ids=list(BROKEN))
def test_a_broken_log_is_bad_input_naming_topic_and_field(tmp_path, capsys, case):
    skip, edit, names = BROKEN[case]
    # the first 10 s: every message of the topic is broken, so a short log is as broken
    path = write_foreign_log(tmp_path / "broken.mcap", clean_track(101), skip=skip, edit=edit)
    with pytest.raises(LogError) as info:
        read_log(path)
    for name in names:
        assert name in str(info.value)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(name in err for name in names)


def test_a_field_broken_in_one_message_only_is_found(tmp_path):
    def late(msg: dict) -> dict:
        return {**msg, "snr_db": "strong"} if msg["t_s"] == 150 else msg

    path = write_foreign_log(tmp_path / "f.mcap", clean_track(), edit={"/link": late})
    with pytest.raises(LogError, match=r"/link: snr_db must be a number or null.*150\.000 s"):
        read_log(path)


def test_an_undecodable_message_of_a_needed_topic_is_bad_input(tmp_path):
    def garbled(msg: dict) -> dict | bytes:
        return b"{not json" if msg["t_s"] == 150 else msg

    path = write_foreign_log(tmp_path / "f.mcap", clean_track(), edit={"/link": garbled})
    with pytest.raises(LogError, match=r"/link: not valid JSON.*150\.000 s"):
        read_log(path)


def test_reading_stays_liberal_where_spec_allows(tmp_path):
    # nulls where SPEC.md allows them, a diverged state as nulls, ints, extra fields: all fine
    def loose(msg: dict) -> dict:
        return {**msg, "extra": {"a": 1}, "buffer_mb": round(msg["buffer_mb"])}

    def diverged(msg: dict) -> dict:
        return {**msg, "x_m": None, "y_m": None} if msg["t_s"] >= 199 else msg

    path = write_foreign_log(
        tmp_path / "f.mcap", clean_track(), edit={"/link": loose, "/aircraft/state": diverged}
    )
    report = check_log(read_log(path))
    assert [v.kind.value for v in report.violations] == ["loss_of_control"]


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
def test_a_truncated_foreign_log_checks_what_it_has(tmp_path, planted, capsys, keep):
    full = planted
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: int(full.stat().st_size * keep)])
    log = read_log(cut)
    assert log.truncated
    report = check_log(log)
    last_t = log.state["t_s"].iloc[-1]
    expected = [e[:3] for e in EXPECTED if e[1] <= last_t]
    last = log.state.iloc[-1]
    to_goal = np.hypot(1700 - log.state["x_m"], 250 - log.state["y_m"])
    if to_goal.min() > 30:  # the goal radius: max(3 s at airspeed, 30 m)
        expected.append(("incomplete", last_t, last_t))
    got = kinds_and_times(report)
    # the cut is evidence lost at the last message read, and the only evidence finding
    (lost,) = [v for v in report.violations if v.kind.value == "evidence"]
    last_message_t = max(frame.index[-1] for frame in log.frames.values())
    assert lost.t_start_s == pytest.approx(last_message_t) and "before its footer" in lost.detail
    got = [g for g in got if g[0] != "evidence"]
    assert [g[:2] for g in got] == [e[:2] for e in expected]  # the last one may be cut short
    if keep == 0.5:
        assert got[-1][0] == "incomplete"
        incomplete = next(v for v in report.violations if v.kind.value == "incomplete")
        assert incomplete.worst == pytest.approx(np.hypot(1700 - last.x_m, 250 - last.y_m))
    code = main(["check", str(cut)])
    assert code == 1
    out = capsys.readouterr().out
    assert out.startswith("FAIL") and "truncated" in out.splitlines()[0]
    assert main(["check", str(cut), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["truncated"] is True


@pytest.mark.parametrize("content", [b"", b"not a log", b"\x89MCAP0\r\n\x01garbage"])
def test_garbage_exits_2_without_traceback(tmp_path, capsys, content):
    path = tmp_path / "g.mcap"
    path.write_bytes(content)
    assert main(["check", str(path)]) == 2
    assert main(["report", str(path), "-o", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and str(path) in err
    assert not (tmp_path / "r.html").exists()


def test_a_log_of_the_first_100_s_is_incomplete(tmp_path, capsys):
    tr = {k: v[: at(0.0, 100.0).stop] for k, v in clean_track().items()}  # x = 100 .. 900 m
    path = write_foreign_log(tmp_path / "short.mcap", tr)
    assert main(["check", str(path), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["truncated"] is False
    (v,) = out["violations"]
    lon, lat = TO_LONLAT.transform(900.0, 250.0)
    assert v["kind"] == "incomplete" and v["t_start_s"] == v["t_end_s"] == pytest.approx(100.0)
    assert v["worst"] == pytest.approx(800.0) and v["limit"] == 30.0  # max(3 s x 8 m/s, 30 m)
    assert (v["lon"], v["lat"]) == pytest.approx((lon, lat), abs=1e-7)


def test_optional_scenario_fields_given_as_null_are_not_set(tmp_path, planted, capsys):
    # another tool writes every optional field it leaves unset as JSON null
    nulls = {
        **PLANTED_SCENARIO,
        "description": None,
        "aircraft": {"model": "c172x", "aircraft_dir": None},
        "base_station": [{**SCENARIO["base_station"][0], "azimuth_deg": None,
                          "beamwidth_deg": None}],
        "planner": None,
    }  # fmt: skip
    ours = check_log(read_log(planted))
    path = write_foreign_log(tmp_path / "nulls.mcap", planted_track(), scenario=nulls)
    theirs = check_log(read_log(path))
    assert theirs.to_dict() == ours.to_dict()
    assert main(["check", str(path)]) == 1  # the planted violations, not bad input
