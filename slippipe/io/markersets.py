"""Reading marker-set mapping files (JSON or TOML) and the built-in sets.

The mapping layout is described in :mod:`slippipe.gait.markersets`; this
module only reads files and hands the parsed mapping to
:func:`slippipe.gait.markersets.markerset_from_mapping`.
"""

from __future__ import annotations

import json
import os
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from ..errors import InputFileError
from ..gait.markersets import BUILTIN_MARKERSETS, MarkerSet, markerset_from_mapping

__all__ = ["read_markerset", "read_builtin_markerset", "builtin_markerset_names"]

_ALIASES = {"pig": "plug-in-gait", "hh": "helen-hayes", "cast": "ior", "opensim": "cluster"}


def builtin_markerset_names() -> tuple[str, ...]:
    """Names of the built-in marker sets, in the order automatic selection tries them."""
    return BUILTIN_MARKERSETS


def read_builtin_markerset(name: str) -> MarkerSet:
    """Read one built-in marker set from the package data.

    Parameters
    ----------
    name : str
        ``"plug-in-gait"`` (alias ``"pig"``), ``"helen-hayes"`` (``"hh"``),
        ``"ior"`` (``"cast"``) or ``"cluster"`` (``"opensim"``).

    Returns
    -------
    MarkerSet

    Raises
    ------
    InputFileError
        If there is no such built-in set.
    """
    key = _ALIASES.get(name.lower(), name.lower())
    if key not in BUILTIN_MARKERSETS:
        import difflib

        close = difflib.get_close_matches(key, list(BUILTIN_MARKERSETS) + list(_ALIASES), n=1)
        raise InputFileError(name, "marker set", f"no built-in marker set of that name; built-in sets: "
                             f"{list(BUILTIN_MARKERSETS)}.", f"Did you mean {close[0]!r}?" if close else "")
    res = resources.files("slippipe").joinpath("data", "markersets", f"{key}.json")
    data = json.loads(res.read_text(encoding="utf-8"))
    return markerset_from_mapping(data, source=f"builtin:{key}")


def read_markerset(path: "str | os.PathLike") -> MarkerSet:
    """Read a marker-set mapping file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.json`` or ``.toml`` file with the layout of
        :mod:`slippipe.gait.markersets`.

    Returns
    -------
    MarkerSet

    Raises
    ------
    InputFileError
        If the file is missing, has another suffix, cannot be parsed, or its
        content is invalid (naming the field).
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "marker set", "no such file and not a built-in marker set.",
                             f"Built-in sets: {list(BUILTIN_MARKERSETS)}; or give a .json/.toml mapping file.")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise InputFileError(path, "suffix", f"expected .json or .toml, got {suffix!r}.")
    try:
        text = path.read_text(encoding="utf-8")
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputFileError(path, "syntax", f"cannot parse: {exc}.") from exc
    if not isinstance(data, Mapping):
        raise InputFileError(path, "top level", "expected a table/object.")
    return markerset_from_mapping(data, source=str(path))
