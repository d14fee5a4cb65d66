"""TrialView (report/_access.py) reads a dataset only when asked for, and gives what reading the whole group gives."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from slippipe.io.hdf5 import read_group
from slippipe.report._access import TrialView
from slippipe.trial import Channel, Group, Table

from .test_report import write_synthetic


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("access") / "sub-syn01_ses-01_task-walk_run-01_desc-slippipe_trial.h5"
    write_synthetic(path)
    return path


def _whole(path, key):
    """The node at ``key`` the plain way: its top-level group read whole, then walked down (None inside a table)."""
    parts = key.split("/")
    node = read_group(path, parts[0])
    for part in parts[1:]:
        if not isinstance(node, Group) or part not in node.items:
            return None
        node = node.items[part]
    return node


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and (np.array_equal(a, b, equal_nan=a.dtype.kind == "f") if a.dtype.kind != "O"
                                       else a.tolist() == b.tolist())
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b or (a != a and b != b)


def test_every_path_as_the_whole_group_gives_it(synthetic):
    with h5py.File(synthetic) as f:
        paths = []
        f.visit(paths.append)
    assert len(paths) > 100
    with TrialView(synthetic) as view:
        for key in paths + ["kinetics/nothing", "kinetics/steps/side/x"]:
            ref = _whole(synthetic, key)
            assert _same(view.attrs(key), dict(ref.attrs) if ref is not None else {}), key
            data = view.data(key)
            assert (data is None) == (not isinstance(ref, Channel)), key
            if data is not None:
                assert _same(data, ref.data), key
            table = view.table(key)
            assert (table is None) == (not isinstance(ref, Table)), key
            if table is not None:
                assert table.equals(ref.to_pandas()), key


def test_a_dataset_is_read_alone(synthetic, monkeypatch):
    with TrialView(synthetic) as view:
        read = []
        group = view._t.group
        monkeypatch.setattr(view._t, "group", lambda key: read.append(key) or group(key))
        grf = view.data("kinetics/left/grf")
        assert grf is not None and grf.ndim == 2
        assert view.attrs("model")                     # a group's attributes: none of its datasets read
        assert read == ["kinetics/left/grf"]
        view.data("kinetics/left/grf")
        assert read == ["kinetics/left/grf"]           # read once
