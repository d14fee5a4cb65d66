"""The HDF5 trial file: round trips of every node type, stage groups, atomicity, version checks."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from slippipe.errors import InputFileError, OutputExistsError
from slippipe.io.hdf5 import FORMAT_VERSION, read_group, read_root_attrs, write_stage, write_trial_file
from slippipe.trial import Channel, Group, Table


def _groups():
    rng = np.random.default_rng(1)
    xyz = rng.normal(size=(20, 3, 3))
    xyz[3, 1] = np.nan
    return {
        "raw": Group({"points": Group({
            "time": Channel(np.arange(20) / 100.0, "s"),
            "xyz": Channel(xyz, "m", "lab", ("x", "y", "z"), {"labels": ["A", "B", "C"], "orig_unit": "mm"}),
        }, {"rate_hz": 100.0})}, {"stage_version": 1, "params": {"fz_min_n": 20.0, "names": ["a", "b"]}}),
        "steps": Table({"side": np.array(["left", "right"], dtype=object), "t_strike": np.array([0.1, 0.6]),
                        "slip": np.array([False, True])}, {"t_strike": "s"}, {"n_steps": 2}),
    }


def test_round_trip_every_node_type(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={"trial_id": "t", "lab_rotation": np.eye(3)})
    attrs = read_root_attrs(path)
    assert attrs["format"] == "slippipe-trial" and attrs["format_version"] == FORMAT_VERSION
    assert np.array_equal(attrs["lab_rotation"], np.eye(3))
    g = read_group(path, "raw")
    assert g.attrs["params"] == {"fz_min_n": 20.0, "names": ["a", "b"]}
    xyz = g["points/xyz"]
    assert xyz.unit == "m" and xyz.frame == "lab" and xyz.components == ("x", "y", "z")
    assert xyz.attrs["labels"] == ["A", "B", "C"] and xyz.attrs["orig_unit"] == "mm"
    assert np.array_equal(xyz.data, _groups()["raw"]["points/xyz"].data, equal_nan=True)
    steps = read_group(path, "steps")
    assert isinstance(steps, Table) and steps.units["t_strike"] == "s"
    assert list(steps.columns["side"]) == ["left", "right"] and steps.attrs["n_steps"] == 2
    df = steps.to_pandas()
    assert df.shape == (2, 3)


def test_refuses_overwrite_and_leaves_no_temporaries(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    before = path.read_bytes()
    with pytest.raises(OutputExistsError, match="--force"):
        write_trial_file(path, _groups(), root_attrs={})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5"]


def test_stage_group_added_atomically(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    write_stage(path, "validate", Group({"rmse": Channel(np.array([0.1, 0.2]), "rad")}, {"stage_version": 1}))
    assert read_group(path, "validate")["rmse"].unit == "rad"
    with pytest.raises(OutputExistsError):
        write_stage(path, "validate", Group({}, {}))
    write_stage(path, "validate", Group({}, {"stage_version": 2}), force=True)
    assert read_group(path, "validate").attrs["stage_version"] == 2
    assert "raw" in read_group(path).items  # the other stages are untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5"]


def test_failed_write_keeps_the_old_file(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    before = path.read_bytes()

    class Boom:
        pass

    with pytest.raises(TypeError):
        write_trial_file(path, {"bad": Boom()}, root_attrs={}, force=True)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.h5"]


def test_newer_format_version_is_refused(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = FORMAT_VERSION + 1
    with pytest.raises(InputFileError, match="format_version"):
        read_group(path, "raw")


def test_not_a_trial_file(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["x"] = 1
    with pytest.raises(InputFileError, match="slippipe-trial"):
        read_group(p)


# ------------------------------------------------------------------------------------------------
# lossless round trip of every type (issue 9) and output faults (issue 10)
# ------------------------------------------------------------------------------------------------

from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

_text = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)
_finite_or_nan = st.floats(allow_infinity=True, allow_nan=True, width=64)
_scalar = st.one_of(st.booleans(), st.integers(-2**62, 2**62), _finite_or_nan, _text)
_attr = st.recursive(
    st.one_of(st.none(), _scalar),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(_text, inner, max_size=3)),
    max_leaves=8)
_arrays = st.one_of(
    hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_]),
               hnp.array_shapes(min_dims=1, max_dims=3, min_side=0, max_side=5)),
    st.lists(_text, max_size=6).map(lambda v: np.asarray(v, dtype=object)),
)


def _same_attr(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return (np.isnan(a) and np.isnan(b)) or a == b
    if isinstance(a, (list, tuple)):
        return isinstance(b, list) and len(a) == len(b) and all(_same_attr(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same_attr(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=_arrays, attrs=st.dictionaries(st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True), _attr, max_size=4),
       col_text=st.lists(_text, min_size=0, max_size=5))
def test_read_group_returns_exactly_what_was_written(tmp_path_factory, data, attrs, col_text):
    tmp = tmp_path_factory.mktemp("rt")
    n = len(col_text)
    table = Table({"name": np.asarray(col_text, dtype=object), "ok": np.arange(n) % 2 == 0,
                   "x": np.linspace(0, 1, n), "k": np.arange(n, dtype=np.int64)}, {"x": "m"}, dict(attrs))
    g = Group({"data": Channel(data, "m", "lab", (), dict(attrs)), "table": table}, dict(attrs))
    path = write_trial_file(tmp / "t.h5", {"stage": g}, root_attrs={})
    back = read_group(path, "stage")
    got = back["data"].data
    assert got.shape == data.shape
    if data.dtype.kind == "O":
        assert got.tolist() == data.tolist()
    else:
        assert got.dtype == data.dtype
        np.testing.assert_array_equal(got, data)
    for k, v in attrs.items():
        assert _same_attr(v, back.attrs[k]), (k, v, back.attrs[k])
        assert _same_attr(v, back["data"].attrs[k]), k
    t = back["table"]
    assert list(t.columns) == ["name", "ok", "x", "k"]
    assert t.columns["name"].tolist() == col_text
    assert t.columns["ok"].dtype == np.bool_ and (~t.columns["ok"]).tolist() == [i % 2 == 1 for i in range(n)]
    assert t.columns["k"].dtype == np.int64 and t.units["x"] == "m"


def test_string_starting_with_bracket_stays_a_string(tmp_path):
    g = Group({}, {"note": "[not json", "json_like": "[1, 2]", "lst": [1, 2], "empty": [], "none": None})
    back = read_group(write_trial_file(tmp_path / "t.h5", {"g": g}, root_attrs={}), "g")
    assert back.attrs == {"note": "[not json", "json_like": "[1, 2]", "lst": [1, 2], "empty": [], "none": None}


def test_files_get_the_users_umask_and_stale_temporaries_are_removed(tmp_path):
    import os
    import time

    old = tmp_path / "t.h5.abc123.tmp"
    old.write_bytes(b"partial")
    past = time.time() - 3600
    os.utime(old, (past, past))
    mask = os.umask(0o022)
    try:
        path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    finally:
        os.umask(mask)
    assert (path.stat().st_mode & 0o777) == 0o644
    assert not old.exists()


@pytest.mark.parametrize("case", ["under_a_file", "read_only", "dev_null"])
def test_output_problems_are_one_clear_error(tmp_path, case):
    import os

    from slippipe.errors import OutputError

    if case == "under_a_file":
        (tmp_path / "afile").write_text("x")
        target = tmp_path / "afile" / "t.h5"
    elif case == "dev_null":
        target = Path("/dev/null") / "t.h5"
    elif os.geteuid() == 0:  # root ignores permission bits; /proc refuses new files to everyone
        target = Path("/proc/slippipe-test/t.h5")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        target = ro / "t.h5"
    with pytest.raises(OutputError, match=str(target.parent).replace("/", ".")):
        write_trial_file(target, _groups(), root_attrs={})
    assert not list(tmp_path.rglob("*.tmp"))


def test_version_1_files_are_refused_with_the_fix(tmp_path):
    path = write_trial_file(tmp_path / "t.h5", _groups(), root_attrs={})
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 1
    with pytest.raises(InputFileError, match="re-ingest|Re-ingest"):
        read_group(path)
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = "one"
    with pytest.raises(InputFileError, match="not an integer"):
        read_group(path)


# ------------------------------------------------------------------------------------------------
# speed work (issue 28): digests from memory, low-level attributes, Blosc
# ------------------------------------------------------------------------------------------------

@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=_arrays, attrs=st.dictionaries(st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True), _attr, max_size=4),
       col_text=st.lists(_text, min_size=0, max_size=5))
def test_digest_of_a_group_being_written_is_the_digest_read_from_the_file(tmp_path_factory, data, attrs, col_text):
    from slippipe.io.hdf5 import _WRITTEN_DIGESTS, group_digest

    tmp = tmp_path_factory.mktemp("dg")
    n = len(col_text)
    table = Table({"name": np.asarray(col_text, dtype=object), "ok": np.arange(n) % 2 == 0,
                   "x": np.linspace(0, 1, n)}, {"x": "m"}, dict(attrs))
    g = Group({"data": Channel(data, "m", "lab", (), dict(attrs)), "table": table,
               "sub": Group({"big": Channel(np.linspace(0, 1, 3000).reshape(1000, 3), "m")}, dict(attrs))},
              dict(attrs))
    seen = {}

    def finalize(f):
        seen["cached"] = (f.filename, "/stage") in _WRITTEN_DIGESTS
        seen["digest"] = group_digest(f["stage"])

    path = write_trial_file(tmp / "t.h5", {"stage": g, "other": Group({}, {"a": 1})}, root_attrs={},
                            finalize=finalize)
    assert seen["cached"] and not any(k[0].startswith(str(tmp)) for k in _WRITTEN_DIGESTS)
    with h5py.File(path, "r") as f:
        assert group_digest(f["stage"]) == seen["digest"]


def test_attributes_read_back_as_h5py_writes_them(tmp_path):
    """The low-level attribute writer gives the same HDF5 types as h5py's own ``attrs[key] = value``."""
    from slippipe.io.hdf5 import _write_attr

    values = {"s": "m", "u": "é,ü", "i": 3, "f": 1.5, "b": np.bool_(True), "a": np.arange(3.0), "m": np.eye(3),
              "i32": np.int32(7), "f32": np.float32(0.25), "strs": np.asarray(["a", "bc"], dtype=object)}
    with h5py.File(tmp_path / "a.h5", "w") as f:
        ref, fast = f.create_group("ref"), f.create_group("fast")
        for k, v in values.items():
            if isinstance(v, np.ndarray) and v.dtype.kind == "O":
                ref.attrs.create(k, v, dtype=h5py.string_dtype())
            else:
                ref.attrs[k] = v
            _write_attr(fast, k, v, fresh=True)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        for k in values:
            a, b = f["ref"].attrs.get_id(k), f["fast"].attrs.get_id(k)
            assert a.get_type().equal(b.get_type()) and a.shape == b.shape, k
            va, vb = f["ref"].attrs[k], f["fast"].attrs[k]
            assert type(va) is type(vb) and np.array_equal(np.asarray(va), np.asarray(vb)), k


def test_large_arrays_are_compressed_losslessly_and_plain_h5py_reads_them(tmp_path):
    import hdf5plugin  # noqa: F401 - what a plain h5py user imports to read Blosc datasets

    from slippipe.io.hdf5 import CODEC

    rng = np.random.default_rng(3)
    x = np.round(rng.normal(size=(5000, 3)) * 1000) / 1000.0   # values of a quantized signal, m
    x[10:20] = np.nan
    path = write_trial_file(tmp_path / "t.h5", {"g": Group({"x": Channel(x, "m")}, {})}, root_attrs={})
    with h5py.File(path, "r") as f:
        ds = f["g/x"]
        assert np.array_equal(ds[()], x, equal_nan=True) and ds.dtype == x.dtype
        assert ds.id.get_storage_size() < x.nbytes
        assert CODEC in ("blosc-zstd", "lzf")


def test_text_arrays_are_fixed_length_utf8_and_read_back_exactly(tmp_path):
    """A per-frame text column is one compressed block of fixed-length UTF-8 (no heap object per string:
    a 30 s trial's 4500-frame column took 120 kB as variable-length strings); the strings come back
    exactly through read_group and h5py's asstr(), empty, non-ASCII and embedded-NUL ones included
    (variable-length strings refuse NUL). A string ending in NUL would lose it to the padding: such an
    array is refused, as before."""
    frames = np.asarray(["S1", "DS", "", "S2ü"] * 1000, dtype=object)
    nul = np.asarray(["a\x00b", "c"], dtype=object)
    short = np.asarray(["left", "right"], dtype=object)
    g = Group({"phase": Channel(frames, "1"), "nul": Channel(nul, "1"), "short": Channel(short, "1")}, {})
    path = write_trial_file(tmp_path / "t.h5", {"g": g}, root_attrs={})
    back = read_group(path, "g")
    for name, values in (("phase", frames), ("nul", nul), ("short", short)):
        assert back[name].data.tolist() == values.tolist(), name
    with h5py.File(path, "r") as f:
        ph = f["g/phase"]
        info = h5py.check_string_dtype(ph.dtype)
        assert info.encoding == "utf-8" and info.length == len("S2ü".encode())
        assert ph.chunks is not None and ph.id.get_storage_size() < 2000   # 4000 strings: compressed
        assert ph.asstr()[()].tolist() == frames.tolist()
        assert h5py.check_string_dtype(f["g/short"].dtype).length == 5 and f["g/short"].chunks is None


def test_trial_files_use_the_hdf5_1_10_formats_and_compact_attributes(tmp_path):
    """Objects in the 1.10 formats (compact chunk indexes: readable by HDF5 >= 1.10), and a group's
    attributes in its header up to ATTR_MAX_COMPACT (HDF5's default moves more than 8 to a heap and two
    B-trees, several kB per group): the same content, a smaller file."""
    from slippipe.io.hdf5 import ATTR_MAX_COMPACT

    attrs = {f"a{k:02d}": float(k) for k in range(20)}
    groups = {f"g{k}": Group({"x": Channel(np.linspace(0, 1, 2000), "m")}, dict(attrs)) for k in range(10)}
    path = write_trial_file(tmp_path / "t.h5", groups, root_attrs={})
    with h5py.File(path, "r") as f:
        assert f.id.get_create_plist().get_version()[0] == 3   # superblock version 3: the 1.10 formats
        assert f["g0"].id.get_create_plist().get_attr_phase_change()[0] == ATTR_MAX_COMPACT
        assert read_group(path, "g3").attrs == attrs
    with h5py.File(tmp_path / "default.h5", "w", track_order=True) as f:   # h5py's defaults, same content
        for name in groups:
            g = f.create_group(name, track_order=True)
            g.attrs.update(attrs)
            g.create_dataset("x", data=np.linspace(0, 1, 2000), chunks=True, compression="lzf")
    assert path.stat().st_size < 0.8 * (tmp_path / "default.h5").stat().st_size
    with pytest.raises(ValueError, match="NUL"):
        write_trial_file(tmp_path / "n.h5", {"g": Group({"t": Channel(np.asarray(["a\x00"], dtype=object), "1")},
                                                        {})}, root_attrs={})


def test_float64_results_are_byte_shuffled_raw_data_bit_shuffled_and_both_read_back_exactly(tmp_path):
    """Float64 results outside /raw are stored with Blosc byte-shuffle (their mantissas are full: ~13 %
    tighter than bit-shuffle on the public set's kinetics and joint centres), /raw and other dtypes with
    bit-shuffle; every value comes back bit for bit (NaN, -0.0) and the content digests are those of the
    same groups written uncompressed."""
    import hdf5plugin  # noqa: F401

    from slippipe.io.hdf5 import CODEC, group_digest

    if CODEC != "blosc-zstd":
        pytest.skip("hdf5plugin not installed: LZF for everything")
    rng = np.random.default_rng(28)
    force = np.cumsum(rng.normal(size=(6000, 3)), axis=0) * 3.7      # a smooth signal, full mantissas, N
    force[100:150] = np.nan
    force[7, 1] = -0.0
    single = force.astype(np.float32)

    def groups():
        return {name: Group({"f": Channel(force, "N"), "s": Channel(single, "N")}, {}) for name in ("raw", "kinetics")}

    path = write_trial_file(tmp_path / "t.h5", groups(), root_attrs={})
    plain = write_trial_file(tmp_path / "plain.h5", groups(), root_attrs={}, compress=False)
    with h5py.File(path, "r") as f, h5py.File(plain, "r") as g:
        shuffle = {k: f[k]._filters["32001"][5] for k in ("raw/f", "raw/s", "kinetics/f", "kinetics/s")}
        assert shuffle == {"raw/f": 2, "raw/s": 2, "kinetics/f": 1, "kinetics/s": 2}   # 1 byte, 2 bit
        for k in ("raw/f", "kinetics/f"):
            assert f[k].dtype == np.float64 and np.array_equal(f[k][()].view(np.int64), force.view(np.int64))
        assert f["kinetics/f"].id.get_storage_size() < 0.95 * f["raw/f"].id.get_storage_size()
        assert {k: group_digest(f[k]) for k in f} == {k: group_digest(g[k]) for k in g}
    back = read_group(path, "kinetics")["f"].data
    assert np.array_equal(back.view(np.int64), force.view(np.int64))


@pytest.mark.parametrize("fresh", [True, False])
def test_scalar_attributes_are_what_h5py_writes(tmp_path, fresh):
    """str, float and int attributes (the fast path of ``_set_attrs``) get h5py's own HDF5 type, shape and
    bytes, replace an existing value when not fresh, and come back from the return value as
    ``_read_attrs`` reads them."""
    from slippipe.io.hdf5 import _read_attrs, _set_attrs

    class Label(str):
        pass

    values = {"s": "m", "u": "é,ü", "e": "", "f": 0.1, "nan": float("nan"), "neg0": -0.0, "f64": np.float64(2.5),
              "i": 3, "i64": np.int64(-7), "big": 2 ** 63, "small": -(2 ** 63), "sub": Label("x"), "b": True}
    with h5py.File(tmp_path / "a.h5", "w") as f:
        ref, got = f.create_group("ref"), f.create_group("got")
        for k, v in values.items():
            ref.attrs[k] = np.bool_(v) if isinstance(v, bool) else str(v) if isinstance(v, str) else v
            if not fresh:
                got.attrs[k] = "old value"
        decoded = _set_attrs(got, values, fresh=fresh)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        back = _read_attrs(f["got"])
        assert list(f["got"].attrs) == list(f["ref"].attrs)
        for k in values:
            a, b = f["got"].attrs.get_id(k), f["ref"].attrs.get_id(k)
            assert a.get_type().equal(b.get_type()) and a.shape == b.shape, k
            va, vb = f["got"].attrs[k], f["ref"].attrs[k]
            assert type(va) is type(vb) and np.asarray(va).tobytes() == np.asarray(vb).tobytes(), k
            assert type(decoded[k]) is type(back[k]) and repr(decoded[k]) == repr(back[k]), k


@pytest.mark.parametrize("value", ["a\x00b", "\udc80"])
def test_attributes_the_c_path_refuses_fail_as_h5py_fails(tmp_path, value):
    """Fresh scalar attributes go through HDF5's C functions; a string with a NUL or one UTF-8 cannot encode
    goes to h5py's API, which raises what h5py raises."""
    from slippipe.io import hdf5
    from slippipe.io.hdf5 import _set_attrs

    assert hdf5._CAPI is not None             # the fast path is the one in use with this h5py
    with h5py.File(tmp_path / "a.h5", "w") as f:
        ref, got = f.create_group("ref"), f.create_group("got")
        with pytest.raises(Exception) as want:
            ref.attrs["k"] = value
        with pytest.raises(type(want.value)):
            _set_attrs(got, {"k": value}, fresh=True)


@pytest.mark.parametrize("n", [3, 2000])
def test_text_datasets_are_what_h5py_create_dataset_makes(tmp_path, n):
    """Fixed-length UTF-8 columns made through the low-level API: h5py's type, shape, layout, chunks, filter,
    fill value and creation properties (small ones contiguous, large ones chunked and compressed)."""
    from slippipe.io.hdf5 import _CODEC_KWARGS, _write_array

    words = np.array([["left", "right", "stance é", ""][i % 4] for i in range(n)], dtype=object)
    fixed = np.array([w.encode() for w in words], dtype="S9").view(h5py.string_dtype("utf-8", 9))
    with h5py.File(tmp_path / "a.h5", "w") as f:
        f.create_dataset("ref", data=fixed, **(dict(_CODEC_KWARGS, chunks=True) if n >= 1024 else {}))
        _write_array(f, "got", words, compress=True)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        ref, got = f["ref"], f["got"]
        assert got.id.get_type().equal(ref.id.get_type())
        assert (got.shape, got.chunks, got.compression, got.compression_opts, got.fillvalue) == \
            (ref.shape, ref.chunks, ref.compression, ref.compression_opts, ref.fillvalue)
        assert (got.chunks is not None) == (n >= 1024)
        pa, pb = got.id.get_create_plist(), ref.id.get_create_plist()
        assert (pa.get_layout(), pa.get_nfilters(), pa.get_obj_track_times(), pa.get_attr_creation_order()) == \
            (pb.get_layout(), pb.get_nfilters(), pb.get_obj_track_times(), pb.get_attr_creation_order())
        assert got.asstr()[()].tolist() == list(words)


def test_datasets_keep_up_to_64_attributes_in_their_header(tmp_path):
    """A dataset with more than HDF5's default 8 attributes keeps them compact (no fractal heap), in h5py's
    name order, with the same values."""
    attrs = {f"a{i:02d}": float(i) for i in range(12)}
    write_trial_file(tmp_path / "t.h5", {"g": Group({"x": Channel(np.arange(5.0), "m", None, (), attrs)})},
                     root_attrs={})
    with h5py.File(tmp_path / "t.h5", "r") as f:
        ds = f["g/x"]
        assert ds.id.get_create_plist().get_attr_phase_change() == (64, 56)
        assert list(ds.attrs) == sorted(["unit", "frame", *attrs])
        assert [float(ds.attrs[k]) for k in attrs] == list(attrs.values())


def test_groups_keep_up_to_64_links_in_their_header(tmp_path):
    """Stage groups keep their members compact (HDF5's default moves more than 8 to dense storage): the
    group's creation properties say so, the members come back in creation order, and the file is smaller
    than with dense links."""
    import ctypes

    from slippipe.io import hdf5

    names = [f"m{25 - i:02d}" for i in range(20)]            # creation order is not name order
    group = {"g": Group({n: Channel(np.arange(3.0) + i, "m") for i, n in enumerate(names)})}
    write_trial_file(tmp_path / "t.h5", group, root_attrs={})
    lib = ctypes.PyDLL(h5py._objects.__file__)
    with h5py.File(tmp_path / "t.h5", "r") as f:
        assert list(f["g"]) == names
        assert [float(f["g"][n][0]) for n in names] == list(map(float, range(20)))
        max_c, min_d = ctypes.c_uint(), ctypes.c_uint()
        assert lib.H5Pget_link_phase_change(ctypes.c_int64(f["g"].id.get_create_plist().id),
                                            ctypes.byref(max_c), ctypes.byref(min_d)) >= 0
        assert (max_c.value, min_d.value) == (64, 56)
    hdf5._GROUP_PLISTS.clear()
    capi, hdf5._CAPI = hdf5._CAPI, None                    # dense links, as before
    try:
        write_trial_file(tmp_path / "dense.h5", group, root_attrs={})
    finally:
        hdf5._CAPI = capi
        hdf5._GROUP_PLISTS.clear()
    assert (tmp_path / "t.h5").stat().st_size < (tmp_path / "dense.h5").stat().st_size - 500
