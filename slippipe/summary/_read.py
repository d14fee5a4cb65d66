"""The thin adapter between trial files and the dataset summary: one trial as plain arrays.

Everything :mod:`slippipe.summary` needs from a trial file is read here, through
:func:`slippipe.io.trialfile.open_trial`, into a :class:`TrialData`: the
identity of the trial (participant, session, BIDS entities), the participant's
mass from ``/subject``, the chosen gait events (``/steps``), the heel
trajectories, and every time series the curves are made of, each with its unit
and frame. The science modules (:mod:`.cycles`, :mod:`.spatiotemporal`) take a
:class:`TrialData` and never open a file.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io.trialfile import open_trial
from ..trial import Group

__all__ = ["Series", "TrialData", "read_trial_data", "STANDARD_GRAVITY"]

#: Standard gravity (m/s^2), as the kinetics stage uses for the body weight (CGPM 1901).
STANDARD_GRAVITY = 9.80665

_JOINTS = ("hip", "knee", "ankle")
_PIG = {"hip": "HipAngles", "knee": "KneeAngles", "ankle": "AnkleAngles"}


@dataclass
class Series:
    """One time series of one side of a trial, ready to be cut into cycles.

    Attributes
    ----------
    variable : str
        Name in the curves table (``knee_flexion``, ``q3``, ``grf_normal``...).
    side : str
        ``left`` or ``right``: the foot whose cycles this series is cut by.
    time : ndarray, shape (n,)
        Sample times in s (mocap clock).
    values : ndarray, shape (n,)
        Values in `unit`; NaN where missing.
    unit : str
        ``deg``, ``BW`` (body weights), ``m`` or ``1``.
    frame : str
        Frame of the value (``sagittal``, ``lab``, ``ankle_left``, ``c3d_model``, ``none``).
    source : str
        ``kinematics``, ``coordinates``, ``plate``, ``shoe``, ``model`` or ``c3d``.
    kind : {"kinematic", "contact"}
        Kinematic series cover the whole cycle, and any NaN in it is a gap;
        contact series (forces, COP, RCOF) exist in stance only and are NaN
        below the force threshold at its ends (not a gap).
    phases : tuple of str
        Normalisations that apply: ``("cycle", "stance")`` or ``("stance",)``.
    """

    variable: str
    side: str
    time: np.ndarray
    values: np.ndarray
    unit: str
    frame: str
    source: str
    kind: str = "kinematic"
    phases: tuple = ("cycle", "stance")


@dataclass
class TrialData:
    """What the dataset summary knows of one trial (see :func:`read_trial_data`)."""

    path: Path
    trial_id: str
    participant: str
    session: str
    entities: dict
    calibration_role: str
    mass_kg: float
    mass_source: str
    steps: object                         # pandas.DataFrame: side, strike_time, off_time, step_length, ...
    series: list = field(default_factory=list)
    contacts: object = None               # pandas.DataFrame of /plate_contacts or None
    heel: dict = field(default_factory=dict)          # side -> (time (n,), xyz (n, 3) m lab)
    lateral_axis: tuple = ()              # (time (n,), axis (n, 3)): the walker's right in lab coordinates
    source_c3d: str = ""
    has_model: bool = False
    notes: list = field(default_factory=list)
    slips: object = None                  # pandas.DataFrame of /slips (joined with /kinetics/slips) or None
    outcome: dict = field(default_factory=dict)       # /outcome attrs (outcome, outcome_source, predicted_outcome...)
    hzd: dict = field(default_factory=dict)           # /hzd attrs of the prediction (recovery, verdict, problems)


def _entities(trial_id: str, root: dict) -> dict:
    out = {k: str(root.get(k) or "") for k in ("task", "run")}
    for key in ("task", "acq", "run", "ses"):
        m = re.search(rf"(?:^|_){key}-([A-Za-z0-9]+)", trial_id)
        if m and not out.get(key):
            out[key] = m.group(1)
    return out


def _subject(t) -> tuple[str, float, str]:
    root = dict(t.root)
    pid = str(root.get("subject") or "")
    mass, source = float("nan"), "unknown"
    if t.has("subject"):
        a = t.attrs("subject")
        pid = str(a.get("participant_id") or pid)
        try:
            mass = float(a.get("mass_kg"))
        except (TypeError, ValueError):
            mass = float("nan")
        source = str(a.get("mass_source") or "unknown")
    return pid, mass, source


def _kinematic_series(t, kin: Group, out: list) -> None:
    time = kin["time"].data
    flex = kin.items.get("flexion")
    for side in ("left", "right"):
        for joint in _JOINTS:
            key = f"{side}_{joint}"
            if flex is not None and key in flex.items:
                out.append(Series(f"{joint}_flexion", side, time, np.degrees(flex[key].data), "deg", "sagittal",
                                  "kinematics"))
    if t.has("coordinates/q"):
        co = t.group("coordinates")
        q = np.degrees(co["q"].data)
        for side in ("left", "right"):
            for k in range(q.shape[1]):
                out.append(Series(f"q{k + 1}", side, co["time"].data, q[:, k], "deg", "sagittal", "coordinates"))
    if t.has("raw/points/angles"):
        ang = t.group("raw/points")["angles"]
        labels = [str(x) for x in ang.attrs.get("labels", [])]
        ptime = t.group("raw/points")["time"].data
        for side, prefix in (("left", "L"), ("right", "R")):
            for joint in _JOINTS:
                label = prefix + _PIG[joint]
                if label in labels:
                    vals = np.degrees(ang.data[:, labels.index(label), 0])
                    out.append(Series(f"pig_{joint}_flexion", side, ptime, vals, "deg", "c3d_model", "c3d"))


def _forward_lateral(kin: Group, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walker's forward and right axes (lab coordinates, unit, horizontal) at `time`.

    ``/kinematics/heading`` is right-handed about lab +y (0 = lab +x), and
    ``x_sagittal = R @ x_lab``: the sagittal x and z axes in lab coordinates
    are the rows 0 and 2 of ``R = R_y(heading)^T``, i.e. ``(cos h, 0, -sin h)``
    and ``(sin h, 0, cos h)``. The heading is interpolated (unwrapped) to `time`.
    """
    h = np.interp(time, kin["time"].data, np.unwrap(kin["heading"].data))
    zero = np.zeros_like(h)
    fwd = np.stack([np.cos(h), zero, -np.sin(h)], axis=1)
    right = np.stack([np.sin(h), zero, np.cos(h)], axis=1)
    return fwd, right


def _contact_series(kinetics: Group, kin: Group | None, weight_n: float, source: str, out: list) -> None:
    for side in ("left", "right"):
        if side not in kinetics.items or "grf" not in kinetics[side].items:
            continue
        g = kinetics[side]
        time = g["time"].data
        grf = g["grf"].data
        if math.isfinite(weight_n) and weight_n > 0:
            out.append(Series("grf_normal", side, time, grf[:, 1] / weight_n, "BW", "lab", source, "contact"))
            if kin is not None:
                fwd, right = _forward_lateral(kin, time)
                out.append(Series("grf_ap", side, time, np.einsum("ij,ij->i", grf, fwd) / weight_n, "BW",
                                  "sagittal", source, "contact"))
                out.append(Series("grf_ml", side, time, np.einsum("ij,ij->i", grf, right) / weight_n, "BW",
                                  "sagittal", source, "contact"))
        if "cop_ankle" in g.items:
            cop = g["cop_ankle"].data
            out.append(Series("cop_x", side, time, cop[:, 0], "m", f"ankle_{side}", source, "contact", ("stance",)))
            out.append(Series("cop_y", side, time, cop[:, 1], "m", f"ankle_{side}", source, "contact", ("stance",)))
        if "rcof" in g.items:
            out.append(Series("rcof", side, time, g["rcof"].data, "1", "none", source, "contact", ("stance",)))


def _model_series(model: Group, weight_n: float, out: list) -> None:
    pr = model.items.get("predicted")
    if pr is None or "time" not in pr.items:
        return
    time = pr["time"].data
    order = np.argsort(time, kind="stable")
    time = time[order]
    q = np.degrees(pr["q"].data[order])
    stance = np.array([str(s) for s in pr["stance_side"].data[order]]) if "stance_side" in pr.items else None
    grf = pr["grf"].data[order] if "grf" in pr.items else None
    for side in ("left", "right"):
        for k in range(q.shape[1]):
            out.append(Series(f"model_q{k + 1}", side, time, q[:, k], "deg", "sagittal", "model"))
        if grf is not None and stance is not None and math.isfinite(weight_n) and weight_n > 0:
            on_stance = stance == side
            fn = np.where(on_stance, grf[:, 1], grf[:, 3]) / weight_n
            fx = np.where(on_stance, grf[:, 0], grf[:, 2]) / weight_n
            out.append(Series("model_grf_normal", side, time, fn, "BW", "sagittal", "model", "contact"))
            out.append(Series("model_grf_ap", side, time, fx, "BW", "sagittal", "model", "contact"))


def _read_kinematics(t, data: TrialData) -> Group | None:
    if not t.has("kinematics"):
        data.notes.append("no /kinematics: no angles, heels or step widths")
        return None
    kin = t.group("kinematics")
    _kinematic_series(t, kin, data.series)
    jc = kin.items.get("joint_centres") or kin.items.get("points")
    if jc is not None:
        for side in ("left", "right"):
            if f"{side}_heel" in jc.items:
                data.heel[side] = (kin["time"].data, jc[f"{side}_heel"].data)
    _, right = _forward_lateral(kin, kin["time"].data)
    data.lateral_axis = (kin["time"].data, right)
    return kin


_HZD_KEYS = ("recovery", "recovery_verdict", "recovery_message", "failure_phase", "failure_event", "verdict",
             "problems")


def _read_slips(t, data: TrialData) -> None:
    """``/slips`` (with ``/kinetics/slips``), ``/outcome``'s attributes and ``/hzd``'s prediction into `data`."""
    if t.has("slips"):
        data.slips = t.slips
    if t.has("outcome"):
        data.outcome = dict(t.attrs("outcome"))
    if t.has("hzd"):
        a = t.attrs("hzd")
        data.hzd = {k: a[k] for k in _HZD_KEYS if k in a}


def read_trial_data(path: str | os.PathLike) -> TrialData:
    """Read one trial file for the dataset summary.

    Parameters
    ----------
    path : str or os.PathLike
        A slippipe trial file.

    Returns
    -------
    TrialData
        Angles in degrees; forces in body weights of ``/subject``'s mass
        (``mass_kg * 9.80665``, never recomputed); COP in m (ankle frame);
        model series only when ``/model`` is present and not stale.
    """
    import pandas as pd

    path = Path(path)
    with open_trial(path) as t:
        root = dict(t.root)
        tid = str(root.get("trial_id") or path.name.removesuffix("_desc-slippipe_trial.h5"))
        pid, mass, mass_source = _subject(t)
        ent = _entities(tid, root)
        steps = t.steps if t.has("steps") else pd.DataFrame(columns=["side", "strike_time", "off_time"])
        sources = root.get("source_files") or []
        if isinstance(sources, str):
            sources = json.loads(sources)
        c3d = next((s.get("path", "") for s in sources if isinstance(s, dict) and s.get("kind") == "c3d"), "")
        data = TrialData(path=path, trial_id=tid, participant=pid or tid,
                         session=str(root.get("session") or ent.get("ses") or ""), entities=ent,
                         calibration_role=str(root.get("calibration_role") or ""), mass_kg=mass,
                         mass_source=mass_source, steps=steps, source_c3d=str(c3d))
        kin = _read_kinematics(t, data)
        weight = mass * STANDARD_GRAVITY
        if not math.isfinite(weight):
            data.notes.append("/subject has no mass: no forces in body weights")
        if t.has("kinetics"):
            kinetics = t.group("kinetics")
            _contact_series(kinetics, kin, weight, "plate", data.series)
            if "shoe" in kinetics.items:
                _contact_series(kinetics["shoe"], kin, weight, "shoe", data.series)
        if t.has("plate_contacts"):
            data.contacts = t.group("plate_contacts").to_pandas()
        _read_slips(t, data)
        if t.has("model") and "model" not in t.stale:
            _model_series(t.group("model"), weight, data.series)
            data.has_model = True
        elif t.has("model"):
            data.notes.append(f"/model is stale ({t.stale['model']}): model curves left out")
    return data
