"""``slippipe summary``: a study's curves, spatiotemporal tables, SPM comparisons and page.

:func:`summarise_dataset` reads every trial file once (:mod:`._read`), cuts
the curves (:mod:`.cycles`), computes the spatiotemporal table
(:mod:`.spatiotemporal`), assigns the conditions (:mod:`.conditions`),
compares each pair of conditions with SPM (:mod:`.spm`) and writes the
tables (Parquet and CSV, each with a JSON sidecar of units) and
``summary.html`` (:mod:`.page`).
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError, ParameterError, SlippipeError
from ..io.tables import write_table
from . import conditions as cond
from .cycles import trial_curves
from .slips import SLIP_UNITS, slip_tables
from .spatiotemporal import SPATIOTEMPORAL_UNITS, summarise_spatiotemporal, trial_spatiotemporal
from .spm import choose_unit, compare_curves, observations, spm_available

__all__ = ["SummaryResult", "summarise_dataset", "parse_spm_variables", "find_trial_files", "SPM_INSTALL_HINT"]

SPM_INSTALL_HINT = "the SPM figures need spm1d: pip install 'slippipe[summary]'"

_DESCRIPTIONS = {
    "dataset_curves": "curves normalised to the gait cycle (strike to strike) and the stance (strike to off), "
                      "101 points, long format (docs/summary.md)",
    "dataset_spatiotemporal": "spatiotemporal parameters, one row per trial and side (docs/summary.md)",
    "dataset_spatiotemporal_summary": "means and SDs of the spatiotemporal parameters per participant and "
                                      "condition, and per condition",
    "dataset_exclusions": "cycles left out of the curves, with the reason",
    "dataset_spm_clusters": "supra-threshold clusters of the SPM{t} comparisons",
    "dataset_slips": "slip incidence and severity per participant and condition, and per condition "
                     "(/slips classes; docs/summary.md)",
    "dataset_slip_trials": "slips by class, the severest slip, and observed and predicted outcome, one row per trial",
    "dataset_outcomes": "observed (/outcome) against predicted (/hzd) outcome: number of trials per pair",
}


@dataclass
class SummaryResult:
    """What :func:`summarise_dataset` wrote and found."""

    out_dir: Path
    files: dict = field(default_factory=dict)
    n_trials: int = 0
    n_curves: int = 0
    conditions: dict = field(default_factory=dict)
    condition_rule: str = ""
    exclusions: dict = field(default_factory=dict)
    comparisons: list = field(default_factory=list)
    spm_note: str = ""
    problems: list = field(default_factory=list)
    curves: object = None
    spatiotemporal: object = None
    spatiotemporal_summary: object = None
    excluded: object = None
    slips: object = None
    slip_trials: object = None
    outcomes: object = None
    slip_rows: object = None


def find_trial_files(paths) -> list[Path]:
    """Trial files among `paths` (files, or folders searched recursively), sorted."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            out += sorted(p.rglob("*_trial.h5"))
        elif p.is_file():
            out.append(p)
        else:
            raise InputFileError(p, "path", "does not exist.")
    return sorted(dict.fromkeys(out))


def parse_spm_variables(text: str) -> list[tuple[str, str]]:
    """``"knee_flexion,grf_normal:stance"`` -> ``[("knee_flexion", "cycle"), ("grf_normal", "stance")]``."""
    out = []
    for item in (x.strip() for x in str(text or "").split(",")):
        if not item:
            continue
        var, _, phase = item.partition(":")
        phase = phase or "cycle"
        if phase not in ("cycle", "stance"):
            raise ParameterError(f"summary: spm_variables: {item!r}: phase must be cycle or stance.")
        out.append((var.strip(), phase))
    return out


def _tsv_folders(paths, trials) -> list[Path]:
    folders = [Path(p) if Path(p).is_dir() else Path(p).parent for p in paths]
    for t in trials:
        if t.source_c3d:
            for base in (Path.cwd(), *[Path(p).resolve().parent for p in paths]):
                c = base / t.source_c3d
                if c.exists():
                    folders.append(c.parent)
                    break
    return folders


def _read_normative(path) -> object:
    import pandas as pd

    path = Path(path)
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise InputFileError(path, "normative", f"cannot be read as CSV: {exc}.") from None
    need = {"variable", "percent", "mean", "sd"}
    if not need <= set(df.columns):
        raise InputFileError(path, "columns", f"needs {', '.join(sorted(need))} (and optionally phase), "
                             f"has {', '.join(map(str, df.columns))}.")
    if "phase" not in df.columns:
        df["phase"] = "cycle"
    return df


def _compare_pair(curves, a: str, b: str, var: str, phase: str, unit: str, alpha: float) -> dict:
    sel = curves[(curves["variable"] == var) & (curves["phase"] == phase)]
    ca, cb = sel[sel["condition"] == a], sel[sel["condition"] == b]
    base = {"condition_a": a, "condition_b": b, "variable": var, "phase": phase,
            "unit_of_value": str(sel["unit"].iloc[0]) if len(sel) else ""}
    if ca.empty or cb.empty:
        return {**base, "skipped": f"no {var} ({phase}) curves in {a if ca.empty else b}"}
    obs_unit = choose_unit(ca, cb, unit)
    xa, ka = observations(ca, obs_unit)
    xb, kb = observations(cb, obs_unit)
    paired = obs_unit == "participant" and sorted(ka) == sorted(kb)
    if paired:
        order = {k: i for i, k in enumerate(ka)}
        xb = xb[[kb.index(k) for k in sorted(order, key=order.get)]]
    try:
        res = compare_curves(xa, xb, percent=np.linspace(0, 100, xa.shape[1]), paired=paired, alpha=alpha)
    except ParameterError as exc:
        return {**base, "observation": obs_unit, "skipped": str(exc).removeprefix("spm: ")}
    return {**base, "observation": obs_unit, "result": res}


def _spm_comparisons(curves, condition_values, variables, unit: str, alpha: float) -> tuple[list, str]:
    levels = sorted(set(condition_values))
    if len(levels) < 2:
        return [], f"one condition ({levels[0] if levels else 'none'}): nothing to compare"
    if not spm_available():
        return [], SPM_INSTALL_HINT
    out = [_compare_pair(curves, a, b, var, phase, unit, alpha)
           for a, b in itertools.combinations(levels, 2) for var, phase in variables]
    return out, ""


def _cluster_table(comparisons):
    import pandas as pd

    rows = []
    for c in comparisons:
        r = c.get("result")
        if r is None:
            continue
        for k, cl in enumerate(r.clusters):
            rows.append({"condition_a": c["condition_a"], "condition_b": c["condition_b"], "variable": c["variable"],
                         "phase": c["phase"], "test": r.test, "observation": c["observation"], "n_a": r.n_a,
                         "n_b": r.n_b, "t_critical": r.t_critical, "alpha": r.alpha, "cluster": k, **cl})
    return pd.DataFrame(rows, columns=["condition_a", "condition_b", "variable", "phase", "test", "observation",
                                       "n_a", "n_b", "t_critical", "alpha", "cluster", "start_pct", "end_pct", "p",
                                       "sign"])


def _read_all(files, res: SummaryResult) -> list:
    from ._read import read_trial_data

    trials = []
    for f in files:
        try:
            trials.append(read_trial_data(f))
        except (SlippipeError, OSError, KeyError) as exc:
            res.problems.append(f"{f}: left out: {exc}")
    return trials


def _write_tables(res: SummaryResult, out_dir: Path, tables: dict, units: dict) -> None:
    for name, df in tables.items():
        for fmt in ("parquet", "csv"):
            res.files[f"{name}.{fmt}"] = write_table(out_dir / name, df, fmt=fmt, units=units.get(name, {}),
                                                      description=_DESCRIPTIONS[name])


def summarise_dataset(paths, out_dir: str | os.PathLike, *, condition: str = "auto",
                      spm_variables: str = "hip_flexion,knee_flexion,ankle_flexion,grf_normal:stance",
                      spm_unit: str = "auto", alpha: float = 0.05, normative: str | os.PathLike | None = None,
                      page: bool = True) -> SummaryResult:
    """Summarise a study: curves, spatiotemporal tables, SPM comparisons, ``summary.html``.

    Parameters
    ----------
    paths : sequence of path-like
        Trial files or folders of them (searched recursively).
    out_dir : path-like
        Output folder (created).
    condition : str, default "auto"
        How each trial's condition is found (:func:`slippipe.summary.conditions.assign_conditions`).
    spm_variables : str, default "hip_flexion,knee_flexion,ankle_flexion,grf_normal:stance"
        Curves compared by SPM (:func:`parse_spm_variables`).
    spm_unit : {"auto", "participant", "trial", "cycle"}, default "auto"
        Observation unit of the SPM tests (:mod:`slippipe.summary.spm`).
    alpha : float, default 0.05
        Family-wise alpha of the SPM tests.
    normative : path-like or None, default None
        CSV of normative bands (``variable, phase, percent, mean, sd``).
    page : bool, default True
        Write ``summary.html``.

    Returns
    -------
    SummaryResult
    """
    import pandas as pd

    out_dir = Path(out_dir)
    files = find_trial_files(paths)
    if not files:
        raise InputFileError(Path(paths[0]) if paths else Path("."), "trial files", "none found (*_trial.h5).",
                             "Run `slippipe ingest` first.")
    res = SummaryResult(out_dir=out_dir)
    trials = _read_all(files, res)
    res.n_trials = len(trials)
    participants, sessions = cond.read_tsv_tables(_tsv_folders(paths, trials))
    res.conditions, res.condition_rule = cond.assign_conditions(trials, condition, participants, sessions)
    curve_parts, exc_parts, st_rows = [], [], []
    for t in trials:
        c, e = trial_curves(t)
        c["condition"] = res.conditions[t.trial_id]
        e.insert(2, "condition", res.conditions[t.trial_id])
        curve_parts.append(c)
        exc_parts.append(e)
        st_rows += trial_spatiotemporal(t, res.conditions[t.trial_id])
        res.problems += [f"{t.trial_id}: {n}" for n in t.notes]
    curves = pd.concat(curve_parts, ignore_index=True) if curve_parts else pd.DataFrame()
    excluded = pd.concat(exc_parts, ignore_index=True) if exc_parts else pd.DataFrame()
    st = pd.DataFrame(st_rows)
    st_units = {"participant": "1", "session": "1", "condition": "1", "trial": "1", "side": "1",
                **SPATIOTEMPORAL_UNITS, **{c: "%" for c in st.columns if c.startswith("si_")}}
    st_summary = summarise_spatiotemporal(st) if len(st) else pd.DataFrame()
    res.n_curves = int(len(curves) // 101)
    res.exclusions = excluded.groupby("reason").size().to_dict() if len(excluded) else {}
    live = [res.conditions[t.trial_id] for t in trials if not t.calibration_role]
    res.comparisons, res.spm_note = _spm_comparisons(curves, live, parse_spm_variables(spm_variables),
                                                     spm_unit, alpha)
    res.slips, res.slip_trials, res.outcomes, res.slip_rows = slip_tables(trials, res.conditions)
    tables = {"dataset_curves": curves, "dataset_spatiotemporal": st, "dataset_spatiotemporal_summary": st_summary,
              "dataset_exclusions": excluded, "dataset_spm_clusters": _cluster_table(res.comparisons),
              "dataset_slips": res.slips, "dataset_slip_trials": res.slip_trials, "dataset_outcomes": res.outcomes}
    units = {"dataset_curves": {"percent": "%", "value": "see the unit column"},
             "dataset_spatiotemporal": st_units, "dataset_spatiotemporal_summary": {"mean": "see unit",
                                                                                   "sd": "see unit"},
             "dataset_spm_clusters": {"start_pct": "%", "end_pct": "%", "t_critical": "1", "p": "1"},
             "dataset_slips": SLIP_UNITS, "dataset_slip_trials": SLIP_UNITS, "dataset_outcomes": {"n_trials": "1"}}
    _write_tables(res, out_dir, tables, units)
    res.curves, res.spatiotemporal, res.spatiotemporal_summary, res.excluded = curves, st, st_summary, excluded
    if page:
        from .page import write_summary_page

        norms = _read_normative(normative) if normative else None
        res.files["summary.html"] = write_summary_page(res, out_dir / "summary.html", normative=norms)
    return res
