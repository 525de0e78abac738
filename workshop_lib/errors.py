"""Errors that reach a person: each carries a one-line message, never a library traceback."""


class WorkshopError(Exception):
    """Base class: the message is a complete, one-line explanation for the user."""


class DataError(WorkshopError, ValueError):
    """An input file is missing, unreadable, or holds the wrong variable, shape or values.

    The message names the file, the variable, what was expected and what was found.
    """


class ExerciseError(WorkshopError):
    """An exercise function (student's or solution's) is missing or returned something unusable."""
