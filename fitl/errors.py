"""The command line's own bad input (a flag, an output path), apart from each stage's."""

from __future__ import annotations

from flightsim.errors import FlightError


class UsageError(FlightError):
    """Bad command-line input (not a scenario or log problem)."""
