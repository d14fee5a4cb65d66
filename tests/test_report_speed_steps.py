"""The report's step table (TrialView.steps: only /kinetics' step tables read) is the reader's (TrialFile.steps)."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pandas as pd
import pytest

from slippipe.io.trialfile import open_trial
from slippipe.report._access import TrialView

from .test_report import write_synthetic


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("steps") / "sub-syn01_ses-01_task-walk_run-01_desc-slippipe_trial.h5"
    write_synthetic(path)
    return path


def _variant(src, dest, edit):
    shutil.copy(src, dest)
    with h5py.File(dest, "r+") as f:
        edit(f)
    return dest


def _shoe_only(f):
    f.create_group("kinetics/shoe")
    f.move("kinetics/steps", "kinetics/shoe/steps")


def _plate_and_shoe(f):
    """Shoe rows as well, all clean: the plate's row first where both match (0.75 s), the shoe's where only it
    does (the third step, 1.30 s: no plate row)."""
    f.copy("kinetics/steps", "kinetics/shoe/steps")
    g = f["kinetics/shoe/steps"]
    assert [str(s, "utf-8") if isinstance(s, bytes) else s for s in g["side"][...]] == ["left", "right"]
    for name, value in (("clean", np.ones(2, bool)), ("t_strike", np.array([1.30, 0.75])),
                        ("peak_rcof", g["peak_rcof"][...] + 0.5)):
        dtype = g[name].dtype
        del g[name]
        g[name] = value.astype(dtype)


def _no_kinetics(f):
    del f["kinetics"]


def _steps_of_both(path):
    with open_trial(path) as t:
        ref = t.steps
    with TrialView(path) as v:
        got = v.steps
        again = v.steps
    return ref, got, again


@pytest.mark.parametrize("edit", [None, _shoe_only, _plate_and_shoe, _no_kinetics])
def test_view_steps_is_the_readers(synthetic, tmp_path, edit):
    path = synthetic if edit is None else _variant(synthetic, tmp_path / synthetic.name, edit)
    ref, got, again = _steps_of_both(path)
    assert again is got                                     # joined once per view
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    src = set(got["rcof_source"])
    # each variant exercises its branch of the join (else the comparison above proves little)
    expected = {None: {"plate", ""}, _shoe_only: {"shoe", ""}, _plate_and_shoe: {"plate", "shoe"},
                _no_kinetics: {""}}[edit]
    assert src == expected, src
    if edit is _no_kinetics:
        assert not np.isfinite(got["peak_rcof"].to_numpy(float)).any()


def test_view_steps_of_the_sample_trials(samples_ingested):
    files = sorted(samples_ingested[0].rglob("*_trial.h5"))
    assert len(files) >= 9
    joined = 0
    for path in files:
        ref, got, _ = _steps_of_both(path)
        if ref is None:
            assert got is None
            continue
        pd.testing.assert_frame_equal(got, ref, check_exact=True)
        joined += int((got["rcof_source"] != "").sum())
    assert joined > 20       # the samples' steps do get an RCOF (plates and shoes)
