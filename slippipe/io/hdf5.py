"""The per-trial HDF5 file (format ``slippipe-trial``, see ``docs/hdf5.md``).

One file per trial; one group per stage (``/raw``, ``/kinematics``,
``/events``, ``/phases``, ``/steps``, ``/coordinates``, ``/sync``,
``/forces``, ``/kinetics``, later ``/model``, ``/hzd``). Every dataset carries
``unit`` and ``frame`` attributes; tables are groups of equal-length column
datasets.

What is written is read back exactly (:func:`read_group`): booleans, integers,
floats (NaN included), strings, empty arrays, text columns of tables, and
attributes that are numbers, strings, arrays, lists or dicts (lists and dicts
are stored as JSON strings, and the attribute ``__json__`` of their owner
lists which ones, so that a plain string that happens to start with ``[``
stays a string; flat lists of ints or of floats are stored as numeric arrays,
listed in ``__lists__``). Tuples come back as lists, dict keys as strings.

Files are written to a temporary file in the same folder and renamed, so a
crash never leaves a half-written result; an existing file or group is only
replaced when ``force`` is given, and replacing a trial file keeps every group
of the old file that the writer does not own. Large numeric datasets are
compressed losslessly by default: Blosc (zstd; bit-shuffle, byte-shuffle for float64 results outside
``/raw``) through ``hdf5plugin`` (plain h5py readers ``import hdf5plugin`` first), LZF when it is not
installed.

Speed (issue 28): new str, float and int attributes are written through HDF5's own C
functions (the library h5py loaded), other attributes through h5py's low-level API with cached
HDF5 types; groups and datasets keep up to 64 attributes, groups up to 64 links, in their object
headers; the content digest of each group written is computed from the values
in memory while it is written (each array hashed once, nothing read back), and
:func:`group_digest` answers from it until the file is closed, and it is stored in the file at commit
(root attribute ``__digests__``, trusted only while the file's modification time is the one set at commit:
:func:`stored_digests`, docs/hdf5.md "Staleness"). Scalar float, int, bool and string attributes and float64
and int64 array attributes are read through HDF5's C functions too (:mod:`slippipe.io._hdf5_c`; half the time
of h5py's reading), the others through h5py.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable

import h5py
import numpy as np

from .._version import __version__
from ..errors import InputFileError, OutputError, OutputExistsError
from ..trial import Channel, Group, Table
from . import _hdf5_c
from .rawcodec import DECODED_RAW, decode_raw, decode_raw_part

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MIN_FORMAT_VERSION",
    "PROVENANCE_ATTRS",
    "write_trial_file",
    "write_groups",
    "write_stage",
    "read_group",
    "read_root_attrs",
    "check_format",
    "group_digest",
    "stored_digests",
    "utc_now",
]

FORMAT = "slippipe-trial"
#: Version 3: ``/raw`` stores the C3D's own numbers (``/raw/points/xyz`` and ``residual`` as the float32
#: point words in POINT:UNITS and the C3D frame, ``/raw/analog/words`` with per-channel offset and scale)
#: and the force plates as what rebuilds them from ``/raw/analog`` on read (docs/hdf5.md, ``/raw``).
#: Version 2: ``/events`` is one table (C3D events are rows with source "c3d"), the C3D's events are
#: also under ``/raw/events``, ``/coordinates`` holds q, ``/steps`` is the events stage's alone, every
#: stage group carries provenance; its ``/raw`` holds SI arrays, and it is read as before. Version-1 files
#: are refused (re-ingest them with ``--force``).
FORMAT_VERSION = 3
#: The oldest ``format_version`` this version reads.
MIN_FORMAT_VERSION = 2
#: Attributes that describe how a group was made, not what it holds: excluded from content digests.
PROVENANCE_ATTRS = ("stage", "stage_version", "slippipe_version", "created", "modified", "stage_params",
                    "inputs", "__json__", "__lists__")
#: Version of :func:`group_digest`'s definition, recorded with every input digest: a digest of
#: another version is not compared (the group is reported as "not checked", not as stale).
DIGEST_VERSION = 1
#: Numeric datasets with at least this many elements are compressed (:data:`CODEC`) unless disabled.
COMPRESS_MIN_SIZE = 1024
_JSON_KEY = "__json__"
_LIST_KEY = "__lists__"
#: Root attribute of the top-level groups' content digests at commit, with the file's modification time then
#: (:func:`stored_digests`); not among the attributes read back.
_DIGESTS_KEY = "__digests__"
_DIGESTS_NAME = _DIGESTS_KEY.encode()
_PROCESS_START = time.time()


def utc_now() -> str:
    """Current time, UTC, ISO 8601 with seconds (``2026-12-12T14:00:00Z``)."""
    return datetime.now(timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


# ------------------------------------------------------------------------------------------------
# attribute and dataset encoding
# ------------------------------------------------------------------------------------------------

def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


#: HDF5 types of attribute values, made once per dtype (``h5py.h5t.py_create`` is a large part of a write).
_ATTR_TYPES: dict = {}
_STR_DTYPE = h5py.string_dtype()
#: Marks an attribute value whose read-back form :func:`_set_attrs` does not predict (read from the file).
_UNPREDICTED = object()


def _attr_types(dtype: np.dtype, key):
    types = _ATTR_TYPES.get(key)
    if types is None:
        types = _ATTR_TYPES[key] = (h5py.h5t.py_create(dtype, logical=True), h5py.h5t.py_create(dtype))
    return types


#: Dataspaces of attributes and of datasets by shape, made once (HDF5 copies a dataspace it is given).
_ATTR_SPACES: dict = {}
_DSET_SPACES: dict = {}


def _attr_space(shape: tuple):
    """The dataspace h5py gives an attribute of this shape (scalar for ``()``), cached."""
    space = _ATTR_SPACES.get(shape)
    if space is None:
        if len(_ATTR_SPACES) > 256:
            _ATTR_SPACES.clear()
        space = _ATTR_SPACES[shape] = (h5py.h5s.create(h5py.h5s.SCALAR) if shape == ()
                                       else h5py.h5s.create_simple(shape))
    return space


def _write_attr(obj, key: str, value, *, fresh: bool) -> None:
    """``obj.attrs[key] = value`` through the low-level API for the common values.

    Strings, numbers, booleans, native-endian numeric arrays and arrays of strings get exactly the
    HDF5 type, shape and bytes that ``h5py``'s ``AttributeManager.create`` gives them (variable-length
    UTF-8 strings, scalar dataspaces for scalars), without its per-call type guessing; anything else
    goes through ``obj.attrs``.
    """
    if isinstance(value, str):
        arr, tkey = np.array(value, dtype=_STR_DTYPE), "str"
    elif isinstance(value, np.ndarray) and value.dtype.kind == "O":
        arr, tkey = np.asarray(value, dtype=_STR_DTYPE), "str"
    elif isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating, np.ndarray)):
        arr = np.asarray(value, order="C")
        if arr.dtype.kind not in "biuf" or arr.dtype.byteorder == ">" or arr.size == 0:
            obj.attrs[key] = value
            return
        tkey = arr.dtype.str
    else:
        obj.attrs[key] = value
        return
    htype, mtype = _attr_types(arr.dtype, tkey)
    oid, name = obj.id, key.encode("utf-8")
    if not fresh and h5py.h5a.exists(oid, name):
        h5py.h5a.delete(oid, name)
    attr = h5py.h5a.create(oid, name, htype, _attr_space(arr.shape))
    try:
        attr.write(arr, mtype=mtype)
    finally:
        attr.close()


#: Exact Python and numpy scalar types written by :func:`_write_scalar` (``bool`` is not among them:
#: it is stored as ``np.bool_``), with their kind.
_SCALAR_KINDS = {str: "s", float: "f", int: "i", np.float64: "f", np.int64: "i"}
_INT64_MIN, _INT64_MAX = -(2 ** 63), 2 ** 63 - 1
#: (HDF5 file type, memory type, numpy dtype, scalar dataspace) of each kind, made on first use.
_SCALAR_TYPES: dict = {}


#: HDF5's attribute calls for :func:`_write_scalar`'s fresh attributes (None: h5py's API for all).
_CAPI = _hdf5_c.load_capi()


def _scalar_types(kind: str):
    types = _SCALAR_TYPES.get(kind)
    if types is None:
        dtype = _STR_DTYPE if kind == "s" else np.dtype(np.float64 if kind == "f" else np.int64)
        htype, mtype = _attr_types(dtype, "str" if kind == "s" else dtype.str)
        ctype = None
        if _CAPI is not None:
            ct = _CAPI[3]
            ctype = ct.c_char_p if kind == "s" else ct.c_double if kind == "f" else ct.c_int64
        # a string's memory type is its file type (a C string pointer): no conversion through Python objects
        types = _SCALAR_TYPES[kind] = (htype, mtype, dtype, _attr_space(()), ctype,
                                       htype.id if kind == "s" else mtype.id)
    return types


def _write_fresh_c(oid, key: str, value, kind: str, types) -> bool:
    """Write a new scalar attribute through HDF5's C functions (:data:`_CAPI`): the same file type,
    dataspace and bytes as h5py writes. False (nothing written) when h5py must do it: a string with a
    NUL or that UTF-8 cannot encode, or an HDF5 error (h5py then raises its own error for it)."""
    htype, _, _, space, ctype, mid = types
    create, write, close, ctypes, phil = _CAPI[:5]
    try:
        if kind == "s":
            if "\x00" in value:
                return False
            buf = ctype(value.encode("utf-8"))
        else:
            buf = ctype(float(value) if kind == "f" else int(value))
        name = key.encode("utf-8")
    except (UnicodeEncodeError, TypeError):
        return False
    with phil:
        aid = create(oid.id, name, htype.id, space.id, 0, 0)
        if aid < 0:
            return False
        ok = write(aid, mid, ctypes.addressof(buf)) >= 0
        if close(aid) < 0 or not ok:
            h5py.h5a.delete(oid, name)
            return False
    return True


def _write_scalar(oid, key: str, value, kind: str, *, fresh: bool):
    """Write a str, float or int attribute as :func:`_write_attr` does; return its read-back value.

    The same HDF5 type (variable-length UTF-8 string, little-endian float64 or int64), scalar
    dataspace and bytes as :func:`_write_attr`, with the types looked up once per kind; a new attribute
    is written through HDF5's C functions (:func:`_write_fresh_c`: a third of h5py's cost per attribute).
    """
    types = _scalar_types(kind)
    if fresh and _CAPI is not None and _write_fresh_c(oid, key, value, kind, types):
        return value if kind == "s" else float(value) if kind == "f" else int(value)
    htype, mtype, dtype, space = types[:4]
    arr = np.array(value, dtype=dtype)
    name = key.encode("utf-8")
    if not fresh and h5py.h5a.exists(oid, name):
        h5py.h5a.delete(oid, name)
    attr = h5py.h5a.create(oid, name, htype, space)
    try:
        attr.write(arr, mtype=mtype)
    finally:
        attr.close()
    return value if kind == "s" else arr.item()


def _as_read(value):
    """What :func:`_read_attrs` gives back for a non-JSON attribute written from `value`."""
    if isinstance(value, str):
        return str(value)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, float, np.integer, np.floating)):
        return np.asarray(value).item()
    if isinstance(value, np.ndarray) and (value.dtype.kind == "O" or
                                          (value.dtype.kind in "biuf" and value.dtype.byteorder != ">")):
        return value
    return _UNPREDICTED


def _set_attrs(obj, attrs: dict, *, fresh: bool = False) -> dict:
    """Write attributes losslessly; lists, dicts and None go as JSON, named in ``__json__``.

    `fresh` says `obj` was just created (it has no attributes yet: nothing to merge or replace).
    Returns the attributes as :func:`_read_attrs` will read them back (a value it cannot predict is
    :data:`_UNPREDICTED`), for the content digest of what is being written.
    """
    if fresh:
        json_keys, list_keys = set(), set()
    else:
        json_keys = set(_decode_json_keys(_attr_or_none(obj, _JSON_KEY)))
        list_keys = set(_decode_json_keys(_attr_or_none(obj, _LIST_KEY)))
    decoded = {}
    oid = obj.id
    for key, value in attrs.items():
        key = str(key)
        if key in (_JSON_KEY, _LIST_KEY, _DIGESTS_KEY):
            continue
        list_keys.discard(key)
        scalar = _SCALAR_KINDS.get(type(value))
        if scalar is not None and (scalar != "i" or _INT64_MIN <= value <= _INT64_MAX):
            json_keys.discard(key)
            decoded[key] = _write_scalar(oid, key, value, scalar, fresh=fresh)
            continue
        if isinstance(value, (list, tuple)) and value and _uniform_numbers(value):
            arr = np.asarray(value)
            _write_attr(obj, key, arr, fresh=fresh)     # plain h5py users get a numeric array
            decoded[key] = arr.tolist()
            list_keys.add(key)
            json_keys.discard(key)
            continue
        if value is None or isinstance(value, (dict, list, tuple)):
            text = json.dumps(_jsonable(value), allow_nan=True)
            _write_scalar(oid, key, text, "s", fresh=fresh)
            decoded[key] = json.loads(text)
            json_keys.add(key)
            continue
        json_keys.discard(key)
        if isinstance(value, Path):
            value = str(value)
        if isinstance(value, np.ndarray) and value.dtype.kind in "UO":
            value = np.asarray([str(v) for v in value.ravel()], dtype=object).reshape(value.shape)
            obj.attrs.create(key, value, dtype=h5py.string_dtype()) if not fresh else \
                _write_attr(obj, key, value, fresh=fresh)
            decoded[key] = value
            continue
        if isinstance(value, (bool, np.bool_)):
            value = np.bool_(value)
        _write_attr(obj, key, value, fresh=fresh)
        decoded[key] = _as_read(value)
    for marker, keys in ((_JSON_KEY, json_keys), (_LIST_KEY, list_keys)):
        if keys:
            _write_scalar(oid, marker, json.dumps(sorted(keys)), "s", fresh=fresh)
        elif not fresh and marker in obj.attrs:
            del obj.attrs[marker]
    return decoded


def _uniform_numbers(values) -> bool:
    """A flat list of ints only, or of floats only (no bools): stored as an array, read back as a list."""
    kinds = set()
    for v in values:
        if isinstance(v, (bool, np.bool_)):
            return False
        if isinstance(v, (int, np.integer)):
            kinds.add("i")
        elif isinstance(v, (float, np.floating)):
            kinds.add("f")
        else:
            return False
    return len(kinds) == 1


def _decode_json_keys(raw) -> list[str]:
    if raw is None:
        return []
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8")
    try:
        keys = json.loads(raw)
    except (TypeError, ValueError):
        return []
    return [str(k) for k in keys] if isinstance(keys, list) else []


def _decode_scalar(value: Any):
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray) and value.dtype.kind == "O":
        return np.asarray([v.decode("utf-8", errors="replace") if isinstance(v, bytes) else v
                           for v in value.ravel()], dtype=object).reshape(value.shape)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


#: Memory types of attribute values read, made once per kind of value (what ``h5t.py_create`` gives for the
#: attribute's dtype: h5py's ``attrs[key]`` makes it again on every read).
_READ_TYPES: dict = {}


def _attr_names(oid) -> list[bytes]:
    """Attribute names of an object in h5py's order: creation order when it is tracked, else by name."""
    cpl = oid.get_create_plist()
    try:
        tracked = cpl.get_attr_creation_order() & h5py.h5p.CRT_ORDER_TRACKED
    finally:
        cpl.close()
    names: list[bytes] = []
    h5py.h5a.iterate(oid, lambda name, *_: names.append(name),
                     index_type=h5py.h5.INDEX_CRT_ORDER if tracked else h5py.h5.INDEX_NAME)
    return names


def _attr_value(obj, name: bytes):
    """``obj.attrs[name]`` through the low-level API: the same value and type for numbers, numeric arrays and
    variable-length strings (h5py's own reading for anything else)."""
    attr = h5py.h5a.open(obj.id, name)
    try:
        shape = attr.shape
        dtype = attr.dtype if shape is not None else None
        vlen = False
        if dtype is None or dtype.subdtype is not None:
            key = None
        elif dtype.metadata is None and dtype.kind in "biuf":
            key = dtype.str
        else:
            info = h5py.h5t.check_string_dtype(dtype)
            vlen = info is not None and info.length is None and dtype.kind == "O"
            key = ("vlen", info.encoding) if vlen else None
        if key is None:
            return obj.attrs[_decode_name(name)]
        mtype = _READ_TYPES.get(key)
        if mtype is None:
            mtype = _READ_TYPES[key] = h5py.h5t.py_create(dtype)
        arr = np.zeros(shape, dtype=dtype, order="C")
        attr.read(arr, mtype=mtype)
    finally:
        attr.close()
    if vlen:
        arr = np.array([b.decode("utf-8", "surrogateescape") for b in arr.flat], dtype=dtype).reshape(arr.shape)
    return arr[()] if arr.ndim == 0 else arr


def _decode_name(name: bytes):
    try:
        return name.decode("utf8")
    except UnicodeDecodeError:
        return name


def _attr_or_none(obj, key: str):
    """``obj.attrs.get(key)`` (see :func:`_attr_value`)."""
    if isinstance(obj, h5py.File):
        obj = obj["/"]
    name = key.encode("utf-8")
    return _attr_value(obj, name) if h5py.h5a.exists(obj.id, name) else None


#: HDF5's attribute-reading calls for :func:`_scalar_attrs_c` (None: h5py's low-level API for all).
_RCAPI = _hdf5_c.RCAPI
_NOT_READ = _hdf5_c.NOT_READ


def _scalar_attrs_c(obj, a=None) -> list | None:
    """:func:`slippipe.io._hdf5_c.scalar_attrs_c` with this module's functions, the digest record left unread."""
    return _hdf5_c.scalar_attrs_c(obj, _RCAPI if a is None else a, unread=_DIGESTS_NAME)


def _read_attrs(obj) -> dict:
    if isinstance(obj, h5py.File):
        obj = obj["/"]
    listed = _scalar_attrs_c(obj) if _RCAPI is not None and isinstance(obj, (h5py.Group, h5py.Dataset)) else None
    if listed is None:
        listed = [(name, _NOT_READ) for name in _attr_names(obj.id)]
    raw = {}
    for name, value in listed:
        if name == _DIGESTS_NAME:
            continue                # the writer's own record (:func:`stored_digests`), not a value
        key = _decode_name(name)
        if value is not _NOT_READ:
            raw[key] = value
            continue
        try:
            raw[key] = _attr_value(obj, name)
        except (OSError, TypeError, ValueError) as exc:  # an attribute HDF5 cannot decode
            raise InputFileError(obj.file.filename, f"{obj.name} attribute {key!r}",
                                 f"cannot be read ({exc}).", "The file is damaged; re-create it.") from None
    json_keys = set(_decode_json_keys(raw.get(_JSON_KEY)))
    list_keys = set(_decode_json_keys(raw.get(_LIST_KEY)))
    out = {}
    for key, value in raw.items():
        if key in (_JSON_KEY, _LIST_KEY):
            continue
        value = _decode_scalar(value)
        if key in json_keys and isinstance(value, str):
            try:
                value = json.loads(value)
            except ValueError:
                raise InputFileError(obj.file.filename, f"{obj.name} attribute {key!r}",
                                     "is marked JSON but is not valid JSON.",
                                     "The file is damaged; re-create it.") from None
        elif key in list_keys and isinstance(value, np.ndarray):
            value = value.tolist()
        out[key] = value
    return out


def _codec() -> tuple[str, dict]:
    """The compression of large numeric datasets: Blosc (zstd, bit-shuffle; :data:`_DERIVED_KWARGS` for
    float64 results) through ``hdf5plugin``, else LZF + shuffle (part of h5py). All lossless; see
    docs/hdf5.md, "Storage"."""
    try:
        import hdf5plugin
    except ImportError:  # pragma: no cover - hdf5plugin is a dependency; LZF keeps files readable anyway
        return "lzf", {"compression": "lzf", "shuffle": True}
    return "blosc-zstd", dict(hdf5plugin.Blosc(cname="zstd", clevel=BLOSC_CLEVEL,
                                               shuffle=hdf5plugin.Blosc.BITSHUFFLE))


def _byte_shuffle(kwargs: dict) -> dict:
    """The Blosc arguments `kwargs` with byte-shuffle instead of bit-shuffle (LZF's are returned as they are)."""
    if kwargs.get("compression") != 32001:
        return kwargs
    opts = list(kwargs["compression_opts"])
    opts[5] = 1                                          # Blosc's shuffle slot: 1 byte-shuffle, 2 bit-shuffle
    return dict(kwargs, compression_opts=tuple(opts))


#: zstd level of the Blosc codec. On a walk's trial file (raw/sub-btk01) level 1 gives 1736 kB of
#: datasets, 2 gives 1571 kB (-10 %: marker coordinates 675 -> 500 kB) for ~15 ms more per file,
#: 3 gives 1546 kB for ~50 ms more (benchmarks/bench_filesize.py; docs/performance.md, "file size").
BLOSC_CLEVEL = 2
CODEC, _CODEC_KWARGS = _codec()
#: The codec of float64 datasets outside ``/raw`` (computed results, full-entropy mantissas): Blosc with
#: byte-shuffle, which packs them ~13 % tighter than bit-shuffle and writes faster (/kinetics and
#: /kinematics/joint_centres of the public set: 17.9 -> 15.6 MB); bit-shuffle stays for ``/raw`` (C3D
#: values: marker coordinates 15 % larger with byte-shuffle) and every other dtype. docs/hdf5.md, "Storage".
_DERIVED_KWARGS = _byte_shuffle(_CODEC_KWARGS)


def _write_array(parent: h5py.Group, name: str, data, *, compress: bool, derived: bool = False):
    """Write one dataset; returns it and the values as written (numeric array, or the list of strings).

    `derived` (a group other than ``/raw``) selects the codec of float64 arrays (:data:`_DERIVED_KWARGS`).
    """
    arr = np.asarray(data)
    big = compress and arr.size >= COMPRESS_MIN_SIZE and arr.ndim >= 1
    if big and derived and arr.dtype == np.float64 and CODEC == "blosc-zstd":
        return _new_dataset(parent, name, arr, big, _DERIVED_KWARGS), arr
    if arr.dtype.kind in "UOS":
        flat = [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in arr.ravel()]
        fixed = _fixed_strings(flat) if arr.ndim >= 1 else None
        if fixed is None:
            ds = parent.create_dataset(name, data=np.asarray(flat, dtype=object).reshape(arr.shape),
                                       dtype=h5py.string_dtype())
        else:
            utf8 = h5py.string_dtype("utf-8", fixed.dtype.itemsize)   # a view: h5py converts no bytes
            if not big or CODEC == "blosc-zstd":
                return _new_dataset(parent, name, fixed.view(utf8).reshape(arr.shape), big), (arr.shape, flat)
            ds = parent.create_dataset(name, data=fixed.view(utf8).reshape(arr.shape),
                                       **(dict(_CODEC_KWARGS, chunks=True) if big else {}))
        return ds, (arr.shape, flat)
    if arr.dtype.kind in "biuf" and arr.dtype.metadata is None and arr.dtype.byteorder != ">" and \
            (not big or CODEC == "blosc-zstd"):
        return _new_dataset(parent, name, arr, big), arr
    kwargs = dict(_CODEC_KWARGS, chunks=True) if big else {}
    return parent.create_dataset(name, data=arr, **kwargs), arr


#: Dataset creation property lists (by chunk shape; None: contiguous) and HDF5 types (by dtype), made once.
_DCPLS: dict = {}
_DSET_TYPES: dict = {}


def _dcpl(chunks: tuple | None, codec: dict | None = None):
    """The creation property list h5py's ``create_dataset`` makes for a numeric dataset: no time stamps, no
    attribute creation order; with `chunks`, the Blosc filter of `codec` (:data:`_CODEC_KWARGS` by default;
    optional). Up to :data:`ATTR_MAX_COMPACT` attributes stay in the object header (h5py's default, 8, moves
    more to a fractal heap and B-trees: ``/raw/points/xyz`` has 11)."""
    codec = _CODEC_KWARGS if codec is None else codec
    key = (chunks, None if chunks is None else codec["compression_opts"])
    dcpl = _DCPLS.get(key)
    if dcpl is None:
        if len(_DCPLS) > 256:
            _DCPLS.clear()
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        if chunks is not None:
            dcpl.set_chunk(chunks)
            dcpl.set_filter(codec["compression"], h5py.h5z.FLAG_OPTIONAL, codec["compression_opts"])
        dcpl.set_obj_track_times(False)
        dcpl.set_attr_creation_order(0)
        dcpl.set_attr_phase_change(ATTR_MAX_COMPACT, ATTR_MAX_COMPACT - 8)   # as the groups: no dense storage
        _DCPLS[key] = dcpl
    return dcpl


def _new_dataset(parent, name: str, arr: np.ndarray, big: bool, codec: dict | None = None) -> _Written:
    """``parent.create_dataset(name, data=arr, **compression if big)`` through the low-level API.

    The same HDF5 type, dataspace, layout (h5py's chunk guess), filter and creation properties as h5py
    gives a native-endian numeric array, without its per-call argument checks and property building.
    """
    from h5py._hl.filters import guess_chunk

    data = np.asarray(arr, order="C")
    tkey = (data.dtype.str, data.dtype.metadata is not None)   # fixed-length UTF-8 text: an S dtype with metadata
    tid = _DSET_TYPES.get(tkey)
    if tid is None:
        tid = _DSET_TYPES[tkey] = h5py.h5t.py_create(data.dtype, logical=1)
    space = _DSET_SPACES.get(data.shape)
    if space is None:
        if len(_DSET_SPACES) > 256:
            _DSET_SPACES.clear()
        space = _DSET_SPACES[data.shape] = h5py.h5s.create_simple(data.shape)
    chunks = guess_chunk(data.shape, None, data.dtype.itemsize) if big else None
    dsid = h5py.h5d.create(parent.id, name.encode("utf-8"), tid, space, dcpl=_dcpl(chunks, codec))
    dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, data)
    return _Written(dsid)


class _Written:
    """A dataset just created, by its low-level id (what the attribute writer needs); its ``h5py.Dataset``
    is made only when something else is asked for."""

    __slots__ = ("_ds", "id")

    def __init__(self, dsid):
        self.id = dsid
        self._ds = None

    @property
    def dataset(self) -> h5py.Dataset:
        if self._ds is None:
            self._ds = h5py.Dataset(self.id)
        return self._ds

    def __getattr__(self, name):
        return getattr(self.dataset, name)


def _fixed_strings(flat: list[str]) -> np.ndarray | None:
    """The strings as one fixed-length UTF-8 array (NUL-padded), or None when that would not read back exactly.

    Variable-length strings cost HDF5 a global-heap object each (16 bytes of pointer in the dataset and
    ~30 in the heap, none of it compressible): a per-frame text column of a 30 s trial took 120 kB that
    way. Fixed-length strings are one compressible block and read back the same through ``asstr()``
    (embedded NULs included); a string ending in NUL would lose it to the padding, so such an array
    goes the variable-length way, which refuses it (as before).
    """
    if not flat:
        return None
    enc = [v.encode("utf-8") for v in flat]
    if any(e.endswith(b"\x00") for e in enc):
        return None
    return np.array(enc, dtype=f"S{max(1, max(map(len, enc)))}")


# A written node's mirror, for its content digest without reading the file back:
# ("d", h5py dataset, attrs as read, values as written) or ("g", h5py group, attrs as read, {name: mirror}).

def _write_channel(parent: h5py.Group, name: str, ch: Channel, *, compress: bool, derived: bool = False):
    ds, values = _write_array(parent, name, ch.data, compress=compress, derived=derived)
    attrs = {"unit": ch.unit, "frame": ch.frame if ch.frame is not None else "none"}
    if ch.components:
        attrs["components"] = ",".join(ch.components)
    attrs.update(ch.attrs)
    return ("d", ds, _set_attrs(ds, attrs, fresh=True), values)


#: Attributes an object keeps in its header before HDF5 moves them to "dense" storage (a fractal heap
#: and two B-trees, several kB per object): HDF5's default is 8; the stage groups carry 10-20.
ATTR_MAX_COMPACT = 64
#: File-format bounds of the trial files: objects in the HDF5 1.10 formats (compact chunk indexes and
#: object headers; any HDF5 >= 1.10, h5py >= 2.8, reads them), not the 1.8 ones that h5py picks by default.
LIBVER = ("v110", "v110")


#: Links a group keeps in its object header before HDF5 moves them to dense storage (a fractal heap and two
#: B-trees, ~1.4 kB per group): HDF5's default is 8; the stage groups have up to 25 members.
LINK_MAX_COMPACT = 64
#: The group and link creation property lists of :func:`_new_group`, made once.
_GROUP_PLISTS: list = []


def _group_plists():
    if not _GROUP_PLISTS:
        gcpl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
        order = h5py.h5p.CRT_ORDER_TRACKED | h5py.h5p.CRT_ORDER_INDEXED
        gcpl.set_link_creation_order(order)
        gcpl.set_attr_creation_order(order)
        gcpl.set_attr_phase_change(ATTR_MAX_COMPACT, ATTR_MAX_COMPACT - 8)
        if _CAPI is not None:
            with _CAPI[4]:
                _CAPI[5](gcpl.id, LINK_MAX_COMPACT, LINK_MAX_COMPACT - 8)
        lcpl = h5py.h5p.create(h5py.h5p.LINK_CREATE)
        lcpl.set_char_encoding(h5py.h5t.CSET_UTF8)
        _GROUP_PLISTS[:] = [gcpl, lcpl]
    return _GROUP_PLISTS


def _new_group(parent: h5py.Group, name: str) -> h5py.Group:
    """``parent.create_group(name, track_order=True)`` with up to :data:`ATTR_MAX_COMPACT` compact attributes
    and :data:`LINK_MAX_COMPACT` compact links."""
    gcpl, lcpl = _group_plists()
    return h5py.Group(h5py.h5g.create(parent.id, name.encode("utf-8"), lcpl=lcpl, gcpl=gcpl))


def _write_node(parent: h5py.Group, name: str, node, *, compress: bool, derived: bool = False):
    if isinstance(node, Channel):
        return _write_channel(parent, name, node, compress=compress, derived=derived)
    if isinstance(node, Table):
        g = _new_group(parent, name)
        children = {}
        for col, values in node.columns.items():
            ds, written = _write_array(g, col, values, compress=False)
            children[col] = ("d", ds, _set_attrs(ds, {"unit": node.units.get(col, "1"), "frame": "none"},
                                                 fresh=True), written)
        attrs = {"kind": "table", "columns": list(node.columns), "n_rows": node.n_rows}
        attrs.update(node.attrs)
        return ("g", g, _set_attrs(g, attrs, fresh=True), children)
    if isinstance(node, Group):
        g = _new_group(parent, name)
        decoded = _set_attrs(g, node.attrs, fresh=True)
        children = {key: _write_node(g, key, child, compress=compress, derived=derived)
                    for key, child in node.items.items()}
        return ("g", g, decoded, children)
    raise TypeError(f"cannot write {type(node).__name__} at {name!r}")


def _put(f: h5py.File, name: str, node, *, compress: bool):
    key = name.strip("/")
    if key in f:
        del f[key]
    parts = key.split("/")
    parent = f
    for part in parts[:-1]:
        parent = parent.require_group(part)
    return _write_node(parent, parts[-1], node, compress=compress, derived=parts[0] != "raw")


# ------------------------------------------------------------------------------------------------
# content digests (staleness)
# ------------------------------------------------------------------------------------------------

def _digest_attrs(h, attrs: dict) -> None:
    for key in sorted(attrs):
        if key in PROVENANCE_ATTRS:
            continue
        h.update(b"@" + key.encode())
        h.update(_json_text(attrs[key]).encode())


def _json_text(value) -> str:
    """``json.dumps(_jsonable(value), sort_keys=True, allow_nan=True, default=str)``, the common scalars directly
    (the same text: json's own string encoder, ``repr`` of ints and floats, its names of NaN and infinities)."""
    t = type(value)
    if t is str:
        return _encode_str(value)
    if t is float:
        return value.__repr__() if value == value and value not in (_INF, -_INF) else \
            ("NaN" if value != value else "Infinity" if value > 0 else "-Infinity")
    if t is int:
        return int.__repr__(value)
    if t is bool:
        return "true" if value else "false"
    return json.dumps(_jsonable(value), sort_keys=True, allow_nan=True, default=str)


_encode_str = json.encoder.encode_basestring_ascii
_INF = float("inf")


def group_digest(obj: h5py.Group | h5py.Dataset) -> str:
    """Content digest of a group or dataset of an open trial file.

    Covers every dataset's name, dtype, shape and values and every attribute
    except the provenance ones (:data:`PROVENANCE_ATTRS`), so that re-running a
    stage on the same inputs gives the same digest and any change of content
    gives another.

    Parameters
    ----------
    obj : h5py.Group or h5py.Dataset

    Returns
    -------
    str
        BLAKE2b hex digest (32 hex digits).
    """
    cached = _WRITTEN_DIGESTS.get((obj.file.filename, obj.name))
    if cached is not None:
        return cached
    h = hashlib.blake2b(digest_size=16)
    _visit_file(h, obj, "")
    return h.hexdigest()


def _visit_file(h, node, name: str) -> None:
    h.update(b"\x00" + name.encode())
    _digest_attrs(h, _read_attrs(node))
    if isinstance(node, h5py.Dataset):
        h.update(str(node.shape).encode())
        if h5py.check_string_dtype(node.dtype) is not None or node.dtype.kind == "O":
            h.update(b"T")
            for v in node.asstr()[()].ravel() if node.shape != () else [node.asstr()[()]]:
                h.update(str(v).encode() + b"\x1f")
        else:
            data = np.ascontiguousarray(node[()])
            h.update(data.dtype.str.encode())
            h.update(data.tobytes())
    else:
        for key in sorted(node.keys()):
            _visit_file(h, node[key], key)


def _visit_mirror(h, mirror, name: str) -> None:
    """:func:`_visit_file` on a node just written, from the values in memory (each array hashed once,
    never read back); the parts it cannot predict are read from the file."""
    kind, obj, attrs, content = mirror
    if any(v is _UNPREDICTED for v in attrs.values()):
        attrs = _read_attrs(obj)
    h.update(b"\x00" + name.encode())
    _digest_attrs(h, attrs)
    if kind == "g":
        for key in sorted(content):
            _visit_mirror(h, content[key], key)
        return
    if isinstance(content, tuple):                      # strings: (shape, flat list)
        shape, flat = content
        h.update(str(shape).encode())
        h.update(b"T")
        for v in flat:
            h.update(v.encode() + b"\x1f")
        return
    if content.dtype.kind not in "biuf" or content.dtype.byteorder == ">":
        _visit_file_data(h, obj)
        return
    h.update(str(content.shape).encode())
    data = np.ascontiguousarray(content)
    h.update(data.dtype.str.encode())
    h.update(data.tobytes())


def _visit_file_data(h, ds) -> None:
    if isinstance(ds, _Written):
        ds = ds.dataset
    h.update(str(ds.shape).encode())
    data = np.ascontiguousarray(ds[()])
    h.update(data.dtype.str.encode())
    h.update(data.tobytes())


def mirror_digest(mirror) -> str:
    """The :func:`group_digest` of a group just written by :func:`_put`, computed from memory."""
    h = hashlib.blake2b(digest_size=16)
    _visit_mirror(h, mirror, "")
    return h.hexdigest()


#: Content digests of the groups written into files still open for writing, keyed by
#: (file name, group path): :func:`group_digest` answers from here instead of reading the group back.
_WRITTEN_DIGESTS: dict[tuple[str, str], str] = {}


def _put_all(f: h5py.File, groups: dict, *, compress: bool) -> None:
    """Write `groups` and remember the digest of every top-level group written whole."""
    names = [n.strip("/") for n in groups]
    for name, group in groups.items():
        mirror = _put(f, name, group, compress=compress)
        key = name.strip("/")
        whole = "/" not in key and not any(other.startswith(key + "/") for other in names)
        if whole:
            _WRITTEN_DIGESTS[(f.filename, "/" + key)] = mirror_digest(mirror)
        else:   # a subgroup changed its top-level group: forget what was known of it
            _WRITTEN_DIGESTS.pop((f.filename, "/" + key.split("/")[0]), None)


def _forget_digests(f: h5py.File) -> None:
    for k in [k for k in _WRITTEN_DIGESTS if k[0] == f.filename]:
        del _WRITTEN_DIGESTS[k]


# ------------------------------------------------------------------------------------------------
# stored digests: a file unchanged since its commit is not hashed again
# ------------------------------------------------------------------------------------------------

def _seal_time_ns() -> int:
    """The modification time a file is given at commit: a whole, even second at least 2 s in the past (ns).

    A file system that keeps times in whole seconds, or in two (FAT), stores it exactly; any later write
    sets the time to "now", which differs from it.
    """
    s = int(time.time()) - 2
    return (s - s % 2) * 1_000_000_000


def _digest_record(f: h5py.File) -> dict | None:
    """The root attribute :data:`_DIGESTS_KEY` of an open file, decoded, or None (absent, another digest
    version, not readable)."""
    try:
        text = _attr_or_none(f, _DIGESTS_KEY)
        rec = json.loads(text) if isinstance(text, str) else None
    except (OSError, TypeError, ValueError):
        return None
    if not (isinstance(rec, dict) and rec.get("digest_version") == DIGEST_VERSION
            and isinstance(rec.get("written_ns"), int) and isinstance(rec.get("groups"), dict)):
        return None
    return rec


def _trusted(rec: dict | None, st: os.stat_result, groups: Iterable[str]) -> dict[str, str]:
    """The digests of `rec` when the file of status `st` and top-level `groups` is unchanged since they were
    stored, else ``{}``.

    Unchanged: its modification time is the one set at commit (``written_ns``) and its status changed
    after that (a write sets both times to "now"; only a change of metadata, the commit's own
    ``os.utime``, a copy with ``cp -p``, leaves the status time later); and the record lists exactly its
    groups.
    """
    if rec is None or st.st_mtime_ns != rec["written_ns"] or st.st_ctime_ns <= st.st_mtime_ns:
        return {}
    known = {str(k): v for k, v in rec["groups"].items() if isinstance(v, str)}
    return known if set(known) == set(groups) else {}       # a record of other groups is not this file's


def stored_digests(f: h5py.File) -> dict[str, str]:
    """Content digests of the top-level groups of an open trial file, as stored when it was written, if the
    file has not been modified since; else ``{}`` (then :func:`group_digest` hashes the groups).

    Every write (``slippipe`` or a hand edit with h5py, even opening the file for writing) moves the file's
    modification time away from the one recorded at commit, so stored digests are only used on a file
    whose bytes are those written (docs/hdf5.md, "Staleness").

    Parameters
    ----------
    f : h5py.File
        Open for reading (the modification time is read from its open descriptor).

    Returns
    -------
    dict of str to str
        Group name to :func:`group_digest`.
    """
    if f.driver != "sec2" or f.mode != "r":
        return {}
    rec = _digest_record(f)
    if rec is None:
        return {}
    try:
        st = os.fstat(f.id.get_vfd_handle())
    except (OSError, TypeError, ValueError):
        return {}
    return _trusted(rec, st, f.keys())


def _seal(f: h5py.File) -> int:
    """Store the digest of every top-level group of a file about to be committed, with its modification time
    (:func:`_seal_time_ns`, returned: the caller sets it after closing the file). Digests are those known from
    the writing (:data:`_WRITTEN_DIGESTS`); a group not known is hashed here."""
    groups = {}
    for key in f.keys():
        known = _WRITTEN_DIGESTS.get((f.filename, "/" + key))
        groups[key] = known if known is not None else group_digest(f[key])
    written_ns = _seal_time_ns()
    text = json.dumps({"digest_version": DIGEST_VERSION, "written_ns": written_ns, "groups": groups},
                      sort_keys=True)
    _write_scalar(f.id, _DIGESTS_KEY, text, "s", fresh=not h5py.h5a.exists(f.id, _DIGESTS_NAME))
    return written_ns


def _set_mtime(tmp: Path, written_ns: int | None) -> None:
    """Give the closed temporary file the modification time recorded in it (a file system that refuses
    leaves it unset: the digests are then not trusted, and the groups are hashed when read)."""
    if written_ns is None:
        return
    try:
        os.utime(tmp, ns=(written_ns, written_ns))
    except OSError:
        pass


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------

def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _output_error(path: Path, exc: OSError) -> OutputError:
    reason = exc.strerror or str(exc)
    return OutputError(f"{path}: cannot write the trial file ({reason}). Check that the output folder exists, "
                       "is a folder, is writable and has free space.")


def _clean_stale_temporaries(path: Path) -> None:
    """Remove ``<name>.*.tmp`` files of this output left by runs that ended before this process started."""
    try:
        for tmp in path.parent.glob(path.name + ".*.tmp"):
            try:
                if tmp.stat().st_mtime < _PROCESS_START:
                    tmp.unlink()
            except OSError:
                pass
    except OSError:
        pass


def _tmp_path(path: Path) -> Path:
    try:
        if path.parent.exists() and not path.parent.is_dir():
            raise OutputError(f"{path.parent}: is a file, not a folder. Pass an output folder (-o DIR).")
        path.parent.mkdir(parents=True, exist_ok=True)
        _clean_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())
    except OSError as exc:
        raise _output_error(path, exc) from None
    return Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise _output_error(path, exc) from None


def write_trial_file(path: str | os.PathLike, groups: dict[str, Group], *, root_attrs: dict, force: bool = False,
                     compress: bool = True, keep: Iterable[str] | None = None,
                     finalize=None) -> Path:
    """Write a trial file atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file (``.h5``). Parent folders are created.
    groups : dict of str to Group
        Groups (``"raw"``, ``"events"``...); a key may be a path such as ``"raw/forcelog"``.
    root_attrs : dict
        Root attributes; ``format``, ``format_version``, ``slippipe_version`` and ``created`` are added.
    force : bool, default False
        Replace an existing file.
    compress : bool, default True
        Compress large numeric datasets (lossless; :data:`CODEC`).
    keep : iterable of str or None, default None
        When an existing file is replaced: its top-level groups to carry over into the new file
        (those another stage owns). None carries over every top-level group not in `groups`.
    finalize : callable or None, default None
        Called with the open temporary ``h5py.File`` after everything is written and before the
        rename (the runner records input digests there).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    OutputExistsError
        If the file exists and ``force`` is False.
    OutputError
        If the file cannot be written (read-only or full disk, output folder is a file...).
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path}: output exists. Use --force to replace it.")
    old = path if path.exists() else None
    if old is not None:
        try:
            old_format = read_root_attrs(old).get("format")
        except (OSError, InputFileError):
            old_format = None
        if old_format != FORMAT:
            raise OutputExistsError(f"{path}: exists and is not a slippipe trial file; it is not replaced. "
                                    "Move it away or choose another output folder.")
    tmp = _tmp_path(path)
    try:
        with h5py.File(tmp, "w", track_order=True, libver=LIBVER) as f:
            attrs = {"format": FORMAT, "format_version": FORMAT_VERSION, "slippipe_version": __version__,
                     "created": utc_now()}
            attrs.update(root_attrs)
            _set_attrs(f, attrs, fresh=True)
            try:
                _put_all(f, groups, compress=compress)
                if old is not None:
                    _carry_over(f, old, groups, keep)
                if finalize is not None:
                    finalize(f)
                written_ns = _seal(f)
            finally:
                _forget_digests(f)
        _set_mtime(tmp, written_ns)
        _commit(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _output_error(path, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _carry_over(f: h5py.File, old: Path, groups: dict, keep) -> None:
    """Copy the top-level groups of the file being replaced that the new one does not write."""
    new_top = {n.strip("/").split("/")[0] for n in groups}
    with h5py.File(old, "r") as src:
        carry = [k for k in src.keys() if k not in new_top] if keep is None else \
            [k for k in keep if k in src and k not in new_top]
        known = stored_digests(src)
        for key in carry:
            src.copy(src[key], f, name=key)
        if stored_digests(src) == known:     # unchanged while copied: the copies have the stored digests
            _WRITTEN_DIGESTS.update({(f.filename, "/" + k): known[k] for k in carry if k in known})


def write_groups(path: str | os.PathLike, groups: dict[str, Group], *, force: bool = False,
                 compress: bool = True, finalize=None) -> Path:
    """Add (or, with ``force``, replace) groups of an existing trial file, atomically.

    The file is copied to a temporary file, the groups written there, and the
    copy renamed over the original, so readers never see a partial result.
    Groups not named are untouched.

    Parameters
    ----------
    path : str or os.PathLike
        An existing trial file.
    groups : dict of str to Group
        Group paths (``"model"``, ``"hzd"``) and contents.
    force : bool, default False
        Replace groups that exist.
    compress : bool, default True
        Compress large numeric datasets (lossless; :data:`CODEC`).
    finalize : callable or None, default None
        Called with the open temporary ``h5py.File`` before the rename.

    Returns
    -------
    Path

    Raises
    ------
    OutputExistsError
        If a group exists and ``force`` is False.
    """
    path = Path(path)
    check_format(path)
    with h5py.File(path, "r") as f:
        existing = [n.strip("/") for n in groups if n.strip("/") in f]
    if existing and not force:
        raise OutputExistsError(f"{path}: group /{existing[0]} exists. Use --force to replace it.")
    tmp = _tmp_path(path)
    try:
        before = os.stat(path)
        shutil.copyfile(path, tmp)
        after = os.stat(path)
        os.chmod(tmp, 0o666 & ~_umask())
        with h5py.File(tmp, "a", libver=LIBVER) as f:
            try:
                _known_from_copy(f, before, after)
                _put_all(f, groups, compress=compress)
                f.attrs["modified"] = utc_now()
                if finalize is not None:
                    finalize(f)
                written_ns = _seal(f)
            finally:
                _forget_digests(f)
        _set_mtime(tmp, written_ns)
        _commit(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _output_error(path, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _known_from_copy(f: h5py.File, before: os.stat_result, after: os.stat_result) -> None:
    """The stored digests of the file `f` was copied from (its status `before` and `after` the copy), as the
    digests of `f`'s groups, when that file was unchanged since its commit and while it was copied."""
    same = (before.st_ino, before.st_dev, before.st_size, before.st_mtime_ns, before.st_ctime_ns) == \
        (after.st_ino, after.st_dev, after.st_size, after.st_mtime_ns, after.st_ctime_ns)
    known = _trusted(_digest_record(f), before, f.keys()) if same else {}
    _WRITTEN_DIGESTS.update({(f.filename, "/" + k): d for k, d in known.items() if k in f})


def write_stage(path: str | os.PathLike, name: str, group: Group, *, force: bool = False,
                compress: bool = True) -> Path:
    """Add (or, with ``force``, replace) one group of an existing trial file; see :func:`write_groups`."""
    return write_groups(path, {name: group}, force=force, compress=compress)



def _read_raw_decoded(path, parts: list[str]):
    """``/raw`` or a node under its decoded parts, in SI (:func:`slippipe.io.rawcodec.decode_raw_part`)."""
    root = check_format(path)
    rot = np.asarray(root.get("lab_rotation", np.eye(3)), dtype=float)
    with h5py.File(path, "r") as f:
        if "raw" not in f or (len(parts) > 1 and f"raw/{parts[1]}" not in f):
            raise KeyError("/".join(parts[:2]))
        stored = (lambda k: _read_node(f[f"raw/{k}"]) if f"raw/{k}" in f else None)
        try:
            if len(parts) == 1:
                return decode_raw(_read_node(f["raw"]), root)
            node = decode_raw_part(parts[1], _read_node(f[f"raw/{parts[1]}"]), stored, rot)
        except InputFileError as exc:
            raise InputFileError(path, exc.field, exc.problem, exc.hint) from None
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            raise InputFileError(path, f"/raw/{parts[1] if len(parts) > 1 else ''}",
                                 f"cannot be decoded ({type(exc).__name__}: {exc}).",
                                 "The file is damaged; re-ingest the trial with --force.") from None
    for i, part in enumerate(parts[2:], start=2):
        if not isinstance(node, Group) or part not in node.items:
            raise KeyError("/".join(parts[:i + 1]))
        node = node.items[part]
    return node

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
        If the file is not HDF5, not a slippipe trial, or has another ``format_version``.
    """
    path = Path(path)
    try:
        attrs = read_root_attrs(path)
    except InputFileError:
        raise
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        raise InputFileError(path, "file", f"is not a readable HDF5 file ({exc}).",
                             "Pass a file written by `slippipe ingest`.") from None
    if attrs.get("format") != FORMAT:
        raise InputFileError(path, "format", f"is {attrs.get('format')!r}, expected {FORMAT!r}.",
                             "Pass a file written by `slippipe ingest`.")
    raw_version = attrs.get("format_version", 0)
    try:
        version = int(raw_version)
    except (TypeError, ValueError):
        raise InputFileError(path, "format_version", f"is {raw_version!r}, not an integer.",
                             "The file is damaged; re-ingest the trial with --force.") from None
    if version > FORMAT_VERSION:
        raise InputFileError(path, "format_version", f"is {version}, this slippipe reads up to {FORMAT_VERSION}.",
                             "Upgrade slippipe.")
    if version < MIN_FORMAT_VERSION:
        raise InputFileError(path, "format_version", f"is {version}; this slippipe reads versions "
                             f"{MIN_FORMAT_VERSION}-{FORMAT_VERSION} "
                             "(one /events table, /coordinates, stage provenance).",
                             "Re-ingest the trial from its raw files with `slippipe ingest --force`.")
    return attrs


def read_root_attrs(path: str | os.PathLike) -> dict:
    """Root attributes of an HDF5 file, decoded (JSON attributes become objects)."""
    with h5py.File(path, "r") as f:
        return _read_attrs(f)


def _read_node(obj):
    if isinstance(obj, h5py.Dataset):
        if h5py.check_string_dtype(obj.dtype) is not None or obj.dtype.kind == "O":
            data = obj.asstr()[()]
            data = np.asarray(data, dtype=object) if obj.shape != () else data
        else:
            data = obj[()]
        attrs = _read_attrs(obj)
        unit = str(attrs.pop("unit", "1"))
        frame = attrs.pop("frame", "none")
        comps = attrs.pop("components", "")
        return Channel(np.asarray(data), unit, None if frame == "none" else str(frame),
                       tuple(str(comps).split(",")) if comps else (), attrs)
    attrs = _read_attrs(obj)
    if attrs.get("kind") == "table":
        cols = attrs.pop("columns", list(obj.keys()))
        attrs.pop("kind")
        attrs.pop("n_rows", None)
        columns, units = {}, {}
        for c in cols:
            if c not in obj:
                raise InputFileError(obj.file.filename, f"{obj.name}/{c}", "is listed in the table's columns but "
                                     "missing.", "The file is damaged; re-create it.")
            ch = _read_node(obj[c])
            columns[c] = ch.data
            units[c] = ch.unit
        return Table(columns, units, attrs)
    return Group({k: _read_node(v) for k, v in obj.items()}, attrs)


def read_group(path: str | os.PathLike, name: str = "/"):
    """Read a group (or dataset) of a trial file back exactly as it was written.

    ``/raw`` and the nodes under ``/raw/points``, ``/raw/analog`` and ``/raw/forceplates`` come back in SI,
    as the C3D reader gave them (:func:`slippipe.io.rawcodec.decode_raw_part`: format 3 stores the C3D's
    words and the plates' recipes); ``name="/"`` gives the file as stored.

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
    InputFileError
        If the file is not a trial file this version reads, or is damaged.
    """
    key = name.strip("/")
    parts = key.split("/")
    if parts[0] == "raw" and (len(parts) == 1 or parts[1] in DECODED_RAW):
        return _read_raw_decoded(path, parts)
    check_format(path)
    with h5py.File(path, "r") as f:
        obj = f if not key else f[key]
        return _read_node(obj)
