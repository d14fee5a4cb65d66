"""Data objects shared by every stage: channels, streams, plates, events, trials.

Conventions (see ``docs/hdf5.md``):

* axis 0 is time; every sampling clock is its own :class:`Stream`;
* SI units inside the package (m, N, N*m, rad, s); the unit and the frame of
  every array travel with it;
* the standard lab frame ``"lab"`` has x forward (walking direction), y up,
  z = x × y (to the walker's right);
* gaps are NaN.

Stage functions return :class:`Group` trees (datasets, tables and attributes)
that :mod:`slippipe.io.hdf5` writes as one HDF5 group per stage.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from .errors import ShapeError

__all__ = [
    "Channel",
    "Stream",
    "ForcePlate",
    "RefusedPlate",
    "Event",
    "Subject",
    "Trial",
    "Table",
    "Group",
    "EVENT_KINDS",
    "SIDES",
]

#: Event kinds that slippipe writes (C3D events keep their own labels).
EVENT_KINDS = ("foot_strike", "foot_off", "slip_start", "slip_end")
#: Sides, in the order slippipe stores them.
SIDES = ("left", "right")


@dataclass(frozen=True)
class Channel:
    """One array with its unit and frame.

    Parameters
    ----------
    data : ndarray, shape (n_samples, ...)
        Axis 0 is time (for time series) or rows (for tables and constants).
    unit : str
        SI unit: ``"m"``, ``"N"``, ``"N*m"``, ``"rad"``, ``"s"``, ``"1"``
        (dimensionless), ``"m/s"``, ``"V"`` ...
    frame : str or None, default None
        Coordinate frame of vector data (``"lab"``, ``"ankle_left"``,
        ``"fp1"``, ``"c3d"``); ``None`` for scalars.
    components : tuple of str, default ()
        Names along the last axis (``("x", "y", "z")``).
    attrs : mapping, default {}
        Extra attributes written next to the data (e.g. ``orig_unit``).
    """

    data: np.ndarray
    unit: str
    frame: str | None = None
    components: tuple[str, ...] = ()
    attrs: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.data, np.ndarray):
            object.__setattr__(self, "data", np.asarray(self.data))
        if self.components and self.data.ndim >= 2 and self.data.shape[-1] != len(self.components):
            raise ShapeError(
                f"channel has {self.data.shape[-1]} components on its last axis, "
                f"but components={self.components!r}"
            )


@dataclass(frozen=True)
class Stream:
    """Samples that share one clock.

    Parameters
    ----------
    time : ndarray, shape (n_samples,)
        Sample times in s, strictly increasing.
    channels : mapping of str to Channel
        Every channel has ``n_samples`` rows.
    rate_hz : float
        Nominal sampling rate in Hz.
    attrs : mapping, default {}
        Stream attributes (``first_frame``, ``clock``...).
    """

    time: np.ndarray
    channels: Mapping[str, Channel]
    rate_hz: float
    attrs: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        time = np.asarray(self.time, dtype=float)
        object.__setattr__(self, "time", time)
        if time.ndim != 1:
            raise ShapeError(f"stream time must be 1-D, got shape {time.shape}")
        for name, ch in self.channels.items():
            if ch.data.shape[0] != time.shape[0]:
                raise ShapeError(
                    f"channel {name!r} has {ch.data.shape[0]} samples, time has {time.shape[0]}"
                )

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.time.shape[0])


@dataclass(frozen=True)
class ForcePlate:
    """One force plate, expressed in the standard lab frame.

    Parameters
    ----------
    name : str
        ``"fp1"`` ... in FORCE_PLATFORM order.
    plate_type : int
        FORCE_PLATFORM:TYPE (1, 2, 3 or 4).
    force : ndarray, shape (n, 3)
        Ground reaction force acting on the subject, in N, lab frame: the
        vertical component (y) is positive while someone stands on the
        plate. This is minus the force the plate measures.
    moment : ndarray, shape (n, 3)
        Moment of the ground reaction about the plate's top-surface centre,
        in N*m, lab frame.
    cop : ndarray, shape (n, 3)
        Centre of pressure on the plate surface in m, lab frame; NaN where
        the vertical force is below ``fz_min_n``.
    free_moment : ndarray, shape (n,)
        Vertical free moment about the COP, N*m.
    corners : ndarray, shape (4, 3)
        Plate corners in m, lab frame.
    centre : ndarray, shape (3,)
        Centre of the plate's top surface in m, lab frame.
    fz_min_n : float
        COP threshold on |vertical force|, N.
    zero_offset_n : ndarray, shape (3,) or None, default None
        The plate's unloaded baseline, already removed from ``force`` (N, lab
        frame, same quantity as ``force``: the force as read is
        ``force + zero_offset_n``); None when not estimated.
    zero_offset_n_m : ndarray, shape (3,) or None, default None
        The same for ``moment``, N*m, lab frame.
    zero_n_unloaded : int, default -1
        Unloaded samples the baseline comes from (0: none found, nothing
        removed; -1: not estimated).
    zero_method : str, default ""
        How the unloaded samples were chosen, or why none were.
    recipe : mapping or None, default None
        How the plate was computed from the analog channels (set by the C3D reader:
        ``channels``, ``geometry``, ``moment_to_n_m``, ``zero_guard_samples``, and ``arrays``, the
        arrays it produced): the trial file stores it instead of the arrays and rebuilds them on read
        (``docs/hdf5.md``, ``/raw``). None for a plate made otherwise: its arrays are stored.
    """

    name: str
    plate_type: int
    force: np.ndarray
    moment: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    corners: np.ndarray
    centre: np.ndarray
    fz_min_n: float
    zero_offset_n: np.ndarray | None = None
    zero_offset_n_m: np.ndarray | None = None
    zero_n_unloaded: int = -1
    zero_method: str = ""
    recipe: Mapping[str, object] | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class RefusedPlate:
    """A force plate declared in the file whose geometry is impossible: no stage uses it.

    Parameters
    ----------
    name : str
        ``"fp1"`` ... in FORCE_PLATFORM order.
    plate_type : int
        FORCE_PLATFORM:TYPE.
    reason : str
        Why it was refused (one line).
    corners : ndarray, shape (4, 3)
        Corners as declared, m, C3D frame (not rotated: the frame is unknown).
    channels : ndarray, shape (n_channels,)
        Its analog channels, 0-based indices into ``Trial.analog``.
    """

    name: str
    plate_type: int
    reason: str
    corners: np.ndarray
    channels: np.ndarray


@dataclass(frozen=True)
class Event:
    """A point event.

    Parameters
    ----------
    time : float
        Event time in s, on the motion-capture clock.
    kind : str
        ``"foot_strike"``, ``"foot_off"``, ``"slip_start"``, ``"slip_end"``,
        or, for events copied from a C3D file, its own label.
    side : str
        ``"left"``, ``"right"`` or ``""`` (general).
    source : str, default "c3d"
        Where the event came from: ``"c3d"``, ``"force"``, ``"kinematic"``.
    """

    time: float
    kind: str
    side: str = ""
    source: str = "c3d"


@dataclass(frozen=True)
class Subject:
    """Subject data found in the recording (NaN when unknown).

    Parameters
    ----------
    mass_kg : float
        Body mass in kg.
    height_m : float
        Body height in m.
    name : str
        Subject name or code, possibly empty.
    """

    mass_kg: float = float("nan")
    height_m: float = float("nan")
    name: str = ""


@dataclass(frozen=True)
class Trial:
    """One recording, in SI units and the standard lab frame.

    Parameters
    ----------
    trial_id : str
        Unique identity (BIDS entities or the file stem).
    points : Stream
        Channel ``"xyz"`` of shape (n_frames, n_markers, 3), m, lab frame;
        ``attrs["labels"]`` is the tuple of marker labels.
    analog : Stream or None
        Channel ``"data"`` of shape (n_samples, n_channels), with
        ``attrs["labels"]`` and ``attrs["units"]``; None without analog data.
    forceplates : tuple of ForcePlate
        Plates in the analog stream's time base (``analog.time``).
    events : tuple of Event
        Events stored in the C3D file.
    subject : Subject
        Subject mass and height when the file holds them.
    lab_rotation : ndarray, shape (3, 3)
        Rotation from the C3D frame to the standard lab frame:
        ``x_lab = lab_rotation @ x_c3d``.
    provenance : mapping
        Source files, hashes, reader problems.
    refused_plates : tuple of RefusedPlate, default ()
        Plates declared in the file but refused (impossible geometry); not in
        ``forceplates``, so no stage uses them.
    archive : mapping, default {}
        The C3D's own words behind ``points`` and ``analog`` (set by the C3D reader, checked to give
        them back bit for bit; ``slippipe.io.c3d.archive_words``), which the trial file stores in
        their place. Empty for a trial made otherwise: its SI arrays are stored.
    """

    trial_id: str
    points: Stream
    analog: Stream | None
    forceplates: tuple[ForcePlate, ...]
    events: tuple[Event, ...]
    subject: Subject
    lab_rotation: np.ndarray
    provenance: Mapping[str, object] = field(default_factory=dict)
    refused_plates: tuple[RefusedPlate, ...] = ()
    archive: Mapping[str, object] = field(default_factory=dict, compare=False, repr=False)

    @property
    def marker_labels(self) -> tuple[str, ...]:
        """Marker labels, in the order of ``points.channels['xyz']``."""
        return tuple(self.points.attrs.get("labels", ()))

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker.

        Parameters
        ----------
        label : str
            Marker label (exact; see :func:`slippipe.gait.sagittal` helpers for
            prefix-tolerant lookup).

        Returns
        -------
        xyz : ndarray, shape (n_frames, 3)
            Position in m, lab frame; NaN where the marker was not seen.

        Raises
        ------
        KeyError
            If the trial has no marker of that label.
        """
        labels = self.marker_labels
        try:
            i = labels.index(label)
        except ValueError:
            raise KeyError(label) from None
        return self.points.channels["xyz"].data[:, i, :]


@dataclass(frozen=True)
class Table:
    """A table: named columns of equal length (one row per step, per fit...).

    Stored in HDF5 as a group with one 1-D dataset per column and the
    attribute ``columns`` giving their order, so that
    ``pandas.DataFrame({c: g[c][()] for c in g.attrs["columns"]})`` reads it.

    Parameters
    ----------
    columns : mapping of str to ndarray
        Column arrays, all of the same length; strings are allowed.
    units : mapping of str to str, default {}
        Unit per column (``"1"`` or missing for dimensionless and text).
    attrs : mapping, default {}
        Table attributes.
    """

    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str] = field(default_factory=dict)
    attrs: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        lengths = {k: len(v) for k, v in self.columns.items()}
        if len(set(lengths.values())) > 1:
            raise ShapeError(f"table columns differ in length: {lengths}")

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return next(iter(len(v) for v in self.columns.values()), 0)

    def to_pandas(self):
        """Return the table as a :class:`pandas.DataFrame`."""
        import pandas as pd

        return pd.DataFrame({k: np.asarray(v) for k, v in self.columns.items()})


Node = Union["Group", Channel, Table]


@dataclass
class Group:
    """A tree of datasets and tables with attributes: one HDF5 group.

    Parameters
    ----------
    items : dict of str to Group, Channel or Table, default {}
        Children.
    attrs : dict, default {}
        Group attributes; numbers, strings, arrays, or dicts (stored as JSON).
    """

    items: dict[str, Node] = field(default_factory=dict)
    attrs: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, path: str) -> Node:
        node: Node = self
        for part in path.strip("/").split("/"):
            if not isinstance(node, Group):
                raise KeyError(path)
            node = node.items[part]
        return node

    def __contains__(self, path: str) -> bool:
        try:
            self[path]
        except KeyError:
            return False
        return True
