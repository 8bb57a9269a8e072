"""The pre-flight envelope check on real JSBSim models (a fraction of a second each).

The quick subset (``-m "not slow"``) keeps one refusal of each kind and the c172x's passes;
the other models' passes, and the refusals and waits that take a second or more of JSBSim
(the Short_S23's, the pc7's untrimmed climb and its fuel refused by fly(), the turns into the
wind), are ``slow``."""

from __future__ import annotations

import dataclasses
import math

import pytest

from flightsim import check_envelope, envelope, fly
from flightsim.envelope import Envelope, begin_envelope_check  # bound before conftest's cache
from flightsim.errors import EnvelopeError, FlightError
from planner import plan
from scenarios import load_scenario, resolve_scenario

SLOW = pytest.mark.slow

POWERLINE = load_scenario(resolve_scenario("powerline"))  # 40 m/s at 150 m


def at(airspeed_mps: float):
    return dataclasses.replace(
        POWERLINE, mission=dataclasses.replace(POWERLINE.mission, airspeed_mps=airspeed_mps)
    )


def test_a_light_aircraft_at_its_cruise_is_flyable_with_its_trim() -> None:
    env = check_envelope(POWERLINE)
    assert env.flyable and env.reason == "" and env.model == "c172x"
    assert 0.3 < env.trim_throttle < 0.9
    assert -2.0 < env.trim_alpha_deg < 10.0
    assert 0.5 < env.max_climb_mps < 6.0 and 0.5 < env.max_sink_mps < 6.0
    assert 20.0 < env.stall_speed_mps < 35.0  # the c172x's clean stall is about 25 m/s
    gains = env.gains()
    assert gains.tecs.max_climb_mps == pytest.approx(env.max_climb_mps)


@pytest.mark.parametrize(
    "model", ["c172x", pytest.param("c172p", marks=SLOW), pytest.param("J3Cub", marks=SLOW)]
)
def test_spec_examples_mission_is_flyable_by_light_aircraft(model: str) -> None:
    # SPEC.md's example scenario: c172x at 30 m/s (the default airspeed), a 30-degree bank limit
    env = check_envelope(at(30.0), model)
    assert env.flyable, env.reason
    assert env.stall_speed_mps < 30.0


@pytest.mark.parametrize(
    "model, airspeed_mps, reason",
    [
        ("ball", 40.0, "not an aircraft"),
        ("SGS", 40.0, "has no engine"),
        ("c172x", 12.0, "too slow at 12 m/s: a 30-degree banked turn needs at least"),
        ("c172x", 150.0, "its engine gives no thrust at 150 m/s"),
        ("c172x", 70.0, "cannot hold 70 m/s level at 150 m"),  # it tops out near 65
        ("Camel", 40.0, "cannot turn: 15 s after the route's 30-degree turns 200 m apart"),
        # a slow roller, far off the last leg
        pytest.param("Boeing314", 50.0, "cannot turn: 15 s after", marks=SLOW),
        # it swings through the route's turns (flown: 340 m off powerline at 40 m/s, 230 m in
        # a 10 m/s wind); faster, it does not settle on the last leg of the check's turns
        pytest.param(
            "Short_S23",
            40.0,
            "cannot hold its bank in the route's 30-degree turns 200 m apart",
            marks=SLOW,  # 2 s of JSBSim
        ),
        pytest.param("Short_S23", 50.0, "cannot turn: 15 s after", marks=SLOW),
        ("no-such-plane", 40.0, "JSBSim cannot load it"),
    ],
)
def test_what_cannot_fly_the_mission_is_refused_in_one_line(
    model: str, airspeed_mps: float, reason: str
) -> None:
    env = check_envelope(at(airspeed_mps), model)
    assert not env.flyable and env.model == model
    assert reason in env.reason and "\n" not in env.reason
    assert not env.reason.startswith("aircraft")  # the caller names the model
    assert math.isnan(env.trim_throttle)
    with pytest.raises(Exception, match=model):
        env.gains()


def test_an_envelope_has_a_reason_exactly_when_refused() -> None:
    with pytest.raises(ValueError):
        Envelope("c172x", 40.0, 150.0, flyable=False)
    with pytest.raises(ValueError):
        Envelope("c172x", 40.0, 150.0, flyable=True, reason="no")


@pytest.mark.slow
def test_an_untrimmed_turboprop_holds_its_altitude_in_the_check() -> None:
    # JSBSim cannot trim the pc7; its turbine is still spooling at the start, and TECS scaled
    # from that transient thrust let it sink 20 m and climb back at 0.5 m/s (refused: "it
    # settles at 45.3 m/s, -16 m off the altitude, throttle 0.65")
    west = dataclasses.replace(at(45.0), origin=(10.0, 50.0))
    env = check_envelope(west, "pc7")
    assert env.flyable, env.reason
    assert not env.jsbsim_trimmed  # the case this is about
    assert env.max_climb_mps > 2.0


def test_fuel_a_route_needs_beyond_the_reserve_is_refused() -> None:
    env = dataclasses.replace(check_envelope(POWERLINE), endurance_s=1000.0, endurance_tank=1)
    assert env.fuel_shortfall(800.0) == ""
    why = env.fuel_shortfall(801.0)
    assert why.startswith("not enough fuel: its tank 1 runs dry after about 1000 s at 40 m/s")
    assert "the route takes about 801 s" in why


@pytest.mark.slow
def test_the_check_measures_how_long_the_fuel_lasts() -> None:
    # the c172x draws from both wing tanks: hours; the pc7's engine feeds from tank 0 alone,
    # half its fuel (82 kg of PT6A fuel at about 0.1 kg/s)
    assert check_envelope(POWERLINE).endurance_s > 5 * 3600
    pc7 = check_envelope(at(45.0), "pc7")
    assert pc7.endurance_tank == 0 and 600.0 < pc7.endurance_s < 1000.0


@pytest.mark.slow  # a second pc7 check (fly() checks afresh); the shortfall's words are above
def test_a_route_longer_than_the_fuel_is_refused_before_flight(tmp_path) -> None:
    m = POWERLINE.mission  # start to goal straight: 38 km, 850 s at 45 m/s (not planned: slow)
    route = [[*m.start, m.altitude_m], [*m.goal, m.altitude_m]]
    with pytest.raises(EnvelopeError, match="aircraft 'pc7': not enough fuel: its tank 0"):
        fly(at(45.0), route, tmp_path / "f.mcap", aircraft_model="pc7")
    assert not list(tmp_path.iterdir())  # nothing half-written


@pytest.mark.skipif(not envelope.CAN_FORK, reason="the turns fly beside only where it forks")
def test_the_turns_fly_beside_the_check_and_refuse_as_flown_in_it(monkeypatch) -> None:
    # the Camel holds 40 m/s level and has the thrust, and fails only the turns (it cannot turn):
    # forked, they are still flying as the check's envelope so far is given (it takes them to
    # pass), and their verdict, read after, is the one the check flies in one process
    beside = begin_envelope_check(at(40.0), "Camel", None, None)
    assert beside.envelope.flyable
    refused = beside.result()
    assert refused.reason.startswith("cannot turn: 15 s after the route's 30-degree turns")
    monkeypatch.setattr(envelope, "CAN_FORK", False)
    here = begin_envelope_check(at(40.0), "Camel", None, None)
    assert here.done() and not here.envelope.flyable
    assert here.result() == refused


def test_an_aircraft_the_turns_refuse_is_refused_in_flight_with_nothing_written(
    tmp_path,
) -> None:
    # fly() starts the flight while the turns are checked beside it; the log waits for them
    m = POWERLINE.mission
    route = [[*m.start, m.altitude_m], [m.start[0] + 3000.0, m.start[1], m.altitude_m]]
    progress: list[float] = []
    with pytest.raises(EnvelopeError, match="aircraft 'Camel': cannot turn: 15 s after"):
        fly(at(40.0), route, tmp_path / "f.mcap", aircraft_model="Camel", progress=progress.append)
    assert progress  # it had begun to fly
    assert not list(tmp_path.iterdir())  # and nothing was written


def _checked_in_a_pool_worker(model: str) -> tuple[bool, str]:
    env = begin_envelope_check(at(40.0), model, None, None).result()
    return env.flyable, env.reason


@pytest.mark.slow
def test_the_check_runs_in_a_daemonic_worker_that_may_not_fork(tmp_path) -> None:
    # a multiprocessing.Pool's workers are daemonic: multiprocessing forbids them children, and
    # the check flies the turns in the worker itself (it raised AssertionError)
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.apply(_checked_in_a_pool_worker, ("c172x",)) == (True, "")
        flyable, reason = pool.apply(_checked_in_a_pool_worker, ("Camel",))
    assert not flyable and reason.startswith("cannot turn: 15 s after")


@pytest.mark.skipif(not envelope.CAN_FORK, reason="the turns fly beside only where it forks")
def test_turns_whose_process_dies_are_a_refusal_that_says_so(monkeypatch) -> None:
    import os

    monkeypatch.setattr(envelope, "_flown_turns", lambda check: os._exit(1))
    env = begin_envelope_check(at(40.0), "c172x", None, None).result()
    assert not env.flyable
    assert env.reason == "the envelope check's turns could not be flown (their process died)"


def test_a_route_both_the_turns_and_the_fuel_refuse_is_refused_for_the_turns(tmp_path) -> None:
    # the Camel cannot turn, nor carry the fuel for 600 km: fly() says the turns, as the check
    # (and so a sweep's row) does, though the fuel is known first
    m = POWERLINE.mission
    far = [[*m.start, m.altitude_m], [m.start[0] + 300_000.0, m.start[1], m.altitude_m],
           [m.start[0] + 300_000.0, m.start[1] + 300_000.0, m.altitude_m]]  # fmt: skip
    with pytest.raises(EnvelopeError, match="aircraft 'Camel': cannot turn: 15 s after"):
        fly(at(40.0), far, tmp_path / "f.mcap", aircraft_model="Camel")
    assert not list(tmp_path.iterdir())


def in_wind(scenario, wind_mps: float):
    return dataclasses.replace(scenario, sim=dataclasses.replace(scenario.sim, wind_mps=wind_mps))


# every model the models table of bench/results/flight.txt shows flying powerline clean: the
# c172x in the quick subset, the others slow
FLIES_POWERLINE_CLEAN = [("c172x", 30.0), ("c172x", 40.0)] + [
    pytest.param(model, airspeed_mps, marks=SLOW)
    for model, airspeed_mps in [("c172p", 40.0), ("c172r", 40.0), ("c182", 40.0), ("pa28", 40.0),
                                ("J3Cub", 40.0), ("DHC6", 50.0), ("T37", 50.0),
                                ("t6texan2", 50.0)]
]  # fmt: skip


@pytest.mark.parametrize("model, airspeed_mps", FLIES_POWERLINE_CLEAN)
@pytest.mark.parametrize("wind_mps", [0.0, 10.0])
def test_what_flies_powerline_clean_passes_the_turns_in_its_wind(
    model: str, airspeed_mps: float, wind_mps: float
) -> None:
    env = check_envelope(in_wind(at(airspeed_mps), wind_mps), model)
    assert env.flyable, env.reason


@pytest.mark.slow
def test_the_check_flies_the_scenarios_own_turns() -> None:
    # the Short_S23 swings through 30-degree turns (refused above), not through 5-degree ones
    gentle = dataclasses.replace(POWERLINE.aircraft, max_turn_deg=5.0)
    env = check_envelope(dataclasses.replace(POWERLINE, aircraft=gentle), "Short_S23")
    assert env.flyable, env.reason


def test_a_stall_in_the_turns_is_said_to_be_in_the_turns() -> None:
    # the Submarine_Scout (an airship) holds 27 m/s level, and falls below 0.8 of its stall speed
    # in the turns
    env = check_envelope(at(27.0), "Submarine_Scout")
    assert env.reason.startswith("cannot hold 27 m/s in the route's turns: stalled"), env.reason


@pytest.mark.slow
def test_the_turns_are_flown_into_the_wind() -> None:
    # upwind they come quickest over the ground: the Short_S23 at 40 m/s in a 10 m/s wind is
    # refused (flown, it ran 230 m off powerline); the DHC6 at 45 m/s is not (it flies it
    # clean, 10 m; downwind the check stalled it)
    assert "cannot turn" in check_envelope(in_wind(at(40.0), 10.0), "Short_S23").reason
    assert check_envelope(in_wind(at(45.0), 10.0), "DHC6").flyable


@pytest.mark.parametrize(
    "from_deg", [0.0, *(pytest.param(d, marks=SLOW) for d in (90.0, 180.0, 270.0))]
)
def test_a_strong_wind_that_slows_the_turns_is_waited_for_not_refused(from_deg: float) -> None:
    # upwind a 25 m/s wind leaves the 40 m/s c172x 15 m/s over the ground: the turns take it
    # longer than the check's time at half the airspeed, and it was refused as "0 m off the last
    # leg, heading 31 deg off it" (still on the leg before); flown, it reaches the goal (below)
    strong = dataclasses.replace(
        POWERLINE, sim=dataclasses.replace(POWERLINE.sim, wind_mps=25.0, wind_from_deg=from_deg)
    )
    env = check_envelope(strong)
    assert env.flyable, env.reason


@pytest.mark.slow
def test_the_c172x_accepted_in_a_25_mps_wind_flies_powerline(tmp_path) -> None:
    from flightsim import FlightEnd

    result = plan(POWERLINE)
    out = fly(POWERLINE, result.waypoints_m, tmp_path / "f.mcap", wind=(25.0, 45.0))
    assert out.end is FlightEnd.GOAL_REACHED, out.reason


@pytest.mark.parametrize("wind_mps", [40.0, 45.0])
def test_a_wind_at_or_above_the_airspeed_is_refused_as_the_wind_not_the_aircraft(
    tmp_path, wind_mps: float
) -> None:
    m = POWERLINE.mission
    route = [[*m.start, m.altitude_m], [*m.goal, m.altitude_m]]
    with pytest.raises(FlightError, match=r"^wind: .* at or above the mission airspeed 40 m/s"):
        fly(POWERLINE, route, tmp_path / "f.mcap", wind=(wind_mps, 0.0))
    assert not list(tmp_path.iterdir())
