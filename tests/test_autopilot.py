"""The autopilot's laws as pure functions and small classes (no JSBSim here)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightsim.autopilot import Autopilot, AutopilotGains, NavState, Trim
from flightsim.control import PID, PIDGains, PitchController, RollController
from flightsim.errors import FlightError
from flightsim.guidance import (
    G_MPS2,
    L1Guidance,
    L1Params,
    WaypointSequencer,
    check_waypoints,
    fly_by_distance_m,
    l1_distance_m,
    turn_angle_rad,
)

coord = st.floats(-5000, 5000)
speed = st.floats(5.0, 80.0)
angle = st.floats(-math.pi, math.pi)


def l1_accel(x: float, y: float, vx: float, vy: float, a=(0.0, 0.0), b=(1000.0, 0.0)) -> float:
    g = L1Guidance(L1Params())
    g.update(x, y, vx, vy, a, b)
    return g.lateral_accel_mps2


def test_l1_distance_is_arduplanes() -> None:
    # ArduPilot: L1 = 1/pi * damping * period * V; 17 s, 0.75 at 30 m/s -> 121.7 m
    assert l1_distance_m(L1Params(), 30.0) == pytest.approx(0.75 * 17 * 30 / math.pi)


@given(along=st.floats(-200, 2000), cross=st.floats(0.5, 400), v=speed)
def test_l1_steers_back_towards_the_track(along: float, cross: float, v: float) -> None:
    # track along +x; right of track is -y. Flying parallel to the track, right of it: turn left
    assert l1_accel(along, -cross, v, 0.0) < 0
    assert l1_accel(along, cross, v, 0.0) > 0


@given(v=speed, psi=st.floats(0.01, 1.5))
def test_l1_on_the_track_turns_against_the_heading_error(v: float, psi: float) -> None:
    # on the track, nose to the right of it (velocity towards -y): turn left
    assert l1_accel(100.0, 0.0, v * math.cos(psi), -v * math.sin(psi)) < 0


@given(x=coord, y=coord, v=speed, psi=angle)
def test_l1_is_mirror_symmetric_and_bounded(x: float, y: float, v: float, psi: float) -> None:
    vx, vy = v * math.cos(psi), v * math.sin(psi)
    a = l1_accel(x, y, vx, vy)
    assert l1_accel(x, -y, vx, -vy) == pytest.approx(-a, abs=1e-9)
    k = 4 * 0.75**2
    assert abs(a) <= k * v * v / l1_distance_m(L1Params(), v) + 1e-9


def test_l1_crosstrack_sign_and_along_track() -> None:
    g = L1Guidance(L1Params())
    g.update(300.0, -20.0, 30.0, 0.0, (0.0, 0.0), (1000.0, 0.0))
    assert g.crosstrack_m == pytest.approx(20.0)
    assert g.along_track_m == pytest.approx(300.0)


def test_turn_angle_and_fly_by_distance() -> None:
    assert math.degrees(turn_angle_rad((0, 0), (1, 0), (2, 1))) == pytest.approx(45.0)
    assert math.degrees(turn_angle_rad((0, 0), (1, 0), (2, -1))) == pytest.approx(45.0)
    # R = V^2 / (g tan(phi)); tangent length R tan(dpsi / 2)
    r = 50.0**2 / (G_MPS2 * math.tan(math.radians(30)))
    got = fly_by_distance_m(math.radians(30), 50.0, math.radians(30))
    assert got == pytest.approx(r * math.tan(math.radians(15)))
    assert fly_by_distance_m(0.0, 50.0, math.radians(30)) == 0.0


def test_sequencer_switches_before_a_turn_and_finishes_after_the_goal() -> None:
    seq = WaypointSequencer([[0, 0], [1000, 0], [2000, 500]], math.radians(30), lead_s=0.0)
    assert not seq.update(500.0, 40.0) and seq.leg == 0
    switch = fly_by_distance_m(turn_angle_rad((0, 0), (1000, 0), (2000, 500)), 40.0,
                               math.radians(30))  # fmt: skip
    assert not seq.update(1000.0 - switch - 1.0, 40.0)
    assert seq.update(1000.0 - switch + 1.0, 40.0) and seq.leg == 1 and seq.target == 2
    last = math.hypot(1000, 500)
    assert not seq.update(last - 1.0, 40.0) and not seq.done
    assert seq.update(last + 0.1, 40.0) and seq.done


def test_sequencer_rejects_degenerate_routes() -> None:
    for bad in ([[0, 0]], [[0, 0], [0, 0]], [[0, 0], [math.nan, 1]], [0, 1, 2]):
        with pytest.raises(ValueError):
            WaypointSequencer(bad, 0.5, 1.0)
    # a route that only repeats a point between other points is still degenerate
    with pytest.raises(ValueError, match="same horizontal position"):
        check_waypoints([[0, 0], [5, 5], [5, 5], [9, 0]])
    # a climb on the spot is no leg a fixed-wing can fly either
    with pytest.raises(ValueError, match="same horizontal position"):
        check_waypoints([[0, 0, 100], [5, 5, 100], [5, 5, 300]])
    ok = check_waypoints([[0, 0], [5, 5]])
    assert ok.dtype == np.float64 and ok.shape == (2, 2)
    assert check_waypoints([[0, 0, 100], [5, 5, 300]]).shape == (2, 3)


def test_autopilot_says_which_waypoint_it_reached() -> None:
    route = [[0, 0, 150], [1000, 0, 150], [2000, 0, 150]]
    ap = Autopilot(AutopilotGains.for_aircraft("c172x"), route, 40, 30, Trim())

    def at(x_m: float) -> tuple[int | None, int, bool]:
        ap.update(NavState(x_m, 0.0, 40.0, 0.0, 150.0, 0.0, 40.0, 0.0, 0.0, 0.0, 0.0), 0.1)
        return ap.reached_waypoint, ap.leg, ap.route_done

    # a straight route has no turn to anticipate: each waypoint is reached where it is passed
    assert at(500.0) == (None, 0, False)
    assert at(1000.5) == (1, 1, False)
    assert at(1500.0) == (None, 1, False)
    assert at(2000.5) == (2, 1, True)


def test_autopilot_demands_the_route_altitude_linear_along_each_leg() -> None:
    route = [[0, 0, 100], [1000, 0, 300], [2000, 0, 200]]
    ap = Autopilot(AutopilotGains.for_aircraft("c172x"), route, 40, 30, Trim())

    def demand_at(x_m: float) -> float:
        ap.update(NavState(x_m, 0.0, 40.0, 0.0, 150.0, 0.0, 40.0, 0.0, 0.0, 0.0, 0.0), 0.1)
        return ap.altitude_dem_m

    assert demand_at(-50.0) == pytest.approx(100.0)  # before the start: the start's altitude
    assert demand_at(250.0) == pytest.approx(150.0)
    assert demand_at(750.0) == pytest.approx(250.0)
    assert demand_at(1500.0) == pytest.approx(250.0)  # second leg, half way down to 200
    assert demand_at(1999.0) == pytest.approx(200.1)


def test_autopilot_refuses_a_route_without_altitudes() -> None:
    with pytest.raises(FlightError, match="n x 3"):
        Autopilot(AutopilotGains.for_aircraft("c172x"), [[0, 0], [1000, 0]], 40, 30, Trim())


@given(errors=st.lists(st.floats(-10, 10), min_size=1, max_size=200))
def test_pid_output_and_integrator_stay_in_bounds(errors: list[float]) -> None:
    pid = PID(PIDGains(kp=0.5, ki=2.0, kd=0.1, i_limit=0.3), -1.0, 1.0, bias=0.2)
    for e in errors:
        out = pid.update(e, 0.0, 0.05)
        assert -1.0 <= out <= 1.0
        assert abs(pid._integral) <= 0.3 + 1e-12


def test_pid_integrates_out_a_constant_error() -> None:
    pid = PID(PIDGains(kp=0.0, ki=1.0, i_limit=10.0), -5.0, 5.0)
    for _ in range(100):
        pid.update(0.5, 0.0, 0.1)
    assert pid.output == pytest.approx(5.0)  # 0.5 * 10 s = 5, at the limit


def test_attitude_loops_push_the_right_way() -> None:
    roll = RollController(PIDGains(kp=1.0, kd=0.1))
    roll.update(math.radians(20), 0.0, 0.0, 0.05)
    assert roll.aileron > 0  # bank right wanted: right aileron
    pitch = PitchController(PIDGains(kp=2.0, kd=0.3))
    pitch.update(math.radians(5), 0.0, 0.0, 0.05)
    assert pitch.elevator < 0  # nose up wanted: JSBSim's elevator is positive nose-down


def test_every_gains_file_loads_and_unknown_aircraft_get_the_default() -> None:
    data = Path(__file__).parents[1] / "flightsim" / "data"
    names = sorted(p.stem for p in data.glob("*.toml"))
    assert {"c172x", "J3Cub", "default"} <= set(names)
    for name in names:
        gains = AutopilotGains.for_aircraft(name)
        assert gains.guidance_hz > 0
    assert AutopilotGains.for_aircraft("some-other-jet") == AutopilotGains.for_aircraft("default")


def test_bad_gains_are_rejected() -> None:
    raw = {
        "guidance_hz": 20, "stall_speed_mps": 20, "stall_margin": 0.8, "alpha_stall_deg": 18,
        "turn_lead_s": 1, "l1": {"period_s": 17, "damping": 0.75},
        "roll": {"kp": 1}, "pitch": {"kp": 1},
        "energy": {"h_to_climb_per_s": 0.2, "max_climb_mps": 3, "climb_to_throttle": 0,
                   "bank_to_pitch": 0, "pitch_min_deg": -10, "pitch_max_deg": 10,
                   "climb": {"kp": 0.1}, "speed": {"kp": 0.1}},
    }  # fmt: skip
    assert AutopilotGains.from_dict(raw).roll.kp == 1
    with pytest.raises(ValueError, match="unknown"):
        AutopilotGains.from_dict({**raw, "roll": {"kp": 1, "kq": 2}})
    with pytest.raises(ValueError):
        AutopilotGains.from_dict({**raw, "pitch": {"kp": -1}})
    assert np.isfinite(raw["guidance_hz"])
