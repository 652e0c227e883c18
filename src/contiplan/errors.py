"""The exception hierarchy: every error the library raises on purpose is a ``ContiplanError``.

The command line turns any ``ContiplanError`` into one line on stderr and exit status 2.
"""

from __future__ import annotations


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


class MissingDependencyError(ContiplanError):
    """An optional part is used but its extra is not installed (the message names the extra)."""


class ClusterError(ContiplanError):
    """A compute cluster (Dask scheduler) cannot be reached or failed the work."""


class ModelError(FileFormatError):
    """A trained IV model file is corrupted, foreign, or made for another robot."""


class ContiplanWarning(UserWarning):
    """A result is still computed, but slower or less certain than usual (the text says why)."""
