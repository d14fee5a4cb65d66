"""Slip incidence and severity per participant and condition, and observed against predicted outcome.

Issue 26 item 6, the dataset part. Every row of each trial's ``/slips``
(one per slide, either direction, any phase; docs/slips.md) is counted by its
``class`` (``no slip`` < 1 cm <= ``microslip`` < 3 cm <= ``slide`` < 10 cm <=
``slip``, the thresholds of the trial's ``/slips`` attr ``class_thresholds_m``).
A *slip* here is a row of class microslip, slide or slip; rows of class
``no slip`` (slides under the first threshold) are counted apart. Severity is
the slip's ``|distance_m|`` and ``|peak_velocity_m_s|`` (slip start to end,
Iraqi et al. 2018's peak sliding speed).

The observed outcome is ``/outcome`` attr ``outcome``; the predicted one is
the model's: ``/outcome`` attr ``predicted_outcome`` when set, else the hzd
stage's recovery chain (``/hzd`` attr ``recovery``, ``success`` -> ``slip,
recovered``, ``failure`` -> ``fall``), else ``not predicted`` with the reason.
Calibration trials are left out (their slides are not detected).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SLIP_CLASSES", "SLIP_UNITS", "predicted_outcome", "trial_slip_row", "slip_tables"]

#: The slip classes counted as slips, mildest first (``no slip`` rows are counted apart).
SLIP_CLASSES = ("microslip", "slide", "slip")

#: Observed outcomes, in the order of the confusion table's rows.
OUTCOMES = ("no slip", "slip, recovered", "fall")

_NOT_PREDICTED = "not predicted"

#: Units of the numeric columns of ``dataset_slips`` and ``dataset_slip_trials``.
SLIP_UNITS = {"n_trials": "1", "n_slips": "1", "n_no_slip_rows": "1", "slips_per_trial": "1",
              **{f"n_{c}": "1" for c in SLIP_CLASSES}, **{f"trials_with_{c}": "1" for c in SLIP_CLASSES},
              "trials_with_any_slip": "1", "median_distance_m": "m", "max_distance_m": "m",
              "median_peak_speed_m_s": "m/s", "max_peak_speed_m_s": "m/s",
              **{f"outcome_{o.replace(', ', '_').replace(' ', '_')}": "1" for o in OUTCOMES},
              "harness_peak_bw": "1 (body weights)", "n_rows": "1"}


def predicted_outcome(outcome_attrs: dict, hzd_attrs: dict) -> tuple[str, str]:
    """The model's predicted outcome of one trial and where it comes from.

    Parameters
    ----------
    outcome_attrs : dict
        ``/outcome``'s attributes (``predicted_outcome`` is used when not empty).
    hzd_attrs : dict
        ``/hzd``'s attributes ``recovery`` (or ``recovery_verdict``), ``verdict``, ``problems``.

    Returns
    -------
    (str, str)
        ``no slip``, ``slip, recovered``, ``fall`` or ``not predicted``; and the source or the reason.
    """
    given = str(outcome_attrs.get("predicted_outcome") or "")
    if given:
        return given, "/outcome attr predicted_outcome"
    if not hzd_attrs:
        return _NOT_PREDICTED, "no /hzd (run slippipe validate)"
    rec = str(hzd_attrs.get("recovery") or hzd_attrs.get("recovery_verdict") or "")
    if rec in ("success", "failure"):
        return ("slip, recovered" if rec == "success" else "fall"), f"/hzd attr recovery = {rec}"
    probs = hzd_attrs.get("problems") or []
    if isinstance(probs, str):
        probs = [probs]
    why = [p for p in map(str, probs) if "recovery chain" in p]
    if why:
        return _NOT_PREDICTED, why[-1].removeprefix("hzd: ")
    return _NOT_PREDICTED, f"no recovery chain (periodic verdict: {hzd_attrs.get('verdict', '?')})"


def _slip_rows(slips):
    """The slip rows (class microslip, slide, slip) of a ``/slips`` table, and the count of ``no slip`` rows."""
    if slips is None or len(slips) == 0 or "class" not in slips.columns:
        return None, 0
    cls = slips["class"].astype(str)
    return slips[cls.isin(SLIP_CLASSES)], int((cls == "no slip").sum())


def trial_slip_row(trial, condition: str) -> dict:
    """One trial's slips by class, its severest slip, and its observed and predicted outcome.

    Parameters
    ----------
    trial : slippipe.summary._read.TrialData
        The trial (its ``slips``, ``outcome`` and ``hzd``).
    condition : str
        Its condition.

    Returns
    -------
    dict
        The row of ``dataset_slip_trials`` (docs/summary.md).
    """
    sl, n_none = _slip_rows(trial.slips)
    row = {"participant": trial.participant, "session": trial.session, "condition": condition,
           "trial": trial.trial_id, "n_rows": 0 if trial.slips is None else int(len(trial.slips)),
           "n_no_slip_rows": n_none, "n_slips": 0 if sl is None else int(len(sl))}
    for c in SLIP_CLASSES:
        row[f"n_{c}"] = 0 if sl is None else int((sl["class"].astype(str) == c).sum())
    dist = np.abs(sl["distance_m"].to_numpy(float)) if sl is not None and len(sl) else np.zeros(0)
    speed = np.abs(sl["peak_velocity_m_s"].to_numpy(float)) if sl is not None and len(sl) else np.zeros(0)
    row["max_distance_m"] = float(np.nanmax(dist)) if dist.size else float("nan")
    row["max_peak_speed_m_s"] = float(np.nanmax(speed)) if speed.size else float("nan")
    o = trial.outcome
    row["outcome"] = str(o.get("outcome") or "") or "unknown (no /outcome)"
    row["outcome_source"] = str(o.get("outcome_source") or "")
    row["harness_peak_bw"] = float(o.get("harness_peak_bw", float("nan")))
    row["predicted_outcome"], row["predicted_source"] = predicted_outcome(o, trial.hzd)
    return row


def _group_row(trials_part, slips_part) -> dict:
    n = len(trials_part)
    row = {"n_trials": n, "n_slips": int(trials_part["n_slips"].sum()),
           "n_no_slip_rows": int(trials_part["n_no_slip_rows"].sum())}
    for c in SLIP_CLASSES:
        row[f"n_{c}"] = int(trials_part[f"n_{c}"].sum())
        row[f"trials_with_{c}"] = int((trials_part[f"n_{c}"] > 0).sum())
    row["trials_with_any_slip"] = int((trials_part["n_slips"] > 0).sum())
    row["slips_per_trial"] = row["n_slips"] / n if n else float("nan")
    d = np.abs(slips_part["distance_m"].to_numpy(float)) if len(slips_part) else np.zeros(0)
    v = np.abs(slips_part["peak_velocity_m_s"].to_numpy(float)) if len(slips_part) else np.zeros(0)
    for name, x in (("distance_m", d), ("peak_speed_m_s", v)):
        row[f"median_{name}"] = float(np.nanmedian(x)) if x.size else float("nan")
        row[f"max_{name}"] = float(np.nanmax(x)) if x.size else float("nan")
    for o in OUTCOMES:
        row[f"outcome_{o.replace(', ', '_').replace(' ', '_')}"] = int((trials_part["outcome"] == o).sum())
    return row


def slip_tables(trials, conditions: dict):
    """The dataset's slip tables.

    Parameters
    ----------
    trials : sequence of slippipe.summary._read.TrialData
        Every trial read (calibration trials are left out here).
    conditions : dict
        Trial id -> condition.

    Returns
    -------
    (pandas.DataFrame, pandas.DataFrame, pandas.DataFrame, pandas.DataFrame)
        ``dataset_slips`` (per participant and condition, and per condition with participant ``all``),
        ``dataset_slip_trials`` (one row per trial), ``dataset_outcomes`` (observed x predicted counts,
        long format) and the slip rows themselves (for the figure).
    """
    import pandas as pd

    live = [t for t in trials if not t.calibration_role]
    per_trial = pd.DataFrame([trial_slip_row(t, conditions[t.trial_id]) for t in live])
    parts = []
    for t in live:
        sl, _ = _slip_rows(t.slips)
        if sl is not None and len(sl):
            parts.append(sl[["side", "class", "direction", "phase", "distance_m", "peak_velocity_m_s"]].assign(
                participant=t.participant, condition=conditions[t.trial_id], trial=t.trial_id))
    slips = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(
        columns=["side", "class", "direction", "phase", "distance_m", "peak_velocity_m_s", "participant",
                 "condition", "trial"])
    rows = []
    if len(per_trial):
        for (pid, cond), g in per_trial.groupby(["participant", "condition"], sort=True):
            s = slips[(slips["participant"] == pid) & (slips["condition"] == cond)]
            rows.append({"level": "participant", "participant": pid, "condition": cond, **_group_row(g, s)})
        for cond, g in per_trial.groupby("condition", sort=True):
            rows.append({"level": "condition", "participant": "all", "condition": cond,
                         **_group_row(g, slips[slips["condition"] == cond])})
    return pd.DataFrame(rows), per_trial, _confusion(per_trial), slips


def _confusion(per_trial):
    """Observed (rows) against predicted (columns) outcome: counts of trials, every pair listed."""
    import pandas as pd

    observed = list(OUTCOMES) + sorted(set(per_trial.get("outcome", [])) - set(OUTCOMES))
    predicted = list(OUTCOMES) + [_NOT_PREDICTED] + sorted(
        set(per_trial.get("predicted_outcome", [])) - set(OUTCOMES) - {_NOT_PREDICTED})
    rows = []
    for o in observed:
        for p in predicted:
            hit = (per_trial["outcome"] == o) & (per_trial["predicted_outcome"] == p) if len(per_trial) else []
            rows.append({"observed": o, "predicted": p, "n_trials": int(sum(hit))})
    return pd.DataFrame(rows, columns=["observed", "predicted", "n_trials"])
