"""The C3D's own numbers in ``/raw`` (trial file format 3): stored words and plate recipes, and their SI.

Format 3 stores ``/raw`` as the archive of the C3D as read (docs/hdf5.md): the point words
(float32, file units, C3D frame), the analog samples with each channel's offset and scale, and
per force plate what rebuilds it from those samples. This module builds those channels for the
writer (:func:`slippipe.io.trialfile.raw_groups`) and decodes them back to the SI arrays the C3D
reader gave (:func:`decode_raw_part`), with the reader's own expressions
(:mod:`slippipe.io.c3d`), so that every reader (:func:`slippipe.io.trialfile.open_trial`,
:func:`slippipe.io.hdf5.read_group`) gets them bit for bit. It depends on neither of those modules.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InputFileError
from ..trial import Channel, ForcePlate, Group
from . import c3d

__all__ = ["DECODED_RAW", "analog_word_channels", "decode_raw", "decode_raw_part", "plate_arrays", "plate_recipe_channels",
           "point_word_channels"]


def point_word_channels(words: dict, xyz: Channel, residual: Channel | None) -> dict:
    """``/raw/points/xyz`` and ``residual`` as the C3D's words (float32, C3D frame, file units; docs/hdf5.md)."""
    conv = "SI = float64(stored) * word_scale * to_si"
    out = {"xyz": Channel(words["xyz"], words["unit"], "c3d", ("x", "y", "z"),
                          {**dict(xyz.attrs), "word_scale": words["xyz_scale"], "to_si": words["to_si"], "si_unit": "m",
                           "si_frame": "lab: x_lab = lab_rotation @ x_c3d", "conversion": conv})}
    if residual is not None:
        out["residual"] = Channel(words["residual"], words["unit"], None, (),
                                  {**dict(residual.attrs), "word_scale": words["residual_scale"],
                                   "to_si": words["to_si"], "si_unit": "m", "conversion": conv})
    return out


def analog_word_channels(words: dict, data: Channel) -> dict:
    """``/raw/analog/words`` and the per-channel ``offset``, ``scale``, ``to_si`` (docs/hdf5.md)."""
    n = data.data.shape[1] if data.data.ndim == 2 else 0
    return {
        "words": Channel(words["words"], "1", None, (),
                         {"gen_scale": words["gen_scale"], "units": list(data.attrs["units"]),
                          "orig_units": list(data.attrs["orig_units"]),
                          "conversion": "C3D units = (float64(words) - offset) * (scale * gen_scale); "
                                        "SI = float32(C3D units * to_si)"}),
        "offset": Channel(np.asarray(words["offset"], dtype=np.float64).reshape(n), "1"),
        "scale": Channel(np.asarray(words["scale"], dtype=np.float64).reshape(n), "1"),
        "to_si": Channel(np.asarray(words["to_si"], dtype=np.float64).reshape(n), "1"),
    }


def plate_arrays(fp: ForcePlate) -> dict:
    """A plate's wrench and COP as arrays (plates not rebuildable from ``/raw/analog``, and format 2)."""
    return {
        "force": Channel(fp.force, "N", "lab", ("x", "y", "z"), {"quantity": "ground reaction force on the subject"}),
        "moment": Channel(fp.moment, "N*m", "lab", ("x", "y", "z"), {"about": "centre of the plate's working surface"}),
        "cop": Channel(fp.cop, "m", "lab", ("x", "y", "z"), {"fz_min_n": fp.fz_min_n}),
        "free_moment": Channel(fp.free_moment, "N*m", "lab", (), {"axis": "vertical (+y)"}),
    }


def plate_recipe_channels(recipe: dict) -> dict:
    """What rebuilds a plate from ``/raw/analog`` (:func:`slippipe.io.c3d.plate_from_recipe`)."""
    g = recipe["geometry"]
    out = {"channels": Channel(np.asarray(recipe["channels"], dtype=np.int64), "1", None, (),
                               {"description": "0-based columns of /raw/analog/words"}),
           "corners_c3d": Channel(np.ascontiguousarray(g.corners, dtype=float), "m", "c3d", ("x", "y", "z")),
           "origin": Channel(np.ascontiguousarray(g.origin, dtype=float), "m", "plate", (),
                             {"description": "FORCE_PLATFORM:ORIGIN as used (z < 0; type 3: a, b, az0)"})}
    if g.cal_matrix is not None:
        out["cal_matrix"] = Channel(np.ascontiguousarray(g.cal_matrix, dtype=float), "1", None, (),
                                    {"description": "wrench = cal_matrix @ channels (CAL_MATRIX, transposed from "
                                                    "the C3D's column-major order)"})
    return out


#: Parts of ``/raw`` stored as the C3D's words or recipes (format 3) and decoded on read.
DECODED_RAW = ("points", "analog", "forceplates")


def decode_raw_part(name: str, node, stored, rot) -> Any:
    """A part of ``/raw`` in SI as the reader gave it (format 2's layout), from its stored layout.

    Parameters
    ----------
    name : str
        ``"points"``, ``"analog"`` or ``"forceplates"`` (other parts are returned as they are).
    node : Group
        The part as stored (format 3: C3D words and plate recipes; format 2: SI arrays, returned as is).
    stored : callable
        ``stored("analog")``: the stored ``/raw/analog`` group, or None (the plates are rebuilt from it).
    rot : ndarray, shape (3, 3)
        The root attribute ``lab_rotation``.

    Returns
    -------
    Group
        ``/raw/points`` with ``xyz`` (m, lab) and ``residual`` (m); ``/raw/analog`` with ``data``
        (float32, SI); ``/raw/forceplates/fpK`` with ``force``, ``moment``, ``cop``, ``free_moment``.
    """
    if not isinstance(node, Group):
        return node
    if name == "points" and "xyz" in node.items and "to_si" in node["xyz"].attrs:
        items = dict(node.items)
        n = int(np.asarray(node["time"].data).shape[0]) if "time" in node.items else 0
        for key in ("xyz", "residual"):
            if key not in items:
                continue
            ch = items[key]
            at = {k: v for k, v in ch.attrs.items() if k not in _WORD_ATTRS}
            si = c3d.words_to_si(ch.data, float(ch.attrs["word_scale"]), float(ch.attrs["to_si"]))
            if key == "xyz":
                xyz = c3d.lab_points(si, np.asarray(rot, dtype=float), n)
                items[key] = Channel(xyz, "m", "lab", ("x", "y", "z"), at)
            else:
                items[key] = Channel(si, "m", None, (), at)
        return Group(items, dict(node.attrs))
    if name == "analog" and "words" in node.items:
        w = node["words"]
        at = {k: v for k, v in w.attrs.items() if k in ("units", "orig_units")}
        data = c3d.analog_si(_analog64(node), node["to_si"].data)
        items = {"time": node["time"], "data": Channel(data, "mixed", None, (), at),
                 **{k: v for k, v in node.items.items() if k not in ("time", "words", "offset", "scale", "to_si")}}
        return Group(items, dict(node.attrs))
    if name == "forceplates" and any(isinstance(g, Group) and "channels" in g.items and "force" not in g.items
                                     for g in node.items.values()):
        a = stored("analog")
        analog = _analog64(a)
        items = {}
        for key, g in node.items.items():
            if not (isinstance(g, Group) and "channels" in g.items and "force" not in g.items):
                items[key] = g
                continue
            fp = c3d.plate_from_recipe(key, analog, int(g.attrs["plate_type"]), g["channels"].data,
                                       g["corners_c3d"].data, g["origin"].data,
                                       g["cal_matrix"].data if "cal_matrix" in g.items else None,
                                       float(g.attrs["moment_to_n_m"]), int(g.attrs["zero_guard_samples"]),
                                       float(g.attrs["fz_min_n"]), rot)
            plate_items = {**plate_arrays(fp), **{k: v for k, v in g.items.items()
                                                   if k not in ("channels", "corners_c3d", "origin", "cal_matrix")}}
            attrs = {k: v for k, v in g.attrs.items()
                     if k not in ("moment_to_n_m", "zero_guard_samples", "rebuilt_from")}
            items[key] = Group(plate_items, attrs)
        return Group(items, dict(node.attrs))
    return node


#: Attributes of stored words that the SI arrays do not carry.
_WORD_ATTRS = ("word_scale", "to_si", "si_unit", "si_frame", "conversion")


def _analog64(a) -> np.ndarray:
    """The analog channels in the C3D's units (float64) from a stored ``/raw/analog`` with ``words``."""
    if not isinstance(a, Group) or "words" not in a.items:
        raise InputFileError("trial file", "/raw/analog/words", "is missing, but the force plates are stored as "
                             "recipes rebuilt from it.", "The file is damaged; re-ingest the trial with --force.")
    return c3d.analog_from_words(a["words"].data, a["offset"].data, a["scale"].data,
                                 float(a["words"].attrs["gen_scale"]))


def decode_raw(raw: Group, root: dict) -> Group:
    """The whole ``/raw`` group in SI (format 2's layout) from either stored layout (:func:`decode_raw_part`)."""
    if not isinstance(raw, Group):
        return raw
    rot = np.asarray(root.get("lab_rotation", np.eye(3)), dtype=float)
    stored = raw.items.get
    items = {k: decode_raw_part(k, v, stored, rot) if k in DECODED_RAW else v for k, v in raw.items.items()}
    return Group(items, dict(raw.attrs))
