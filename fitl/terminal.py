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

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        percent = int(max(0.0, min(1.0, fraction)) * 100)
        if percent == self._last_drawn:
            return
        self._last_drawn = percent
        filled = percent * 30 // 100
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {percent:3d}%")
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
