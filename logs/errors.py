"""The root exception of the `logs` package."""

from scenarios.errors import FitlError


class LogError(FitlError):
    """A flight log cannot be read or checked (not MCAP, no scenario, bad scenario, ...).

    The message is one line a user can act on: ``FILE: what is wrong``. The command line
    turns it into exit code 2 and prints only the message. A log that reads but breaks the
    rules is not an error: that is a :class:`logs.violations.CheckReport` with violations.
    """


class LogLimitError(LogError):
    """A log larger than fitl reads (logs.mcapscan's bounds): no other reading of it is tried."""


def at_text(time_s: float) -> str:
    """Where in a log a bad message is, as a :class:`LogError` says it."""
    return f"(message at log time {time_s:.3f} s)"
