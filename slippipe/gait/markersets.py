"""Marker sets: which markers define the pelvis, joint centres, heel, toe and trunk.

A marker set maps *keys* to marker labels. Keys are grouped by segment:

``pelvis.asis_left``, ``pelvis.asis_right``, ``pelvis.posterior``
    Anterior superior iliac spines and the posterior pelvis (the mean of the
    two PSIS markers or the sacral marker).
``trunk.top``
    A point on the upper trunk (default: the mean of C7 and CLAV); the HAT
    segment runs from the mid-hip point to it.
``<side>.knee_lateral``, ``<side>.knee_medial``, ``<side>.ankle_lateral``,
``<side>.ankle_medial``, ``<side>.heel``, ``<side>.toe``
    Per side (``left``/``right``); medial markers are always optional.

Each key lists *alternatives* in order of preference; an alternative is one
or more labels whose mean position is used (``["LPSI", "RPSI"]`` is the
mid-PSIS point). The first alternative whose labels are all in the trial is
taken; with marker data at hand, an alternative whose markers are never
visible is passed over (a labelled but empty medial marker, PSIS markers
replaced by SACR). Keys named in ``optional`` may be absent.

The built-in set is Vicon Plug-in Gait (``slippipe/data/markersets/
plug-in-gait.json``). Other sets come from a JSON or TOML file with the same
layout::

    name = "my-lab"
    optional = ["trunk.top"]
    [pelvis]
    asis_left = "L_ASIS"
    asis_right = "R_ASIS"
    posterior = [["L_PSIS", "R_PSIS"], ["SACRUM"]]
    [left]
    knee_lateral = "L_LFC"
    ...

Labels are matched tolerantly: an exact match first, then the part after the
last ``:`` (``"Subject:LASI"`` matches ``LASI``), then case-insensitively.
When a label occurs twice (some exports duplicate markers), the copy with the
most visible frames is used.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputFileError, MarkerSetError, ShapeError

__all__ = [
    "MarkerSet",
    "ResolvedMarkers",
    "SEGMENT_KEYS",
    "KEYS_KINEMATICS",
    "KEYS_EVENTS",
    "KEYS_FEET",
    "default_markerset",
    "load_markerset",
    "find_label",
    "resolve_markers",
    "markerset_from_mapping",
    "ALWAYS_OPTIONAL",
]

#: Every key a marker set can define, by group.
SEGMENT_KEYS: dict[str, tuple[str, ...]] = {
    "pelvis": ("asis_left", "asis_right", "posterior"),
    "trunk": ("top",),
    "left": ("knee_lateral", "knee_medial", "ankle_lateral", "ankle_medial", "heel", "toe"),
    "right": ("knee_lateral", "knee_medial", "ankle_lateral", "ankle_medial", "heel", "toe"),
}

_ALL_KEYS = tuple(f"{g}.{k}" for g, ks in SEGMENT_KEYS.items() for k in ks)

#: Keys that are always optional (the joint centre then comes from the lateral marker).
ALWAYS_OPTIONAL = frozenset(f"{s}.{j}_medial" for s in ("left", "right") for j in ("knee", "ankle"))

#: Keys used by :func:`slippipe.gait.sagittal.compute_kinematics`.
KEYS_KINEMATICS: tuple[str, ...] = _ALL_KEYS
#: Keys used by kinematic event detection (Zeni et al. 2008).
KEYS_EVENTS: tuple[str, ...] = (
    "pelvis.asis_left", "pelvis.asis_right", "pelvis.posterior",
    "left.heel", "left.toe", "right.heel", "right.toe",
)
#: Keys used to assign force-plate contacts to a foot.
KEYS_FEET: tuple[str, ...] = ("left.heel", "left.toe", "right.heel", "right.toe")

_BUILTIN = {"plug-in-gait": "plug-in-gait.json", "pig": "plug-in-gait.json"}


@dataclass(frozen=True)
class MarkerSet:
    """A mapping from marker-set keys to label alternatives.

    Parameters
    ----------
    name : str
        Name of the set (``"plug-in-gait"``).
    entries : mapping of str to tuple of tuple of str
        ``key -> alternatives``; each alternative is a tuple of labels whose
        mean position is used.
    optional : frozenset of str
        Keys that may be missing from a trial.
    source : str
        Where the set was loaded from (``"builtin:plug-in-gait"`` or a path).
    """

    name: str
    entries: Mapping[str, tuple[tuple[str, ...], ...]]
    optional: frozenset[str] = frozenset()
    source: str = ""

    def describe(self, key: str) -> str:
        """Human-readable alternatives of one key, e.g. ``'LPSI+RPSI or SACR'``."""
        alts = self.entries.get(key, ())
        return " or ".join("+".join(a) for a in alts) if alts else "(not defined)"

    def to_attrs(self) -> dict[str, object]:
        """The set as a JSON-able dict, for HDF5 attributes."""
        return {
            "name": self.name,
            "source": self.source,
            "entries": {k: [list(a) for a in v] for k, v in self.entries.items()},
            "optional": sorted(self.optional),
        }


@dataclass(frozen=True)
class ResolvedMarkers:
    """Marker-set keys resolved against one trial's labels.

    Parameters
    ----------
    markerset : MarkerSet
        The set that was resolved.
    indices : mapping of str to tuple of int
        ``key -> marker indices`` (into the trial's point array) of the
        alternative that was found; optional keys that were not found are
        absent.
    labels : mapping of str to tuple of str
        ``key -> trial labels`` used, in the same order as ``indices``.
    """

    markerset: MarkerSet
    indices: Mapping[str, tuple[int, ...]]
    labels: Mapping[str, tuple[str, ...]]

    def has(self, key: str) -> bool:
        """Whether a key was found in the trial.

        Parameters
        ----------
        key : str
            Marker-set key (``"left.knee_medial"``).

        Returns
        -------
        bool
        """
        return key in self.indices

    def position(self, xyz: np.ndarray, key: str) -> np.ndarray:
        """Mean position of the markers of one key.

        Parameters
        ----------
        xyz : ndarray, shape (n_frames, n_markers, 3)
            Marker positions in m, lab frame (the trial's point array, or a
            filtered copy of it).
        key : str
            A resolved key.

        Returns
        -------
        ndarray, shape (n_frames, 3)
            Position in m, lab frame; NaN where any of its markers is NaN.

        Raises
        ------
        KeyError
            If ``key`` was not resolved.
        """
        idx = self.indices[key]
        return np.mean(xyz[:, list(idx), :], axis=1)

    def used_indices(self) -> list[int]:
        """Sorted marker indices used by any resolved key."""
        return sorted({i for idx in self.indices.values() for i in idx})

    def to_attrs(self) -> dict[str, object]:
        """Resolved labels as a JSON-able dict, for HDF5 attributes."""
        return {k: list(v) for k, v in self.labels.items()}


def _normalise_alternatives(value, key: str, source: str) -> tuple[tuple[str, ...], ...]:
    if isinstance(value, str):
        return ((value,),)
    if isinstance(value, Sequence) and value and all(isinstance(v, str) for v in value):
        return (tuple(value),)
    if isinstance(value, Sequence) and value and all(
        isinstance(v, Sequence) and not isinstance(v, str) and v and all(isinstance(x, str) for x in v)
        for v in value
    ):
        return tuple(tuple(v) for v in value)
    raise InputFileError(
        source, key,
        f"expected a label, a list of labels or a list of label lists, got {value!r}.",
        'Write e.g. "LASI", ["LPSI", "RPSI"] or [["LPSI", "RPSI"], ["SACR"]].',
    )


def markerset_from_mapping(mapping: Mapping[str, object], *, source: str = "<mapping>") -> MarkerSet:
    """Build a :class:`MarkerSet` from a parsed JSON/TOML mapping.

    Parameters
    ----------
    mapping : mapping
        Top-level keys ``name``, ``pelvis``, ``trunk``, ``left``, ``right``,
        ``optional`` (and free-text ``description``, ``format_version``).
    source : str, default "<mapping>"
        Where the mapping came from, for error messages.

    Returns
    -------
    MarkerSet

    Raises
    ------
    InputFileError
        If a group or key is unknown or a value has the wrong type.
    """
    allowed_top = set(SEGMENT_KEYS) | {"name", "optional", "description", "format_version", "source"}
    unknown = sorted(set(mapping) - allowed_top)
    if unknown:
        raise InputFileError(source, unknown[0], f"unknown top-level entry; allowed: {sorted(allowed_top)}.")
    entries: dict[str, tuple[tuple[str, ...], ...]] = {}
    for group, keys in SEGMENT_KEYS.items():
        sub = mapping.get(group, {})
        if not isinstance(sub, Mapping):
            raise InputFileError(source, group, f"expected a table of keys {list(keys)}, got {type(sub).__name__}.")
        bad = sorted(set(sub) - set(keys))
        if bad:
            raise InputFileError(source, f"{group}.{bad[0]}", f"unknown key; allowed in [{group}]: {list(keys)}.")
        for k, v in sub.items():
            entries[f"{group}.{k}"] = _normalise_alternatives(v, f"{group}.{k}", source)
    optional = mapping.get("optional", [])
    if isinstance(optional, str) or not all(isinstance(o, str) for o in optional):
        raise InputFileError(source, "optional", f"expected a list of keys, got {optional!r}.")
    bad_opt = sorted(set(optional) - set(_ALL_KEYS))
    if bad_opt:
        raise InputFileError(source, "optional", f"unknown key {bad_opt[0]!r}; keys are {list(_ALL_KEYS)}.")
    name = str(mapping.get("name", Path(source).stem if source else "custom"))
    return MarkerSet(name=name, entries=entries, optional=frozenset(optional), source=source)


def default_markerset() -> MarkerSet:
    """The built-in Plug-in Gait marker set (lower body and trunk)."""
    return load_markerset("plug-in-gait")


def load_markerset(spec: "str | os.PathLike | Mapping | MarkerSet | None" = None) -> MarkerSet:
    """Load a marker set.

    Parameters
    ----------
    spec : str, path, mapping, MarkerSet or None, default None
        ``None`` or ``"plug-in-gait"`` (alias ``"pig"``) for the built-in
        set; a path to a ``.json`` or ``.toml`` mapping file; an already
        parsed mapping; or a :class:`MarkerSet` (returned as is).

    Returns
    -------
    MarkerSet

    Raises
    ------
    InputFileError
        If the file cannot be read or parsed, or its content is invalid.
    """
    if isinstance(spec, MarkerSet):
        return spec
    if spec is None:
        spec = "plug-in-gait"
    if isinstance(spec, Mapping):
        return markerset_from_mapping(spec)
    text_spec = os.fspath(spec)
    if text_spec.lower() in _BUILTIN:
        res = resources.files("slippipe").joinpath("data", "markersets", _BUILTIN[text_spec.lower()])
        data = json.loads(res.read_text(encoding="utf-8"))
        ms = markerset_from_mapping(data, source=f"builtin:{data.get('name', text_spec)}")
        return ms
    path = Path(text_spec)
    if not path.is_file():
        raise InputFileError(
            path, "marker set", "no such file and not a built-in marker set.",
            f"Built-in sets: {sorted(_BUILTIN)}; or give a .json/.toml mapping file.",
        )
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            data = json.loads(path.read_text(encoding="utf-8"))
        elif suffix == ".toml":
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        else:
            raise InputFileError(path, "suffix", f"expected .json or .toml, got {suffix!r}.")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputFileError(path, "syntax", f"cannot parse: {exc}.") from exc
    if not isinstance(data, Mapping):
        raise InputFileError(path, "top level", "expected a table/object.")
    return markerset_from_mapping(data, source=str(path))


def _strip(label: str) -> str:
    return label.rsplit(":", 1)[-1].strip()


def find_label(labels: Sequence[str], name: str, *, xyz: np.ndarray | None = None) -> int | None:
    """Index of a marker label, tolerant to subject prefixes and case.

    Parameters
    ----------
    labels : sequence of str
        The trial's marker labels.
    name : str
        The label wanted (``"LASI"``).
    xyz : ndarray, shape (n_frames, n_markers, 3), optional
        Marker positions; when several labels match, the one with the most
        non-NaN frames is chosen.

    Returns
    -------
    int or None
        Index into ``labels``, or None when nothing matches.
    """
    for test in (
        lambda lab: lab == name,
        lambda lab: _strip(lab) == name,
        lambda lab: _strip(lab).lower() == name.lower(),
    ):
        hits = [i for i, lab in enumerate(labels) if test(lab)]
        if hits:
            if len(hits) > 1 and xyz is not None:
                counts = [int(np.sum(np.all(np.isfinite(xyz[:, i, :]), axis=1))) for i in hits]
                return hits[int(np.argmax(counts))]
            return hits[0]
    return None


def _visible(xyz: np.ndarray, i: int) -> bool:
    return bool(np.any(np.all(np.isfinite(xyz[:, i, :]), axis=1)))


def resolve_markers(
    labels: Sequence[str],
    markerset: "MarkerSet | str | os.PathLike | Mapping | None" = None,
    *,
    keys: Iterable[str] = KEYS_KINEMATICS,
    xyz: np.ndarray | None = None,
    trial_id: str = "",
) -> ResolvedMarkers:
    """Find the markers of a marker set in a trial.

    Parameters
    ----------
    labels : sequence of str
        The trial's marker labels (``Trial.marker_labels``).
    markerset : MarkerSet, str, path, mapping or None, default None
        See :func:`load_markerset`; None is Plug-in Gait.
    keys : iterable of str, default KEYS_KINEMATICS
        Keys needed. Optional keys of the set that are missing are skipped;
        any other missing key is an error.
    xyz : ndarray, shape (n_frames, n_markers, 3), optional
        Marker positions, used to choose between duplicate labels and to pass
        over alternatives that are never visible (an optional key whose only
        labelled alternative is never visible counts as absent).
    trial_id : str, default ""
        Named in the error message.

    Returns
    -------
    ResolvedMarkers

    Raises
    ------
    MarkerSetError
        Listing every missing required key, with the labels it needs, in one
        message.
    ShapeError
        If ``xyz`` does not have one column per label.
    """
    ms = load_markerset(markerset)
    labels = list(labels)
    if xyz is not None and (xyz.ndim != 3 or xyz.shape[1] != len(labels)):
        raise ShapeError(f"xyz must be (n_frames, {len(labels)}, 3), got {xyz.shape}")
    indices: dict[str, tuple[int, ...]] = {}
    used: dict[str, tuple[str, ...]] = {}
    missing: list[str] = []
    for key in keys:
        if key not in _ALL_KEYS:
            raise MarkerSetError(f"unknown marker-set key {key!r}; keys are {list(_ALL_KEYS)}")
        alts = ms.entries.get(key, ())
        found = None
        fallback = None
        for alt in alts:
            idx = [find_label(labels, name, xyz=xyz) for name in alt]
            if all(i is not None for i in idx):
                cand = tuple(int(i) for i in idx)
                if xyz is None or all(_visible(xyz, i) for i in cand):
                    found = cand
                    break
                fallback = fallback or cand
        if found is None and fallback is not None and key not in ms.optional:
            found = fallback  # labelled but never visible: resolved, all NaN (reported by the gap report)
        if found is not None:
            indices[key] = found
            used[key] = tuple(labels[i] for i in found)
        elif key not in ms.optional and key not in ALWAYS_OPTIONAL:
            missing.append(key)
    if missing:
        need = "; ".join(f"{k} needs {ms.describe(k)}" for k in missing)
        where = f"trial {trial_id!r}: " if trial_id else ""
        shown = ", ".join(labels[:30]) + (" ..." if len(labels) > 30 else "")
        raise MarkerSetError(
            f"{where}marker set {ms.name!r} ({ms.source}) is missing markers: {need}. "
            f"Trial labels: {shown or '(none)'}. Use a marker-set mapping file (JSON/TOML) that names this "
            f"trial's markers."
        )
    return ResolvedMarkers(markerset=ms, indices=indices, labels=used)
