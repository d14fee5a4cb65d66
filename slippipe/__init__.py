"""slippipe: from raw gait and slip recordings to validated bipedal-model science.

The package has one module per stage (see ``docs/``): ``io`` reads and writes
files, ``kinematics``, ``kinetics``, ``sync`` and ``model`` compute, ``cli`` is
the command line. Importing slippipe does no I/O.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("slippipe")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from .errors import InputFileError, SlippipeError, SlippipeWarning  # noqa: E402

__all__ = ["__version__", "SlippipeError", "InputFileError", "SlippipeWarning"]
