"""HDF5's own C functions for attributes, called through ctypes from the library h5py itself loaded.

:mod:`slippipe.io.hdf5` writes new scalar attributes through ``H5Acreate2``/``H5Awrite`` (a third of h5py's cost
per attribute) and reads scalar numbers, booleans, variable-length strings and float64/int64 arrays through
``H5Aopen_by_idx``/``H5Aread`` (half of h5py's). The functions are looked up through h5py's extension module
(its HDF5 is among that module's dependencies, so these are the functions and identifiers h5py calls) and
called with the GIL held (``PyDLL``) and h5py's lock taken. Anything else, another build (HDF5 before 1.10, a
big-endian machine, a symbol not found), or a reading that differs from h5py's in the check at import
(:func:`checked_read_capi`), and h5py's API does all of it, as before (issue 28; tests/test_attr_reads.py,
tests/test_hdf5.py).

This module imports only h5py and numpy.
"""

from __future__ import annotations

import h5py
import numpy as np

__all__ = ["load_capi", "load_read_capi", "checked_read_capi", "scalar_attrs_c", "RCAPI", "NOT_READ"]


def load_capi():
    """HDF5's ``H5Acreate2``, ``H5Awrite``, ``H5Aclose`` and ``H5Pset_link_phase_change`` (which h5py does not
    wrap) of the library h5py itself uses, or None.

    They are looked up through h5py's own extension module (its HDF5 is among that module's dependencies,
    so these are the same functions and identifiers h5py calls) and called with the GIL held (``PyDLL``)
    and h5py's lock taken, as h5py calls them. None (h5py's API is used) when they cannot be found or
    HDF5 is older than 1.10 (32-bit identifiers).
    """
    try:
        import ctypes
        from h5py import _objects

        if h5py.version.hdf5_version_tuple < (1, 10, 0):
            return None
        lib, hid = ctypes.PyDLL(_objects.__file__), ctypes.c_int64
        create, write, close = lib.H5Acreate2, lib.H5Awrite, lib.H5Aclose
        link_phase = lib.H5Pset_link_phase_change
    except (ImportError, OSError, AttributeError):  # pragma: no cover - another build of h5py
        return None
    create.restype, create.argtypes = hid, [hid, ctypes.c_char_p, hid, hid, hid, hid]
    write.restype, write.argtypes = ctypes.c_int, [hid, hid, ctypes.c_void_p]
    close.restype, close.argtypes = ctypes.c_int, [hid]
    link_phase.restype, link_phase.argtypes = ctypes.c_int, [hid, ctypes.c_uint, ctypes.c_uint]
    return create, write, close, ctypes, _objects.phil, link_phase


def load_read_capi():
    """HDF5's attribute-reading functions of the library h5py uses (see :func:`load_capi`), or None."""
    try:
        import ctypes
        import sys
        from h5py import _objects

        if sys.byteorder != "little" or h5py.version.hdf5_version_tuple < (1, 10, 0):
            return None
        lib, hid, c = ctypes.PyDLL(_objects.__file__), ctypes.c_int64, ctypes
        spec = {"H5Aopen_by_idx": (hid, [hid, c.c_char_p, c.c_int, c.c_int, c.c_uint64, hid, hid]),
                "H5Aget_name": (c.c_ssize_t, [hid, c.c_size_t, c.c_char_p]),
                "H5Aget_type": (hid, [hid]), "H5Aget_space": (hid, [hid]),
                "H5Sget_simple_extent_type": (c.c_int, [hid]),
                "H5Tequal": (c.c_int, [hid, hid]), "H5Tget_class": (c.c_int, [hid]),
                "H5Tis_variable_str": (c.c_int, [hid]), "H5Aread": (c.c_int, [hid, hid, c.c_void_p]),
                "H5Tclose": (c.c_int, [hid]), "H5Sclose": (c.c_int, [hid]), "H5Aclose": (c.c_int, [hid]),
                "H5free_memory": (c.c_int, [c.c_void_p]), "H5Gget_create_plist": (hid, [hid]),
                "H5Dget_create_plist": (hid, [hid]), "H5Pget_attr_creation_order": (c.c_int, [hid, c.c_void_p]),
                "H5Pclose": (c.c_int, [hid]), "H5Sget_simple_extent_ndims": (c.c_int, [hid]),
                "H5Sget_simple_extent_dims": (c.c_int, [hid, c.c_void_p, c.c_void_p])}
        fns = {}
        for name, (restype, argtypes) in spec.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = restype, argtypes
            fns[name[2:]] = fn
    except (ImportError, OSError, AttributeError):  # pragma: no cover - another build of h5py
        return None
    boolean = h5py.h5t.py_create(np.dtype(bool), logical=True)     # kept: its identifier lives as long as it
    fns.update(ctypes=ctypes, phil=_objects.phil, f64=h5py.h5t.IEEE_F64LE.id, i64=h5py.h5t.STD_I64LE.id,
               boolean_type=boolean, boolean=boolean.id, dims=(ctypes.c_uint64 * 32)(),
               tracked=h5py.h5p.CRT_ORDER_TRACKED, string=h5py.h5t.STRING, scalar=h5py.h5s.SCALAR,
               simple=h5py.h5s.SIMPLE,
               by_order=h5py.h5.INDEX_CRT_ORDER, by_name=h5py.h5.INDEX_NAME, inc=h5py.h5.ITER_INC)
    return fns


#: Marks an attribute :func:`scalar_attrs_c` leaves to h5py (:func:`slippipe.io.hdf5._attr_value`).
NOT_READ = object()


def scalar_attrs_c(obj, a=None, *, unread: bytes | None = None) -> list | None:
    """``[(name, value)]`` of every attribute of a group or dataset in h5py's order, read through HDF5's C
    functions: scalar float64, int64 and boolean (h5py's enum) attributes as Python floats, ints and bools,
    scalar variable-length strings as str (decoded as :func:`slippipe.io.hdf5._attr_value` decodes them),
    little-endian float64 and int64 arrays as numpy arrays; anything else, and the attribute named `unread`, is
    :data:`NOT_READ`. None when the attributes cannot be listed (h5py's API is used instead). `a`: the functions
    (:data:`RCAPI`)."""
    a, oid = RCAPI if a is None else a, obj.id
    n = h5py.h5a.get_num_attrs(oid)
    if n == 0:
        return []
    ct = a["ctypes"]
    flags, buf, num = ct.c_uint(0), ct.create_string_buffer(256), ct.c_double()
    out = []
    with a["phil"]:
        loc = oid.id
        cpl = (a["Dget_create_plist"] if isinstance(obj, h5py.Dataset) else a["Gget_create_plist"])(loc)
        if cpl < 0:
            return None
        ok = a["Pget_attr_creation_order"](cpl, ct.addressof(flags))
        a["Pclose"](cpl)
        if ok < 0:
            return None
        index = a["by_order"] if flags.value & a["tracked"] else a["by_name"]
        for i in range(n):
            aid = a["Aopen_by_idx"](loc, b".", index, a["inc"], i, 0, 0)
            if aid < 0:
                return None
            try:
                size = a["Aget_name"](aid, 256, buf)
                if size < 0:
                    return None
                if size >= 256:
                    big = ct.create_string_buffer(size + 1)
                    a["Aget_name"](aid, size + 1, big)
                    name = big.raw[:size]
                else:
                    name = buf.raw[:size]
                out.append((name, _scalar_value_c(a, aid, num) if name != unread else NOT_READ))
            finally:
                a["Aclose"](aid)
    return out


def _attr_shape_c(a, aid: int):
    """``()`` for a scalar attribute, its shape for a simple one without zero-length axes, else None."""
    sid = a["Aget_space"](aid)
    if sid < 0:
        return None
    try:
        kind = a["Sget_simple_extent_type"](sid)
        if kind == a["scalar"]:
            return ()
        if kind != a["simple"]:
            return None
        ndim = a["Sget_simple_extent_ndims"](sid)
        if not 0 < ndim <= 32 or a["Sget_simple_extent_dims"](sid, a["ctypes"].addressof(a["dims"]), None) < 0:
            return None
        shape = tuple(a["dims"][:ndim])
        return shape if all(shape) else None
    finally:
        a["Sclose"](sid)


def _array_value_c(a, aid: int, tid: int, shape: tuple):
    """A float64 or int64 array attribute of `shape`, as :func:`slippipe.io.hdf5._attr_value` gives it, or
    :data:`NOT_READ`."""
    for key, dtype in (("f64", "<f8"), ("i64", "<i8")):
        if a["Tequal"](tid, a[key]) > 0:
            arr = np.empty(shape, dtype=dtype)
            return arr if a["Aread"](aid, tid, arr.ctypes.data) >= 0 else NOT_READ
    return NOT_READ


def _scalar_value_c(a, aid: int, num):
    """The value of an open attribute if it is a scalar float64, int64, bool (h5py's enum) or variable-length
    string, or a float64 or int64 array, else :data:`NOT_READ` (see :func:`scalar_attrs_c`)."""
    shape = _attr_shape_c(a, aid)
    if shape is None:
        return NOT_READ
    tid = a["Aget_type"](aid)
    if tid < 0:
        return NOT_READ
    ct = a["ctypes"]
    try:
        if shape:
            return _array_value_c(a, aid, tid, shape)
        if a["Tequal"](tid, a["f64"]) > 0:
            return num.value if a["Aread"](aid, tid, ct.addressof(num)) >= 0 else NOT_READ
        if a["Tequal"](tid, a["i64"]) > 0:
            val = ct.c_int64()
            return val.value if a["Aread"](aid, tid, ct.addressof(val)) >= 0 else NOT_READ
        if a["Tequal"](tid, a["boolean"]) > 0:                  # the enum h5py writes (and reads) as bool
            flag = ct.c_int8()
            return bool(flag.value) if a["Aread"](aid, tid, ct.addressof(flag)) >= 0 else NOT_READ
        if a["Tget_class"](tid) == a["string"] and a["Tis_variable_str"](tid) > 0:
            ptr = ct.c_void_p()
            if a["Aread"](aid, tid, ct.addressof(ptr)) < 0 or not ptr.value:
                return NOT_READ
            try:
                return ct.string_at(ptr.value).decode("utf-8", "surrogateescape")
            finally:
                a["free_memory"](ptr.value)
        return NOT_READ
    finally:
        a["Tclose"](tid)


def checked_read_capi(fns):
    """`fns` if reading one attribute of each kind through them gives what h5py gives, in h5py's order, else None
    (a build whose functions behave otherwise is not used). A file in memory, a few milliseconds."""
    if fns is None:
        return None
    want = {"f": 1.5, "i": -3, "t": True, "s": "\u00e9\u2713", "v": np.arange(3.0), "n": np.arange(2),
            "a_f32": np.float32(2.0)}
    try:
        with h5py.File("slippipe-attr-check.h5", "w", driver="core", backing_store=False) as f:
            g = f.create_group("g", track_order=True)
            for k, v in want.items():
                g.attrs[k] = v
            got = scalar_attrs_c(g, fns)
    except Exception:   # pragma: no cover - any failure of another build: h5py reads everything
        return None
    if got is None or [n for n, _ in got] != [k.encode() for k in want] or got[-1][1] is not NOT_READ:
        return None
    for (_, value), expect in zip(got[:-1], list(want.values())[:-1]):
        if isinstance(expect, np.ndarray):
            if not (isinstance(value, np.ndarray) and value.dtype == expect.dtype and np.array_equal(value, expect)):
                return None
        elif type(value) is not type(expect) or value != expect:
            return None
    return fns


#: HDF5's attribute-reading calls for :func:`scalar_attrs_c` (None: h5py's low-level API for all).
RCAPI = checked_read_capi(load_read_capi())
