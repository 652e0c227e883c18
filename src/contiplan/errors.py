"""The exception hierarchy: every error the library raises on purpose is a ``ContiplanError``.

The command line turns any ``ContiplanError`` into one line on stderr and exit status 2.
"""

from __future__ import annotations


def one_line(message: object) -> str:
    """``message`` as one printable line: line breaks and other control characters escaped.

    Error messages quote user input (file names, values), which may hold newlines.
    """
    text = str(message)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class ContiplanError(Exception):
    """Base of every domain error raised by contiplan."""


class InvalidInputError(ContiplanError, ValueError):
    """A value given by the user is malformed, out of range or inconsistent."""


class RobotError(InvalidInputError):
    """A robot description is invalid (limits, counts, unknown built-in name)."""


class PathError(InvalidInputError):
    """A path description is invalid (malformed parameters, wrong start point, bad file)."""


class ConfigurationError(InvalidInputError):
    """A configuration vector does not fit the robot (shape, limits, non-finite values)."""


class PlannerError(InvalidInputError):
    """A planner name or planner option is invalid."""


class FileFormatError(ContiplanError):
    """A file could not be read, or is not in the expected format."""


class SceneError(InvalidInputError):
    """An obstacle scene is invalid (sizes, unknown tables, overlap with the robot's start)."""


class TrajectoryError(InvalidInputError):
    """A plan cannot be turned into a trajectory (missing limits, another robot, bad rate)."""


class ActuatorLimitError(TrajectoryError):
    """A plan needs an actuator beyond its position limits.

    Attributes:
        actuator: The actuator's name, e.g. ``seg3_tendon2``.
        step: Index of the planned configuration (0 = the start) at or after which it happens;
            -1 for an online target.
        value: The position it needs, mm from ``C_init``.
        limit: The limit it passes, mm.
    """

    def __init__(self, message: str, actuator: str, step: int, value: float, limit: float):
        super().__init__(message)
        self.actuator, self.step, self.value, self.limit = actuator, step, value, limit


class MissingDependencyError(ContiplanError):
    """An optional part is used but its extra is not installed (the message names the extra)."""


class ClusterError(ContiplanError):
    """A compute cluster (Dask scheduler) cannot be reached or failed the work."""


class ModelError(FileFormatError):
    """A trained IV model file is corrupted, foreign, or made for another robot."""


class ServingError(ContiplanError):
    """A steering server answered an error (the message is its error line) or did not answer."""


class RecordingError(FileFormatError):
    """A recording CSV has missing, unknown or malformed columns, or too few rows."""


class ContiplanWarning(UserWarning):
    """A result is still computed, but slower or less certain than usual (the text says why)."""
