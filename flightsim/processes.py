"""Signals held over the few steps that must not be cut in two.

Ctrl-C, SIGTERM and SIGHUP become Python exceptions between any two bytecodes. Two places must
not be interrupted that way: a message half-written into a pipe (the reader then decodes
garbage), and the moment between a fork and the child setting its own dispositions (the child
would run the parent's handlers and print a traceback). :func:`held_signals` blocks them at the
OS level; one that arrives meanwhile is delivered, once, when the block ends.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

STOP_SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM, signal.SIGHUP})


@contextmanager
def held_signals() -> Iterator[None]:
    """Block STOP_SIGNALS in this thread for the ``with`` body (a forked child inherits the
    block: it calls :func:`release_signals` once its own handlers are set)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def release_signals() -> None:
    """In a child forked under :func:`held_signals`: take the stop signals again."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
