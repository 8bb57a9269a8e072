"""A verdict needs a whole log (SPEC.md "Check report": evidence, altitude): gaps, thin topics,
a logged link that disagrees with the recomputation, damaged bytes, the route's altitude band.
Logs are synthetic flights (logs.synthetic, real MCAP through fitl's writer) of a 3 km line."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from fitl.cli import main
from logs import LayerKind, ViolationKind, check_log, map_layers, read_log
from logs.columns import Columns
from logs.evidence import GAP_PERIODS, MERGE_PERIODS, gaps
from logs.plannedroute import ROUTE_KIND
from logs.synthetic import SyntheticFlight, synthetic_flight, write_flight
from scenarios import Scenario, parse_scenario
from scenarios.frame import local_to_lonlat

SCENARIO = {
    "name": "evidence",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[0, 0], [3000, 0]], "row_m": 50, "dof_m": 300},
    "mission": {"start": [0, 175], "goal": [3000, 175], "altitude_m": 150, "airspeed_mps": 30},
    "aircraft": {"model": "c172x"},
    # covers the middle of the pass; the ends are holes the buffer rides out
    "base_station": [{"name": "mast", "position": [1500, 175], "gain_dbi": 15,
                      "max_range_m": 1000}],
    "storage": {"capacity_mb": 100, "video_mbps": 8},
}  # fmt: skip


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "evidence", None)


@pytest.fixture(scope="module")
def flight(scenario: Scenario) -> SyntheticFlight:
    return synthetic_flight(scenario)  # 100 s at 10 Hz


def evidence(path: Path) -> list[str]:
    report = check_log(read_log(path))
    assert all(v.kind is ViolationKind.EVIDENCE for v in report.violations), report.violations
    return [v.detail for v in report.violations]


def test_the_whole_synthetic_log_is_clean(tmp_path, scenario, flight):
    write_flight(tmp_path / "f.mcap", scenario, flight)
    report = check_log(read_log(tmp_path / "f.mcap"))
    assert report.ok, report.violations
    assert report.metrics["max_buffer_mb"] == pytest.approx(flight.buffer_mb.max())


@pytest.mark.parametrize("topic", ["/link", "/aircraft/state", "/aircraft/fix"])
def test_a_topic_thinned_to_a_few_messages_is_evidence_lost(tmp_path, scenario, flight, topic):
    path = tmp_path / "thin.mcap"
    write_flight(path, scenario, flight, keep=lambda t, i: t != topic or i % 250 == 0)
    # (a thinned track also recomputes to another buffer than the one logged: more evidence)
    first, *_ = evidence(path)
    assert first == f"{topic}: 4 gaps, the longest 25.0 s between t=0.0 and 100.0 s"
    assert main(["check", str(path)]) == 1


def test_a_topic_that_stops_early_has_a_gap_at_its_end(tmp_path, scenario, flight):
    path = tmp_path / "early.mcap"
    write_flight(path, scenario, flight, keep=lambda t, i: t != "/link" or i <= 600)
    (detail,) = evidence(path)
    assert detail == "/link: a gap of 40.0 s between t=60.0 and 100.0 s"
    (v,) = check_log(read_log(path)).violations
    # worst: the gap (s); limit: two log periods (10 Hz)
    assert (v.worst, v.limit) == (pytest.approx(40.0), pytest.approx(GAP_PERIODS * 0.1))


def test_a_single_state_sample_is_not_a_flight(tmp_path, scenario, flight):
    path = tmp_path / "one.mcap"
    write_flight(path, scenario, flight, keep=lambda t, i: t != "/aircraft/state" or i == 0)
    report = check_log(read_log(path))
    details = [v.detail for v in report.violations if v.kind is ViolationKind.EVIDENCE]
    assert "/aircraft/state: a single message" in details
    (one,) = [v for v in report.violations if v.detail == "/aircraft/state: a single message"]
    # the one message at t=0 leaves the rest of the 100 s span uncovered
    assert (one.worst, one.limit) == (pytest.approx(100.0), pytest.approx(GAP_PERIODS * 0.1))
    assert main(["check", str(path)]) == 1


def test_a_missing_link_is_evidence_lost_and_storage_is_still_judged(tmp_path, scenario, flight):
    path = tmp_path / "nolink.mcap"
    write_flight(path, scenario, flight, keep=lambda t, i: t != "/link")
    assert evidence(path) == ["/link: no messages"]
    report = check_log(read_log(path))
    (v,) = report.violations
    assert (v.worst, v.limit) == (pytest.approx(100.0), pytest.approx(GAP_PERIODS * 0.1))
    assert report.metrics["max_buffer_mb"] == pytest.approx(flight.buffer_mb.max())


def off_between(values: np.ndarray, t: np.ndarray, t0: float, t1: float, by: float) -> np.ndarray:
    out = values.copy()
    out[(t >= t0) & (t <= t1)] += by
    return out


@pytest.mark.parametrize(
    ("field", "by", "found"),
    [("snr_db", 0.2, True), ("snr_db", -0.05, False), ("buffer_mb", 2.0, True),
     ("buffer_mb", 0.5, False), ("dropped_mb", 1.5, True)],
)  # fmt: skip
def test_a_logged_link_that_disagrees_with_the_recomputation(
    tmp_path, scenario, flight, field, by, found
):
    t = flight.t_s
    edited = dataclasses.replace(
        flight, **{field: off_between(getattr(flight, field), t, 40, 45, by)}
    )
    path = tmp_path / "off.mcap"
    write_flight(path, scenario, edited)
    details = evidence(path)
    if not found:
        assert details == []
        return
    (detail,) = details
    assert detail.startswith(f"/link {field} disagrees with the link budget and buffer")
    v = check_log(read_log(path)).violations[0]
    assert (v.t_start_s, v.t_end_s) == (40.0, 45.0)
    assert v.worst == pytest.approx(abs(by), abs=1e-9)
    assert v.limit == (0.1 if field == "snr_db" else 1.0)  # dB, MB: SPEC.md's tolerances


def test_storage_is_judged_from_the_physics_not_the_logged_counter(tmp_path, scenario, flight):
    small = parse_scenario({**SCENARIO, "storage": {"capacity_mb": 10, "video_mbps": 8}})
    short = synthetic_flight(small)
    liar = dataclasses.replace(short, dropped_mb=np.zeros(len(short)))  # "nothing lost"
    path = tmp_path / "liar.mcap"
    write_flight(path, small, liar)
    report = check_log(read_log(path))
    kinds = {v.kind for v in report.violations}
    assert ViolationKind.STORAGE_OVERFLOW in kinds and ViolationKind.EVIDENCE in kinds
    lost = sum(v.worst for v in report.violations if v.kind is ViolationKind.STORAGE_OVERFLOW)
    assert lost == pytest.approx(short.dropped_mb[-1]) and lost > 0


def route_3d(scenario: Scenario, flight: SyntheticFlight, alt_m: list[float]) -> dict:
    """The /route of the flight's path with its waypoints at ``alt_m`` (MSL)."""
    layers = map_layers(scenario, flight.route_m)
    (route,) = [f for f in layers["features"] if f["properties"]["kind"] == "route"]
    lon, lat = local_to_lonlat(flight.route_m[:, 0], flight.route_m[:, 1], scenario.origin)
    route["geometry"]["coordinates"] = [
        [float(a), float(b), z] for a, b, z in zip(lon, lat, alt_m, strict=True)
    ]
    return layers


def test_altitude_is_held_to_the_3d_route_interpolated_along_it(tmp_path, scenario, flight):
    assert len(flight.route_m) == 2  # one leg, 3 km: climbing 150 -> 250 m along it
    path = tmp_path / "climb.mcap"
    write_flight(path, scenario, flight, layers=route_3d(scenario, flight, [150.0, 250.0]))
    (v,) = check_log(read_log(path)).violations
    assert v.kind is ViolationKind.ALTITUDE and v.limit == 30.0
    # the band is left where the route is above 180 m: 30% of the way, at 30 m/s
    assert v.t_start_s == pytest.approx(30.1, abs=0.11) and v.t_end_s == 100.0
    assert v.worst == pytest.approx(-100.0) and "below" in v.detail


def test_the_planned_route_is_found_by_its_layer_kind():
    assert LayerKind.ROUTE.value == ROUTE_KIND


def test_a_2d_route_is_held_to_the_mission_altitude(tmp_path, scenario, flight):
    high = dataclasses.replace(flight, alt_m=off_between(flight.alt_m, flight.t_s, 10, 20, 31.0))
    path = tmp_path / "high.mcap"
    write_flight(path, scenario, high)
    (v,) = [v for v in check_log(read_log(path)).violations if v.kind is ViolationKind.ALTITUDE]
    assert (v.t_start_s, v.t_end_s, v.worst) == (10.0, 20.0, pytest.approx(31.0))


def test_a_malformed_planned_route_is_bad_input(tmp_path, scenario, flight, capsys):
    layers = route_3d(scenario, flight, [150.0, 250.0])
    layers["features"][0]["geometry"]["coordinates"][1] = [10.0, "north", 1.0]
    path = tmp_path / "bad-route.mcap"
    write_flight(path, scenario, flight, layers=layers)
    assert main(["check", str(path)]) == 2
    assert "/route: the planned route" in capsys.readouterr().err


def naive_gaps(times: list[float], span: tuple[float, float], period: float) -> list[tuple]:
    edges = [span[0], *times, span[1]]
    raw = [(a, b) for a, b in itertools.pairwise(edges) if b - a > GAP_PERIODS * period]
    merged: list[list[float]] = []
    for a, b in raw:
        if merged and a - merged[-1][1] <= MERGE_PERIODS * period:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [tuple(m) for m in merged]


@given(st.lists(st.floats(0, 100, allow_nan=False), max_size=60))
@settings(deadline=None)
def test_gaps_are_the_stretches_without_a_message(raw):
    times = sorted(raw)
    span = (0.0, 100.0)
    found = gaps(np.asarray(times), span, 0.5)
    assert [(g.t_start_s, g.t_end_s) for g in found] == naive_gaps(times, span, 0.5)
    assert all(g.longest_s > 1.0 and g.count >= 1 for g in found)
    assert sum(g.count for g in found) == sum(
        1 for a, b in zip([0.0, *times], [*times, 100.0], strict=True) if b - a > 1.0
    )


def test_damage_is_found_where_it_is(tmp_path, scenario, flight):
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight)
    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes[3]
    data = bytearray(path.read_bytes())
    data[index.chunk_start_offset + index.chunk_length - 10] ^= 0x10  # in its compressed body
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    details = evidence(bad)
    assert any("the data section fails its CRC" in d for d in details)
    (chunk,) = [d for d in details if d.startswith("the chunk at byte")]
    start, end = index.message_start_time / 1e9, index.message_end_time / 1e9
    assert f"the chunk at byte {index.chunk_start_offset} " in chunk
    assert f"log time {start:.1f}-{end:.1f} s lost" in chunk
    report = check_log(read_log(bad))
    assert not math.isnan(report.violations[0].lon)
    (lost,) = [v for v in report.violations if v.detail == chunk]
    assert (lost.worst, lost.limit) == (pytest.approx(end - start), 0.0)  # the seconds lost
    (crc,) = [v for v in report.violations if "the data section fails its CRC" in v.detail]
    assert (crc.worst, crc.limit) == (None, None)  # which seconds that costs, it does not say


def test_a_state_time_off_its_log_time_gives_how_far_off(tmp_path, scenario, flight):
    path = tmp_path / "f.mcap"
    write_flight(path, scenario, flight)
    log = read_log(path)
    state = log.table("/aircraft/state")
    t_s = state["t_s"].copy()
    t_s[300:351] += np.linspace(0.5, 2.0, 51)  # 30-35 s: up to 2 s ahead of its log time
    moved = Columns(state.log_time_s, {**state.fields, "t_s": t_s})
    report = check_log(dataclasses.replace(log, tables={**log.tables, "/aircraft/state": moved}))
    (v,) = [v for v in report.violations if v.detail.startswith("/aircraft/state: t_s differs")]
    assert (v.t_start_s, v.t_end_s) == (pytest.approx(30.0), pytest.approx(35.0))
    assert (v.worst, v.limit) == (pytest.approx(2.0), pytest.approx(0.1))  # s, one log period
