"""The JSBSim wrapper: loading aircraft, the trimmed start, wind, quietness."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import jsbsim
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flightsim import FlightError
from flightsim.sim import (
    Environment,
    InitialState,
    Prop,
    Simulator,
    crab_air_velocity_mps,
    wind_ned_mps,
)
from scenarios.model import Turbulence

START = InitialState(lat_deg=50.0, lon_deg=10.0, alt_m=150.0, airspeed_mps=40.0, heading_deg=60.0)


def ground_track_deg(sim: Simulator) -> float:
    s = sim.state()
    return math.degrees(math.atan2(s.v_east_mps, s.v_north_mps)) % 360.0


@pytest.mark.parametrize(("model", "speed"), [("c172x", 45.0), ("J3Cub", 25.0)])
def test_starts_trimmed_in_the_air_where_asked(model: str, speed: float) -> None:
    sim = Simulator(model, 120.0)
    start = InitialState(50.0, 10.0, 150.0, speed, 60.0)
    sim.start(start, Environment())
    assert sim.trimmed
    s = sim.state()
    assert math.degrees(s.lat_rad) == pytest.approx(50.0, abs=1e-9)
    assert math.degrees(s.lon_rad) == pytest.approx(10.0, abs=1e-9)
    assert s.alt_m == pytest.approx(150.0, abs=0.01)
    assert s.airspeed_mps == pytest.approx(speed, abs=0.01)
    assert ground_track_deg(sim) == pytest.approx(60.0, abs=0.1)
    assert not s.on_ground
    sim.run(600)  # 5 s with the trimmed controls held: a steady state, engine delivering
    s = sim.state()
    assert s.t_s == pytest.approx(5.0)
    assert s.alt_m == pytest.approx(150.0, abs=3.0)
    assert s.airspeed_mps == pytest.approx(speed, abs=1.0)
    assert abs(math.degrees(s.roll_rad)) < 3.0
    assert sim["propulsion/engine[0]/set-running"] == 1.0


@pytest.mark.parametrize("from_deg", [0.0, 135.0, 330.0])
def test_crosswind_start_crabs_into_the_wind(from_deg: float) -> None:
    sim = Simulator("c172x", 120.0)
    sim.start(START, Environment(wind_mps=10.0, wind_from_deg=from_deg))
    s = sim.state()
    assert s.airspeed_mps == pytest.approx(40.0, abs=0.05)
    assert ground_track_deg(sim) == pytest.approx(60.0, abs=0.2)
    wn, we = wind_ned_mps(10.0, from_deg)
    assert sim[Prop.WIND_N_FPS] * 0.3048 == pytest.approx(wn, abs=1e-6)
    assert sim[Prop.WIND_E_FPS] * 0.3048 == pytest.approx(we, abs=1e-6)


def test_wind_from_the_west_blows_east() -> None:
    n, e = wind_ned_mps(10.0, 270.0)
    assert n == pytest.approx(0.0, abs=1e-9) and e == pytest.approx(10.0)
    n, e = wind_ned_mps(4.0, 0.0)
    assert n == pytest.approx(-4.0) and e == pytest.approx(0.0, abs=1e-9)


@given(
    v=st.floats(10, 80),
    track=st.floats(0, 360),
    w=st.floats(0, 9.9),
    frm=st.floats(0, 360),
)
def test_crab_velocity_solves_the_wind_triangle(v: float, track: float, w: float, frm: float):
    wn, we = wind_ned_mps(w, frm)
    an, ae = crab_air_velocity_mps(v, track, wn, we)
    assert math.hypot(an, ae) == pytest.approx(v)
    gn, ge = an + wn, ae + we
    tn, te = math.cos(math.radians(track)), math.sin(math.radians(track))
    assert -gn * te + ge * tn == pytest.approx(0.0, abs=1e-6)  # no ground speed across track
    assert gn * tn + ge * te > 0


def test_turbulence_is_set_up_from_the_severity() -> None:
    sim = Simulator("c172x", 120.0)
    sim.start(START, Environment(turbulence=Turbulence.MODERATE, seed=3))
    assert sim[Prop.TURB_TYPE] == 3
    assert sim[Prop.TURB_SEVERITY] == 4
    assert sim[Prop.TURB_W20_FPS] == 50.0
    before = sim.state()
    sim.run(240)
    assert sim.state().p_radps != before.p_radps


def test_an_impossible_trim_falls_back_and_does_not_raise() -> None:
    sim = Simulator("c172x", 120.0)
    sim.start(InitialState(50.0, 10.0, 150.0, 8.0, 0.0), Environment())
    assert not sim.trimmed
    assert sim.state().airspeed_mps == pytest.approx(8.0, abs=0.01)


def test_unknown_aircraft_is_a_flight_error() -> None:
    with pytest.raises(FlightError, match="no-such-plane"):
        Simulator("no-such-plane", 120.0)
    with pytest.raises(FlightError, match="rate_hz"):
        Simulator("c172x", 0.0)


def test_aircraft_from_an_aircraft_dir(tmp_path: Path) -> None:
    shipped = Path(jsbsim.get_default_root_dir()) / "aircraft" / "c172x"
    own = tmp_path / "bird"
    shutil.copytree(shipped, own)
    (own / "c172x.xml").rename(own / "bird.xml")
    sim = Simulator("bird", 120.0, aircraft_dir=tmp_path)
    sim.start(START, Environment())
    assert sim.trimmed
    with pytest.raises(FlightError):
        Simulator("bird", 120.0)  # not shipped with jsbsim


def test_quiet_and_writes_no_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    sim = Simulator("c172x", 120.0)
    sim.start(InitialState(50.0, 10.0, 150.0, 8.0, 0.0), Environment())  # a failing trim too
    sim.run(120)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert list(tmp_path.iterdir()) == []
