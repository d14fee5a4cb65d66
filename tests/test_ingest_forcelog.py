"""Ingest of trials with shoe force logs: pairing, synchronization, stored groups, refusals."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from conftest import RAW

from slippipe.io.hdf5 import read_group
from slippipe.io.paths import find_c3d_files
from slippipe.runner import IngestOptions, ingest_batch


@pytest.fixture(scope="module")
def ingested(samples_ingested):
    """raw/ ingested with the default options (the session's shared, read-only copy)."""
    return {r.source: r for r in samples_ingested[1] if not _calibration(r.output)}


def _calibration(path) -> bool:
    """A session's calibration trial (raw/sub-sim*/.../task-hiprom): ingested, but it has no shoe log."""
    with h5py.File(path, "r") as f:
        return bool(f.attrs.get("calibration_role", ""))


def test_sample_logs_are_paired_and_synchronized(ingested):
    """raw/ holds simulated shoe logs with known clock offsets: recovered within one mocap frame (10 ms).

    Drift is not identifiable over a 3 s trial (200 ppm x 3 s = 0.6 ms); the sync reports it as
    not estimated, and the offset then absorbs drift x t_log (< 1 ms here), hence 1 ms below.
    """
    truth = json.loads((RAW / "forcelog_truth.json").read_text())
    for rel, t in truth.items():
        r = ingested[str(RAW / rel)]
        assert "sync" in r.stages and r.forcelog.endswith(t["forcelog"])
        with h5py.File(r.output, "r") as f:
            sync = f["sync"].attrs
            assert sync["method"] == "xcorr"
            assert abs(sync["offset_s"] - t["offset_s"]) < 1e-3
            assert sync["offset_uncertainty_s"] < 0.01
            assert 0.0 <= sync["quality"] <= 1.0
            for foot in ("left", "right"):
                g = f[f"forces/{foot}"]
                assert g["force"].attrs["unit"] == "N" and g["force"].attrs["frame"] == "lab"
                assert g["cop"].attrs["unit"] == "m"
                t_m = g["time"][()]
                # resampled on the mocap clock: same time base as the points
                assert np.allclose(t_m, f["raw/points/time"][()])
            raw = f["raw/forcelog"]
            assert "left" in raw and raw["left/time"].attrs.get("clock", "logger") != "mocap"


def test_shoe_force_matches_plate_during_clean_stance(ingested):
    """The synthetic shoe carries the plate wrench: after sync, shoe vertical force = plate's (2 % BW)."""
    rel = "sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"
    r = ingested[str(RAW / rel)]
    with h5py.File(r.output, "r") as f:
        t = f["raw/points/time"][()]
        at = f["raw/analog/time"][()]
        plate = read_group(r.output, "raw/forceplates/fp2/force").data[:, 1]   # rebuilt on read (format 3)
        shoe = f["forces/left/force"][()][:, 1]
        mass = f.attrs["subject_mass_kg"]
    p = np.interp(t, at, plate)
    loaded = p > 0.5 * mass * 9.81
    assert loaded.sum() > 20
    err = np.nanmax(np.abs(shoe[loaded] - p[loaded]))
    print(f"max |shoe - plate| in loaded stance: {err:.2f} N = {100 * err / (mass * 9.81):.2f} % BW")
    assert err < 0.02 * mass * 9.81


def test_refused_sync_keeps_the_trial(tmp_path):
    """A log whose clock cannot be matched (plates removed, no markers to match events): refused, trial kept."""
    src = RAW / "sub-btk01/ses-01/motion"
    dst = tmp_path / "raw"
    dst.mkdir()
    for p in src.iterdir():
        shutil.copy(p, dst / p.name)
    log = next(dst.glob("*_tracksys-forceshoe_motion.csv"))
    lines = log.read_text().splitlines()
    # keep the header, flatten every force to noise-free zero: nothing to correlate
    cols = lines[0].split(",")
    zero = [lines[0]] + [",".join([row.split(",")[0]] + ["0"] * (len(cols) - 1)) for row in lines[1:]]
    log.write_text("\n".join(zero) + "\n")
    (r,) = ingest_batch(find_c3d_files([dst]), tmp_path / "out", options=IngestOptions())
    assert r.status == "ok" and r.sync.startswith("refused: ")
    assert any("not synchronized" in p for p in r.problems)
    with h5py.File(r.output, "r") as f:
        assert f["sync"].attrs["success"] == np.False_ or f["sync"].attrs["success"] is False
        assert "forces" not in f and "raw/forcelog" in f


def test_one_event_per_contact_with_plate_and_shoe(ingested):
    """A strike seen by a clean plate and by the shoe is one event (the plate's), not two 7 ms apart."""
    for r in ingested.values():
        with h5py.File(r.output, "r") as f:
            t = f["events/time"][()]
            kind = f["events/kind"].asstr()[()]
            side = f["events/side"].asstr()[()]
            src = f["events/source"].asstr()[()]
        detected = src != "c3d"  # the C3D's own events are rows of /events too (source c3d), not detections
        for s in ("left", "right"):
            for k in ("foot_strike", "foot_off"):
                ts = np.sort(t[(kind == k) & (side == s) & detected])
                assert np.all(np.diff(ts) > 0.2), (r.trial_id, s, k, ts)
        assert "force" in set(src) and "shoe" in set(src)
