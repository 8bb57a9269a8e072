"""flightsim.processes: a stop signal held over a step is delivered once the step is done."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from flightsim.processes import held_signals


def test_a_ctrl_c_inside_the_held_step_comes_after_it() -> None:
    done = []
    with pytest.raises(KeyboardInterrupt):
        with held_signals():
            # to the main thread itself: sent to the process, the OS may hand it to another
            # thread of pytest's, and it then lands some time later, past this test
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
            done.append("the whole message")  # not cut: the signal waits
        done.append("after")  # the interrupt lands as the block ends
    assert done == ["the whole message"]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())  # released


def test_a_ctrl_c_is_held_while_another_thread_could_take_it() -> None:
    # the block is the main thread's: the OS gives a signal sent to the process to a thread
    # that takes it (here a waiting one, as pytest-xdist's), and Python then raised it at once
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    done = []
    try:
        with pytest.raises(KeyboardInterrupt):
            with held_signals():
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(20):  # 0.2 s for the other thread to take it
                    time.sleep(0.01)
                done.append("the whole message")
            done.append("after")
    finally:
        stop.set()
        other.join()
    assert done == ["the whole message"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # its handler back


def _session_and_rows(path):
    """An unopened LogSession of a straight flight to ``path``, and 50 log samples (10 Hz)."""
    import tomllib

    import numpy as np

    from flightsim.logsession import LogSession
    from scenarios import parse_scenario
    from tests.conftest import FLYABLE_TOML

    scenario = parse_scenario(tomllib.loads(FLYABLE_TOML))
    waypoints = np.array([[*scenario.mission.start, 300.0], [*scenario.mission.goal, 300.0]])
    lat, lon = np.radians(scenario.origin[1]), np.radians(scenario.origin[0])
    rows = [(0.1 * k, lat, lon, 300.0, 30.0, 30.0, 0.0, 0.0, 0.0, 0.5, 0.0) for k in range(50)]
    return LogSession(path, scenario, waypoints), rows


@pytest.mark.parametrize("in_child", [True, False])
def test_a_batch_is_logged_once_when_a_ctrl_c_lands_as_it_is_handed_over(
    in_child: bool, tmp_path
) -> None:
    # the flight's error path logs what it still holds: a batch the log already took must not
    # be in it (sent twice, the child saw time run backwards and closed the log on a ValueError)
    import numpy as np

    from flightsim.logsession import ChildLog, LogSession
    from logs import EventLevel, read_log

    session, rows = _session_and_rows(tmp_path / "f.mcap")
    log: ChildLog | LogSession
    if in_child:
        log = ChildLog(session)
    else:
        log = session
        session.open()
    samples, events = list(rows[:30]), [(1.0, EventLevel.INFO, "waypoint 1 reached")]
    # the signal comes while the batch is handed over
    with pytest.raises(KeyboardInterrupt), held_signals():
        os.kill(os.getpid(), signal.SIGINT)
        log.write(samples, events)
    assert samples == [] and events == []  # taken: the error path has nothing to resend
    samples.extend(rows[30:])
    log.write(samples, events)  # what the flight still held
    log.abort(KeyboardInterrupt())
    flight = read_log(tmp_path / "f.mcap")
    t = flight.frames["/aircraft/state"]["t_s"].to_numpy()
    assert np.allclose(t, [row[0] for row in rows])
    assert list(flight.events.message).count("waypoint 1 reached") == 1
    assert "log closed early by KeyboardInterrupt" in flight.events.message.iloc[-1]


def test_the_log_is_whole_when_the_child_says_so_and_the_child_then_ends_by_itself(
    tmp_path,
) -> None:
    # finish() returns on the child's answer, before the child has exited: the file must be
    # complete by then, and the child must still end without being told to
    from flightsim.logsession import ChildLog
    from logs import EventLevel, read_log

    session, rows = _session_and_rows(tmp_path / "f.mcap")
    log = ChildLog(session)
    log.write(rows, [])
    log.finish(5.0, EventLevel.INFO, "goal_reached: test")
    flight = read_log(tmp_path / "f.mcap")  # at once: no wait for the child
    assert len(flight.frames["/aircraft/state"]) == 50
    assert flight.events.message.iloc[-1].startswith("end of flight: goal_reached")
    assert not list(tmp_path.glob("*.tmp"))
    log._proc.join(timeout=30)
    assert log._proc.exitcode == 0
