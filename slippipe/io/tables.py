"""Writing tables for other tools: CSV or Parquet, with a JSON sidecar of units (``slippipe export``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..errors import OutputError, ParameterError

__all__ = ["write_table"]


def write_table(path: str | os.PathLike, df, *, fmt: str, units: dict | None = None,
                description: str = "") -> Path:
    """Write one table (and its JSON sidecar of units).

    Parameters
    ----------
    path : str or os.PathLike
        Output file without or with its extension (``.csv``/``.parquet`` is set).
    df : pandas.DataFrame
        The table.
    fmt : {"csv", "parquet"}
        File format.
    units : dict or None, default None
        Column -> unit for the sidecar (``<stem>.json``).
    description : str, default ""
        Table description in the sidecar.

    Returns
    -------
    Path
        The table file.
    """
    path = Path(path).with_suffix("." + fmt)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if fmt == "csv":
            df.to_csv(path, index=False, float_format=None, lineterminator="\n", encoding="utf-8")
        elif fmt == "parquet":
            try:
                df.to_parquet(path, index=False)
            except ImportError as exc:
                raise ParameterError("export --to parquet needs pyarrow: pip install 'slippipe[parquet]'.") from exc
        else:
            raise ParameterError(f"export: fmt must be 'csv' or 'parquet', got {fmt!r}.")
        side = {"Description": description,
                **{c: {"Units": (units or {}).get(c, "1")} for c in df.columns}}
        path.with_suffix(".json").write_text(json.dumps(side, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}.") from exc
    return path
