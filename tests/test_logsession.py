"""The flight's writing side (flightsim.logsession): the log does not depend on the batches."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flightsim.logsession import Event, LogSession
from logs import EventLevel, read_log
from logs.synthetic import synthetic_flight
from scenarios import Scenario, parse_scenario
from tests.test_flight import SCENARIO

DURATION_S = 300.0  # on the unit scenario: coverage lost and regained, overflow start and end


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "flight-unit", None)


def _flight(scenario: Scenario) -> tuple[np.ndarray, list[tuple[float, ...]], list[Event]]:
    """The route, sample_row's rows of a synthetic flight, and the loop's events among them."""
    flight = synthetic_flight(scenario, duration_s=DURATION_S)
    n = len(flight)
    speed = np.full(n, scenario.mission.airspeed_mps)
    rows = np.column_stack([
        flight.t_s, np.radians(flight.lat_deg), np.radians(flight.lon_deg), flight.alt_m,
        speed, speed, np.zeros(n), np.zeros(n), np.radians(flight.heading_deg),
        np.full(n, 0.6), np.zeros(n),
    ]).tolist()  # fmt: skip
    # at a sample's time, between two, two at once
    events = [(t_s, EventLevel.INFO, f"at {t_s} s") for t_s in (0.0, 12.3, 12.35, 77.0, 77.0)]
    return flight.route_m + np.array([0.0, 3.0]), [tuple(r) for r in rows], events


def _write(path, scenario: Scenario, cuts: list[int]) -> tuple[float, float, float]:
    """Log the synthetic flight to ``path`` in batches that end before sample ``cuts[i]``."""
    route, rows, events = _flight(scenario)
    session = LogSession(path, scenario, route)
    session.open()
    for a, b in itertools.pairwise([0, *sorted(cuts), len(rows)]):
        t_end = rows[b][0] if b < len(rows) else np.inf  # the loop's events up to then
        session.write(rows[a:b], [e for e in events if rows[a][0] <= e[0] < t_end or
                                  (a == 0 and e[0] < rows[0][0])])  # fmt: skip
    return session.finish(rows[-1][0], EventLevel.INFO, "goal_reached: test")


N_SAMPLES = int(DURATION_S * 10) + 1


@pytest.fixture(scope="module")
def sample_by_sample(scenario: Scenario, tmp_path_factory: pytest.TempPathFactory):
    """The log written two samples at a time (the link budget of one point alone is scalar
    math, whose last bits differ from numpy's: a batch of one is not compared)."""
    path = tmp_path_factory.mktemp("log") / "pairs.mcap"
    return path, _write(path, scenario, list(range(2, N_SAMPLES - 1, 2)))


def test_the_radio_events_fire(sample_by_sample) -> None:
    path, (distance_m, peak_mb, dropped_mb) = sample_by_sample
    messages = [m.split(":")[0] for m in read_log(path).events.message]
    for what in ("coverage lost", "coverage regained", "buffer overflow start",
                 "buffer overflow end"):  # fmt: skip
        assert what in messages
    assert dropped_mb > 0 and peak_mb == 6.0 and distance_m > 10_000


@pytest.mark.slow
@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(cuts=st.lists(st.integers(min_value=2, max_value=N_SAMPLES - 2), max_size=12, unique=True))
def test_the_log_is_the_same_file_however_the_samples_are_batched(
    scenario: Scenario, sample_by_sample, tmp_path, cuts: list[int]
) -> None:
    # a batch is written as a sample-by-sample loop would write it: buffer, track length,
    # radio events and the loop's events in the same places, the same floats, the same chunks
    path, totals = sample_by_sample
    cuts = [c for c in cuts if all(abs(c - other) >= 2 for other in cuts if other != c)]
    batched = tmp_path / "batched.mcap"
    assert _write(batched, scenario, cuts) == totals
    assert batched.read_bytes() == path.read_bytes()
