"""Real JSBSim flights through fly(): tracking, events, the log, determinism, loss of control.

The quick subset keeps one flight of each kind (the module's clean flight and what reads it, a
loss of control, a goal missed, an interrupted flight, each log mode once); the flights that
repeat those with other inputs (a second aircraft, route altitudes, turbulence three times
over, the other causes and log rate of a loss of control) are ``slow``."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from shapely.geometry import LineString, Point

from flightsim import FlightEnd, FlightError, fly, loop
from flightsim.autopilot import AutopilotGains
from flightsim.envelope import Envelope, begin_envelope_check, check_envelope
from flightsim.sim import AircraftState
from logs import EventLevel, ViolationKind, check_log, read_log
from logs.flight_checks import check_loss_of_control
from logs.track import Track
from scenarios import parse_scenario
from scenarios.frame import local_to_lonlat
from scenarios.model import Scenario, Turbulence

# A straight 6.5 km line along x in a local frame; one station covers the first ~2 km of the
# route, then the buffer (tiny on purpose) fills and overflows.
SCENARIO = {
    "name": "flight-unit",
    "crs": "local",
    "origin": [10.0, 50.0],
    "infrastructure": {"line": [[-500.0, 0.0], [6000.0, 0.0]], "row_m": 60, "dof_m": 300},
    "mission": {"start": [0.0, -150.0], "goal": [3200.0, -150.0], "altitude_m": 150,
                "airspeed_mps": 40},
    "aircraft": {"model": "c172x", "max_turn_deg": 30, "min_leg_m": 200, "max_bank_deg": 30},
    "base_station": [{"name": "west", "position": [500.0, -400.0], "height_m": 30,
                      "gain_dbi": 15, "max_range_m": 1500}],
    "storage": {"capacity_mb": 6, "video_mbps": 8},
    "sim": {"rate_hz": 120, "log_rate_hz": 10},
}  # fmt: skip
SLOW = pytest.mark.slow

ROUTE = np.array([[0.0, -150.0], [1200.0, -150.0], [1800.0, -250.0], [2400.0, -150.0],
                  [3200.0, -150.0]])  # fmt: skip


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "flight-unit", None)


@pytest.fixture(scope="module")
def flown(scenario: Scenario, tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("flight") / "flight.mcap"
    return fly(scenario, ROUTE, path), read_log(path), path


@pytest.fixture(scope="module")
def gains(scenario: Scenario) -> AutopilotGains:
    """The c172x's gains at the unit scenario's 40 m/s, from its real envelope check."""
    return check_envelope(scenario).gains()


@pytest.fixture
def unchecked(scenario: Scenario, monkeypatch: pytest.MonkeyPatch) -> None:
    """fly() without its pre-flight refusal: the envelope of the unit scenario is used whatever
    the mission, so that the in-flight loss-of-control handling can be tested at all."""
    monkeypatch.setattr(
        loop,
        "begin_envelope_check",
        lambda *args, **kwargs: begin_envelope_check(scenario, None, None, None),
    )


def messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=True)
        ]


def test_short_flight_reaches_the_goal_and_tracks_the_route(flown) -> None:
    outcome, log, _ = flown
    assert outcome.end is FlightEnd.GOAL_REACHED
    route_m = float(np.hypot(*np.diff(ROUTE, axis=0).T).sum())
    assert outcome.duration_s == pytest.approx(route_m / 40.0, rel=0.1)
    assert outcome.distance_m == pytest.approx(route_m, rel=0.05)
    state = log.frames["/aircraft/state"]
    line = LineString(ROUTE)
    dist = np.array([line.distance(Point(x, y)) for x, y in zip(state.x_m, state.y_m, strict=True)])
    assert dist.max() < 25.0
    assert np.abs(state.alt_m - 150.0).max() < 10.0
    assert np.abs(state.airspeed_mps - 40.0).max() < 4.0
    # the state's waypoint counts up through the route
    assert list(dict.fromkeys(state.waypoint.astype(int))) == [1, 2, 3, 4]


ROUTE_ALT_M = np.array([150.0, 190.0, 190.0, 160.0, 160.0])


def route_altitude_m(route_xyz: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """The route's altitude (linear between waypoints) at the nearest point of its polyline."""
    line = LineString(route_xyz)  # 3D: shapely interpolates z along the line
    return np.array(
        [line.interpolate(line.project(Point(x, y))).z for x, y in zip(x_m, y_m, strict=True)]
    )


@pytest.mark.slow
def test_a_route_with_altitudes_is_flown_at_them(scenario: Scenario, tmp_path: Path) -> None:
    route = np.column_stack([ROUTE, ROUTE_ALT_M])
    path = tmp_path / "climb.mcap"
    outcome = fly(scenario, route, path)
    assert outcome.end is FlightEnd.GOAL_REACHED
    log = read_log(path)
    state = log.frames["/aircraft/state"]
    assert state.alt_m.iloc[0] == pytest.approx(150.0, abs=1.0)  # starts at the route's start
    want = route_altitude_m(route, state.x_m.to_numpy(), state.y_m.to_numpy())
    assert np.abs(state.alt_m.to_numpy() - want).max() < 15.0
    assert state.alt_m.max() > 180.0  # it did climb (a level flight at 150 m fails above)
    planned = next(f for f in log.route["features"] if f["properties"]["kind"] == "route")
    np.testing.assert_allclose([c[2] for c in planned["geometry"]["coordinates"]], ROUTE_ALT_M)


def test_the_state_carries_the_separation_from_the_line(flown, scenario: Scenario) -> None:
    _, log, _ = flown
    state = log.frames["/aircraft/state"]
    line = scenario.infrastructure.line
    expected = [line.distance(Point(x, y)) for x, y in zip(state.x_m, state.y_m, strict=True)]
    np.testing.assert_allclose(state.separation_m, expected, rtol=0, atol=1e-9)
    assert (
        100.0 < state.separation_m.min() < state.separation_m.max() < 300.0
    )  # route: y -250..-150


def test_log_has_every_topic_at_the_log_rate(flown) -> None:
    outcome, log, _ = flown
    for topic in ("/aircraft/fix", "/aircraft/state", "/link"):
        frame = log.frames[topic]
        assert len(frame) == pytest.approx(outcome.duration_s * 10, abs=2)
        dt = np.diff(frame.index.to_numpy(dtype=float))
        assert np.allclose(dt[:-1], 0.1, atol=1e-6)
    state, fix = log.frames["/aircraft/state"], log.frames["/aircraft/fix"]
    assert fix.latitude.min() > 49.99 and fix.longitude.max() < 10.06
    assert state.t_s.iloc[0] == 0.0
    assert log.scenario["name"] == "flight-unit"
    assert not log.truncated


def test_events_tell_the_story(flown) -> None:
    outcome, log, _ = flown
    text = list(log.events.message)
    reached = [m for m in text if m.startswith("waypoint")]
    assert reached == [f"waypoint {i} reached" for i in range(1, 5)]
    lost = [m for m in text if m.startswith("coverage lost")]
    overflow = [m for m in text if m.startswith("buffer overflow start")]
    assert len(lost) == 1 and len(overflow) == 1
    t = log.events.t_s.to_numpy()
    assert t[text.index(lost[0])] < t[text.index(overflow[0])]
    assert text[-1].startswith("end of flight: goal_reached")
    assert outcome.dropped_mb > 0 and outcome.max_buffer_mb == pytest.approx(6.0)


def test_logged_buffer_integrates_the_logged_rate(flown, scenario: Scenario) -> None:
    _, log, _ = flown
    link = log.frames["/link"]
    rate = link.rate_mbps.to_numpy()
    dt = np.diff(link.t_s.to_numpy())
    level, dropped = 0.0, 0.0
    for r, d, got, got_dropped in zip(rate[:-1], dt, link.buffer_mb[1:], link.dropped_mb[1:],
                                      strict=True):  # fmt: skip
        level += (scenario.storage.video_mbps - r) / 8.0 * d
        if level > scenario.storage.capacity_mb:
            dropped += level - scenario.storage.capacity_mb
            level = scenario.storage.capacity_mb
        level = max(level, 0.0)
        assert got == pytest.approx(level, abs=1e-9)
        assert got_dropped == pytest.approx(dropped, abs=1e-9)


def test_checker_reads_the_log(flown) -> None:
    _, log, _ = flown
    report = check_log(log)
    kinds = {v.kind for v in report.violations}
    assert kinds == {ViolationKind.STORAGE_OVERFLOW}


@pytest.mark.slow
def test_same_inputs_give_identical_messages(scenario: Scenario, tmp_path: Path) -> None:
    windy = dataclasses.replace(
        scenario, sim=dataclasses.replace(scenario.sim, turbulence=Turbulence.LIGHT, seed=7)
    )
    route = ROUTE[:3]
    a, b, c = (tmp_path / f"{n}.mcap" for n in "abc")
    fly(windy, route, a, wind=(5.0, 200.0))
    fly(windy, route, b, wind=(5.0, 200.0))
    fly(windy, route, c, wind=(5.0, 200.0), seed=8)
    assert messages(a) == messages(b)
    assert messages(a) != messages(c)  # the seed reaches the turbulence


def _loss_of_control(scenario: Scenario, tmp_path: Path, **mission: float):
    bad = dataclasses.replace(scenario, mission=dataclasses.replace(scenario.mission, **mission))
    path = tmp_path / "loc.mcap"
    outcome = fly(bad, ROUTE, path)
    log = read_log(path)
    assert outcome.end is FlightEnd.LOSS_OF_CONTROL
    assert any("loss of control" in m for m in log.events.message)
    assert ViolationKind.LOSS_OF_CONTROL in {v.kind for v in check_log(log).violations}
    assert not log.truncated
    return outcome


def test_airspeed_far_below_stall_is_loss_of_control(
    scenario: Scenario, tmp_path: Path, unchecked: None
) -> None:
    outcome = _loss_of_control(scenario, tmp_path, airspeed_mps=12.0)
    assert "stall" in outcome.reason


@pytest.mark.slow
def test_altitude_too_low_to_hold_is_loss_of_control(
    scenario: Scenario, tmp_path: Path, unchecked: None
) -> None:
    outcome = _loss_of_control(scenario, tmp_path, altitude_m=0.5)
    assert "ground" in outcome.reason


def test_what_cannot_fly_the_mission_is_refused_before_flight(
    scenario: Scenario, tmp_path: Path
) -> None:
    slow_mission = dataclasses.replace(scenario.mission, airspeed_mps=12.0)
    slow = dataclasses.replace(scenario, mission=slow_mission)
    with pytest.raises(FlightError, match=r"aircraft 'c172x': too slow at 12 m/s"):
        fly(slow, ROUTE, tmp_path / "slow.mcap")
    with pytest.raises(FlightError, match=r"aircraft 'ball': not an aircraft"):
        fly(scenario, ROUTE, tmp_path / "ball.mcap", aircraft_model="ball")
    with pytest.raises(FlightError, match=r"aircraft 'SGS': has no engine"):
        fly(scenario, ROUTE, tmp_path / "sgs.mcap", aircraft_model="SGS")
    # the ground is no altitude to hold: the level hold before flight hits it
    low = np.column_stack([ROUTE, np.full(len(ROUTE), 0.5)])
    with pytest.raises(FlightError, match=r"cannot hold 40 m/s level at 0.5 m: "):
        fly(scenario, low, tmp_path / "low.mcap")
    assert not any(tmp_path.iterdir())


def test_the_expected_duration_follows_the_wind_triangle() -> None:
    east = np.array([[0.0, 0.0], [1200.0, 0.0]])  # one leg flown towards the east
    assert loop.expected_duration_s(east, 40.0, 0.0, 0.0) == pytest.approx(30.0)
    assert loop.expected_duration_s(east, 40.0, 10.0, 90.0) == pytest.approx(1200 / 30)  # head
    assert loop.expected_duration_s(east, 40.0, 10.0, 270.0) == pytest.approx(1200 / 50)  # tail
    cross = 1200 / math.sqrt(40.0**2 - 30.0**2)
    assert loop.expected_duration_s(east, 40.0, 30.0, 0.0) == pytest.approx(cross)
    # no ground speed left: the leg still gets an end, at the minimum progress
    floor = 1200 / (loop.MIN_PROGRESS_FRACTION * 40)
    assert loop.expected_duration_s(east, 40.0, 45.0, 90.0) == pytest.approx(floor)


@pytest.mark.slow
def test_a_flight_that_cannot_reach_the_goal_hits_the_time_limit(
    scenario: Scenario, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the limit set at half the expected duration (a wind at or above the airspeed, which would
    # never get there, is refused before flight): the flight is cut halfway, and the reason
    # names the limit as it is set
    monkeypatch.setattr(loop, "TIME_LIMIT_FACTOR", 0.5)
    path = tmp_path / "t.mcap"
    outcome = fly(scenario, ROUTE[:2], path)
    assert outcome.end is FlightEnd.TIME_LIMIT
    expected_s = loop.expected_duration_s(np.asarray(ROUTE[:2], dtype=float), 40.0, 0.0, 0.0)
    assert outcome.duration_s == pytest.approx(0.5 * expected_s, abs=0.2)
    assert f"time limit {0.5 * expected_s:.0f} s (0.5 times the expected duration" in outcome.reason
    # an unfinished flight is a warning, in the log and for the caller, not routine news
    last = read_log(path).events.iloc[-1]
    assert last.message.startswith("end of flight: time_limit")
    assert "not reached" in last.message
    assert last.level == EventLevel.WARNING
    assert [w for w in outcome.warnings if "time limit" in w and "not reached" in w]


def test_bad_input_is_a_flight_error(scenario: Scenario, tmp_path: Path) -> None:
    with pytest.raises(FlightError, match="aircraft"):
        fly(scenario, ROUTE, tmp_path / "x.mcap", aircraft_model="no-such-plane")
    with pytest.raises(FlightError, match="route"):
        fly(scenario, ROUTE[:1], tmp_path / "y.mcap")
    with pytest.raises(FlightError, match="route"):
        fly(scenario, [[0.0, 0.0], [0.0, 0.0]], tmp_path / "z.mcap")
    assert not any(tmp_path.iterdir())


def test_a_route_that_ends_short_of_the_goal_misses_it(scenario: Scenario, tmp_path: Path):
    # the route's end is 2 km before the scenario's goal: passing it is no arrival
    path = tmp_path / "short.mcap"
    outcome = fly(scenario, ROUTE[:2], path)
    assert outcome.end is FlightEnd.GOAL_MISSED
    assert re.search(r"route 1,9\d\d m from the goal \(the goal radius is 120 m\)", outcome.reason)
    assert [w for w in outcome.warnings if w.startswith("goal missed")]
    log = read_log(path)
    assert log.events.iloc[-1].level == EventLevel.WARNING
    assert ViolationKind.INCOMPLETE in {v.kind for v in check_log(log).violations}


def test_progress_is_reported_up_to_one(scenario: Scenario, tmp_path: Path) -> None:
    seen: list[float] = []
    fly(scenario, ROUTE[:2], tmp_path / "p.mcap", progress=seen.append)
    assert seen and seen[-1] == 1.0
    assert all(0.0 <= f <= 1.0 for f in seen) and seen == sorted(seen)
    assert not math.isnan(sum(seen))


@pytest.fixture(params=["inline", "child"])
def log_mode(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Write the log in-process or in the forked writer process."""
    child = request.param == "child"
    if child and not loop.LOG_IN_CHILD:
        pytest.skip("no fork on this platform")
    monkeypatch.setattr(loop, "LOG_IN_CHILD", child)
    return request.param


# each log mode once in the quick subset: the child writes the module's clean flight
# (LOG_IN_CHILD where there is fork and a second core), compared here with the inline writer's
@pytest.mark.parametrize("log_mode", ["inline", pytest.param("child", marks=SLOW)], indirect=True)
def test_the_log_is_the_same_wherever_it_is_written(
    scenario: Scenario, tmp_path: Path, log_mode: str, flown
) -> None:
    path = tmp_path / "m.mcap"
    fly(scenario, ROUTE, path)
    assert messages(path) == messages(flown[2])


@pytest.mark.parametrize("log_mode", [pytest.param("inline", marks=SLOW), "child"], indirect=True)
def test_an_interrupted_flight_leaves_a_finalized_log(
    scenario: Scenario, tmp_path: Path, log_mode: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(loop, "PROGRESS_EVERY_S", 0.0)  # a call every guidance update
    calls = []

    def interrupt(fraction: float) -> None:
        calls.append(fraction)
        if len(calls) == 300:  # 30 s into the flight
            raise KeyboardInterrupt

    path = tmp_path / "i.mcap"
    with pytest.raises(KeyboardInterrupt):
        fly(scenario, ROUTE, path, progress=interrupt)
    log = read_log(path)
    assert "log closed early by KeyboardInterrupt" in log.events.message.iloc[-1]
    assert log.frames["/aircraft/state"].t_s.max() == pytest.approx(30.0, abs=0.5)
    assert not list(tmp_path.glob("i.mcap.*.tmp"))


@given(
    dx=st.floats(-1500, 1500),
    dy=st.floats(-1500, 1500),
    track=st.floats(0, 2 * math.pi),
)
@settings(deadline=None)
def test_the_guidance_frame_matches_the_exact_projection(dx: float, dy: float, track: float):
    origin = (77.45, 12.8)
    frame = loop.LocalLinearization(origin)
    x0, y0 = 8000.0, 6000.0  # the reference is wherever the aircraft first is
    lon0, lat0 = (float(v) for v in local_to_lonlat(x0, y0, origin))
    lon1, lat1 = (float(v) for v in local_to_lonlat(x0 + dx, y0 + dy, origin))
    v = 40.0
    vn, ve = v * math.cos(track), v * math.sin(track)

    def state(lon: float, lat: float) -> AircraftState:
        zeros = [0.0] * 9
        return AircraftState(0.0, math.radians(lat), math.radians(lon), 150.0, 150.0, v, vn, ve,
                             *zeros, False)  # fmt: skip

    frame.nav(state(lon0, lat0))
    x, y, vx, vy = frame.nav(state(lon1, lat1))
    assert x == pytest.approx(x0 + dx, abs=0.2) and y == pytest.approx(y0 + dy, abs=0.2)
    # a ground velocity of 40 m/s on the map, pointing (almost: grid convergence) its way
    assert math.hypot(vx, vy) == pytest.approx(v, rel=1e-4)
    off = (math.atan2(vx, vy) - track + math.pi) % (2 * math.pi) - math.pi
    assert abs(off) < 0.01


@pytest.mark.slow
def test_the_j3cub_flies_the_same_route(scenario: Scenario, tmp_path: Path) -> None:
    mission = dataclasses.replace(scenario.mission, airspeed_mps=25.0)
    slow = dataclasses.replace(scenario, mission=mission)
    path = tmp_path / "cub.mcap"
    outcome = fly(slow, ROUTE, path, aircraft_model="J3Cub", wind=(5.0, 360.0), seed=7)
    assert outcome.end is FlightEnd.GOAL_REACHED
    log = read_log(path)
    state = log.frames["/aircraft/state"]
    assert np.abs(state.crosstrack_m).max() < 25.0
    assert np.abs(state.airspeed_mps - 25.0).max() < 4.0
    # the log records what was flown, not the scenario file; the checker reads it from there
    logged = log.scenario_model
    for flown in (logged, outcome.scenario):
        assert flown.aircraft.model == "J3Cub"
        assert (flown.sim.wind_mps, flown.sim.wind_from_deg, flown.sim.seed) == (5.0, 0.0, 7)
        assert flown.mission == slow.mission
    assert logged == outcome.scenario
    assert log.scenario == outcome.scenario.to_dict()
    assert outcome.warnings == ()


def test_bad_overrides_are_a_flight_error(scenario: Scenario, tmp_path: Path) -> None:
    with pytest.raises(FlightError, match="wind_mps"):
        fly(scenario, ROUTE, tmp_path / "w.mcap", wind=(-1.0, 0.0))
    with pytest.raises(FlightError, match="seed"):
        fly(scenario, ROUTE, tmp_path / "s.mcap", seed=-1)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("log_rate_hz", [pytest.param(10.0, marks=SLOW), 40.0])
def test_the_flight_ends_where_the_checker_sees_loss_of_control(
    scenario: Scenario,
    tmp_path: Path,
    log_rate_hz: float,
    unchecked: None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a c172x told to fly 150 m/s, past the envelope check and with its nose held level (else
    # TECS dives for the speed), slows to below half of it; at 40 Hz most log samples fall
    # between the 10 Hz guidance updates
    level = check_envelope(scenario).gains()
    level = dataclasses.replace(level, tecs=dataclasses.replace(level.tecs, pitch_min_deg=-0.5))
    monkeypatch.setattr(Envelope, "gains", lambda self: level)
    fast = dataclasses.replace(
        scenario,
        mission=dataclasses.replace(scenario.mission, airspeed_mps=150.0),
        sim=dataclasses.replace(scenario.sim, log_rate_hz=log_rate_hz),
    )
    path = tmp_path / "fast.mcap"
    outcome = fly(fast, ROUTE, path)
    assert outcome.end is FlightEnd.LOSS_OF_CONTROL
    assert "too slow" in outcome.reason and "mission airspeed 150 m/s" in outcome.reason
    log = read_log(path)
    loc = [v for v in check_log(log).violations if v.kind is ViolationKind.LOSS_OF_CONTROL]
    # flagged by the checker only at the last sample: the flight did not fly on out of control
    assert [(v.t_start_s, v.t_end_s) for v in loc] == [(outcome.duration_s, outcome.duration_s)]
    assert loc[0].limit == 75.0 and loc[0].worst < 75.0  # too slow, in the checker's words
    assert log.events.level.iloc[-1] == EventLevel.ERROR


@given(
    alt_m=st.one_of(st.floats(-20.0, 400.0), st.just(math.nan)),
    airspeed_mps=st.floats(0.0, 200.0),
    roll_deg=st.floats(-180.0, 180.0),
    pitch_deg=st.floats(-90.0, 90.0),
    mission_mps=st.floats(10.0, 150.0),
    max_bank_deg=st.floats(5.0, 60.0),
)
@settings(deadline=None)
def test_the_flight_is_at_least_as_strict_as_the_checker(
    scenario: Scenario,
    gains: AutopilotGains,
    alt_m: float,
    airspeed_mps: float,
    roll_deg: float,
    pitch_deg: float,
    mission_mps: float,
    max_bank_deg: float,
) -> None:
    sc = dataclasses.replace(
        scenario,
        mission=dataclasses.replace(scenario.mission, airspeed_mps=mission_mps),
        aircraft=dataclasses.replace(scenario.aircraft, max_bank_deg=max_bank_deg),
    )
    limits = loop.ControlLimits.for_flight(gains, sc)
    roll, pitch = math.radians(roll_deg), math.radians(pitch_deg)
    s = AircraftState(5.0, 0.87, 0.17, alt_m, alt_m, airspeed_mps, airspeed_mps, 0.0, 0.0,
                      roll, pitch, *[0.0] * 6, False)  # fmt: skip
    # one logged sample of that state, as the recorder writes it
    row = {"t_s": 5.0, "x_m": 0.0, "y_m": 0.0, "alt_m": alt_m, "airspeed_mps": airspeed_mps,
           "roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch)}  # fmt: skip
    state = pd.DataFrame([row])
    track = Track(state.t_s.to_numpy(), state.x_m.to_numpy(), state.y_m.to_numpy(),
                  state.alt_m.to_numpy(), state)  # fmt: skip
    flagged = check_loss_of_control(track, pd.DataFrame(), sc)
    why, _ = loop.loss_of_control(s, 5.0, limits, None)
    if flagged:
        assert why is not None


def test_loss_of_control_causes(scenario: Scenario, gains: AutopilotGains) -> None:
    limits = loop.ControlLimits.for_flight(gains, scenario)  # mission 40 m/s, bank limit 30 deg
    assert limits.min_airspeed_mps == gains.stall_margin * gains.stall_speed_mps  # 20 > 40 / 2
    ok = AircraftState(10.0, 0.1, 0.2, 150.0, 150.0, 40.0, 40.0, 0.0, *[0.0] * 9, False)
    assert loop.loss_of_control(ok, 10.0, limits, None) == (None, None)
    banked = ok._replace(roll_rad=math.radians(-59))
    assert loop.loss_of_control(banked, 10.0, limits, None)[0] is None
    cases = {
        "diverged": ok._replace(alt_m=math.nan),
        "ground": ok._replace(on_ground=True),
        "upset: bank": ok._replace(roll_rad=math.radians(-61)),
        "upset: pitch": ok._replace(pitch_rad=math.radians(31)),
        "stalled: airspeed": ok._replace(airspeed_mps=0.7 * gains.stall_speed_mps),
    }
    for word, state in cases.items():
        why, _ = loop.loss_of_control(state, 10.0, limits, None)
        assert why is not None and word in why
    # a faster mission: half its airspeed is the floor, as the checker has it
    fast = dataclasses.replace(scenario.mission, airspeed_mps=60.0)
    fast_limits = loop.ControlLimits.for_flight(gains, dataclasses.replace(scenario, mission=fast))
    why, _ = loop.loss_of_control(ok._replace(airspeed_mps=29.0), 10.0, fast_limits, None)
    assert why is not None and why.startswith("too slow")
    assert "0.5 of the mission airspeed 60 m/s" in why
    assert loop.loss_of_control(ok._replace(airspeed_mps=29.0), 10.0, limits, None)[0] is None
    # a high angle of attack is a stall only when it lasts (a gust is not)
    high = ok._replace(alpha_rad=math.radians(gains.alpha_stall_deg + 2))
    why, since = loop.loss_of_control(high, 10.0, limits, None)
    assert why is None and since == 10.0
    assert loop.loss_of_control(high, 10.5, limits, since)[0] is None
    why, _ = loop.loss_of_control(high, 11.0, limits, since)
    assert why is not None and "angle of attack" in why
    assert loop.loss_of_control(ok, 10.5, limits, since) == (None, None)
    # the hold is timed by the time given, the log's clock, not by JSBSim's float sum
    why, since = loop.loss_of_control(high._replace(t_s=11.5), 10.5, limits, 10.0)
    assert why is None and since == 10.0
    why, _ = loop.loss_of_control(high._replace(t_s=10.9), 11.0, limits, 10.0)
    assert why is not None


@pytest.mark.slow
def test_a_ctrl_c_while_the_turns_verdict_is_awaited_keeps_the_flight_log(
    scenario: Scenario, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the turns (in the check's child) answer only after the flight has ended: fly() waits for
    # them before it writes the log, and a Ctrl-C then (here 0.8 s in) must still leave the
    # flown log, closed early (the wait's pipe was closed by the interruption: no log at all)
    import os
    import signal
    import threading
    import time

    from flightsim import envelope

    turns = envelope._Check.turns

    def late(check):  # in the child
        time.sleep(2.0)
        return turns(check)

    monkeypatch.setattr(envelope._Check, "turns", late)
    out = tmp_path / "f.mcap"
    timer = threading.Timer(0.8, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            fly(scenario, ROUTE[:2], out)
    finally:
        timer.cancel()
    log = read_log(out)
    assert any("log closed early by KeyboardInterrupt" in m for m in log.events.message)
