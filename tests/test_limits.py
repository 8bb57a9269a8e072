"""The loss-of-control test of one state (flightsim.limits), without JSBSim."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from flightsim.limits import ControlLimits, loss_of_control
from flightsim.sim import AircraftState

LIMITS = ControlLimits(min_airspeed_mps=20.0, max_roll_deg=45.0, max_pitch_deg=30.0,
                       alpha_stall_deg=18.0)  # fmt: skip
LEVEL = AircraftState(10.0, 0.8, 0.1, 150.0, 150.0, 40.0, 30.0, 25.0, 0.1, 0.05, 0.02, 1.0,
                      0.0, 0.0, 0.0, 0.03, 0.0, False)  # fmt: skip


def test_a_level_state_is_in_control() -> None:
    assert loss_of_control(LEVEL, 10.0, LIMITS, None) == (None, None)


@given(
    field=st.integers(min_value=0, max_value=len(AircraftState._fields) - 2),  # not on_ground
    bad=st.sampled_from([math.nan, math.inf, -math.inf]),
)
def test_any_non_finite_field_is_divergence(field: int, bad: float) -> None:
    values = list(LEVEL)
    values[field] = bad
    why, _ = loss_of_control(AircraftState(*values), 10.0, LIMITS, None)
    assert why == "the simulation diverged (non-finite state)"


@given(st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=17, max_size=17))
def test_finite_states_are_never_divergence(values: list[float]) -> None:
    why, _ = loss_of_control(AircraftState(*values, False), 10.0, LIMITS, None)
    assert why is None or "diverged" not in why
