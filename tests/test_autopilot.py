"""The autopilot's laws as pure functions and small classes (no JSBSim here)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightsim.autopilot import (
    REFERENCE_GAINS,
    AircraftFigures,
    Autopilot,
    AutopilotGains,
    NavState,
    Trim,
)
from flightsim.control import (
    PID,
    PIDGains,
    PitchController,
    RollController,
    TotalEnergyController,
    YawDamper,
)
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
from flightsim.navframe import LocalLinearization
from flightsim.sim import AircraftState, Airframe

# the c172x's figures at 45 m/s and 150 m (as JSBSim gives them), the reference aircraft
C172X = AircraftFigures(
    Airframe(weight_n=11031.6, wing_area_m2=16.165, span_m=10.973, chord_m=1.4935,
             ixx_kgm2=2841.4, iyy_kgm2=2040.5, izz_kgm2=4271.4, engines=1, rho_kgm3=1.2075),
    airspeed_mps=45.0, thrust_max_n=2240.0, thrust_idle_n=15.0, thrust_level_n=990.0,
)  # fmt: skip
C172X_GAINS = AutopilotGains.for_aircraft(C172X, stall_speed_mps=27.5)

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
    ap = Autopilot(C172X_GAINS, route, 40, 30, Trim())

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
    ap = Autopilot(C172X_GAINS, route, 40, 30, Trim())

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
        Autopilot(C172X_GAINS, [[0, 0], [1000, 0]], 40, 30, Trim())


@given(errors=st.lists(st.floats(-10, 10), min_size=1, max_size=200))
def test_pid_output_and_integrator_stay_in_bounds(errors: list[float]) -> None:
    pid = PID(PIDGains(kp=0.5, ki=2.0, kd=0.1, i_limit=0.3), -1.0, 1.0, bias=0.2)
    for e in errors:
        out = pid.update(e, 0.0, 0.05)
        assert -1.0 <= out <= 1.0
        assert abs(pid.integral) <= 0.3 + 1e-12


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


def test_the_reference_aircraft_gets_the_reference_gains() -> None:
    raw = tomllib.loads(REFERENCE_GAINS.read_text(encoding="utf-8"))
    # the c172x at the reference airspeed: scale 1 on every axis, to rounding of its figures
    assert C172X_GAINS.roll.kp == pytest.approx(raw["roll"]["kp"], rel=1e-3)
    assert C172X_GAINS.pitch.kd == pytest.approx(raw["pitch"]["kd"], rel=1e-3)
    assert C172X_GAINS.yaw_rate_gain_s == pytest.approx(raw["yaw"]["yaw_rate_gain_s"], rel=1e-3)
    # climb and sink from the excess thrust: 0.6 * V * (T - D) / W
    assert C172X_GAINS.tecs.max_climb_mps == pytest.approx(0.6 * 45 * (2240 - 990) / 11031.6)
    assert C172X_GAINS.tecs.max_sink_mps == pytest.approx(0.6 * 45 * (990 - 15) / 11031.6)
    assert C172X_GAINS.tecs.throttle_per_gamma == pytest.approx(11031.6 / (2240 - 15))


@given(q_ratio=st.floats(0.3, 3.0), inertia_ratio=st.floats(0.3, 3.0))
def test_gains_scale_with_inertia_over_dynamic_pressure(q_ratio: float, inertia_ratio: float):
    airframe = dataclasses.replace(C172X.airframe, ixx_kgm2=C172X.airframe.ixx_kgm2 * inertia_ratio,
                                   iyy_kgm2=C172X.airframe.iyy_kgm2 * inertia_ratio)  # fmt: skip
    other = dataclasses.replace(C172X, airframe=airframe, airspeed_mps=45.0 * math.sqrt(q_ratio))
    gains = AutopilotGains.for_aircraft(other, stall_speed_mps=27.5)
    k = min(max(inertia_ratio / q_ratio, 0.2), 5.0)
    assert gains.roll.kp == pytest.approx(C172X_GAINS.roll.kp * k, rel=1e-3)
    assert gains.pitch.kp == pytest.approx(C172X_GAINS.pitch.kp * k, rel=1e-3)
    assert gains.yaw_rate_gain_s == pytest.approx(C172X_GAINS.yaw_rate_gain_s / q_ratio, rel=1e-3)


def test_bad_gains_are_rejected(tmp_path: Path) -> None:
    raw = tomllib.loads(REFERENCE_GAINS.read_text(encoding="utf-8"))
    assert AutopilotGains.scaled(raw, C172X, 27.5).roll.kp == pytest.approx(
        raw["roll"]["kp"], rel=1e-3
    )
    with pytest.raises(ValueError, match="unknown"):
        AutopilotGains.scaled({**raw, "roll": {"kp": 1, "kq": 2}}, C172X, 27.5)
    with pytest.raises(ValueError):
        AutopilotGains.scaled({**raw, "pitch": {"kp": -1}}, C172X, 27.5)
    bad = tmp_path / "gains.toml"
    bad.write_text("guidance_hz = ", encoding="utf-8")
    with pytest.raises(FlightError, match=r"gains\.toml: bad autopilot gains"):
        AutopilotGains.for_aircraft(C172X, 27.5, reference=bad)


def _tecs(**limits: float) -> TotalEnergyController:
    gains = dataclasses.replace(C172X_GAINS.tecs, **limits)
    return TotalEnergyController(gains, pitch_trim_rad=0.04, throttle_trim=0.6)


def test_tecs_a_climb_comes_with_its_thrust_and_pitch_at_once() -> None:
    tecs = _tecs()
    tecs.update(250.0, 0.0, 150.0, 0.0, 40.0, 40.0, 0.0, 0.1)  # 100 m low, on speed
    assert tecs.climb_dem_mps == pytest.approx(C172X_GAINS.tecs.max_climb_mps)  # limited
    # throttle up by at least the energy rate of that climb; nose up
    gamma = tecs.climb_dem_mps / 40.0
    assert tecs.throttle >= 0.6 + C172X_GAINS.tecs.throttle_per_gamma * gamma - 1e-9
    assert tecs.pitch_dem_rad > 0.04


def test_tecs_slow_on_altitude_trades_throttle_not_height() -> None:
    tecs = _tecs()
    tecs.update(150.0, 0.0, 150.0, 0.0, 40.0, 36.0, 0.0, 0.1)  # 4 m/s slow at the altitude
    assert tecs.throttle > 0.6  # energy is short: throttle
    assert tecs.pitch_dem_rad < 0.04  # balance: some height for speed, nose down


def test_tecs_descent_at_idle_holds_speed_with_pitch() -> None:
    tecs = _tecs()
    for _ in range(50):  # well above, fast: the throttle saturates at idle
        tecs.update(100.0, 0.0, 400.0, -1.0, 40.0, 44.0, 0.0, 0.1)
    assert tecs.throttle == 0.0
    assert tecs.climb_dem_mps == pytest.approx(-C172X_GAINS.tecs.max_sink_mps)
    # with the throttle at idle pitch holds airspeed alone: too fast means nose up
    assert tecs.pitch_dem_rad > 0.04 - 1e-9


@given(
    alt_err=st.floats(-500, 500), v_err=st.floats(-15, 15), climb=st.floats(-10, 10),
    roll=st.floats(-1.0, 1.0),
)  # fmt: skip
def test_tecs_outputs_stay_in_their_limits(alt_err: float, v_err: float, climb: float, roll):
    tecs = _tecs()
    g = C172X_GAINS.tecs
    for _ in range(20):
        tecs.update(150.0 + alt_err, 0.0, 150.0, climb, 40.0 + v_err, 40.0, roll, 0.1)
        assert 0.0 <= tecs.throttle <= 1.0
        assert math.radians(g.pitch_min_deg) <= tecs.pitch_dem_rad <= math.radians(g.pitch_max_deg)
        assert -g.max_sink_mps <= tecs.climb_dem_mps <= g.max_climb_mps


def test_yaw_damper_coordinates_the_turn() -> None:
    yaw = YawDamper(k_r_s=1.0, k_beta=1.0)
    # banked right 30 deg at 40 m/s: a coordinated turn yaws at g tan(30)/40 rad/s to the right
    r_turn = G_MPS2 * math.tan(math.radians(30)) / 40.0
    yaw.update(r_turn, 0.0, math.radians(30), 40.0)
    assert yaw.rudder == pytest.approx(0.0)
    yaw.update(0.0, 0.0, math.radians(30), 40.0)  # not yawing with the bank: right rudder
    assert yaw.rudder < 0  # (JSBSim's positive rudder yaws left)
    yaw.update(0.0, 0.05, 0.0, 40.0)  # sideslip from the right: yaw right into it
    assert yaw.rudder < 0


def test_guidance_computes_in_python_floats_and_update_returns_the_commands() -> None:
    """A numpy scalar among guidance's inputs (the local frame's Jacobian once was four)
    makes every operation downstream of it numpy's, ten times a float's: the frame hands the
    autopilot floats, and the autopilot's commands are floats, the same as its getters'."""
    frame = LocalLinearization((10.0, 50.0))
    state = AircraftState(0.0, math.radians(50.001), math.radians(10.002), 150.0, 150.0,
                          40.0, 30.0, 25.0, -0.5, 0.05, 0.02, 0.7, 0.0, 0.0, 0.0, 0.03, 0.0,
                          False)  # fmt: skip
    nav = frame.nav_state(state)
    assert [type(v) for v in nav] == [float] * len(NavState._fields)
    assert nav.climb_mps == 0.5 and nav.x_m > 0 and nav.y_m > 0  # east and north of the origin
    ap = Autopilot(C172X_GAINS, [[0, 0, 150], [1000, 0, 150], [2000, 500, 150]], 40, 30, Trim())
    trimmed = ap.commands
    commands = ap.update(nav, 0.1)
    assert [type(v) for v in commands] == [float] * 4
    assert commands == ap.commands == (ap.aileron, ap.elevator, ap.rudder, ap.throttle)
    assert commands != trimmed  # 18 m left of the first leg, climbing: the update acted
