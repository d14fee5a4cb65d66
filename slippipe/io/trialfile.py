"""Reading trial files back: :func:`open_trial`, provenance and staleness.

:func:`open_trial` is the one reader of a trial file. It gives the trial's
parts as the objects the stages produce (:class:`~slippipe.trial.Trial` for
the raw data, :class:`~slippipe.trial.Group` trees, pandas DataFrames for the
tables), with their units and frames, and says which groups are stale: a
group is stale when a group it was computed from has changed since (its
content digest differs from the one recorded in the group's ``inputs``), or
when one of its inputs is itself stale or gone.

:func:`raw_groups` and :func:`trial_from_groups` are the two directions
between the in-memory :class:`~slippipe.trial.Trial` and the ``/raw`` group.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..errors import InputFileError
from ..trial import Channel, Event, ForcePlate, Group, RefusedPlate, Stream, Subject, Table, Trial
from .hdf5 import DIGEST_VERSION, _read_attrs, _read_node, check_format, group_digest, stored_digests
from .rawcodec import (DECODED_RAW, analog_word_channels, plate_arrays, plate_recipe_channels,
                       point_word_channels, decode_raw, decode_raw_part)

__all__ = ["open_trial", "TrialFile", "raw_groups", "trial_from_groups", "decode_raw", "decode_raw_part", "find_stale",
           "STEP_JOIN_TOLERANCE_S"]

#: A kinetics per-step row joins a step when their strike times differ by less than this (s).
STEP_JOIN_TOLERANCE_S = 0.06


# ------------------------------------------------------------------------------------------------
# /raw <-> Trial
# ------------------------------------------------------------------------------------------------

def raw_groups(trial: Trial) -> dict[str, Group]:
    """The ``/raw`` group of a trial (documented in ``docs/hdf5.md``).

    Parameters
    ----------
    trial : Trial
        As read by :func:`slippipe.io.c3d.read_trial`.

    Returns
    -------
    dict of str to Group
        ``{"raw": ...}``, with ``/raw/points``, ``/raw/analog``,
        ``/raw/forceplates`` and ``/raw/events`` (the C3D's own events).
    """
    pts = trial.points
    p_items: dict = {"time": Channel(pts.time, "s", None, (), {"first_frame": int(pts.attrs.get("first_frame", 1))})}
    for name, ch in pts.channels.items():
        p_items[name] = ch
    arch = trial.archive or {}
    words = arch.get("points")
    if words is not None and "xyz" in pts.channels and words["for"] is pts.channels["xyz"].data:
        p_items.update(point_word_channels(words, pts.channels["xyz"], pts.channels.get("residual")))
    p_items["labels"] = Channel(np.asarray(trial.marker_labels, dtype=object), "1")
    points = Group(p_items, {"rate_hz": float(pts.rate_hz), "n_frames": pts.n_samples, "clock": "mocap",
                             "first_frame": int(pts.attrs.get("first_frame", 1))})
    raw_items: dict = {"points": points}
    a_words = arch.get("analog")
    if trial.analog is not None:
        a = trial.analog
        data = a.channels["data"]
        if a_words is not None and a_words["for"] is not data.data:
            a_words = None
        a_items = {"time": Channel(a.time, "s")}
        if a_words is None:
            a_items["data"] = Channel(data.data, "mixed", None, (), {"units": list(data.attrs["units"]),
                                                                     "orig_units": list(data.attrs["orig_units"])})
        else:
            a_items.update(analog_word_channels(a_words, data))
        a_items["labels"] = Channel(np.asarray(data.attrs["labels"], dtype=object), "1")
        a_items["units"] = Channel(np.asarray(data.attrs["units"], dtype=object), "1")
        raw_items["analog"] = Group(a_items, {"rate_hz": float(a.rate_hz), "n_samples": a.n_samples, "clock": "mocap",
                                              "first_frame": int(a.attrs.get("first_frame", 1))})
    fps: dict = {}
    for fp in trial.forceplates:
        zero_attrs = {} if fp.zero_offset_n is None else {
            "zero_offset_n": [float(x) for x in fp.zero_offset_n], "zero_offset_n_unit": "N",
            "zero_offset_n_m": [float(x) for x in fp.zero_offset_n_m], "zero_offset_n_m_unit": "N*m",
            "zero_offset_frame": "lab", "zero_offset_n_unloaded": int(fp.zero_n_unloaded),
            "zero_offset_method": fp.zero_method,
            "zero_offset_note": "removed from force and moment (and so from cop, free_moment): as read = stored + "
                                "offset; /raw/analog/data is as read"}
        recipe = fp.recipe
        if a_words is None or recipe is None or any(x is not y for x, y in zip(
                recipe.get("arrays", ()), (fp.force, fp.moment, fp.cop, fp.free_moment))):
            items, extra = plate_arrays(fp), {}
        else:
            items, extra = plate_recipe_channels(recipe), {"moment_to_n_m": float(recipe["moment_to_n_m"]),
                                                            "zero_guard_samples": int(recipe["zero_guard_samples"]),
                                                            "rebuilt_from": "/raw/analog"}
        items["corners"] = Channel(fp.corners, "m", "lab", ("x", "y", "z"))
        items["centre"] = Channel(fp.centre, "m", "lab", ("x", "y", "z"))
        fps[fp.name] = Group(items, {"plate_type": int(fp.plate_type), "fz_min_n": float(fp.fz_min_n),
                                     "time": "/raw/analog/time", **extra, **zero_attrs})
    raw_items["forceplates"] = Group(fps, {"n_plates": len(fps)})
    if trial.refused_plates:
        raw_items["refused_forceplates"] = Group({rp.name: Group({
            "corners": Channel(np.asarray(rp.corners, dtype=float), "m", "c3d", ("x", "y", "z")),
            "channels": Channel(np.asarray(rp.channels, dtype=np.int64), "1", None, (),
                                {"description": "0-based columns of /raw/analog/data"}),
        }, {"refused": True, "reason": rp.reason, "plate_type": int(rp.plate_type)}) for rp in trial.refused_plates},
            {"n_plates": len(trial.refused_plates), "description": "declared plates of impossible geometry: no stage "
                                                                    "uses them"})
    ev = trial.events
    raw_items["events"] = Table({
        "time": np.array([e.time for e in ev], dtype=float),
        "kind": np.array([e.kind for e in ev], dtype=object),
        "side": np.array([e.side for e in ev], dtype=object),
        "source": np.array([e.source for e in ev], dtype=object),
    }, {"time": "s"}, {"clock": "mocap", "description": "events stored in the C3D file, as read"})
    return {"raw": Group(raw_items, {"created_by": "slippipe.io.c3d.read_trial"})}


def trial_from_groups(raw: Group, root: dict) -> Trial:
    """Rebuild the :class:`~slippipe.trial.Trial` from a ``/raw`` group and the root attributes.

    The inverse of :func:`raw_groups` (with :func:`slippipe.io.c3d.read_trial`'s
    provenance taken from the root attributes).

    Parameters
    ----------
    raw : Group
        The ``/raw`` group, as read back.
    root : dict
        Root attributes of the trial file.

    Returns
    -------
    Trial
    """
    raw = decode_raw(raw, root)
    p = raw["points"]
    labels = [str(x) for x in np.asarray(p["labels"].data).ravel()]
    channels = {k: v for k, v in p.items.items() if k not in ("time", "labels") and isinstance(v, Channel)}
    points = Stream(np.asarray(p["time"].data, dtype=float), channels, float(p.attrs.get("rate_hz", np.nan)),
                    {"labels": labels, "first_frame": int(p.attrs.get("first_frame", 1)), "clock": "mocap"})
    analog = None
    if "analog" in raw.items:
        a = raw["analog"]
        d = a["data"]
        alabels = [str(x) for x in np.asarray(a["labels"].data).ravel()]
        units = list(d.attrs.get("units", [str(x) for x in np.asarray(a["units"].data).ravel()]))
        data = Channel(d.data, d.unit, d.frame, d.components,
                       {"labels": alabels, "units": units, "orig_units": list(d.attrs.get("orig_units", units))})
        analog = Stream(np.asarray(a["time"].data, dtype=float), {"data": data}, float(a.attrs.get("rate_hz", np.nan)),
                        {"labels": alabels, "units": units, "first_frame": int(a.attrs.get("first_frame", 1)),
                         "clock": "mocap"})
    plates = []
    fps = raw.items.get("forceplates")
    if isinstance(fps, Group):
        for name, g in fps.items.items():
            zero = g.attrs.get("zero_offset_n")
            zero_m = g.attrs.get("zero_offset_n_m")
            plates.append(ForcePlate(name, int(g.attrs.get("plate_type", 0)), g["force"].data, g["moment"].data,
                                     g["cop"].data, g["free_moment"].data, g["corners"].data, g["centre"].data,
                                     float(g.attrs.get("fz_min_n", 20.0)),
                                     None if zero is None else np.asarray(zero, dtype=float),
                                     None if zero_m is None else np.asarray(zero_m, dtype=float),
                                     int(g.attrs.get("zero_offset_n_unloaded", -1)),
                                     str(g.attrs.get("zero_offset_method", ""))))
    refused = []
    rfs = raw.items.get("refused_forceplates")
    if isinstance(rfs, Group):
        for name, g in rfs.items.items():
            refused.append(RefusedPlate(name, int(g.attrs.get("plate_type", 0)), str(g.attrs.get("reason", "")),
                                        g["corners"].data, g["channels"].data))
    events = []
    ev = raw.items.get("events")
    if isinstance(ev, Table):
        c = ev.columns
        for i in range(ev.n_rows):
            events.append(Event(float(c["time"][i]), str(c["kind"][i]), str(c["side"][i]), str(c["source"][i])))
    mass = root.get("subject_mass_kg")
    height = root.get("subject_height_m")
    subject = Subject(float(mass) if isinstance(mass, (int, float)) else float("nan"),
                      float(height) if isinstance(height, (int, float)) else float("nan"),
                      str(root.get("subject_name", "")))
    lab_frame = root.get("lab_frame") or {}
    provenance = {"source_file": next((s.get("path", "") for s in root.get("source_files") or []
                                       if isinstance(s, dict) and s.get("kind") == "c3d"), ""),
                  "processor": root.get("c3d_processor", ""), "storage": root.get("c3d_storage", ""),
                  "first_frame": int(root.get("c3d_first_frame", 1)), "problems": list(root.get("problems") or []),
                  "lab_frame": lab_frame, "manufacturer": root.get("manufacturer", "")}
    rot = np.asarray(root.get("lab_rotation", np.eye(3)), dtype=float)
    return Trial(str(root.get("trial_id", "")), points, analog, tuple(plates), tuple(events), subject, rot, provenance,
                 tuple(refused))


# ------------------------------------------------------------------------------------------------
# staleness
# ------------------------------------------------------------------------------------------------

def find_stale(f: h5py.File) -> dict[str, str]:
    """Stale groups of an open trial file, with the reason.

    A group records the groups it was computed from, with their content
    digests, in its ``inputs`` attribute. It is stale when an input is gone,
    when an input's digest differs from the recorded one, or when an input is
    itself stale. The digests are those stored in the file when it was written, when it has not been
    modified since (:func:`slippipe.io.hdf5.stored_digests`); otherwise the groups are hashed.

    Parameters
    ----------
    f : h5py.File

    Returns
    -------
    dict of str to str
        Group name to reason; empty when nothing is stale.
    """
    digests: dict[str, str] = stored_digests(f)    # a file unchanged since it was written: digests stored then

    def digest(name):
        if name not in digests:
            digests[name] = group_digest(f[name])
        return digests[name]

    records = {}
    for key in f.keys():
        try:
            attrs = _read_attrs(f[key])
        except InputFileError:
            continue
        inputs = attrs.get("inputs")
        if isinstance(inputs, list):
            records[key] = [i for i in inputs if isinstance(i, dict) and "group" in i]
    stale: dict[str, str] = {}
    for key, inputs in records.items():
        for item in inputs:
            name = str(item["group"])
            if name not in f:
                stale[key] = f"its input /{name} is gone"
                break
            if item.get("digest_version", DIGEST_VERSION) != DIGEST_VERSION:
                continue  # recorded with another digest definition: cannot be compared, not called stale
            if item.get("digest") and digest(name) != item["digest"]:
                stale[key] = f"its input /{name} changed after it was computed"
                break
    changed = True
    while changed:
        changed = False
        for key, inputs in records.items():
            if key in stale:
                continue
            for item in inputs:
                if str(item["group"]) in stale:
                    stale[key] = f"its input /{item['group']} is stale"
                    changed = True
                    break
    return stale


# ------------------------------------------------------------------------------------------------
# the reader
# ------------------------------------------------------------------------------------------------

class TrialFile:
    """A trial file opened read-only (use :func:`open_trial`).

    Attributes
    ----------
    path : Path
        The file.
    root : dict
        Root attributes (``trial_id``, ``subject_mass_kg``, ``lab_rotation``, ``problems``...).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.root = check_format(self.path)
        try:
            self._f = h5py.File(self.path, "r")
        except OSError as exc:
            raise InputFileError(self.path, "file", f"cannot be opened ({exc}).", "Re-create it with ingest.") from None
        self._cache: dict[str, Any] = {}
        self._stale: dict[str, str] | None = None
        self._trial: Trial | None = None

    # context manager -----------------------------------------------------------------------------
    def __enter__(self) -> "TrialFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        if self._f is not None:
            self._f.close()
            self._f = None

    def __repr__(self) -> str:
        return f"<TrialFile {self.root.get('trial_id', '')!r}: groups {self.groups}>"

    # groups --------------------------------------------------------------------------------------
    @property
    def groups(self) -> list[str]:
        """Top-level groups, in file order."""
        return list(self._f.keys())

    def has(self, name: str) -> bool:
        """Whether the file has group (or dataset) `name`; under ``/raw``, as :meth:`group` gives it
        (``raw/forceplates/fp1/force`` is rebuilt on read in format 3, not stored)."""
        key = name.strip("/")
        if key in self._f:
            return True
        parts = key.split("/")
        if len(parts) > 2 and parts[0] == "raw" and parts[1] in DECODED_RAW and f"raw/{parts[1]}" in self._f:
            try:
                self._raw_node(parts)
            except InputFileError:
                return False
            return True
        return False

    def group(self, name: str):
        """Group `name` as the stages produce it (:class:`Group`, :class:`Table` or :class:`Channel`).

        Raises
        ------
        InputFileError
            If the file has no such group, or it is damaged.
        """
        key = name.strip("/")
        parts = key.split("/")
        if parts[0] == "raw" and (len(parts) == 1 or parts[1] in DECODED_RAW):
            return self._raw_node(parts)
        if key not in self._cache:
            if key not in self._f:
                raise InputFileError(self.path, f"/{key}", "is missing.",
                                     "Run the stage that writes it (slippipe ingest / validate).")
            try:
                self._cache[key] = _read_node(self._f[key])
            except InputFileError:
                raise
            except (OSError, KeyError, ValueError, TypeError) as exc:
                raise InputFileError(self.path, f"/{key}", f"cannot be read ({type(exc).__name__}: {exc}).",
                                     "The file is damaged; re-create it.") from None
        return self._cache[key]

    def _stored(self, key: str):
        """Group `key` as stored (no decoding), read once."""
        skey = "stored:" + key
        if skey not in self._cache:
            if key not in self._f:
                raise InputFileError(self.path, f"/{key}", "is missing.",
                                     "Run the stage that writes it (slippipe ingest / validate).")
            try:
                self._cache[skey] = _read_node(self._f[key])
            except InputFileError:
                raise
            except (OSError, KeyError, ValueError, TypeError) as exc:
                raise InputFileError(self.path, f"/{key}", f"cannot be read ({type(exc).__name__}: {exc}).",
                                     "The file is damaged; re-create it.") from None
        return self._cache[skey]

    def _raw_node(self, parts: list[str]):
        """``/raw`` or a node under its decoded parts, in SI (:func:`decode_raw_part`), decoded once per part."""
        if len(parts) == 1:
            if "raw" not in self._cache:
                if "raw" not in self._f:
                    raise InputFileError(self.path, "/raw", "is missing.", "Re-create the file with `slippipe ingest`.")
                items = {k: (self._raw_node(["raw", k]) if k in DECODED_RAW else self._stored(f"raw/{k}"))
                         for k in self._f["raw"].keys()}
                self._cache["raw"] = Group(items, self.attrs("raw"))
            return self._cache["raw"]
        top = f"raw/{parts[1]}"
        if top not in self._cache:
            rot = np.asarray(self.root.get("lab_rotation", np.eye(3)), dtype=float)
            stored = (lambda k: self._stored(f"raw/{k}") if f"raw/{k}" in self._f else None)
            try:
                self._cache[top] = decode_raw_part(parts[1], self._stored(top), stored, rot)
            except InputFileError as exc:
                raise InputFileError(self.path, exc.field, exc.problem, exc.hint) from None
            except (KeyError, ValueError, TypeError, IndexError) as exc:
                raise InputFileError(self.path, f"/{top}", f"cannot be decoded ({type(exc).__name__}: {exc}).",
                                     "The file is damaged; re-ingest the trial with --force.") from None
        node = self._cache[top]
        for i, part in enumerate(parts[2:], start=2):
            if not isinstance(node, Group) or part not in node.items:
                raise InputFileError(self.path, "/" + "/".join(parts[:i + 1]), "is missing.",
                                     "Re-create the file with `slippipe ingest --force`.")
            node = node.items[part]
        return node

    def get(self, name: str):
        """Group `name`, or None when absent."""
        return self.group(name) if self.has(name) else None

    def attrs(self, name: str) -> dict:
        """Attributes of group `name` (decoded), without reading its datasets."""
        return _read_attrs(self._f[name.strip("/")])

    # provenance ----------------------------------------------------------------------------------
    @property
    def stale(self) -> dict[str, str]:
        """Stale groups with the reason (see :func:`find_stale`)."""
        if self._stale is None:
            self._stale = find_stale(self._f)
        return self._stale

    @property
    def stages(self) -> dict[str, dict]:
        """Provenance of every stage group: ``{group: {stage, stage_version, slippipe_version, created, stage_params, inputs}}``."""
        out = {}
        for key in self._f.keys():
            attrs = self.attrs(key)
            if "stage" in attrs:
                out[key] = {k: attrs.get(k) for k in ("stage", "stage_version", "slippipe_version", "created",
                                                      "stage_params", "inputs")}
        return out

    # typed views ---------------------------------------------------------------------------------
    @property
    def trial(self) -> Trial:
        """The raw trial (points, analog, force plates, the C3D's events, subject), as ``read_trial`` gave it."""
        if self._trial is None:
            self._trial = trial_from_groups(self.group("raw"), self.root)
        return self._trial

    @property
    def points(self) -> Stream:
        """Marker trajectories: channel ``xyz`` (frames, markers, 3), m, lab frame; ``attrs["labels"]``."""
        return self.trial.points

    @property
    def forceplates(self) -> tuple[ForcePlate, ...]:
        """Force plates (lab frame, on the analog clock)."""
        return self.trial.forceplates

    def _frame(self, name: str):
        node = self.get(name)
        if node is None:
            return None
        if isinstance(node, Table):
            return node.to_pandas()
        raise InputFileError(self.path, f"/{name}", "is not a table.", "The file is damaged; re-create it.")

    @property
    def events(self):
        """``/events`` as a DataFrame (time s, kind, side, source), or None before the events stage."""
        return self._frame("events")

    @property
    def phases(self):
        """``/phases`` as a DataFrame (one row per frame: time, phase, stance side...), or None."""
        node = self.get("phases")
        if node is None:
            return None
        import pandas as pd

        if isinstance(node, Table):
            return node.to_pandas()
        cols = {k: np.asarray(v.data) for k, v in node.items.items()
                if isinstance(v, Channel) and np.asarray(v.data).ndim == 1}
        lengths = {len(v) for v in cols.values()}
        if len(lengths) > 1:  # keep the per-frame columns (those as long as time)
            n = len(cols.get("time", next(iter(cols.values()))))
            cols = {k: v for k, v in cols.items() if len(v) == n}
        return pd.DataFrame(cols)

    @property
    def steps(self):
        """``/steps`` joined with the kinetics per-step RCOF (plates first, else shoes), or None.

        The kinetics rows (``/kinetics/steps``, ``/kinetics/shoe/steps``, clean
        contacts only) are matched by side and strike time within
        :data:`STEP_JOIN_TOLERANCE_S` (``pandas.merge_asof``, nearest);
        ``rcof_source`` says which one was used (``"plate"``, ``"shoe"`` or ``""``).
        """
        steps = self._frame("steps")
        if steps is None:
            return None
        return join_step_kinetics(steps, self.get("kinetics"))

    @property
    def slips(self):
        """``/slips`` (one row per slide, docs/slips.md) joined with ``/kinetics/slips``, or None.

        ``/kinetics/slips`` (the force measures at SS and PSS, written by the kinetics stage) has one row per
        ``/slips`` row in the same order; its columns are added when its row count, sides and onsets match
        (a ``/kinetics`` computed over another ``/slips`` is stale and not joined). Without it the force
        columns are absent.
        """
        slips = self._frame("slips")
        if slips is None:
            return None
        if not self.has("kinetics/slips"):
            return slips
        ks = self.group("kinetics/slips").to_pandas()
        same = (len(ks) == len(slips) and "onset_s" in slips and
                np.array_equal(ks["side"].astype(str).to_numpy(), slips["side"].astype(str).to_numpy()) and
                np.allclose(ks["onset_s"].to_numpy(float), slips["onset_s"].to_numpy(float), equal_nan=True))
        if not same:
            return slips
        out = slips.copy()
        for c in ks.columns:
            if c not in out:
                out[c] = ks[c].to_numpy()
        return out

    @property
    def kinematics(self) -> Group | None:
        """``/kinematics``: time, joint centres, segment angles, flexion, heading."""
        return self.get("kinematics")

    @property
    def coordinates(self) -> Group | None:
        """``/coordinates``: time, q (n, 7) rad in the model's conventions, stance side, x_s."""
        return self.get("coordinates")

    @property
    def kinetics(self) -> Group | None:
        """``/kinetics``: per-foot GRF, ankle-frame COP, RCOF, circle fits."""
        return self.get("kinetics")

    @property
    def sync(self) -> dict | None:
        """``/sync`` attributes (offset_s, drift_ppm, uncertainty, quality, success, message), or None."""
        return dict(self.group("sync").attrs) if self.has("sync") else None

    @property
    def forces(self) -> Group | None:
        """``/forces``: synchronized shoe forces, or None."""
        return self.get("forces")

    @property
    def model(self) -> Group | None:
        """``/model`` (validate stage), or None."""
        return self.get("model")

    @property
    def hzd(self) -> Group | None:
        """``/hzd`` (hzd stage), or None."""
        return self.get("hzd")


def join_step_kinetics(steps, kinetics: Group | None):
    """Join the per-step RCOF of the kinetics stage onto the step table (see :attr:`TrialFile.steps`)."""
    import pandas as pd

    out = steps.copy()
    n = len(out)
    add = {"plate": np.full(n, "", dtype=object), "peak_rcof": np.full(n, np.nan), "peak_rcof_x": np.full(n, np.nan),
           "mean_rcof": np.full(n, np.nan), "exceeds_available": np.zeros(n, dtype=bool),
           "rcof_source": np.full(n, "", dtype=object)}
    if kinetics is not None and n and "strike_time" in out and "side" in out:
        order = np.argsort(out["strike_time"].to_numpy(dtype=float), kind="stable")
        left = pd.DataFrame({"_row": np.arange(n)[order], "side": out["side"].to_numpy()[order].astype(str),
                             "t": out["strike_time"].to_numpy(dtype=float)[order]})
        left = left[np.isfinite(left["t"])]
        for source, key in (("plate", "steps"), ("shoe", "shoe/steps")):
            if key not in kinetics:
                continue
            ks = kinetics[key]
            if not isinstance(ks, Table) or ks.n_rows == 0:
                continue
            right = ks.to_pandas()
            right = right[right["clean"].astype(bool)].copy()
            if right.empty:
                continue
            right["side"] = right["side"].astype(str)
            right["t"] = right["t_strike"].astype(float)
            right = right.sort_values("t")
            m = pd.merge_asof(left.sort_values("t"), right, on="t", by="side", tolerance=STEP_JOIN_TOLERANCE_S,
                              direction="nearest")
            for _, r in m.iterrows():
                i = int(r["_row"])
                if add["rcof_source"][i] or not np.isfinite(r.get("t_strike", np.nan)):
                    continue
                if source == "plate":
                    add["plate"][i] = r.get("plate", "")
                for k in ("peak_rcof", "peak_rcof_x", "mean_rcof"):
                    add[k][i] = r.get(k, np.nan)
                add["exceeds_available"][i] = bool(r.get("exceeds_available", False))
                add["rcof_source"][i] = source
    for k, v in add.items():
        out[k] = v
    return out


def open_trial(path: str | os.PathLike) -> TrialFile:
    """Open a trial file read-only.

    Parameters
    ----------
    path : str or os.PathLike
        A file written by ``slippipe ingest``.

    Returns
    -------
    TrialFile
        A context manager: ``with open_trial(p) as t: t.steps``.

    Raises
    ------
    InputFileError
        If the file is not a trial file this version reads.

    Examples
    --------
    >>> with open_trial("processed/sub-01/ses-01/sub-01_ses-01_task-walk_run-01_desc-slippipe_trial.h5") as t:
    ...     q = t.coordinates["q"].data        # (n, 7) rad                       # doctest: +SKIP
    ...     t.steps[["side", "strike_time", "peak_rcof"]]                         # doctest: +SKIP
    """
    return TrialFile(path)
