"""The root exception of every fitl stage, and the `scenarios` package's own.

:class:`FitlError` lives in the first stage so that every later stage's root can subclass it
(``ScenarioError``, ``planner.PlannerError``, ``logs.LogError``, ``flightsim.FlightError``)
and a caller catches all of fitl's bad-input errors with one ``except fitl.FitlError``.
"""


class FitlError(Exception):
    """fitl was given input it cannot work with (a scenario, a route, a log, an option).

    The message is one line a user can act on: ``FILE: FIELD: what is wrong``. The command
    line turns it into exit code 2 and prints only the message. Expected outcomes (no route,
    violations) are never exceptions: they are results.
    """


class ScenarioError(FitlError):
    """A scenario (or a file it references) is bad input.

    The message is one line a user can act on: ``FILE: FIELD: what is wrong``.
    The command line turns it into exit code 2 and prints only the message.
    """
