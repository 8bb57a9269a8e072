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
            os.kill(os.getpid(), signal.SIGINT)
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
