"""export --series (issue 27): the long-format time series are the stored arrays."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from conftest import copy_samples, run_slippipe

ROOT = Path(__file__).resolve().parents[1]


def test_series_rows_are_the_stored_samples(samples_ingested, tmp_path):
    if not (ROOT / "raw" / "sub-btk01").exists():
        pytest.skip("raw/sub-btk01 is absent")
    copy_samples(samples_ingested, tmp_path / "p", ["sub-btk01"])      # the session's ingest of raw/
    run_slippipe("export", tmp_path / "p", "--to", "parquet", "--series", "-o", tmp_path / "x", "--no-progress")
    s = pd.read_parquet(next((tmp_path / "x").glob("*_series.parquet")))
    trial = next((tmp_path / "p").rglob("*_trial.h5"))
    with h5py.File(trial) as f:
        knee = f["kinematics/flexion/right_knee"][()]
        grf = f["kinetics/left/grf"][()]
        n_events = len(f["events/time"][()])
    k = s[(s.variable == "flexion_knee") & (s.side == "right")]
    np.testing.assert_array_equal(k["value"].to_numpy(), knee)
    assert (k["unit"] == "rad").all()
    fy = s[(s.variable == "grf") & (s.side == "left") & (s.component == "y")]
    np.testing.assert_array_equal(fy["value"].to_numpy(), grf[np.isfinite(grf[:, 1]), 1])
    assert (s.variable == "event").sum() == n_events
