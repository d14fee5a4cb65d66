"""Read-only access to a trial file for the report (the one place that knows the file layout).

Everything the report shows is read through :class:`TrialView`, a thin layer over
:func:`slippipe.io.trialfile.open_trial` (the stage API's reader), which adds
the lookups the figures need (a dataset's array, a table as a DataFrame, phase
intervals, a group's stage parameters) and returns None for what is absent.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np

from ..io.trialfile import join_step_kinetics, open_trial
from ..trial import Channel, Group, Table

__all__ = ["TrialView", "open_view", "G", "num", "finite", "truthy", "jsonable"]

#: Standard gravity used for body weight (N = kg * G).
G = 9.81


class TrialView:
    """Read-only view of one trial file (a context manager).

    Parameters
    ----------
    path : str or os.PathLike
        A slippipe trial file.

    Attributes
    ----------
    path : Path
        The file.
    root : dict
        Root attributes, decoded.
    top : tuple of str
        Names of the top-level groups present.
    stale : dict of str to str
        Stale groups with the reason (from the stage API).
    """

    def __init__(self, path, stale: dict | None = None):
        self.path = Path(path)
        self._t = open_trial(self.path)
        self.root = dict(self._t.root)
        self.top = tuple(self._t.groups)
        # the caller's find_stale of this file when it has one (slippipe report: the runner's), else computed here
        self.stale = dict(self._t.stale if stale is None else stale)
        self._steps = None
        self._nodes: dict = {}           # nodes read, by path: each dataset read once, and only when asked for
        self._kinds: dict = {}           # path -> "dataset", "table", "group" or "" (absent)
        self._attrs: dict = {}           # path -> attributes of a group (read without its datasets)

    def __enter__(self) -> "TrialView":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._t.close()

    # -- access -----------------------------------------------------------------------------------
    def has(self, name: str) -> bool:
        """Whether group or dataset ``name`` (``"kinetics/left/cop_ankle"``) exists."""
        return self._t.has(name)

    def node(self, name: str):
        """Group, Table or Channel at ``name``; None when absent (or inside a table or a dataset).

        Read when first asked for and kept: a dataset is read alone, a table or a group whole (with
        everything under it); a node inside a group read whole already is taken from it.
        """
        key = name.strip("/")
        if key in self._nodes:
            return self._nodes[key]
        parts = key.split("/")
        node = None
        if all(self._kind("/".join(parts[:i])) == "group" for i in range(1, len(parts))) and self._kind(key):
            node = self._from_read_group(parts)
            if node is None:
                node = self._t.group(key)
        self._nodes[key] = node
        return node

    def _kind(self, key: str) -> str:
        """``"dataset"``, ``"table"``, ``"group"``, or ``""`` when the file has no ``key``."""
        kind = self._kinds.get(key)
        if kind is None:
            h = self._t._f.get(key)          # the open h5py file of the stage API's reader (None when absent)
            if h is None:
                kind = ""
            elif isinstance(h, h5py.Dataset):
                kind = "dataset"
            else:
                a = self._attrs[key] = self._t.attrs(key)
                kind = "table" if a.get("kind") == "table" else "group"
            self._kinds[key] = kind
        return kind

    def _from_read_group(self, parts: list[str]):
        """The node at ``parts`` from an ancestor read whole already (here or by the reader: ``steps``), else None."""
        for i in range(len(parts) - 1, 0, -1):
            top = "/".join(parts[:i])
            node = self._nodes.get(top)
            if node is None:
                node = self._t._cache.get(top)      # the reader's own cache (``TrialFile.group``)
            if isinstance(node, Group):
                for part in parts[i:]:
                    node = node.items.get(part) if isinstance(node, Group) else None
                return node
        return None

    def data(self, name: str):
        """Array of the dataset ``name``; None when absent or not a dataset."""
        if self._kind(name.strip("/")) != "dataset":
            return None
        n = self.node(name)
        return n.data if isinstance(n, Channel) else None

    def attrs(self, name: str) -> dict:
        """Attributes of a group, table or dataset (``{}`` when absent); a group's without reading its datasets."""
        key = name.strip("/")
        if key not in self._nodes and self._kind(key) == "group" and all(
                self._kind("/".join(key.split("/")[:i])) == "group" for i in range(1, key.count("/") + 1)):
            return dict(self._attrs[key])
        n = self.node(name)
        return dict(n.attrs) if n is not None else {}

    def table(self, name: str):
        """A table as a :class:`pandas.DataFrame`; None when absent or not a table."""
        n = self.node(name)
        return n.to_pandas() if isinstance(n, Table) else None

    @property
    def events(self):
        """The events table (``time, kind, side, source``) or None."""
        return self._t.events if self._t.has("events") else None

    @property
    def slips(self):
        """``/slips`` joined with ``/kinetics/slips`` (see ``TrialFile.slips``), or None."""
        return self._t.slips if self._t.has("slips") else None

    @property
    def steps(self):
        """The steps table joined with the per-step RCOF (see ``TrialFile.steps``), or None.

        The same join (:func:`slippipe.io.trialfile.join_step_kinetics`) over only the two step tables of
        ``/kinetics`` (``steps``, ``shoe/steps``), not the whole group (``TrialFile.steps`` reads all of it).
        """
        if self._steps is None and self._t.has("steps"):
            tab = self.node("steps")
            if not isinstance(tab, Table) or self._kind("kinetics") not in ("", "group"):
                self._steps = self._t.steps          # the reader's own path (and its error for a damaged file)
            else:
                self._steps = join_step_kinetics(tab.to_pandas(), self._step_kinetics())
        return self._steps

    def _step_kinetics(self) -> Group | None:
        """``/kinetics`` holding only what :func:`join_step_kinetics` reads (``steps``, ``shoe/steps``); None when absent."""
        if self._kind("kinetics") != "group":
            return None
        items = {}
        if self.node("kinetics/steps") is not None:
            items["steps"] = self.node("kinetics/steps")
        if self.node("kinetics/shoe/steps") is not None:
            items["shoe"] = Group({"steps": self.node("kinetics/shoe/steps")})
        return Group(items)

    @property
    def phase_intervals(self) -> list[tuple[str, float, float]]:
        """Phase intervals ``(phase, t_start, t_end)`` (S1..S4), [] when absent."""
        df = self.table("phases/intervals")
        if df is None or not {"phase", "t_start", "t_end"} <= set(df.columns):
            return []
        return [(str(p), float(a), float(b)) for p, a, b in zip(df["phase"], df["t_start"], df["t_end"])]

    def subject(self) -> dict:
        """The subject's mass and body weight, with their source (the one place that reads them).

        Reads ``/subject`` (``participant_id``, ``mass_kg``, ``mass_source``, ``mass_is_estimate``,
        ``mass_uncertainty_kg``, ``height_m``, ``height_source``, ``leg_length_m``). Older files
        without ``/subject`` fall back to the ``/kinetics`` attributes ``body_weight_n`` and
        ``body_weight_source``, then to the root ``subject_mass_kg``; ``fallback`` says which.

        Returns
        -------
        dict
            ``participant_id`` (str), ``mass_kg``, ``mass_uncertainty_kg``, ``height_m``,
            ``leg_length_m`` (float, NaN when unknown), ``mass_source``, ``height_source`` (str),
            ``mass_is_estimate`` (bool), ``body_weight_n`` (``mass_kg * G``; NaN when unknown),
            ``body_weight_source`` (str: where the body weight came from, "" when unknown),
            ``fallback`` (str: "" when read from ``/subject``, else what was used instead and why).
        """
        def num(v):
            try:
                v = float(v)
            except (TypeError, ValueError):
                return float("nan")
            return v if math.isfinite(v) else float("nan")

        out = {"participant_id": str(self.root.get("subject", "") or self.root.get("subject_name", "") or ""),
               "mass_kg": float("nan"), "mass_uncertainty_kg": float("nan"), "mass_source": "",
               "mass_is_estimate": False, "height_m": num(self.root.get("subject_height_m")),
               "height_source": "", "leg_length_m": float("nan"), "body_weight_n": float("nan"),
               "body_weight_source": "", "fallback": ""}
        if self.has("subject"):
            a = self.attrs("subject")
            out["participant_id"] = str(a.get("participant_id", "") or out["participant_id"])
            out["mass_kg"] = num(a.get("mass_kg"))
            out["mass_uncertainty_kg"] = num(a.get("mass_uncertainty_kg"))
            out["mass_source"] = str(a.get("mass_source", "") or "")
            v = a.get("mass_is_estimate", False)
            out["mass_is_estimate"] = (str(v).strip().lower() in ("1", "true", "yes")) if isinstance(v, (str, bytes)) \
                else bool(v)
            if math.isfinite(num(a.get("height_m"))):
                out["height_m"] = num(a.get("height_m"))
            out["height_source"] = str(a.get("height_source", "") or "")
            out["leg_length_m"] = num(a.get("leg_length_m"))
            if math.isfinite(out["mass_kg"]) and out["mass_kg"] > 0:
                out["body_weight_n"] = out["mass_kg"] * G
                out["body_weight_source"] = f"/subject mass_kg x {G} m/s^2 ({out['mass_source'] or 'source not stored'})"
            return out
        bw = num(self.attrs("kinetics").get("body_weight_n")) if self.has("kinetics") else float("nan")
        if math.isfinite(bw) and bw > 0:
            src = str(self.attrs("kinetics").get("body_weight_source", "") or "source not stored")
            out["body_weight_n"] = bw
            out["body_weight_source"] = f"/kinetics body_weight_n ({src})"
            out["mass_kg"] = bw / G
            out["mass_source"] = f"body weight of the kinetics stage / {G} ({src})"
            out["fallback"] = f"no /subject group in this file (older file): body weight from /kinetics ({src})"
            return out
        m = num(self.root.get("subject_mass_kg"))
        if math.isfinite(m) and m > 0:
            out["mass_kg"] = m
            out["mass_source"] = "root attribute subject_mass_kg"
            out["body_weight_n"] = m * G
            out["body_weight_source"] = f"root subject_mass_kg x {G} m/s^2"
            out["fallback"] = "no /subject group in this file (older file): mass from the root attribute subject_mass_kg"
            return out
        out["fallback"] = "no /subject group in this file (older file) and no body weight in /kinetics: mass unknown"
        return out

    def group_params(self, name: str) -> dict:
        """The stage parameters recorded on a group (``params`` attribute), decoded."""
        a = self.attrs(name)
        p = a.get("params", a.get("stage_params", {}))
        if isinstance(p, str):
            try:
                p = json.loads(p)
            except json.JSONDecodeError:
                p = {"params": p}
        return p if isinstance(p, dict) else {"params": p}


# ------------------------------------------------------------------------------------------------
# decoding stored values (attributes come back as numpy scalars, strings or JSON)
# ------------------------------------------------------------------------------------------------

def num(x) -> float:
    """A stored value as float (NaN when it is not a number)."""
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def finite(x) -> bool:
    """Whether ``x`` is a finite number (not None, not a string)."""
    return x is not None and isinstance(x, (int, float, np.floating, np.integer)) and math.isfinite(float(x))


def truthy(v) -> bool:
    """A stored flag as bool ("1", "true", "yes" in any case are true; None is false)."""
    if isinstance(v, (str, bytes)):
        return (v.decode() if isinstance(v, bytes) else v).strip().lower() in ("1", "true", "yes")
    return bool(v) if v is not None else False


def jsonable(v):
    """Plain Python for JSON: numpy scalars and arrays converted, NaN and inf become None."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    return v


def json_list(v) -> list:
    """A stored list (a list, a JSON text of one, or a single string) as a list."""
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str):
        try:
            v = json.loads(v)
        except json.JSONDecodeError:
            return [v] if v.strip() else []
    if v is None:
        return []
    if isinstance(v, np.ndarray):
        v = v.tolist()
    return list(v) if isinstance(v, (list, tuple)) else [v]


def open_view(path) -> TrialView:
    """Open a trial file for reading (see :class:`TrialView`)."""
    return TrialView(path)
