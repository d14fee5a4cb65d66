"""A trial's tables as CSV or Parquet, for R, SPSS and pandas users.

Tables (each with ``trial_id`` as its first column, then the columns as
stored in the trial file, ``docs/hdf5.md``):

========================  ==============================================================
``steps``                 ``/steps``: one row per step (side, strike/off time, step
                          length and time, speed, slip, RCOF of the step...)
``events``                ``/events``: time, kind, side, source
``phases``                ``/phases/intervals``: phase (S1-S4), t_start, t_end
``kinetics_steps``        ``/kinetics/steps`` (``source = "plate"``) and
                          ``/kinetics/shoe/steps`` (``source = "shoe"``): RCOF per contact
``model_metrics``         ``/model/metrics`` (validate stage): one row of model-vs-experiment
                          metrics; per-coordinate lists become ``<name>_q1`` ... ``_q7``
========================  ==============================================================

Per trial, ``<trial_id>_<table>.csv`` (or ``.parquet``) for every table the
trial has, and a BIDS-style sidecar ``<trial_id>_<table>.json`` giving each
column's unit (SI, as in the trial file: s, m, m/s, rad; ``1`` for
dimensionless and text) and description. The dataset-wide files
``dataset_<table>.<ext>`` stack the trials' rows (columns missing in a trial
are empty). CSV: comma separated, a header line, ``.`` decimal point, empty
cells for missing values, full float precision (``repr``), UTF-8; read with
``pandas.read_csv(path)`` or ``read.csv(path)`` in R.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable

import numpy as np

from ..errors import ParameterError
from ._common import ExportResult, TrialReader

from ..io.tables import write_table

__all__ = ["TABLE_NAMES", "trial_tables", "export_tables", "export_dataset_tables", "write_table"]

#: Tables written, in order.
TABLE_NAMES = ("steps", "events", "phases", "kinetics_steps", "model_metrics")

_Q = ("q1", "q2", "q3", "q4", "q5", "q6", "q7")


def _frame(table, trial_id: str):
    """A stored Table as a DataFrame with decoded text, plus its units; trial_id first."""
    import pandas as pd

    cols = {}
    for k, v in table.columns.items():
        a = np.asarray(v)
        if a.dtype.kind in "OSU":
            a = np.array([x.decode() if isinstance(x, bytes) else str(x) for x in a.tolist()], dtype=object)
        elif a.dtype.kind == "b":
            a = a.astype(bool)
        cols[k] = a
    df = pd.DataFrame(cols)
    df.insert(0, "trial_id", trial_id)
    units = {"trial_id": "1", **{k: str(table.units.get(k, "1") or "1") for k in table.columns}}
    return df, units


def trial_tables(trial_path: str | os.PathLike) -> tuple[dict, dict]:
    """The tables of one trial.

    Parameters
    ----------
    trial_path : str or os.PathLike
        A slippipe trial file.

    Returns
    -------
    tables : dict of str to pandas.DataFrame
        The tables of :data:`TABLE_NAMES` the trial has (a stage that did
        not run gives no table).
    units : dict of str to dict
        Per table, column -> unit.
    """
    import pandas as pd

    reader = TrialReader(trial_path)
    tid = reader.trial_id
    out, units = {}, {}
    for name, path in (("steps", "steps"), ("events", "events"), ("phases", "phases/intervals")):
        if reader.has(path):
            out[name], units[name] = _frame(reader.group(path), tid)
    parts, part_units = [], {}
    for source, path in (("plate", "kinetics/steps"), ("shoe", "kinetics/shoe/steps")):
        if reader.has(path):
            df, u = _frame(reader.group(path), tid)
            if "source" in df.columns:  # the shoe table's own column (sensor name)
                df = df.rename(columns={"source": "sensor"})
                u["sensor"] = u.pop("source")
            df.insert(1, "source", source)
            parts.append(df)
            part_units.update(u)
    if parts:
        out["kinetics_steps"] = pd.concat(parts, ignore_index=True, sort=False)
        units["kinetics_steps"] = {"source": "1", **part_units}
    if reader.has("model/metrics"):
        attrs = dict(reader.group("model/metrics").attrs)
        row: dict[str, object] = {"trial_id": tid}
        u: dict[str, str] = {"trial_id": "1"}
        for k, v in attrs.items():
            if isinstance(v, str):
                try:
                    parsed = json.loads(v)
                    v = parsed if isinstance(parsed, (list, dict)) else v
                except ValueError:
                    pass
            if isinstance(v, dict):
                continue
            if isinstance(v, (list, tuple, np.ndarray)):
                vals = list(np.asarray(v).ravel())
                names = _Q if len(vals) == 7 else tuple(str(i + 1) for i in range(len(vals)))
                for n, x in zip(names, vals):
                    row[f"{k}_{n}"] = x
                    u[f"{k}_{n}"] = _metric_unit(k)
            else:
                row[k] = v.item() if isinstance(v, np.generic) else v
                u[k] = _metric_unit(k)
        out["model_metrics"] = pd.DataFrame([row])
        units["model_metrics"] = u
    return out, units


def _metric_unit(name: str) -> str:
    for suffix, unit in (("_deg", "deg"), ("_m", "m"), ("_s", "s"), ("_bw", "body weight"), ("_pct", "%")):
        if name.endswith(suffix) or f"{suffix}_" in name:
            return unit
    return "1"




_DESCRIPTIONS = {
    "steps": "one row per step (docs/hdf5.md /steps)",
    "events": "gait events (docs/hdf5.md /events)",
    "phases": "phase intervals S1-S4 (docs/hdf5.md /phases/intervals)",
    "kinetics_steps": "RCOF per foot contact, from the plates (source plate) and the shoes (source shoe)",
    "model_metrics": "model-vs-experiment metrics of the validate stage (/model/metrics)",
}


def export_tables(trial_path: str | os.PathLike, out_dir: str | os.PathLike, *, fmt: str = "csv") -> ExportResult:
    """Write one file per table of a trial.

    Parameters
    ----------
    trial_path : str or os.PathLike
        A slippipe trial file.
    out_dir : str or os.PathLike
        Output folder.
    fmt : {"csv", "parquet"}, default "csv"
        File format.

    Returns
    -------
    ExportResult
        ``files`` maps table names to files; ``tables`` holds the DataFrames
        and units (for :func:`export_dataset_tables`); status ``"skipped"``
        when the trial has no table.
    """
    if fmt not in ("csv", "parquet"):
        raise ParameterError(f"export: fmt must be 'csv' or 'parquet', got {fmt!r}.")
    tables, units = trial_tables(trial_path)
    reader = TrialReader(trial_path)
    res = ExportResult(trial_id=reader.trial_id, path=reader.path)
    for name in TABLE_NAMES:
        if name not in tables:
            res.problems.append(f"no {name} table (its stage did not run on this trial)")
            continue
        res.files[name] = write_table(Path(out_dir) / f"{res.trial_id}_{name}", tables[name], fmt=fmt,
                                      units=units[name], description=_DESCRIPTIONS[name])
        res.tables[name] = (tables[name], units[name])
    if not res.files:
        res.status = "skipped"
    return res


def export_dataset_tables(results: Iterable[ExportResult], out_dir: str | os.PathLike, *,
                          fmt: str = "csv") -> list[Path]:
    """Write ``dataset_<table>.<ext>``: every trial's rows of each table, stacked.

    Parameters
    ----------
    results : iterable of ExportResult
        Per-trial results of :func:`export_tables` (failed or skipped trials
        contribute nothing).
    out_dir : str or os.PathLike
        Output folder.
    fmt : {"csv", "parquet"}, default "csv"
        File format.

    Returns
    -------
    list of Path
        The files written (one per table that any trial has).
    """
    import pandas as pd

    results = list(results)
    out = []
    for name in TABLE_NAMES:
        parts = [r.tables[name] for r in results if getattr(r, "tables", None) and name in r.tables]
        if not parts:
            continue
        df = pd.concat([p[0] for p in parts], ignore_index=True, sort=False)
        units: dict[str, str] = {}
        for _, u in parts:
            units.update(u)
        out.append(write_table(Path(out_dir) / f"dataset_{name}", df, fmt=fmt, units=units,
                               description=_DESCRIPTIONS[name] + "; all trials"))
    return out
