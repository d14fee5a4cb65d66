"""Read and write in-shoe force-sensor logs (format: ``docs/forcelog.md``).

A force log is a CSV file (or a headerless ASCII export) with one row per
sample on the logger's own clock: a ``time`` column, per sensor the six
columns ``<sensor>_Fx ... <sensor>_Mz`` (force and moment in the sensor
frame), and optionally a ``trigger`` column and a ``counter`` column. A JSON
sidecar with the same stem gives the sampling rate, the units and, per
sensor, its foot and its mounting (sensor frame -> foot/ankle frame).

:func:`read_forcelog` validates the file row by row (every error names the
file, the line and the fix), converts to SI, puts the samples on the
logger's uniform sample grid, detects dropped samples (wireless packet
loss), fills short gaps by linear interpolation (flagged) and leaves long
ones NaN. :func:`find_forcelog` pairs a C3D trial with its log by name and
:func:`write_forcelog` writes the format (sample trials, tests).
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from difflib import get_close_matches
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import Transform
from ..trial import SIDES, Channel, Stream

__all__ = [
    "ForceLog",
    "Gap",
    "read_forcelog",
    "find_forcelog",
    "write_forcelog",
    "COMPONENTS",
    "FORCE_UNITS",
    "MOMENT_UNITS",
    "TIME_UNITS",
]

#: Column suffixes of one sensor, in file order.
COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
#: Accepted force units and their factor to N.
FORCE_UNITS = {"N": 1.0, "kN": 1000.0, "lbf": 4.4482216152605}
#: Accepted moment units and their factor to N*m.
MOMENT_UNITS = {"N*m": 1.0, "Nm": 1.0, "N.m": 1.0, "N m": 1.0, "N*mm": 1e-3, "Nmm": 1e-3, "N.mm": 1e-3,
                "lbf*in": 0.1129848290276167}
#: Accepted time units and their factor to s.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}

#: Sidecar ``format`` and the newest ``format_version`` this reader knows.
FORMAT = "slippipe-forcelog"
FORMAT_VERSION = 1
#: Largest plausible load on one foot (N): about 15 body weights of a 100 kg person, beyond any landing
#: from a jump; a larger peak means a wrong unit or a corrupt file.
MAX_FOOT_FORCE_N = 15000.0
#: Largest plausible value of one force/moment sample (N or N*m); larger samples are corrupt and dropped.
_MAX_SAMPLE = 1e6
_LOG_SUFFIXES = (".csv", ".asc")
_SENSOR_NAME = re.compile(r"^(left|right)(_[A-Za-z0-9]+)?$")
_MAX_JITTER = 0.45  # largest distance (in sample periods) of a time stamp from its grid point


@dataclass(frozen=True)
class Gap:
    """A run of missing samples of one sensor (or of the whole row).

    Parameters
    ----------
    sensor : str
        Sensor name, or ``"*"`` when whole rows are missing (all sensors).
    t_start : float
        Logger time (s) of the first missing grid sample.
    n_samples : int
        Number of missing samples.
    filled : bool
        True when the gap was short enough to be filled by interpolation.
    """

    sensor: str
    t_start: float
    n_samples: int
    filled: bool


@dataclass(frozen=True)
class ForceLog:
    """One in-shoe force log, on the logger's clock, in SI units.

    Parameters
    ----------
    path : Path
        The log file.
    time : ndarray, shape (n,)
        Uniform sample grid on the logger clock, s: ``t0 + k / rate_hz``.
        Dropped samples are grid points without a row in the file.
    rate_hz : float
        Sampling rate, Hz.
    sensors : dict of str to Stream
        Per sensor (``"left"``, ``"right"``, or ``"left_heel"`` ... when a
        shoe has several sensors): a Stream on ``time`` with channels
        ``"force"`` (n, 3) N and ``"moment"`` (n, 3) N*m (about the sensor
        origin), both in frame ``"sensor_<name>"``, the load applied *to the
        foot* (polarity applied), and ``"filled"`` (n,) bool, True where the
        sample was interpolated over a short gap. Long gaps are NaN.
    feet : dict of str to str
        Foot (``"left"``/``"right"``) of each sensor.
    mounting : dict of str to Transform
        Per sensor the rigid transform ``"sensor_<name>" -> "ankle_<foot>"``
        (rotation (3, 3), translation (3,) in m: the sensor origin in the
        ankle frame).
    trigger : Channel or None
        Trigger column on ``time`` (shape (n,), unit from the sidecar,
        short gaps filled, long gaps NaN); None without a trigger column.
    raw : dict of str to Stream
        The file rows exactly as read (time stamps as written, no grid, no
        filling, no polarity), converted to SI; one Stream per sensor with
        ``"force"`` and ``"moment"``, and ``"trigger"`` when present.
    gaps : tuple of Gap
        Every run of missing samples.
    problems : tuple of str
        What was assumed or repaired (defaults taken, gaps filled...).
    sole_height_m : dict of str to float
        Per foot, the height of the ankle-frame origin above the shoe sole
        (m), when the sidecar gives it.
    sole_pitch_rad : dict of str to float
        Per foot, the tilt of the sole plane in the ankle frame (rad), when
        the sidecar gives it.
    trigger_info : dict
        Sidecar ``trigger`` entry (``c3d_channel``, ``threshold``, ``edge``).
    sidecar : dict
        The sidecar contents as read (empty without a sidecar).
    """

    path: Path
    time: np.ndarray
    rate_hz: float
    sensors: dict[str, Stream]
    feet: dict[str, str]
    mounting: dict[str, Transform]
    trigger: Channel | None
    raw: dict[str, Stream]
    gaps: tuple[Gap, ...] = ()
    problems: tuple[str, ...] = ()
    sole_height_m: dict[str, float] = field(default_factory=dict)
    sole_pitch_rad: dict[str, float] = field(default_factory=dict)
    trigger_info: dict = field(default_factory=dict)
    sidecar: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of grid samples."""
        return int(self.time.shape[0])

    def foot_sensors(self, foot: str) -> list[str]:
        """Names of the sensors of one foot, in file order."""
        return [s for s, f in self.feet.items() if f == foot]

    def foot_wrench(self, foot: str) -> tuple[np.ndarray, np.ndarray]:
        """Total load on one foot in its ankle frame, on the logger clock.

        Each sensor's wrench is rotated by its mounting and its moment moved
        from the sensor origin to the ankle origin
        (``M_ankle = R M_sensor + t x (R F_sensor)``); the sensors of the foot
        are summed.

        Parameters
        ----------
        foot : str
            ``"left"`` or ``"right"``.

        Returns
        -------
        force : ndarray, shape (n, 3)
            N, frame ``"ankle_<foot>"``.
        moment : ndarray, shape (n, 3)
            N*m about the ankle-frame origin, frame ``"ankle_<foot>"``.

        Raises
        ------
        KeyError
            If the log has no sensor on that foot.
        """
        names = self.foot_sensors(foot)
        if not names:
            raise KeyError(f"log {self.path} has no sensor on the {foot} foot (sensors: {list(self.feet)})")
        force = np.zeros((self.n_samples, 3))
        moment = np.zeros((self.n_samples, 3))
        for s in names:
            tr = self.mounting[s]
            f = tr.apply_vector(self.sensors[s].channels["force"].data)
            m = tr.apply_vector(self.sensors[s].channels["moment"].data)
            force += f
            moment += m + np.cross(np.asarray(tr.translation, dtype=float), f)
        return force, moment


# ----------------------------------------------------------------------------------------------
# pairing
# ----------------------------------------------------------------------------------------------
def _c3d_stem(c3d_path: Path) -> str:
    name = c3d_path.name
    low = name.lower()
    for suf in (".c3d.zip", ".c3d"):
        if low.endswith(suf):
            return name[: -len(suf)]
    return c3d_path.stem


def find_forcelog(c3d_path: str | os.PathLike) -> Path | None:
    """The force log that belongs to a C3D trial, paired by file name.

    In the C3D file's folder, looks for ``<stem>_forcelog.csv`` (or
    ``.asc``) and, for a BIDS name ``<entities>_tracksys-<x>_motion.c3d``,
    for ``<entities>_tracksys-forceshoe_motion.csv`` (or
    ``tracksys-forcelog``, ``.asc``). Case of the suffix is ignored.

    Parameters
    ----------
    c3d_path : str or os.PathLike
        The trial's C3D file (or ``.c3d.zip``).

    Returns
    -------
    Path or None
        The log, or None when there is none.

    Raises
    ------
    InputFileError
        If more than one log matches the trial.
    """
    c3d_path = Path(c3d_path)
    stem = _c3d_stem(c3d_path)
    folder = c3d_path.parent
    wanted = {f"{stem}_forcelog{suf}".lower() for suf in _LOG_SUFFIXES}
    m = re.match(r"^(?P<ent>.*)_tracksys-[A-Za-z0-9]+_motion$", stem)
    if m:
        for sys_name in ("forceshoe", "forcelog"):
            wanted |= {f"{m['ent']}_tracksys-{sys_name}_motion{suf}".lower() for suf in _LOG_SUFFIXES}
    if not folder.is_dir():
        return None
    hits = sorted(p for p in folder.iterdir() if p.is_file() and p.name.lower() in wanted)
    if len(hits) > 1:
        raise InputFileError(c3d_path, "force log", f"several logs match this trial: {[p.name for p in hits]}.",
                             "Keep one log per trial (remove or rename the others).")
    return hits[0] if hits else None


# ----------------------------------------------------------------------------------------------
# sidecar
# ----------------------------------------------------------------------------------------------
def _suggest(word: str, allowed: Sequence[str]) -> str:
    close = get_close_matches(word, list(allowed), n=1)
    return f" Did you mean {close[0]!r}?" if close else ""


def _read_sidecar(path: Path, sidecar) -> tuple[dict, Path | None]:
    if sidecar is None:
        cand = path.with_suffix(".json")
        if not cand.is_file():
            return {}, None
        sidecar = cand
    if isinstance(sidecar, Mapping):
        return dict(sidecar), None
    spath = Path(sidecar)
    try:
        data = json.loads(spath.read_text(encoding="utf-8"), parse_constant=_no_json_constant)
    except FileNotFoundError:
        raise InputFileError(spath, "sidecar", "file not found.", "Give an existing JSON sidecar or none.") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(spath, "sidecar", f"not UTF-8 text ({exc.reason} at byte {exc.start}).",
                             "Save the sidecar as UTF-8 JSON.") from None
    except OSError as exc:
        raise InputFileError(spath, "sidecar", f"cannot be read: {exc.strerror or exc}.",
                             "Check the path and permissions.") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(spath, f"line {exc.lineno}", f"not valid JSON: {exc.msg}.",
                             "Fix the JSON syntax (see docs/forcelog.md for an example).") from None
    except ValueError as exc:  # NaN / Infinity, which JSON does not have
        raise InputFileError(spath, "sidecar", f"not valid JSON: {exc}.",
                             "Write numbers as finite JSON numbers.") from None
    if not isinstance(data, dict):
        raise InputFileError(spath, "top level", "expected a JSON object.", "See docs/forcelog.md.")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise InputFileError(spath, "format", f"expected {FORMAT!r}, got {fmt!r}.",
                             "This sidecar is not a slippipe force-log sidecar; see docs/forcelog.md.")
    version = data.get("format_version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise InputFileError(spath, "format_version", f"expected a positive integer, got {version!r}.",
                             f"Version {FORMAT_VERSION} is the current one.")
    if version > FORMAT_VERSION:
        raise InputFileError(spath, "format_version", f"is {version}; this slippipe reads version "
                             f"{FORMAT_VERSION} and older.", "Upgrade slippipe to read this log.")
    return data, spath


def _no_json_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _unit_factor(where, key: str, value, table: Mapping[str, float]) -> float:
    if not isinstance(value, str) or value not in table:
        raise InputFileError(where, f"units.{key}", f"unknown unit {value!r}; expected one of {list(table)}.",
                             "Write the unit as listed in docs/forcelog.md." + _suggest(str(value), list(table)))
    return table[value]


def _matrix(where, key: str, value, shape) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
        raise InputFileError(where, key, f"expected {'x'.join(map(str, shape))} finite numbers, got {value!r}.",
                             "See docs/forcelog.md for the mounting entries.")
    return arr


def _sensor_foot(where, name: str, entry: Mapping) -> str:
    foot = entry.get("foot")
    if foot is None:
        m = _SENSOR_NAME.match(name)
        if not m:
            raise InputFileError(where, f"sensors.{name}.foot", "missing, and the sensor name does not start with "
                                 "'left' or 'right'.", "Add \"foot\": \"left\" or \"right\" to the sensor entry.")
        return m.group(1)
    if foot not in SIDES:
        raise InputFileError(where, f"sensors.{name}.foot", f"expected 'left' or 'right', got {foot!r}.",
                             "Name the foot the sensor is in." + _suggest(str(foot), SIDES))
    return str(foot)


def _parse_mounting(where, name: str, entry: Mapping, foot: str) -> Transform:
    rot = _matrix(where, f"sensors.{name}.rotation", entry.get("rotation", np.eye(3).tolist()), (3, 3))
    trans = _matrix(where, f"sensors.{name}.translation_m", entry.get("translation_m", [0.0, 0.0, 0.0]), (3,))
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-4) or np.linalg.det(rot) < 0:
        raise InputFileError(where, f"sensors.{name}.rotation", "not a proper rotation matrix (orthonormal, "
                             f"determinant +1); got determinant {np.linalg.det(rot):.4g}.",
                             "Give the sensor axes as the columns of a rotation into the ankle frame; a "
                             "sensor that reports the reaction on itself needs \"polarity\": -1, not a mirror.")
    return Transform(f"sensor_{name}", f"ankle_{foot}", rot, trans)


# ----------------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------------
def _split_lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputFileError(path, "file", "not found.", "Check the path.") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(path, "file", f"not a text file ({exc.reason} at byte {exc.start}).",
                             "Export the log as CSV text.") from None
    out = []
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if s and not s.startswith("#"):
            out.append((i, s))
    return out


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _default_columns(path: Path, n_fields: int, sensor: str | None, line_no: int) -> list[str]:
    if n_fields == 7:
        if sensor is None:
            raise InputFileError(path, f"line {line_no}", "headerless 7-column file (time + one sensor): the "
                                 "sensor is not named.", "Pass sensor='left' or 'right' (or give \"columns\" in "
                                 "the JSON sidecar).")
        return ["time"] + [f"{sensor}_{c}" for c in COMPONENTS]
    if n_fields == 13:
        return ["time"] + [f"{s}_{c}" for s in SIDES for c in COMPONENTS]
    raise InputFileError(path, f"line {line_no}", f"headerless file with {n_fields} columns; without a header "
                         "only 7 (time + one sensor) or 13 (time + left + right) columns are understood.",
                         "Add a header line (docs/forcelog.md) or list the columns in the sidecar \"columns\".")


def _check_columns(path: Path, columns: list[str], line_no: int,
                   sidecar_sensors: Sequence[str]) -> tuple[list[str], dict]:
    """Sensor names in order and the column index of each quantity."""
    index: dict[str, int] = {}
    for j, c in enumerate(columns):
        if c in index:
            raise InputFileError(path, f"line {line_no}", f"column {c!r} appears twice.", "Give each column once.")
        index[c] = j
    if "time" not in index:
        raise InputFileError(path, f"line {line_no}", f"no 'time' column; columns are {columns}.",
                             "Name the logger-clock column 'time' (s)." + _suggest("time", columns))
    sensors: list[str] = []
    known = {"time", "trigger", "counter"}
    pattern = re.compile(r"^(?P<s>[A-Za-z0-9_]+)_(?P<c>Fx|Fy|Fz|Mx|My|Mz)$")
    for c in columns:
        m = pattern.match(c)
        if m:
            if m["s"] not in sensors:
                sensors.append(m["s"])
        elif c not in known:
            allowed = ["time", "trigger", "counter"] + [f"{s}_{k}" for s in (sensors or list(SIDES))
                                                        for k in COMPONENTS]
            raise InputFileError(path, f"line {line_no}", f"unknown column {c!r}.",
                                 "Columns are time, <sensor>_Fx ... <sensor>_Mz, trigger, counter."
                                 + _suggest(c, allowed))
    if not sensors:
        raise InputFileError(path, f"line {line_no}", "no sensor columns (<sensor>_Fx ... <sensor>_Mz).",
                             "Name the columns as in docs/forcelog.md, e.g. left_Fx ... right_Mz.")
    for s in sensors:
        missing = [f"{s}_{k}" for k in COMPONENTS if f"{s}_{k}" not in index]
        if missing:
            raise InputFileError(path, f"line {line_no}", f"sensor {s!r} lacks columns {missing}.",
                                 "Every sensor needs all six columns Fx Fy Fz Mx My Mz.")
    for s in sidecar_sensors:
        if s not in sensors:
            raise InputFileError(path, f"line {line_no}", f"the sidecar describes sensor {s!r} but the file has no "
                                 f"{s}_Fx ... {s}_Mz columns (sensors in the file: {sensors}).",
                                 "Add the columns or remove the sensor from the sidecar.")
    return sensors, index


def _parse_rows(path: Path, rows: list[tuple[int, str]], n_cols: int, has_header: bool) -> np.ndarray:
    first = 1 if has_header else 0
    body = rows[first:]
    if not body:
        raise InputFileError(path, "data", "no data rows.", "The log must hold at least two samples.")
    fields = [s.split(",") for _, s in body]
    lens = np.fromiter((len(f) for f in fields), dtype=int, count=len(fields))
    bad = np.flatnonzero(lens != n_cols)
    if bad.size:
        k = int(bad[0])
        raise InputFileError(path, f"line {body[k][0]}", f"malformed row: {lens[k]} fields, expected {n_cols}.",
                             "Every row needs one value per column (empty for a missing value).")
    try:
        return np.array(fields, dtype=float)
    except ValueError:
        pass
    out = np.empty((len(fields), n_cols))
    for k, f in enumerate(fields):
        for j, v in enumerate(f):
            v = v.strip()
            if v == "":
                out[k, j] = np.nan
                continue
            try:
                out[k, j] = float(v)
            except ValueError:
                raise InputFileError(path, f"line {body[k][0]}", f"malformed row: field {j + 1} is {v!r}, not a "
                                     "number.", "Write numbers with '.' as decimal mark; leave missing values "
                                     "empty.") from None
    return out


def _fill_gaps(values: np.ndarray, missing: np.ndarray,
               max_fill: int) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, bool]]]:
    """Linear interpolation over runs of missing rows (values is 2-D) no longer than max_fill; edges stay NaN."""
    n = missing.size
    out = values.copy()
    filled = np.zeros(n, dtype=bool)
    runs: list[tuple[int, int, bool]] = []
    if not missing.any():
        return out, filled, runs
    d = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    for a, b in zip(starts, ends):
        fill = (b - a) <= max_fill and a > 0 and b < n
        if fill:
            w = (np.arange(a, b) - (a - 1)) / (b - (a - 1))
            out[a:b] = out[a - 1] + w[:, None] * (out[b] - out[a - 1])
            filled[a:b] = True
        else:
            out[a:b] = np.nan
        runs.append((int(a), int(b - a), bool(fill)))
    return out, filled, runs


def _per_foot_numbers(where, meta: Mapping, key: str, lo: float, hi: float, what: str) -> dict[str, float]:
    value = meta.get(key)
    out: dict[str, float] = {}
    if value is None:
        return out
    items = value.items() if isinstance(value, Mapping) else ((f, value) for f in SIDES)
    for foot, v in items:
        if foot not in SIDES or isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v < hi):
            raise InputFileError(where, key, f"expected {what} per foot 'left'/'right' (or one for both), got "
                                 f"{value!r}.", "See docs/forcelog.md.")
        out[str(foot)] = float(v)
    return out


def read_forcelog(path: str | os.PathLike, *, rate_hz: float | None = None,
                  sidecar: "str | os.PathLike | Mapping | None" = None, sensor: str | None = None,
                  max_fill_samples: int = 5) -> ForceLog:
    """Read an in-shoe force log (CSV with header, or headerless ASCII export).

    Parameters
    ----------
    path : str or os.PathLike
        The log (``.csv``, ``.asc`` or any comma-separated text).
    rate_hz : float, optional
        Sampling rate in Hz; overrides the sidecar's ``SamplingFrequency``.
        Without either, it is inferred from the time stamps (noted in
        ``problems``).
    sidecar : str, os.PathLike or mapping, optional
        JSON sidecar (path or its parsed contents). Default: the file with
        the same stem and suffix ``.json``, if present.
    sensor : str, optional
        Sensor name (``"left"`` or ``"right"``) of a headerless 7-column
        file (time + one sensor); ignored when the file has a header.
    max_fill_samples : int, default 5
        Gaps of at most this many missing samples are filled by linear
        interpolation (and flagged); longer gaps stay NaN.

    Returns
    -------
    ForceLog

    Raises
    ------
    InputFileError
        Malformed rows, missing or unknown columns, non-monotonic or
        repeated time stamps, time stamps off the sample grid, a rate that
        contradicts the time stamps, unknown units, bad mounting entries.
        The message names the file, the line (or sidecar key) and the fix.
    """
    path = Path(path)
    if max_fill_samples < 0:
        raise ValueError(f"max_fill_samples must be >= 0, got {max_fill_samples}")
    meta, spath = _read_sidecar(path, sidecar)
    where = spath or path
    problems: list[str] = []
    sc_sensors = meta.get("sensors", {}) or {}
    if not isinstance(sc_sensors, Mapping):
        raise InputFileError(where, "sensors", "expected an object {name: {...}}.", "See docs/forcelog.md.")

    units = meta.get("units", {}) or {}
    if not isinstance(units, Mapping):
        raise InputFileError(where, "units", "expected an object {\"force\": \"N\", ...}.", "See docs/forcelog.md.")
    for key in units:
        if key not in ("time", "force", "moment", "trigger"):
            raise InputFileError(where, f"units.{key}", "unknown quantity.",
                                 "Units are given for time, force, moment, trigger." +
                                 _suggest(key, ["time", "force", "moment", "trigger"]))
    if not units:
        problems.append("no units given: assumed s, N, N*m")
    f_time = _unit_factor(where, "time", units.get("time", "s"), TIME_UNITS)
    f_force = _unit_factor(where, "force", units.get("force", "N"), FORCE_UNITS)
    f_moment = _unit_factor(where, "moment", units.get("moment", "N*m"), MOMENT_UNITS)
    trig_unit = str(units.get("trigger", "V"))

    rows = _split_lines(path)
    if not rows:
        raise InputFileError(path, "file", "empty (no data rows).", "Export the log again.")
    head_line, head = rows[0]
    head_fields = [c.strip() for c in head.split(",")]
    has_header = not all(_is_number(c) or c == "" for c in head_fields)
    if has_header:
        columns = head_fields
        if "columns" in meta:
            problems.append("sidecar 'columns' ignored: the file has a header")
    elif "columns" in meta:
        columns = [str(c) for c in meta["columns"]]
        if len(columns) != len(head_fields):
            raise InputFileError(path, f"line {head_line}", f"{len(head_fields)} fields, but the sidecar lists "
                                 f"{len(columns)} columns.", "Make the sidecar's \"columns\" match the file.")
    else:
        if sensor is None and len(sc_sensors) == 1 and len(head_fields) == 7:
            sensor = next(iter(sc_sensors))
        columns = _default_columns(path, len(head_fields), sensor, head_line)
        problems.append(f"headerless file: columns taken as {columns}")
    sensors, index = _check_columns(path, columns, head_line, list(sc_sensors))

    data = _parse_rows(path, rows, len(columns), has_header)
    line_nos = np.array([ln for ln, _ in rows[1 if has_header else 0:]])
    t = data[:, index["time"]]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputFileError(path, f"line {line_nos[bad[0]]}", "malformed row: the time value is missing.",
                             "Every row needs a time stamp; delete rows without one.")
    if t.size < 2:
        raise InputFileError(path, "data", "fewer than two samples.", "The log must hold at least two samples.")
    t = t * f_time
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0])
        kind = "repeated" if dt[k] == 0 else "non-monotonic (goes back)"
        raise InputFileError(path, f"line {line_nos[k + 1]}",
                             f"{kind} time stamp: {t[k + 1]:.6g} s after {t[k]:.6g} s at line {line_nos[k]}.",
                             "Time must increase strictly; remove duplicated rows or re-export the log.")

    # sampling rate
    med_dt = float(np.median(dt))
    rate_src = "option"
    if rate_hz is None and "SamplingFrequency" in meta:
        rate_hz, rate_src = meta["SamplingFrequency"], "sidecar"
    if rate_hz is None:
        rate_hz = 1.0 / med_dt
        rounded = round(rate_hz)
        if rounded > 0 and abs(rate_hz - rounded) < 1e-3 * rate_hz:
            rate_hz = float(rounded)
        problems.append(f"sampling rate not given: inferred {rate_hz:g} Hz from the time stamps")
    else:
        try:
            rate_hz = float(rate_hz)
        except (TypeError, ValueError):
            rate_hz = float("nan")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InputFileError(where, "SamplingFrequency" if rate_src == "sidecar" else "rate_hz",
                                 f"expected a positive rate in Hz, got {rate_hz!r}.", "Give the logger's rate in Hz.")
        if abs(med_dt * rate_hz - 1.0) > 0.02:
            raise InputFileError(path, "time", f"time stamps are {med_dt * 1e3:.4g} ms apart ({1 / med_dt:.5g} Hz), "
                                 f"but the {rate_src} says {rate_hz:g} Hz.",
                                 "Correct SamplingFrequency (or rate_hz), or the time unit in the sidecar.")

    # grid
    pos = (t - t[0]) * rate_hz
    if not np.all(np.isfinite(pos)) or pos[-1] > 2**52:
        raise InputFileError(path, "time", f"time stamps run from {t[0]:.6g} to {t[-1]:.6g} s: too far apart to "
                             f"index at {rate_hz:g} Hz.", "Check the time column and its unit (sidecar units.time).")
    k = np.rint(pos).astype(np.int64)
    off = np.abs(pos - k)
    bad = np.flatnonzero(off > _MAX_JITTER)
    if bad.size:
        j = int(bad[0])
        raise InputFileError(path, f"line {line_nos[j]}", f"time stamp {t[j]:.6g} s is {off[j]:.2f} sample periods "
                             f"off the {rate_hz:g} Hz sample grid started at {t[0]:.6g} s.",
                             "Check SamplingFrequency; the logger must sample at a constant rate.")
    bad = np.flatnonzero(np.diff(k) == 0)
    if bad.size:
        j = int(bad[0]) + 1
        raise InputFileError(path, f"line {line_nos[j]}", f"two time stamps ({t[j - 1]:.6g} s and {t[j]:.6g} s) within "
                             f"one {rate_hz:g} Hz sample period.", "Remove the duplicated sample.")
    n = int(k[-1]) + 1
    if n > 10 * t.size + 100_000:
        raise InputFileError(path, "time", f"time stamps span {t[-1] - t[0]:.6g} s, {n} samples at {rate_hz:g} Hz, "
                             f"for {t.size} rows: more than 90 % of the log would be missing.",
                             "Check the time column and its unit (sidecar units.time).")
    grid = t[0] + np.arange(n) / rate_hz
    row_missing = np.ones(n, dtype=bool)
    row_missing[k] = False

    if "counter" in index:
        cnt = data[:, index["counter"]]
        if np.all(np.isfinite(cnt)):
            expect = cnt[0] + k
            if not np.array_equal(cnt, expect):
                j = int(np.flatnonzero(cnt != expect)[0])
                problems.append(f"counter disagrees with the time stamps from line {line_nos[j]} "
                                f"(counter {cnt[j]:.0f}, time stamps imply {expect[j]:.0f}); time stamps used")

    # per sensor
    feet: dict[str, str] = {}
    mounting: dict[str, Transform] = {}
    streams: dict[str, Stream] = {}
    raw: dict[str, Stream] = {}
    gaps: list[Gap] = []
    whole = _fill_gaps(np.zeros((n, 1)), row_missing, max_fill_samples)[2]
    for a, length, fill in whole:
        gaps.append(Gap("*", float(grid[a]), length, fill))
    if not sc_sensors:
        problems.append("no sensor mounting given: each sensor frame is taken as its ankle frame")
    for s in sensors:
        entry = sc_sensors.get(s, {})
        if not isinstance(entry, Mapping):
            raise InputFileError(where, f"sensors.{s}", "expected an object.", "See docs/forcelog.md.")
        foot = _sensor_foot(where, s, entry)
        feet[s] = foot
        mounting[s] = _parse_mounting(where, s, entry, foot)
        polarity = entry.get("polarity", 1)
        if polarity not in (1, -1):
            raise InputFileError(where, f"sensors.{s}.polarity", f"expected 1 or -1, got {polarity!r}.",
                                 "Use -1 when the sensor reports the load on itself rather than on the foot.")
        cols = [index[f"{s}_{c}"] for c in COMPONENTS]
        vals = data[:, cols] * np.array([f_force] * 3 + [f_moment] * 3)
        with np.errstate(invalid="ignore"):
            wild = np.isinf(vals) | (np.abs(vals) > _MAX_SAMPLE)
        if wild.any():
            rows_bad = np.flatnonzero(wild.any(axis=1))
            j = int(rows_bad[0])
            if rows_bad.size > max(5, 0.01 * vals.shape[0]):
                raise InputFileError(path, f"line {line_nos[j]}", f"{rows_bad.size} rows of sensor {s!r} hold values "
                                     f"beyond +-{_MAX_SAMPLE:g} N or N*m (e.g. {data[j, cols][wild[j]][0]!r} in the "
                                     "file).", "The log is corrupt or its units are wrong; re-export it.")
            problems.append(f"sensor {s!r}: {rows_bad.size} sample(s) beyond +-{_MAX_SAMPLE:g} N or N*m (first at "
                            f"line {line_nos[j]}: {data[j, cols][wild[j]][0]!r}) treated as missing")
            vals[wild.any(axis=1)] = np.nan
        with np.errstate(invalid="ignore"):
            peak = float(np.nanmax(np.linalg.norm(vals[:, :3], axis=1))) if np.isfinite(vals[:, :3]).any() else 0.0
        if peak > MAX_FOOT_FORCE_N:
            unit = units.get("force", "N")
            raise InputFileError(where, "units.force", f"sensor {s!r} peaks at {peak / 1e3:.4g} kN with force unit "
                                 f"{unit!r}; a foot bears at most about {MAX_FOOT_FORCE_N / 1e3:g} kN (15 body "
                                 "weights).", "Check units.force in the sidecar (N rather than kN?)." +
                                 (f" Read as N, the peak would be {peak / f_force:.4g} N." if f_force != 1 else ""))
        frame = f"sensor_{s}"
        raw[s] = Stream(t.copy(), {"force": Channel(vals[:, :3].copy(), "N", frame, ("x", "y", "z"),
                                                    {"orig_unit": units.get("force", "N")}),
                                   "moment": Channel(vals[:, 3:].copy(), "N*m", frame, ("x", "y", "z"),
                                                     {"orig_unit": units.get("moment", "N*m")})},
                        rate_hz, {"clock": "logger", "sensor": s, "foot": foot})
        g = np.full((n, 6), np.nan)
        g[k] = vals * polarity
        miss = ~np.all(np.isfinite(g), axis=1)
        g[miss] = np.nan
        g, filled, runs = _fill_gaps(g, miss, max_fill_samples)
        for a, length, fill in runs:
            if not np.all(row_missing[a:a + length]):
                gaps.append(Gap(s, float(grid[a]), length, fill))
        streams[s] = Stream(grid, {"force": Channel(g[:, :3], "N", frame, ("x", "y", "z")),
                                   "moment": Channel(g[:, 3:], "N*m", frame, ("x", "y", "z")),
                                   "filled": Channel(filled, "1")},
                            rate_hz, {"clock": "logger", "sensor": s, "foot": foot, "polarity": polarity})
    trigger = None
    if "trigger" in index:
        tv = data[:, index["trigger"]].copy()
        with np.errstate(invalid="ignore"):
            wild = np.isinf(tv) | (np.abs(tv) > _MAX_SAMPLE)
        if wild.any():
            problems.append(f"trigger: {int(wild.sum())} sample(s) infinite or beyond +-{_MAX_SAMPLE:g} treated as "
                            "missing")
            tv[wild] = np.nan
        raw["trigger"] = Stream(t.copy(), {"trigger": Channel(tv.copy(), trig_unit)}, rate_hz, {"clock": "logger"})
        tg = np.full(n, np.nan)
        tg[k] = tv
        tg, tfill, _ = _fill_gaps(tg[:, None], ~np.isfinite(tg), max_fill_samples)
        trigger = Channel(tg[:, 0], trig_unit, None, (), {"filled": int(tfill.sum())})

    n_drop = int(row_missing.sum())
    if n_drop:
        row_gaps = [g_ for g_ in gaps if g_.sensor == "*"]
        longest = max(row_gaps, key=lambda g_: g_.n_samples)
        n_fill = sum(g_.filled for g_ in row_gaps)
        problems.append(f"{n_drop} dropped samples ({100 * n_drop / n:.2g} %) in {len(row_gaps)} gaps, longest "
                        f"{longest.n_samples} samples at t = {longest.t_start:.6g} s; {n_fill} gaps of <= "
                        f"{max_fill_samples} samples interpolated, {len(row_gaps) - n_fill} left NaN")
    per_sensor = [g_ for g_ in gaps if g_.sensor != "*"]
    if per_sensor:
        problems.append(f"{sum(g_.n_samples for g_ in per_sensor)} samples with missing values in "
                        f"{len(per_sensor)} gaps ({sorted({g_.sensor for g_ in per_sensor})}); "
                        f"{sum(g_.filled for g_ in per_sensor)} gaps interpolated")

    sole = _per_foot_numbers(where, meta, "sole_height_m", 0.0, 0.5, "a height in m (0 <= h < 0.5)")
    sole_pitch = _per_foot_numbers(where, meta, "sole_pitch_rad", -0.8, 0.8, "an angle in rad (|b| < 0.8)")
    trig_info = meta.get("trigger", {}) or {}
    if not isinstance(trig_info, Mapping):
        raise InputFileError(where, "trigger", "expected an object {\"c3d_channel\": ..., \"threshold\": ...}.",
                             "See docs/forcelog.md.")
    for key in trig_info:
        if key not in ("c3d_channel", "threshold", "c3d_threshold", "edge"):
            raise InputFileError(where, f"trigger.{key}", "unknown key.", "Keys are c3d_channel, threshold, "
                                 "c3d_threshold, edge."
                                 + _suggest(key, ["c3d_channel", "threshold", "c3d_threshold", "edge"]))
    for key in ("threshold", "c3d_threshold"):
        v = trig_info.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise InputFileError(where, f"trigger.{key}", f"expected a number, got {v!r}.",
                                 "Give the edge level in the trigger's unit.")
    if not isinstance(trig_info.get("c3d_channel", ""), str):
        raise InputFileError(where, "trigger.c3d_channel", f"expected a label, got {trig_info['c3d_channel']!r}.",
                             "Give the C3D analog label of the trigger.")
    if trig_info.get("edge", "rising") not in ("rising", "falling", "both"):
        raise InputFileError(where, "trigger.edge",
                             f"expected 'rising', 'falling' or 'both', got {trig_info['edge']!r}.",
                             "Name the trigger edge to use.")
    return ForceLog(path=path, time=grid, rate_hz=float(rate_hz), sensors=streams, feet=feet, mounting=mounting,
                    trigger=trigger, raw=raw, gaps=tuple(gaps), problems=tuple(problems), sole_height_m=sole,
                    sole_pitch_rad=sole_pitch,
                    trigger_info=dict(trig_info), sidecar=meta)


# ----------------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------------
def _fmt_column(values: np.ndarray, digits: int) -> list[str]:
    out = [f"{v:.{digits}g}" for v in values.tolist()]
    return ["" if s == "nan" else s for s in out]


def write_forcelog(path: str | os.PathLike, *, time: np.ndarray, sensors: Mapping[str, tuple[np.ndarray, np.ndarray]],
                   rate_hz: float, mounting: Mapping[str, Transform | tuple[np.ndarray, np.ndarray]] | None = None,
                   feet: Mapping[str, str] | None = None, trigger: np.ndarray | None = None, trigger_unit: str = "V",
                   trigger_info: Mapping | None = None, sole_height_m: Mapping[str, float] | None = None,
                   sole_pitch_rad: Mapping[str, float] | None = None,
                   counter: bool = False, header: bool = True, sidecar: bool = True, digits: int = 8,
                   extra: Mapping | None = None) -> Path:
    """Write a force log (CSV) and its JSON sidecar.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file; the sidecar goes next to it with suffix ``.json``.
    time : ndarray, shape (n,)
        Logger-clock time stamps in s, strictly increasing (rows of dropped
        samples are simply absent).
    sensors : mapping of str to (force, moment)
        Per sensor name, arrays of shape (n, 3): force in N and moment in
        N*m about the sensor origin, sensor frame, load on the foot. NaN
        values are written as empty fields.
    rate_hz : float
        Nominal sampling rate, Hz (sidecar ``SamplingFrequency``).
    mounting : mapping of str to Transform or (rotation, translation), optional
        Per sensor, sensor frame -> ankle frame: rotation (3, 3) and
        translation (3,) in m. Default: identity.
    feet : mapping of str to str, optional
        Foot of each sensor; default from the name prefix.
    trigger : ndarray, shape (n,), optional
        Trigger column.
    trigger_unit : str, default "V"
        Unit of the trigger column.
    trigger_info : mapping, optional
        Sidecar ``trigger`` entry (``c3d_channel``, ``threshold``, ``edge``).
    sole_height_m : mapping of str to float, optional
        Per foot, ankle-origin height above the sole, m.
    sole_pitch_rad : mapping of str to float, optional
        Per foot, tilt of the sole plane in the ankle frame, rad.
    counter : bool, default False
        Also write a ``counter`` column (sample index on the logger grid).
    header : bool, default True
        Write the header line (False: a headerless export; the sidecar then
        lists the columns).
    sidecar : bool, default True
        Write the JSON sidecar.
    digits : int, default 8
        Significant digits of the values (time stamps get enough digits to
        stay on the grid).
    extra : mapping, optional
        More sidecar entries (e.g. ``"synthetic": {...}`` provenance).

    Returns
    -------
    Path
        The CSV file written.
    """
    path = Path(path)
    time = np.asarray(time, dtype=float)
    n = time.size
    cols: list[str] = ["time"]
    arrays: list[list[str]] = []
    t_digits = max(digits, int(math.ceil(math.log10(max(1.0, np.max(np.abs(time)) * rate_hz)))) + 4)
    arrays.append([f"{v:.{t_digits}g}" for v in time.tolist()])
    if counter:
        cols.append("counter")
        k = np.rint((time - time[0]) * rate_hz).astype(np.int64)
        arrays.append([str(v) for v in k.tolist()])
    for s, (f, m) in sensors.items():
        wr = np.hstack([np.asarray(f, dtype=float).reshape(n, 3), np.asarray(m, dtype=float).reshape(n, 3)])
        for j, c in enumerate(COMPONENTS):
            cols.append(f"{s}_{c}")
            arrays.append(_fmt_column(wr[:, j], digits))
    if trigger is not None:
        cols.append("trigger")
        arrays.append(_fmt_column(np.asarray(trigger, dtype=float).reshape(n), digits))
    lines = [",".join(cols)] if header else []
    lines.extend(",".join(r) for r in zip(*arrays))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    if sidecar:
        meta: dict = {"format": "slippipe-forcelog", "format_version": 1, "SamplingFrequency": float(rate_hz),
                      "units": {"time": "s", "force": "N", "moment": "N*m"}}
        if trigger is not None:
            meta["units"]["trigger"] = trigger_unit
        sens = {}
        for s in sensors:
            entry: dict = {}
            foot = (feet or {}).get(s)
            if foot is None:
                m_ = _SENSOR_NAME.match(s)
                foot = m_.group(1) if m_ else None
            if foot is not None:
                entry["foot"] = foot
            mt = (mounting or {}).get(s)
            if mt is not None:
                rot, tr = (mt.rotation, mt.translation) if isinstance(mt, Transform) else mt
                entry["rotation"] = np.asarray(rot, dtype=float).round(12).tolist()
                entry["translation_m"] = np.asarray(tr, dtype=float).round(12).tolist()
            sens[s] = entry
        meta["sensors"] = sens
        if trigger_info:
            meta["trigger"] = dict(trigger_info)
        if sole_height_m:
            meta["sole_height_m"] = {k_: float(v) for k_, v in sole_height_m.items()}
        if sole_pitch_rad:
            meta["sole_pitch_rad"] = {k_: float(v) for k_, v in sole_pitch_rad.items()}
        if not header:
            meta["columns"] = cols
        if extra:
            meta.update(extra)
        path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return path
