"""export --to c3d (issue 27): the copy's raw data are the input's, read back by py-c3d and ezc3d."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import copy_samples, run_slippipe

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "raw/sub-btk01/ses-01/motion/sub-btk01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"


@pytest.fixture(scope="module")
def exported(samples_ingested, tmp_path_factory):
    if not SRC.exists():
        pytest.skip("raw/sub-btk01 is absent")
    out = tmp_path_factory.mktemp("c3d")
    copy_samples(samples_ingested, out / "p", ["sub-btk01"])          # the session's ingest of raw/
    run_slippipe("export", out / "p", "--to", "c3d", "-o", out / "x", "--no-progress")
    return next((out / "p").rglob("*_trial.h5")), next((out / "x").glob("*_slippipe.c3d"))


def _pyc3d(path):
    import c3d

    with open(path, "rb") as fh:
        r = c3d.Reader(fh)
        frames = list(r.read_frames(copy=True))
    return np.stack([f[1] for f in frames]), np.stack([f[2] for f in frames])


def test_raw_data_bit_identical_in_pyc3d_and_ezc3d(exported):
    ezc3d = pytest.importorskip("ezc3d")
    _, out = exported
    pa, aa = _pyc3d(SRC)
    pb, ab = _pyc3d(out)
    n = pa.shape[1]
    assert pb.shape[1] > n                                  # points were added after the originals
    assert np.array_equal(pa, pb[:, :n]) and np.array_equal(aa, ab)
    ea, eb = ezc3d.c3d(str(SRC)), ezc3d.c3d(str(out))
    assert np.array_equal(ea["data"]["points"], eb["data"]["points"][:, :n], equal_nan=True)
    assert np.array_equal(ea["data"]["analogs"], eb["data"]["analogs"])


def test_events_angles_and_normalised_grf(exported):
    ezc3d = pytest.importorskip("ezc3d")
    trial, out = exported
    e = ezc3d.c3d(str(out))
    ev = e["parameters"]["EVENT"]
    times = np.asarray(ev["TIMES"]["value"])[1]
    labels, contexts = ev["LABELS"]["value"], ev["CONTEXTS"]["value"]
    with h5py.File(trial) as f:
        g = f["steps"]
        side = g["side"].asstr()[()]
        strikes = g["strike_time"][()]
        flex = np.degrees(f["kinematics/flexion/left_knee"][()])
        mass = float(f["subject"].attrs["mass_kg"])
    got = sorted(t for t, lab, c in zip(times, labels, contexts) if lab == "Foot Strike" and c == "Left")
    np.testing.assert_allclose(got, np.sort(strikes[side == "left"]), atol=1e-6)   # float32 seconds
    assert "EVENT_ORIGINAL" in e["parameters"]                                     # the file's own events kept
    pl = e["parameters"]["POINT"]["LABELS"]["value"]
    pts = e["data"]["points"]
    k = pl.index("LKneeFlexion")
    assert "LKneeFlexion" in e["parameters"]["POINT"]["ANGLES"]["value"]
    np.testing.assert_allclose(pts[0, k], flex, atol=1e-4)                         # float32 storage
    # our LNormalisedGRF against Nexus' own (Plug-in Gait, % body weight): measured 0.16 %BW at most vertically,
    # 0.07 along x (the walk is along lab +x, PiG's x); PiG's y is medial-positive (the left foot's is -lab y)
    mine, pig = pts[:3, pl.index("LNormalisedGRF_slp")], pts[:3, pl.index("LNormalisedGRF")]
    both = np.isfinite(mine[2]) & (np.abs(pig[2]) > 5)
    assert both.sum() > 40 and mass > 0
    assert np.max(np.abs(mine[2, both] - pig[2, both])) < 0.5      # a point sample at the frame time: 3.0
    assert np.max(np.abs(mine[0, both] - pig[0, both])) < 0.3
    assert np.max(np.abs(mine[1, both] + pig[1, both])) < 0.3


ZOO = ROOT / "raw/sub-zoo01/ses-01/motion/sub-zoo01_ses-01_task-walk_run-01_tracksys-vicon_motion.c3d"


@pytest.fixture(scope="module")
def zoo(samples_ingested, tmp_path_factory):
    """sub-zoo01 (biomechzoo, Nexus 2.2.3 full-body Plug-in Gait: 286 points, labels in LABELS and LABELS2)."""
    if not ZOO.exists():
        pytest.skip("raw/sub-zoo01 is absent")
    out = tmp_path_factory.mktemp("zoo")
    copy_samples(samples_ingested, out / "p", ["sub-zoo01"])          # the session's ingest of raw/
    run_slippipe("export", out / "p", "--to", "c3d", "-o", out / "x", "--no-progress")
    return next((out / "p").rglob("*_trial.h5")), next((out / "x").glob("*_slippipe.c3d"))


def _labels(e, key="LABELS"):
    p = e["parameters"]["POINT"]
    return [str(x).strip() for k in (key, f"{key}2", f"{key}3") if k in p for x in p[k]["value"]]


def test_zoo01_labels_past_255_and_normalised_grf_as_nexus(zoo):
    """The disagreement of sub-zoo01's NormalisedGRF, explained: labels past the 255th, and Nexus' frame means.

    1. The file has 286 points (LABELS holds 255, LABELS2 31). The export read LABELS only, so its 30 added
       labels were written over the 31 of LABELS2, each added label naming the wrong point's data
       (``LNormalisedGRF_slp`` named a Plug-in Gait output, peak 3 %BW against Nexus' 119 %BW).
    2. Nexus writes a frame's NormalisedGRF as the mean of the analog samples over the frame period centred on
       the frame; a point sample at the frame time differs by up to 20.6 %BW at the strike (measured).
    3. Both use the same mass (the C3D's PROCESSING:BODYMASS, 32.1 kg); Plug-in Gait's horizontal axes are its
       own: this walk is along lab +y and PiG's x is -y (backward), its y +x on the right foot, -x on the left.
    """
    ezc3d = pytest.importorskip("ezc3d")
    trial, out = zoo
    src, e = ezc3d.c3d(str(ZOO)), ezc3d.c3d(str(out))
    orig, labels = _labels(src), _labels(e)
    n = len(orig)
    assert n == src["data"]["points"].shape[1] == 286 and len(src["parameters"]["POINT"]["LABELS2"]["value"]) == 31
    assert len(labels) == e["data"]["points"].shape[1] and labels[:n] == orig          # every label on its point
    assert len(_labels(e, "DESCRIPTIONS")) == len(labels)
    pts = e["data"]["points"]
    with _h5py().File(trial) as f:
        pt = f["raw/points/time"][()]
        rot = np.asarray(f.attrs["lab_rotation"], float)
        weight = float(f["subject"].attrs["mass_kg"]) * 9.80665
        grf = {s: (f[f"kinetics/{s}/time"][()], f[f"kinetics/{s}/grf"][()]) for s in ("left", "right")}
    proc = {k.upper(): v for k, v in src["parameters"]["PROCESSING"].items()}
    assert weight / 9.80665 == pytest.approx(float(proc["BODYMASS"]["value"][0]))          # 32.1 kg
    for side, p in (("left", "L"), ("right", "R")):
        mine, pig = pts[:3, labels.index(f"{p}NormalisedGRF_slp")], pts[:3, labels.index(f"{p}NormalisedGRF")]
        # by hand: the 1000 Hz force averaged over the 10 ms centred on each frame, in the C3D frame, % BW
        t, g = grf[side]
        win = np.mean([[np.interp(pt + o, t, g[:, k], left=np.nan, right=np.nan) for k in range(3)]
                       for o in (np.arange(10) - 4.5) * 1e-3], axis=0)
        hand = 100.0 * (win.T @ rot).T / weight
        ok = np.isfinite(hand[2])
        np.testing.assert_allclose(mine[:, ok], hand[:, ok], atol=1e-3)            # float32 storage
        both = ok & (np.abs(pig[2]) > 5)
        assert both.sum() >= 50, both.sum()
        # against Nexus: vertical within 2.9 %BW (measured 2.85 at the left foot's first frame; 0.11 on the right)
        dz = np.abs(mine[2, both] - pig[2, both])
        assert dz.max() < 3.5 and np.sqrt(np.mean(dz ** 2)) < 0.5, (side, dz.max())
        lat = 1.0 if side == "right" else -1.0
        assert np.max(np.abs(mine[1, both] + pig[0, both])) < 0.3                   # PiG x = -lab y
        assert np.max(np.abs(mine[0, both] - lat * pig[1, both])) < 0.3             # PiG y = +-lab x


def _h5py():
    try:
        import hdf5plugin  # noqa: F401 - registers the Blosc filter of slippipe's compressed datasets
    except ImportError:
        pass
    return h5py
