"""The per-trial HDF5 file (format ``slippipe-trial``, see ``docs/hdf5.md``).

One file per trial; one group per stage (``/raw``, ``/events``,
``/kinematics``, ``/kinetics``, ``/sync``, ``/forces``, later ``/model``,
``/validate``, ``/hzd``, ``/report``). Every dataset carries ``unit`` and
``frame`` attributes; tables are groups of equal-length column datasets.
Files are written to a temporary file in the same folder and renamed, so a
crash never leaves a half-written result, and an existing file or group is
only replaced when ``force`` is given.
"""

from __future__ import annotations

import json
import os
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .. import __version__
from ..errors import InputFileError, OutputExistsError
from ..trial import Channel, Group, Table

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "write_trial_file",
    "write_stage",
    "read_group",
    "read_root_attrs",
    "check_format",
    "utc_now",
]

FORMAT = "slippipe-trial"
FORMAT_VERSION = 1


def utc_now() -> str:
    """Current time, UTC, ISO 8601 with seconds (``2026-12-12T14:00:00Z``)."""
    return datetime.now(timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


# ------------------------------------------------------------------------------------------------
# attribute and dataset encoding
# ------------------------------------------------------------------------------------------------

def _encode_attr(value: Any):
    if value is None:
        return "null"
    if isinstance(value, (dict, list, tuple)):
        arr = None
        if isinstance(value, (list, tuple)) and value and all(isinstance(v, (int, float, np.number)) and
                                                              not isinstance(v, bool) for v in value):
            arr = np.asarray(value, dtype=float)
        if arr is not None:
            return arr
        return json.dumps(_jsonable(value))
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray) and value.dtype.kind in "UO":
        return json.dumps([str(v) for v in value.ravel()])
    return value


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


def _decode_attr(value: Any):
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    if isinstance(value, str):
        if value == "null":
            return None
        if value[:1] in "[{":
            try:
                return json.loads(value)
            except json.JSONDecodeError:
                return value
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _set_attrs(obj, attrs: dict):
    for k, v in attrs.items():
        obj.attrs[k] = _encode_attr(v)


def _write_array(parent: h5py.Group, name: str, data: np.ndarray, *, compress: bool) -> h5py.Dataset:
    arr = np.asarray(data)
    if arr.dtype.kind in "UO":
        return parent.create_dataset(name, data=np.asarray([str(x) for x in arr.ravel()], dtype=object).reshape(arr.shape),
                                     dtype=h5py.string_dtype())
    if arr.dtype.kind == "b":
        arr = arr.astype(np.uint8)
    kwargs = {}
    if compress and arr.size >= 4096:
        kwargs = {"compression": "gzip", "compression_opts": 1, "shuffle": True, "chunks": True}
    return parent.create_dataset(name, data=arr, **kwargs)


def _write_channel(parent: h5py.Group, name: str, ch: Channel, *, compress: bool):
    attrs = dict(ch.attrs)
    labels = attrs.pop("labels", None)
    ds = _write_array(parent, name, ch.data, compress=compress)
    ds.attrs["unit"] = ch.unit
    ds.attrs["frame"] = ch.frame if ch.frame is not None else "none"
    if ch.components:
        ds.attrs["components"] = ",".join(ch.components)
    if labels is not None:
        ds.attrs["labels"] = json.dumps([str(x) for x in labels])
    _set_attrs(ds, attrs)


def _write_group(parent: h5py.Group, name: str, node, *, compress: bool):
    if isinstance(node, Channel):
        _write_channel(parent, name, node, compress=compress)
    elif isinstance(node, Table):
        g = parent.create_group(name)
        g.attrs["kind"] = "table"
        g.attrs["columns"] = json.dumps(list(node.columns))
        g.attrs["n_rows"] = node.n_rows
        for col, values in node.columns.items():
            ds = _write_array(g, col, np.asarray(values), compress=False)
            ds.attrs["unit"] = node.units.get(col, "1")
            ds.attrs["frame"] = "none"
        _set_attrs(g, dict(node.attrs))
    elif isinstance(node, Group):
        g = parent.create_group(name)
        _set_attrs(g, node.attrs)
        for key, child in node.items.items():
            _write_group(g, key, child, compress=compress)
    else:
        raise TypeError(f"cannot write {type(node).__name__} at {name!r}")


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------

def _tmp_path(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def write_trial_file(path: str | os.PathLike, groups: dict[str, Group], *, root_attrs: dict, force: bool = False,
                     compress: bool = True) -> Path:
    """Write a new trial file atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (``.h5``). Parent folders are created.
    groups : dict of str to Group
        Top-level groups (``"raw"``, ``"events"``...); a key may be a path
        such as ``"raw/forcelog"``.
    root_attrs : dict
        Root attributes; ``format``, ``format_version``,
        ``slippipe_version`` and ``created`` are added.
    force : bool, default False
        Replace an existing file.
    compress : bool, default True
        gzip level 1 for large datasets (lossless).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    OutputExistsError
        If the file exists and ``force`` is False.
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: output exists. Use --force to replace it.")
    tmp = _tmp_path(path)
    try:
        with h5py.File(tmp, "w", track_order=True) as f:
            attrs = {"format": FORMAT, "format_version": FORMAT_VERSION, "slippipe_version": __version__,
                     "created": utc_now()}
            attrs.update(root_attrs)
            _set_attrs(f, attrs)
            for name, group in groups.items():
                parent = f
                parts = name.strip("/").split("/")
                for part in parts[:-1]:
                    parent = parent.require_group(part)
                _write_group(parent, parts[-1], group, compress=compress)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_stage(path: str | os.PathLike, name: str, group: Group, *, force: bool = False,
                compress: bool = True) -> Path:
    """Add (or, with ``force``, replace) one stage group of an existing trial file, atomically.

    The file is copied to a temporary file, the group written there, and the
    copy renamed over the original, so readers never see a partial group.

    Parameters
    ----------
    path : str or os.PathLike
        An existing trial file.
    name : str
        Group path (``"validate"``, ``"model/fit"``).
    group : Group
        Contents.
    force : bool, default False
        Replace the group if it exists.
    compress : bool, default True
        gzip large datasets.

    Returns
    -------
    Path

    Raises
    ------
    OutputExistsError
        If the group exists and ``force`` is False.
    """
    import shutil

    path = Path(path)
    check_format(path)
    with h5py.File(path, "r") as f:
        exists = name.strip("/") in f
    if exists and not force:
        raise OutputExistsError(f"{path}: group /{name.strip('/')} exists. Use --force to replace it.")
    tmp = _tmp_path(path)
    try:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as f:
            key = name.strip("/")
            if key in f:
                del f[key]
            parts = key.split("/")
            parent = f
            for part in parts[:-1]:
                parent = parent.require_group(part)
            _write_group(parent, parts[-1], group, compress=compress)
            f.attrs["modified"] = utc_now()
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def check_format(path: str | os.PathLike) -> dict:
    """Check that a file is a slippipe trial file this version can read.

    Parameters
    ----------
    path : str or os.PathLike
        HDF5 file.

    Returns
    -------
    dict
        Root attributes.

    Raises
    ------
    InputFileError
        If the file is not HDF5, not a slippipe trial, or has a newer
        ``format_version``.
    """
    path = Path(path)
    try:
        attrs = read_root_attrs(path)
    except OSError as exc:
        raise InputFileError(path, "file", f"is not a readable HDF5 file ({exc}).",
                             "Pass a file written by `slippipe ingest`.") from None
    if attrs.get("format") != FORMAT:
        raise InputFileError(path, "format", f"is {attrs.get('format')!r}, expected {FORMAT!r}.",
                             "Pass a file written by `slippipe ingest`.")
    version = int(attrs.get("format_version", 0))
    if version > FORMAT_VERSION:
        raise InputFileError(path, "format_version", f"is {version}, this slippipe reads up to {FORMAT_VERSION}.",
                             "Upgrade slippipe.")
    return attrs


def read_root_attrs(path: str | os.PathLike) -> dict:
    """Root attributes of an HDF5 file, decoded (JSON strings become objects)."""
    with h5py.File(path, "r") as f:
        return {k: _decode_attr(v) for k, v in f.attrs.items()}


def _read_node(obj):
    if isinstance(obj, h5py.Dataset):
        data = obj[()]
        if obj.dtype.kind == "O" or h5py.check_string_dtype(obj.dtype):
            data = np.asarray(obj.asstr()[()], dtype=object)
        attrs = {k: _decode_attr(v) for k, v in obj.attrs.items()}
        unit = attrs.pop("unit", "1")
        frame = attrs.pop("frame", "none")
        comps = attrs.pop("components", "")
        return Channel(np.asarray(data), unit, None if frame == "none" else frame,
                       tuple(comps.split(",")) if comps else (), attrs)
    attrs = {k: _decode_attr(v) for k, v in obj.attrs.items()}
    if attrs.get("kind") == "table":
        cols = attrs.pop("columns")
        attrs.pop("kind")
        attrs.pop("n_rows", None)
        columns, units = {}, {}
        for c in cols:
            ch = _read_node(obj[c])
            columns[c] = ch.data
            units[c] = ch.unit
        return Table(columns, units, attrs)
    return Group({k: _read_node(v) for k, v in obj.items()}, attrs)


def read_group(path: str | os.PathLike, name: str = "/"):
    """Read a group (or dataset) of a trial file back as Group / Table / Channel.

    Parameters
    ----------
    path : str or os.PathLike
        Trial file.
    name : str, default "/"
        Group path.

    Returns
    -------
    Group, Table or Channel

    Raises
    ------
    KeyError
        If the group does not exist.
    """
    check_format(path)
    with h5py.File(path, "r") as f:
        key = name.strip("/")
        obj = f if not key else f[key]
        return _read_node(obj)
