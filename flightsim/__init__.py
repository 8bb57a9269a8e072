"""flightsim: fly a route in JSBSim with fitl's own autopilot and log the flight (SPEC.md).

The only package that imports jsbsim. ``fly`` is the entry point; the ``fitl`` command lives in
the ``fitl`` package (the only one that imports every stage).
"""

from .errors import FlightError
from .loop import FlightEnd, FlightOutcome, fly

__all__ = ["FlightEnd", "FlightError", "FlightOutcome", "fly"]
