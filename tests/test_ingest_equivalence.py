"""The faster ingest paths give exactly what the plain ones give: batched residual search and low-pass,
low-level HDF5 dataset and attribute I/O, input digests from memory, the markers-only C3D read."""

from __future__ import annotations

from functools import partial

import h5py
import numpy as np
import pytest
from scipy.signal import sosfiltfilt

from slippipe.methods import filtering as F
from slippipe.trial import Channel, Group, Table

# ------------------------------------------------------------------------------------------------
# residual analysis and low-pass, many signals at once
# ------------------------------------------------------------------------------------------------

def _reference_cutoff(x, fs_hz, order=4, bounds_hz=(4.0, 15.0), step_hz=0.25, fit_range_frac=(0.2, 0.4)):
    """The residual search one signal at a time, as written before it was batched (scipy's sosfiltfilt)."""
    x = np.asarray(x, dtype=float).reshape(x.shape[0], -1)
    lo, hi = bounds_hz
    f0, f1 = (v * fs_hz for v in fit_range_frac)
    f1 = min(f1, 0.45 * fs_hz)
    fit_f = np.linspace(f0, f1, 9)
    grid = np.arange(lo, min(hi, f0) + 1e-9, step_hz)

    def resid(f):
        sos = F._sos(float(f), fs_hz, order, 2)
        pad = F._padlen(sos)
        y = np.full_like(x, np.nan)
        for a, b in F.valid_runs(np.all(np.isfinite(x), axis=1)):
            if b - a > pad:
                y[a:b] = sosfiltfilt(sos, x[a:b], axis=0)
        d = (y - x)[np.all(np.isfinite(y), axis=1)]
        return float(np.sqrt(np.mean(d ** 2))) if d.size else np.nan

    r_fit = np.array([resid(f) for f in fit_f])
    if not np.all(np.isfinite(r_fit)):
        return np.nan, np.nan, {}
    intercept = np.polyfit(fit_f, r_fit, 1)[1]
    cache = {}
    lo_i, hi_i = 0, grid.size - 1
    cache[hi_i] = resid(grid[hi_i])
    if cache[hi_i] > intercept:
        return hi, float(intercept), cache
    while lo_i < hi_i:
        mid = (lo_i + hi_i) // 2
        cache[mid] = resid(grid[mid])
        if cache[mid] <= intercept:
            hi_i = mid
        else:
            lo_i = mid + 1
    return float(np.clip(grid[lo_i], lo, hi)), float(intercept), cache


def _markers(seed=3, n=400, m=9):
    """Marker-like signals (m, 3 components) with noise, some sharing gaps, some with their own."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    x = np.stack([np.stack([np.sin(2 * np.pi * (0.8 + 0.4 * i) * t + k) for k in range(3)], axis=1)
                  for i in range(m)], axis=1) * 0.1
    x += rng.normal(scale=0.002, size=x.shape) * (1 + np.arange(m))[None, :, None]
    x[50:60, 1:4] = np.nan          # a gap shared by markers 1-3
    x[200:205, 5] = np.nan          # one marker's own gap
    x[:392, 7] = np.nan             # too short to filter: the analysis fails for it
    x[300:, 8, 2] = np.nan          # one component missing
    return x


def test_batched_residual_search_is_the_one_signal_search_bit_for_bit():
    x = _markers()
    got = F.estimate_cutoffs_residual(x, fs_hz=100.0)
    for i, rc in enumerate(got):
        cutoff, noise, cache = _reference_cutoff(x[:, i, :], 100.0)
        if not np.isfinite(noise):
            assert not rc.success and rc.message == "too few samples between gaps to filter"
            continue
        assert rc.success and rc.cutoff_hz == cutoff and rc.noise_rms == noise, i
        grid = np.arange(4.0, 15.0 + 1e-9, 0.25)
        assert dict(zip(rc.frequencies_hz[:len(cache)].tolist(), rc.residuals[:len(cache)].tolist())) == \
            {float(grid[k]): v for k, v in cache.items()}, i
    # a signal alone gives what it gives in the batch
    alone = F.estimate_cutoff_residual(x[:, 4, :], fs_hz=100.0)
    assert alone.cutoff_hz == got[4].cutoff_hz and np.array_equal(alone.residuals, got[4].residuals)


def test_batched_lowpass_is_the_per_column_lowpass_bit_for_bit():
    x = _markers(seed=5).reshape(400, -1)
    cutoffs = np.repeat([6.0, 8.5, 6.0, 12.0, 6.0, 6.0, 8.5, 6.0, 4.0], 3)
    for short_runs in ("nan", "keep"):
        got = F._lowpass_columns(x, cutoffs, fs_hz=100.0, order=4, n_passes=2, short_runs=short_runs)
        for j in range(x.shape[1]):
            sos = F._sos(cutoffs[j], 100.0, 4, 2)
            want = np.full(x.shape[0], np.nan)
            for a, b in F.valid_runs(np.isfinite(x[:, j])):
                if b - a > F._padlen(sos):
                    want[a:b] = sosfiltfilt(sos, x[a:b, j])
                elif short_runs == "keep":
                    want[a:b] = x[a:b, j]
            assert want.tobytes() == got[:, j].tobytes(), (short_runs, j)


# ------------------------------------------------------------------------------------------------
# HDF5: low-level writes and reads are h5py's
# ------------------------------------------------------------------------------------------------

def _dcpl(ds):
    p = ds.id.get_create_plist()
    return (p.get_layout(), ds.chunks, [p.get_filter(i)[:3] for i in range(p.get_nfilters())],
            p.get_obj_track_times(), p.get_attr_creation_order(), p.get_fill_time(), p.get_alloc_time())


@pytest.mark.parametrize("compress", [False, True])
def test_low_level_datasets_are_what_h5py_create_dataset_makes(tmp_path, compress):
    from slippipe.io.hdf5 import _CODEC_KWARGS, COMPRESS_MIN_SIZE, LIBVER, _write_array

    arrays = [np.arange(5.0), np.float64(2.5), np.zeros((0, 3)), np.arange(3000, dtype=np.int64).reshape(1000, 3),
              np.ones((700, 4), dtype=np.float32), np.array([True, False]), np.arange(2000, dtype=np.uint8),
              np.asfortranarray(np.random.default_rng(0).normal(size=(60, 30)))]
    with h5py.File(tmp_path / "a.h5", "w", libver=LIBVER) as f:   # v1.10 headers keep the time-stamp flag
        for i, a in enumerate(arrays):
            _write_array(f, f"fast{i}", a, compress=compress)
            big = compress and np.size(a) >= COMPRESS_MIN_SIZE and np.ndim(a) >= 1
            f.create_dataset(f"ref{i}", data=a, **(dict(_CODEC_KWARGS, chunks=True) if big else {}))
    with h5py.File(tmp_path / "a.h5", "r") as f:
        for i in range(len(arrays)):
            a, b = f[f"ref{i}"], f[f"fast{i}"]
            assert a.id.get_type().equal(b.id.get_type()) and a.shape == b.shape and _dcpl(a) == _dcpl(b), i
            assert np.asarray(a[()]).tobytes() == np.asarray(b[()]).tobytes(), i


def test_attributes_are_read_as_h5py_reads_them(tmp_path):
    from slippipe.io.hdf5 import _read_attrs, _set_attrs

    values = {"s": "m", "u": "é,ü", "i": 3, "f": float("nan"), "b": np.bool_(True), "a": np.arange(3.0),
              "m": np.eye(2), "i32": np.int32(7), "f32": np.float32(0.25), "big": np.array([1.0, 2.0], dtype=">f8"),
              "fixed": np.bytes_(b"abc"), "empty": h5py.Empty("f8"), "strs": np.array(["a", "bc"], dtype=object),
              "e": np.zeros(0), "lst": [1, 2], "d": {"k": [1.5, None]}}
    with h5py.File(tmp_path / "a.h5", "w", track_order=True) as f:
        g = f.create_group("g", track_order=True)
        d = f.create_dataset("d", data=[1.0])   # attributes not in creation order: by name
        for obj in (g, d):
            for k, v in values.items():
                if k in ("lst", "d"):
                    continue
                obj.attrs[k] = v
            _set_attrs(obj, {"lst": values["lst"], "d": values["d"]})
    with h5py.File(tmp_path / "a.h5", "r") as f:
        for obj in (f["g"], f["d"]):
            got = _read_attrs(obj)
            assert list(got) == [k for k in obj.attrs if not k.startswith("__")]
            for k, v in got.items():
                ref = obj.attrs[k]
                if k == "lst":
                    assert v == [1, 2]
                elif k == "d":
                    assert v == {"k": [1.5, None]}
                elif k == "fixed":
                    assert v == "abc"                           # bytes decoded, as before
                elif isinstance(ref, np.ndarray):
                    assert type(v) is np.ndarray and v.dtype == ref.dtype and v.shape == ref.shape, k
                    assert v.tolist() == ref.tolist() if v.dtype.kind == "O" else v.tobytes() == ref.tobytes(), k
                elif isinstance(ref, float) and np.isnan(ref):
                    assert np.isnan(v)
                else:
                    assert type(v) is type(ref.item() if isinstance(ref, np.generic) else ref) or k == "empty", k
                    assert v == ref or k == "empty", k


def test_input_digests_from_memory_are_those_read_from_the_file(tmp_path):
    from slippipe.io.hdf5 import write_trial_file
    from slippipe.runner.apply import _record_digests

    def groups():
        inputs = [{"group": "raw", "digest": None}, {"group": "missing", "digest": None}]
        return {"raw": Group({"x": Channel(np.arange(3000.0), "m")}, {"stage": "raw"}),
                "kin": Group({"t": Table({"a": np.arange(3)}, {}, {})}, {"inputs": inputs, "stage": "k"}),
                "plain": Group({}, {"note": "no inputs"})}

    a = write_trial_file(tmp_path / "a.h5", groups(), root_attrs={}, finalize=_record_digests)
    g = groups()
    b = write_trial_file(tmp_path / "b.h5", g, root_attrs={}, finalize=partial(_record_digests, groups=g))
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        ia, ib = fa["kin"].attrs["inputs"], fb["kin"].attrs["inputs"]
        assert ia == ib and '"digest": null' in ia and '"digest_version"' in ia   # "missing" stays None
    assert g["kin"].attrs["inputs"][0]["digest"] is None      # the groups in memory are not changed


# ------------------------------------------------------------------------------------------------
# the markers-only read of a C3D file
# ------------------------------------------------------------------------------------------------

def test_markers_only_read_has_the_same_points():
    from conftest import RAW

    from slippipe.io.c3d import read_trial

    path = next((RAW / "sub-btk01").rglob("*.c3d"))
    full, quick = read_trial(path), read_trial(path, plates=False)
    assert full.forceplates and not quick.forceplates and quick.analog is None
    assert np.array_equal(full.lab_rotation, quick.lab_rotation)
    a, b = full.points.channels["xyz"].data, quick.points.channels["xyz"].data
    assert a.tobytes() == b.tobytes() and full.marker_labels == quick.marker_labels
