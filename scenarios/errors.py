"""The root exception of the `scenarios` package."""


class ScenarioError(Exception):
    """A scenario (or a file it references) is bad input.

    The message is one line a user can act on: ``FILE: FIELD: what is wrong``.
    The command line turns it into exit code 2 and prints only the message.
    """
