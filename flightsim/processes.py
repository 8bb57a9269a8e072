"""Signals held over the few steps that must not be cut in two, and a forked child's stdio.

Ctrl-C, SIGTERM and SIGHUP become Python exceptions between any two bytecodes. Two places must
not be interrupted that way: a message half-written into a pipe (the reader then decodes
garbage), and the moment between a fork and the child setting its own dispositions (the child
would run the parent's handlers and print a traceback). :func:`held_signals` blocks them at the
OS level; one that arrives meanwhile is delivered, once, when the block ends.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM, signal.SIGHUP})


@contextmanager
def held_signals() -> Iterator[None]:
    """Block STOP_SIGNALS in this thread for the ``with`` body (a forked child inherits the
    block: it calls :func:`release_signals` once its own handlers are set).

    The block is this thread's only: a signal sent to the process goes to another of its
    threads that takes it (pytest-xdist's, a library's), and Python would run its handler here
    at once, or its default action end the process. So in the main thread the stop signals'
    handlers are also swapped for one that notes the signal, and what it noted is raised again,
    once each, after the block (with the handlers back, as the OS would have delivered it)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    noted: list[int] = []

    def note(signum: int, frame: FrameType | None) -> None:
        noted.append(signum)

    handlers: dict[int, Callable[[int, FrameType | None], Any] | int | None] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in STOP_SIGNALS:
            handler = signal.getsignal(signum)
            if handler is not signal.SIG_IGN and handler is not None:  # None: not set by Python
                handlers[signum] = signal.signal(signum, note)
    try:
        yield
    finally:
        for signum, handler in handlers.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]  (None is never stored)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        for signum in dict.fromkeys(noted):  # in the order they came, each once
            signal.raise_signal(signum)


def release_signals() -> None:
    """In a child forked under :func:`held_signals`: take the stop signals again."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def detach_stdio() -> None:
    """In a forked child: point fds 0, 1, 2 at /dev/null, so that the child never holds the
    caller's pipes (a caller reading our output sees EOF when the flight process ends, whatever
    the child still does)."""
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    os.close(devnull)
