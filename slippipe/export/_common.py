"""Shared pieces of the exporters: the result object and the one trial-file accessor."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputFileError

__all__ = ["ExportResult", "TrialReader"]


@dataclass
class ExportResult:
    """What one trial's export wrote.

    Attributes
    ----------
    trial_id : str
        The trial's id.
    path : Path
        The trial file read.
    files : dict of str to Path
        Kind of file (``"trc"``, ``"grf_plates"``, ``"osim"``, table names...)
        -> file written.
    problems : list of str
        What could not be exported and why (e.g. "no shoe forces").
    notes : list of str
        Facts about what was exported (e.g. where the model parameters came from).
    tables : dict
        For the tables exporter: table name -> pandas DataFrame (kept for
        the dataset-wide files).
    status : str
        ``"ok"`` or ``"skipped"`` (nothing to export).
    checks : dict
        Figures of checks made on the export (``--run ik``: OpenSim's IK
        against slippipe's q, :func:`slippipe.export.opensim_run.run_opensim_tools`).
    """

    trial_id: str
    path: Path
    files: dict[str, Path] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    tables: dict = field(default_factory=dict)
    status: str = "ok"
    checks: dict = field(default_factory=dict)


class TrialReader:
    """Read-only access to a trial file: the one place that knows its layout.

    Reads through :func:`slippipe.io.trialfile.open_trial` and
    :func:`slippipe.io.hdf5.read_group`. The layout moves to
    ``format_version`` 2 (joint centres under ``/kinematics/points``); both
    spellings are accepted here, so the exporters do not change.

    Parameters
    ----------
    path : str or os.PathLike
        Trial file.
    """

    def __init__(self, path: str | os.PathLike):
        from ..io import hdf5

        self.path = Path(path)
        self._hdf5 = hdf5
        self.root = hdf5.read_root_attrs(self.path)
        self._cache: dict = {}
        self._has: dict[str, bool] = {}

    @property
    def trial_id(self) -> str:
        """The trial id (root attribute ``trial_id``, else the file stem)."""
        return str(self.root.get("trial_id") or self.path.stem)

    def has(self, name: str) -> bool:
        """Whether the group or dataset `name` exists."""
        from ..io.trialfile import open_trial

        key = name.strip("/")
        if key not in self._has:
            with open_trial(self.path) as t:
                self._has[key] = t.has(key)
        return self._has[key]

    def group(self, name: str):
        """A group, table or channel, read once (``Group``/``Table``/``Channel``).

        Raises
        ------
        InputFileError
            If it is missing.
        """
        key = name.strip("/")
        if key not in self._cache:
            try:
                self._cache[key] = self._hdf5.read_group(self.path, key)
            except KeyError:
                raise InputFileError(self.path, f"/{key}", "missing from the trial file.",
                                     "Run `slippipe ingest` (or the stage that writes it) first.") from None
        return self._cache[key]

    def table(self, name: str):
        """A table group as a pandas DataFrame."""
        return self.group(name).to_pandas()

    def points_group_name(self) -> str:
        """Where the joint centres are: ``kinematics/points`` (v2) or ``kinematics/joint_centres`` (v1)."""
        for name in ("kinematics/points", "kinematics/joint_centres"):
            if self.has(name):
                return name
        raise InputFileError(self.path, "/kinematics/points", "no joint centres in the trial file.",
                             "Run `slippipe ingest` with a marker set that resolves in this trial.")

    def coordinates(self):
        """``(time, q, stance)`` from ``/coordinates`` (v2) or ``/kinematics`` (v1)."""
        if self.has("coordinates/q"):
            g = self.group("coordinates")
            return g["time"].data, g["q"].data, g["stance"].data.astype(str)
        g = self.group("kinematics")
        stance = g["stance"].data.astype(str) if "stance" in g else None
        return g["time"].data, g["q"].data, stance

    def json_attr(self, group: str, key: str):
        """A group attribute that may be stored as JSON text."""
        value = self.group(group).attrs.get(key)
        if isinstance(value, str):
            try:
                return json.loads(value)
            except ValueError:
                return value
        return value
