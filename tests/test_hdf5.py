"""The HDF5 trial file: round trips of every node type, stage groups, atomicity, version checks."""

from __future__ import annotations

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
