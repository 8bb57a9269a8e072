"""flightsim: fly a route in JSBSim with fitl's own autopilot and log the flight (SPEC.md).

The only package that imports jsbsim. ``fly`` is the entry point; the ``fitl`` command lives in
the ``fitl`` package (the only one that imports every stage). Names are imported on first use
(:mod:`scenarios.lazy`): ``flightsim.errors`` does not load JSBSim.
"""

from __future__ import annotations

from scenarios.lazy import lazy_exports

_EXPORTS = {
    ".envelope": ("Envelope", "check_envelope"),
    ".errors": ("FlightError",),
    ".loop": ("FlightEnd", "FlightOutcome", "fly"),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _EXPORTS)
