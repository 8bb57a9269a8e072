"""The writer's /aircraft/state: what the caller gives is what is logged, in call order."""

from __future__ import annotations

import math

from mcap.reader import make_reader

from logs import FlightLogWriter, read_log
from scenarios import load_scenario, resolve_scenario


def test_state_separation_is_the_callers_and_written_at_once(tmp_path) -> None:
    scenario = load_scenario(resolve_scenario(None))
    x, y = scenario.mission.start
    path = tmp_path / "w.mcap"
    with FlightLogWriter(path) as log:
        log.write_scenario(scenario.to_dict())
        log.write_state(0.0, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0, separation_m=123.25)
        log.write_link(0.0, None, None, None, None, 0.0, 0.0, 0.0)
        log.write_state(0.1, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0)  # none given
        log.write_state(0.2, x, y, 150, 30, 30, 0, 0, 90, 0.5, 1, 0.0, separation_m=math.nan)
    state = read_log(path).state
    assert state["separation_m"].iloc[0] == 123.25  # as given: the writer computes nothing
    assert state["separation_m"].iloc[1:].isna().all()  # omitted or NaN: null
    with open(path, "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages(log_time_order=False)]
    # no state is held back for later: the file has the messages in the order written
    assert topics == [
        "/scenario",
        "/aircraft/state",
        "/link",
        "/aircraft/state",
        "/aircraft/state",
    ]
