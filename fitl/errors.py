"""The command line's own bad input (a flag, an output path), apart from each stage's."""

from __future__ import annotations

from scenarios.errors import FitlError


class UsageError(FitlError):
    """Bad command-line or API input (not a scenario, route or log problem)."""
