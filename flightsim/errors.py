"""The root exception of the `flightsim` package."""

from scenarios.errors import FitlError


class FlightError(FitlError):
    """A flight cannot be set up: bad input such as an aircraft JSBSim cannot load.

    Expected outcomes of a flight (loss of control, a time limit) are not errors: they are
    :class:`flightsim.loop.FlightOutcome` values. The command line turns this into exit code 2.
    """


class EnvelopeError(FlightError):
    """The pre-flight envelope check refused the aircraft for this mission (its message is the
    check's one-line reason); the command line names the scenario file and field with it."""


class LiveError(FlightError):
    """The live view cannot be served: its address is taken, or not one of this machine's."""
