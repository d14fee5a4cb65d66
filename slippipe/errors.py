"""Exceptions and warnings of slippipe.

Every error a user can cause by their input is a :class:`SlippipeError`; the
command line shows it as one line, without a traceback (unless ``--debug``).
Domain errors also subclass the matching builtin, so ``except ValueError``
keeps working for library users.
"""

from __future__ import annotations

import os

__all__ = [
    "SlippipeError",
    "InputFileError",
    "ShapeError",
    "FrameError",
    "OutputExistsError",
    "OutputError",
    "ParameterError",
    "StageInputError",
    "SyncError",
    "MarkerSetError",
    "SlippipeWarning",
]


class SlippipeError(Exception):
    """Bad user input or data; the CLI shows it without a traceback."""


class InputFileError(SlippipeError, ValueError):
    """A file that cannot be read as asked.

    Parameters
    ----------
    path : str or os.PathLike
        The offending file.
    field : str
        Where in the file: a C3D parameter (``"POINT:UNITS"``), a CSV line
        (``"line 17"``), a section (``"header"``).
    problem : str
        What is wrong, with what was expected and what was found.
    hint : str, default ""
        What the user can do about it.
    """

    def __init__(self, path: str | os.PathLike, field: str, problem: str, hint: str = ""):
        message = f"{os.fspath(path)}: {field}: {problem}"
        if hint:
            message += f" {hint}"
        super().__init__(message)
        self.path = os.fspath(path)
        self.field = field
        self.problem = problem
        self.hint = hint


class ShapeError(SlippipeError, ValueError):
    """Arrays whose shapes do not fit together."""


class FrameError(SlippipeError, ValueError):
    """Quantities in different coordinate frames were combined."""


class OutputExistsError(SlippipeError, FileExistsError):
    """An output exists and ``force`` was not given."""


class OutputError(SlippipeError, OSError):
    """An output cannot be written (read-only or full disk, a file where a folder is needed...)."""


class ParameterError(SlippipeError, ValueError):
    """A stage parameter or option value is not allowed."""


class StageInputError(SlippipeError):
    """A stage's input group is missing or stale."""


class SyncError(SlippipeError, ValueError):
    """Clock synchronization is impossible or ambiguous."""


class MarkerSetError(SlippipeError, KeyError):
    """Markers needed by the marker set are missing."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class SlippipeWarning(UserWarning):
    """Something worth knowing that does not stop the computation."""
