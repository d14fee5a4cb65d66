"""/raw stores the C3D's own words and the plates' recipes (format 3), and reads back bit for bit (docs/hdf5.md)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import hdf5plugin  # noqa: F401  (the Blosc filter, as a plain h5py user needs it)
import numpy as np
import pytest

from conftest import public_file
from slippipe.info import describe
from slippipe.io.c3d import read_trial
from slippipe.io.hdf5 import FORMAT_VERSION, read_group, write_trial_file
from slippipe.io.trialfile import open_trial, raw_groups

REPO = Path(__file__).resolve().parents[1]
BTK01 = REPO / "raw/sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
#: A float C3D (the sample walk: float32 analog words) and integer C3Ds with type 2, 3 and 4 plates.
CASES = [("float", None), ("integer type 2", "c3dorg/TYPE-2a.c3d"), ("integer type 3 and 2", "c3dorg/TYPE-3.c3d"),
         ("integer type 4", "c3dorg/TYPE-4a.c3d"), ("float, uint16 analog", "c3dorg/16bitanalog.c3d")]


def _c3d(rel):
    return BTK01 if rel is None else public_file(rel)


def _write(trial, path: Path, version: int | None = None) -> Path:
    write_trial_file(path, raw_groups(trial), root_attrs={"trial_id": trial.trial_id,
                                                          "lab_rotation": trial.lab_rotation}, force=True)
    if version is not None:
        with h5py.File(path, "r+") as f:
            f.attrs["format_version"] = version
    return path


def _same(a, b) -> bool:
    """Bit for bit: dtype, shape and every byte (NaN payloads and signed zeros included)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a.view(np.uint8), b.view(np.uint8))


def _assert_same_trial(t, r):
    for k, ch in t.points.channels.items():
        assert _same(ch.data, r.points.channels[k].data), f"points/{k}"
        assert ch.unit == r.points.channels[k].unit and ch.frame == r.points.channels[k].frame
    assert _same(t.analog.channels["data"].data, r.analog.channels["data"].data)
    assert len(t.forceplates) == len(r.forceplates) > 0
    for a, b in zip(t.forceplates, r.forceplates):
        for k in ("force", "moment", "cop", "free_moment", "corners", "centre", "zero_offset_n", "zero_offset_n_m"):
            assert _same(getattr(a, k), getattr(b, k)), f"{a.name}/{k}"
        assert (a.zero_n_unloaded, a.zero_method, a.plate_type) == (b.zero_n_unloaded, b.zero_method, b.plate_type)


@pytest.mark.parametrize("kind,rel", CASES, ids=[c[0] for c in CASES])
def test_round_trip_is_bit_identical_and_stores_the_c3d_words(kind, rel, tmp_path):
    t = read_trial(_c3d(rel))
    p = _write(t, tmp_path / "t.h5")
    with open_trial(p) as tf:
        _assert_same_trial(t, tf.trial)
    with h5py.File(p, "r") as f:
        assert f.attrs["format_version"] == FORMAT_VERSION == 3
        xyz = f["raw/points/xyz"]
        assert xyz.dtype == np.float32 and xyz.attrs["unit"] == "mm" and xyz.attrs["to_si"] == 0.001
        words = f["raw/analog/words"]
        assert words.dtype == {"float": np.float32, "float, uint16 analog": np.uint16}.get(kind, np.int16)
        assert "data" not in f["raw/analog"]
        for name in f["raw/forceplates"]:
            g = f[f"raw/forceplates/{name}"]
            assert "force" not in g and "channels" in g and g.attrs["rebuilt_from"] == "/raw/analog"
            assert ("cal_matrix" in g) == (g.attrs["plate_type"] == 4)


def test_plain_h5py_recipe_of_the_docs_gives_the_si_values(tmp_path):
    """The 5-line example of docs/hdf5.md: SI markers in the lab frame and SI analog channels from h5py alone."""
    t = read_trial(public_file("c3dorg/TYPE-2a.c3d"))          # an integer C3D: POINT:SCALE matters
    p = _write(t, tmp_path / "t.h5")
    with h5py.File(p, "r") as f:
        x = f["raw/points/xyz"]
        xyz = x[()].astype(float) * x.attrs["word_scale"] * x.attrs["to_si"] @ f.attrs["lab_rotation"].T   # m, lab
        a = f["raw/analog"]
        analog = (a["words"][()] - a["offset"][()]) * (a["scale"][()] * a["words"].attrs["gen_scale"]) * a["to_si"][()]
        word_scale = x.attrs["word_scale"]
    assert word_scale != 1.0
    # the same values; the matrix product may give -0.0 where the reader's rotation gives 0.0, hence equality
    np.testing.assert_array_equal(xyz, t.points.channels["xyz"].data)
    np.testing.assert_array_equal(analog.astype(np.float32), t.analog.channels["data"].data)


def test_a_wrong_stored_factor_is_seen(tmp_path):
    """A planted error in the stored words' factor changes what every reader gets (the round trip would fail)."""
    t = read_trial(BTK01)
    p = _write(t, tmp_path / "t.h5")
    with h5py.File(p, "r+") as f:
        f["raw/points/xyz"].attrs["to_si"] = 0.01
    with open_trial(p) as tf:
        xyz = tf.trial.points.channels["xyz"].data
    ok = np.isfinite(xyz)
    assert np.allclose(xyz[ok], 10 * t.points.channels["xyz"].data[ok], rtol=1e-12)


def test_format_2_files_still_read(tmp_path):
    """A file of the old layout (SI arrays, plate arrays, format_version 2) reads as before, and `info` works."""
    t = read_trial(public_file("c3dorg/TYPE-4a.c3d"))
    old = dataclasses.replace(t, archive={}, forceplates=tuple(dataclasses.replace(fp, recipe=None)
                                                                for fp in t.forceplates))
    p2 = _write(old, tmp_path / "v2.h5", version=2)
    p3 = _write(t, tmp_path / "v3.h5")
    with h5py.File(p2, "r") as f:
        assert f["raw/points/xyz"].dtype == np.float64 and "data" in f["raw/analog"] and "force" in f["raw/forceplates/fp1"]
    with open_trial(p2) as a, open_trial(p3) as b:
        _assert_same_trial(a.trial, b.trial)
        _assert_same_trial(t, a.trial)
        for key in ("raw/forceplates/fp1/force", "raw/points/xyz", "raw/analog/data"):
            assert _same(a.group(key).data, b.group(key).data), key
    assert _same(read_group(p2, "raw/forceplates/fp2/cop").data, read_group(p3, "raw/forceplates/fp2/cop").data)
    d2, d3 = describe(p2), describe(p3)
    assert d2["forceplates"] == d3["forceplates"] and len(d3["forceplates"]) == 2
    assert d2["points"] == d3["points"] and d2["analog"] == d3["analog"]


def test_changed_plates_or_points_are_stored_as_arrays(tmp_path):
    """A trial whose plates or points were replaced after reading keeps what it holds, not the C3D's words."""
    t = read_trial(BTK01)
    fp = t.forceplates[0]
    moved = dataclasses.replace(fp, force=fp.force + 1.0)
    xyz = t.points.channels["xyz"]
    points = dataclasses.replace(t.points, channels={**t.points.channels,
                                                     "xyz": dataclasses.replace(xyz, data=xyz.data + 0.5)})
    changed = dataclasses.replace(t, points=points, forceplates=(moved,) + t.forceplates[1:])
    p = _write(changed, tmp_path / "t.h5")
    with h5py.File(p, "r") as f:
        assert "force" in f["raw/forceplates/fp1"] and "force" not in f["raw/forceplates/fp2"]
        assert f["raw/points/xyz"].dtype == np.float64
    with open_trial(p) as tf:
        r = tf.trial
    assert _same(r.forceplates[0].force, moved.force) and _same(r.forceplates[1].force, t.forceplates[1].force)
    assert _same(r.points.channels["xyz"].data, xyz.data + 0.5)


def test_the_reader_names_the_rebuilt_arrays(tmp_path):
    """``has`` and ``group`` agree on the plates' arrays, which format 3 does not store; a missing name is missing."""
    t = read_trial(BTK01)
    p = _write(t, tmp_path / "t.h5")
    with open_trial(p) as tf:
        assert tf.has("raw/forceplates/fp1/force") and tf.has("raw/analog/data") and tf.has("raw/points/xyz")
        assert not tf.has("raw/forceplates/fp9/force") and not tf.has("raw/analog/nothing")
        assert _same(tf.group("raw/forceplates/fp1/free_moment").data, t.forceplates[0].free_moment)
    with pytest.raises(KeyError):
        read_group(p, "raw/forceplates/fp9")
