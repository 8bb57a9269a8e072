"""flightsim.processes: a stop signal held over a step is delivered once the step is done."""

from __future__ import annotations

import os
import signal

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
