"""Run a search kernel so that Ctrl-C, SIGTERM and SIGHUP stop it within milliseconds.

Python runs signal handlers in the main thread, between bytecodes; a numba kernel holds the
main thread for as long as it searches (minutes on a large infeasible lattice), so a signal
waited until the kernel returned. Here the kernel runs in a worker thread with the GIL
released (``nogil=True``) while the main thread waits in ``Thread.join``, which a signal
interrupts. The handler's exception (KeyboardInterrupt, or what fitl's SIGTERM/SIGHUP handler
raises) then sets ``stop[0]``, a flag the kernel reads once an expansion, waits for the kernel
to return, and propagates. The kernel's result is never boxed in the main thread, so the
boxing that a signal broke (see _search_common) cannot happen there either.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from typing import Any

import numpy as np


def run_stoppable(kernel: Callable[..., Any], *args: Any) -> Any:
    """``kernel(*args, stop)``, stopped (``stop[0] = 1``) when the waiting thread is
    interrupted; the interrupt is re-raised once the kernel has returned.

    ``kernel`` must be compiled with ``nogil=True`` and return promptly once ``stop[0]`` is
    set (its result is then discarded).
    """
    stop = np.zeros(1, np.uint8)
    result: list[Any] = []
    failure: list[BaseException] = []

    def work() -> None:
        try:
            result.append(kernel(*args, stop))
        except BaseException as e:  # handed to the caller's thread
            failure.append(e)

    worker = threading.Thread(target=work, name="planner-search", daemon=True)
    worker.start()
    try:
        worker.join()
    except BaseException:
        stop[0] = 1
        _join_through_interrupts(worker)
        raise
    if failure:
        raise failure[0]
    return result[0]


def _join_through_interrupts(worker: threading.Thread) -> None:
    """Wait for a stopped kernel; a second signal meanwhile changes nothing (the first one is
    already on its way out, and the kernel returns within one expansion)."""
    while worker.is_alive():
        with contextlib.suppress(BaseException):  # the first interrupt is the one re-raised
            worker.join()
