"""Attribute reads through HDF5's C functions give exactly what h5py's low-level reading gives."""

from __future__ import annotations

import math
import sys

import h5py
import numpy as np
import pytest

from slippipe.io import _hdf5_c as capi
from slippipe.io import hdf5
from slippipe.io.hdf5 import _read_attrs, read_group, write_trial_file
from slippipe.trial import Channel, Group, Table

#: The tests that call the C reading itself; the others compare the reading as it is with h5py's (the same
#: reading when the C functions are not used).
needs_c = pytest.mark.skipif(hdf5._RCAPI is None, reason="HDF5's C functions not found in this h5py build")

#: Every kind of attribute value the writer stores (str, float, int, bool, JSON lists and dicts, None,
#: numeric lists, arrays, string arrays), with the awkward values of each.
WRITER_ATTRS = {
    "s": "m", "u": "é,ü ✓", "empty": "", "bracket": "[not json", "f": 1.5, "nan": math.nan, "inf": -math.inf,
    "tiny": 5e-324, "i": 3, "big": 2 ** 63 - 1, "neg": -(2 ** 63), "t": True, "no": False,
    "np_f": np.float64(0.1), "np_i": np.int64(-7), "np_b": np.bool_(True), "f32": np.float32(0.25), "i32": np.int32(9),
    "u8": np.uint8(200), "lst": [1, 2, 3], "flst": [0.5, math.nan], "mixed": [1, "a", None], "nested": {"a": [1, {"b": 2}]},
    "none": None, "emptylist": [], "vec": np.arange(3.0), "mat": np.eye(3), "ivec": np.arange(4), "bvec": np.array([True, False]),
    "strs": np.asarray(["a", "bc"], dtype=object), "f32vec": np.ones(2, dtype=np.float32), "one": np.array([2.5]),
    "zero_d": np.array(4.0), "long_" + "n" * 300: "a name longer than the read buffer",
}


def _groups():
    table = Table({"side": np.array(["left", "right"], dtype=object), "x": np.array([0.1, 0.6])}, {"x": "s"},
                  dict(WRITER_ATTRS))
    return {"g": Group({"d": Channel(np.arange(5.0), "m", "lab", ("x",), dict(WRITER_ATTRS)), "t": table},
                       dict(WRITER_ATTRS))}


def _same(a, b) -> bool:
    """Same type, dtype, shape and value (NaN equal to NaN, bit for bit for floats)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and \
            (a.tolist() == b.tolist() if a.dtype.kind == "O" else a.tobytes() == b.tobytes())
    if isinstance(a, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _all_attrs(path) -> list:
    with h5py.File(path, "r") as f:
        objs = [f]
        f.visititems(lambda name, obj: objs.append(obj))
        return [(getattr(o, "name", "/"), _read_attrs(o)) for o in objs]


def _h5py_path(monkeypatch):
    monkeypatch.setattr(hdf5, "_RCAPI", None)


def test_every_attribute_the_writer_makes_reads_back_as_through_h5py(tmp_path, monkeypatch):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={"trial_id": "t", **WRITER_ATTRS})
    fast = _all_attrs(path)
    g = read_group(path, "g")
    with monkeypatch.context() as m:
        _h5py_path(m)
        slow = _all_attrs(path)
        g_slow = read_group(path, "g")
    assert [n for n, _ in fast] == [n for n, _ in slow] and len(fast) == 6     # /, g, d, t and its 2 columns
    for (name, a), (_, b) in zip(fast, slow):
        assert list(a) == list(b), name                                         # the same names in the same order
        for k in a:
            assert _same(a[k], b[k]), (name, k, a[k], b[k])
    for node, node_slow in ((g, g_slow), (g["d"], g_slow["d"]), (g["t"], g_slow["t"])):
        assert _same(dict(node.attrs), dict(node_slow.attrs))
    want = {"s": "m", "nan": math.nan, "big": 2 ** 63 - 1, "t": True, "np_i": -7, "lst": [1, 2, 3],
            "mixed": [1, "a", None], "none": None, "emptylist": []}
    for k, v in want.items():                                                   # and what was written
        assert _same(g.attrs[k], v), (k, g.attrs[k])
    assert type(g.attrs["f32"]) is float and g.attrs["vec"].dtype == np.float64 and g.attrs["bvec"].dtype == np.bool_
    assert g.attrs["ivec"].dtype == np.int64 and g.attrs["strs"].tolist() == ["a", "bc"]


def test_attributes_written_by_plain_h5py_read_as_before(tmp_path, monkeypatch):
    """Kinds the writer does not make (a user's or another tool's): the same values as h5py's reading."""
    path = tmp_path / "h.h5"
    with h5py.File(path, "w", track_order=False) as f:
        g = f.create_group("g", track_order=True)
        d = f.create_dataset("d", data=np.arange(3))
        for obj in (f, g, d):
            a = obj.attrs
            a["z_last"] = 1.0
            a["fixed"] = np.bytes_(b"fixed")
            a.create("ascii", "abc", dtype=h5py.string_dtype("ascii"))
            a.create("bytes_utf8", np.array(b"\xff\xfe", dtype=h5py.string_dtype("utf-8")))
            a["be"] = np.array(2.0, dtype=">f8")
            a["be_i"] = np.array([1, 2], dtype=">i8")
            a["i16"] = np.int16(-3)
            a["c"] = np.complex128(1 + 2j)
            a["empty_arr"] = np.zeros((0,))
            a["empty"] = h5py.Empty("f8")
            a["enum"] = np.array(1, dtype=h5py.enum_dtype({"A": 0, "B": 1, "C": 2}, basetype="i1"))
            a["compound"] = np.array((1, 2.0), dtype=[("a", "i4"), ("b", "f8")])
            a["a_first"] = np.int64(5)
            a["strarr"] = np.array([b"x", b"yz"])
            a["nanbits"] = np.frombuffer(np.uint64(0x7FF800000000ABCD).tobytes(), dtype="<f8")[0]
    fast = _all_attrs(path)
    with monkeypatch.context() as m:
        _h5py_path(m)
        slow = _all_attrs(path)
    assert len(fast) == 3
    for (name, a), (_, b) in zip(fast, slow):
        assert list(a) == list(b), name
        for k in a:
            assert _same(a[k], b[k]), (name, k, a[k], b[k])
    order = {name: list(a) for name, a in fast}
    assert order["/g"][0] == "z_last" and order["/d"][0] == "a_first"          # creation order only where tracked
    assert fast[0][1]["nanbits"] != fast[0][1]["nanbits"]


@needs_c
def test_the_common_kinds_are_read_through_the_c_functions(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    with h5py.File(path, "r") as f:
        listed = dict(hdf5._scalar_attrs_c(f["g"]))
    read = {k.decode() for k, v in listed.items() if v is not hdf5._NOT_READ}
    assert {"s", "u", "empty", "f", "nan", "i", "big", "neg", "t", "no", "np_b", "lst", "flst", "nested", "vec", "mat",
            "ivec", "one", "zero_d", "long_" + "n" * 300} <= read
    assert {"strs", "bvec", "f32vec", "i32", "u8"}.isdisjoint(read)           # left to h5py's reading


def test_every_object_of_the_ingested_samples_reads_as_through_h5py(samples_ingested, monkeypatch):
    """The trial files ingest makes of raw/ (every group, dataset and the root), both ways."""
    folder = samples_ingested[0]
    paths = sorted(folder.rglob("*_trial.h5"))
    assert len(paths) == 9
    fast = [_all_attrs(p) for p in paths]
    with monkeypatch.context() as m:
        _h5py_path(m)
        slow = [_all_attrs(p) for p in paths]
    n = 0
    for file_fast, file_slow in zip(fast, slow):
        assert [name for name, _ in file_fast] == [name for name, _ in file_slow]
        for (name, a), (_, b) in zip(file_fast, file_slow):
            assert list(a) == list(b), name
            for k in a:
                assert _same(a[k], b[k]), (name, k, a[k], b[k])
                n += 1
    assert n > 10_000                                        # 9 files, ~17,000 attributes


@needs_c
def test_reads_from_threads_at_once_give_the_serial_values(tmp_path):
    """h5py's lock is held around the C calls: threads reading the same file see the same values."""
    from concurrent.futures import ThreadPoolExecutor

    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={"trial_id": "t", **WRITER_ATTRS})
    want = _all_attrs(path)
    with h5py.File(path, "r") as f:
        objs = [f["g"], f["g/d"], f["g/t"]]
        names = [o.name for o in objs]

        def read(i):
            return [_read_attrs(objs[(i + j) % 3]) for j in range(60)]

        with ThreadPoolExecutor(4) as pool:
            got = list(pool.map(read, range(8)))
    by_name = dict(want)
    for i, reads in enumerate(got):
        for j, attrs in enumerate(reads):
            ref = by_name[names[(i + j) % 3]]
            assert list(attrs) == list(ref) and all(_same(attrs[k], ref[k]) for k in ref)


@needs_c
def test_without_the_c_functions_h5py_reads_everything(tmp_path, monkeypatch):
    """Another build (HDF5 before 1.10, functions not found) gives None; a C call that fails mid-way falls back to
    h5py's reading for the whole object."""
    import ctypes

    with monkeypatch.context() as m:
        m.setattr(h5py.version, "hdf5_version_tuple", (1, 8, 22))
        assert capi.load_read_capi() is None
    with monkeypatch.context() as m:
        def missing(*args, **kwargs):
            raise OSError("no such library")
        m.setattr(ctypes, "PyDLL", missing)
        assert capi.load_read_capi() is None
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={"trial_id": "t"})
    want = _all_attrs(path)
    calls = []
    real = hdf5._RCAPI["Aopen_by_idx"]

    def fails_third(*args):
        calls.append(args)
        return -1 if len(calls) % 3 == 0 else real(*args)

    monkeypatch.setitem(hdf5._RCAPI, "Aopen_by_idx", fails_third)
    with h5py.File(path, "r") as f:
        assert hdf5._scalar_attrs_c(f["g"]) is None
    got = _all_attrs(path)
    assert calls and [n for n, _ in got] == [n for n, _ in want]
    for (name, a), (_, b) in zip(got, want):
        assert list(a) == list(b) and all(_same(a[k], b[k]) for k in a), name


@pytest.mark.skipif(not sys.platform.startswith("linux") or h5py.version.hdf5_version_tuple < (1, 10, 0),
                    reason="the C functions are looked up through h5py's module on Linux")
def test_the_c_functions_are_found_and_pass_their_check():
    """On Linux builds the fast reading is on (it would be off, silently, if its load-time check failed)."""
    assert hdf5._RCAPI is not None
    assert capi.checked_read_capi(capi.load_read_capi()) is not None


@needs_c
def test_functions_that_read_otherwise_are_not_used(monkeypatch):
    """The load-time check refuses functions that give other values (as another build's might)."""
    for key, broken in (("Tequal", lambda *a: 0),                       # nothing recognised: nothing read by C
                        ("Aget_name", lambda aid, size, buf: 0),        # names lost
                        ("Aread", lambda *a: -1)):                      # every read fails
        fns = capi.load_read_capi()
        fns[key] = broken
        assert capi.checked_read_capi(fns) is None, key
    fns = capi.load_read_capi()
    fns["by_order"] = fns["by_name"]                                   # h5py's order not kept
    assert capi.checked_read_capi(fns) is None
