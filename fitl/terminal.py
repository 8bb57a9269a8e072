"""What a person at a terminal sees: results on stdout, progress and status on stderr."""

from __future__ import annotations

import sys
from typing import IO


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, label: str, stream: IO[str] | None = None) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self._last_drawn = -1
        self._last_detail = ""

    def __call__(self, fraction: float, detail: str = "") -> None:
        """Draw ``fraction`` done, and ``detail`` after it (redrawn when either changes)."""
        if not self.enabled:
            return
        percent = int(max(0.0, min(1.0, fraction)) * 100)
        if percent == self._last_drawn and detail == self._last_detail:
            return
        # pad over the end of a longer line drawn before
        pad = " " * max(0, len(self._last_detail) - len(detail))
        self._last_drawn, self._last_detail = percent, detail
        filled = percent * 30 // 100
        tail = f" {detail}" if detail else ""
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {percent:3d}%{tail}{pad}"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self._last_drawn >= 0:
            self.stream.write("\n")
            self.stream.flush()


def say(line: str = "") -> None:
    print(line, flush=True)


def status(line: str) -> None:
    """What a long step is doing, on stderr, only for a person at a terminal."""
    if sys.stderr.isatty():
        print(line, file=sys.stderr, flush=True)


def note(line: str) -> None:
    """What the command took or assumed, on stderr: ``note: ...`` (errors are ``fitl
    COMMAND: ...``, warnings ``warning: ...``; stdout stays the result's)."""
    print(f"note: {line}", file=sys.stderr, flush=True)


def warn(line: str) -> None:
    """Something the user should know that does not stop the command: ``warning: ...``."""
    print(f"warning: {line}", file=sys.stderr, flush=True)
