"""Instrumented-treadmill kinetics: belt correction (slippipe.gait.belts), steps with kinetics (issue 26 item 5)."""

import warnings

import numpy as np
import pytest
from conftest import SHARED_PUBLIC, ingest_one, read_public_trial

from slippipe.gait.belts import estimate_cop_offset

TREADMILL_WALKS = ["gaitkit/fukuchi_WBDS19walkT01.c3d", "gaitkit/vanderzee_p10_trial3.c3d"]


def _synthetic_belt(offset, depth, n_stances=20, seed=0):
    """Stances of a foot carried back by a belt: the true COP runs heel -> toe + 3 cm along a 0.2 m heel-toe
    segment, the GRF's fore-aft ratio goes -0.2 (braking) -> +0.2 (propulsion), lateral 0.05; the measured COP
    misses the offset and the sensor depth (COP_meas = COP_true - offset - depth F_h / F_v) plus 5 mm noise."""
    rng = np.random.default_rng(seed)
    cols = [[], [], [], [], [], []]
    for j in range(n_stances):
        s = np.linspace(0.0, 1.0, 80)
        heel = np.column_stack([0.3 - 0.6 * s + rng.normal(0, 0.02), np.full(s.size, 0.1 * (j % 2))])
        toe = heel + [0.2, 0.03]
        cop_true = heel + (toe - heel) * (-0.1 + 1.25 * s)[:, None]
        fy = 700.0 * (np.sin(np.pi * s) + 0.3)
        force = np.column_stack([fy * (-0.2 + 0.4 * s), fy, fy * 0.05 * np.cos(np.pi * s)])
        meas = cop_true - offset - depth * force[:, [0, 2]] / force[:, 1:2] + rng.normal(0, 0.005, cop_true.shape)
        for c, v in zip(cols, (meas, force, heel, toe, np.full(s.size, j), cop_true)):
            c.append(v)
    return [np.concatenate(c) for c in cols]


@pytest.mark.parametrize("offset,depth", [((0.09, -0.01), 0.06), ((-0.05, 0.02), 0.0), ((0.0, 0.0), 0.15)])
def test_cop_offset_recovered_and_the_depth_error_bounded(offset, depth):
    """A planted horizontal offset is found within 1 cm, and the corrected COP lies within 1 cm + 0.2 z0 of the true
    COP (less the planted 5 mm noise) in 99 % of the frames. The COP runs 10 % behind the heel marker and 25 % past
    the toe marker, as a real COP does. The sensor depth z0 is not applied (the feet do not identify it, see
    slippipe.gait.belts): the error it leaves is z0 |F_x / F_y| <= 0.2 z0 (measured 99th percentiles 1.7, 0.5 and
    3.6 cm; the depth fit reports 0.00 for a planted 0.06 and 0.15 m). A planted bug (the offset's sign
    flipped) fails it."""
    cop, force, heel, toe, stance, _ = _synthetic_belt(np.array(offset), depth)
    est = estimate_cop_offset(cop, force, heel, toe, stance)
    assert est["applied"] and est["depth_m"] == 0.0, est["reason"]
    assert np.all(np.abs(est["offset_m"] - offset) < 0.01), est["reason"]
    assert 0.0 <= est["depth_fitted_m"] <= 0.2
    fixed = cop + est["offset_m"]
    ideal = cop + np.array(offset) + depth * force[:, [0, 2]] / force[:, 1:2]   # the truth with the 5 mm noise
    err = np.hypot(*(fixed - ideal).T)
    print(f"offset {est['offset_m']}, depth fitted {est['depth_fitted_m']:.3f}, err99 {np.percentile(err, 99):.4f}")
    assert np.percentile(err, 99) < 0.01 + 0.2 * depth, (np.percentile(err, 99), est["reason"])


def test_cop_offset_refused_on_weak_evidence():
    """Too few stances: nothing applied; odd and even stances that disagree (+8 and -8 cm): not applied."""
    few = estimate_cop_offset(*_synthetic_belt(np.array([0.05, 0.0]), 0.0, n_stances=5)[:5])
    assert not few["applied"] and "fewer than" in few["reason"]
    a = _synthetic_belt(np.array([0.08, 0.0]), 0.0, n_stances=10, seed=1)
    b = _synthetic_belt(np.array([-0.08, 0.0]), 0.0, n_stances=10, seed=2)
    mixed = [np.concatenate([x, y]) for x, y in zip(a[:4], b[:4])] + [np.concatenate([2 * a[4], 2 * b[4] + 1])]
    bad = estimate_cop_offset(*mixed)
    assert not bad["applied"] and "not applied" in bad["reason"], bad["reason"]


@pytest.fixture(scope="module")
def ingested(tmp_path_factory):
    out = {}
    for rel in TREADMILL_WALKS:
        if not (SHARED_PUBLIC / rel).exists():
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out[rel] = ingest_one(SHARED_PUBLIC / rel, tmp_path_factory.mktemp("tm"))
    return out


@pytest.mark.parametrize("rel", TREADMILL_WALKS)
def test_treadmill_steps_have_kinetics(rel, ingested):
    """At least 80 % of the kinematic steps of each side have a clean belt stance with kinetics, and its vertical
    GRF peak is a walking foot's (0.9-1.5 BW). Measured 2026-12-25: fukuchi 15/15, 15/16; vanderzee 57/58, 55/58;
    peaks 0.95-1.44 BW."""
    import h5py
    import hdf5plugin  # noqa: F401  (the trial files' Blosc filter)


    if rel not in ingested:
        pytest.skip(f"{rel} absent")
    with h5py.File(ingested[rel], "r") as h:
        def col(g, k):
            v = h[g][k][()]
            return np.array([x.decode() if isinstance(x, bytes) else x for x in v])
        side, strike = col("steps", "side"), h["steps/strike_time"][()]
        ks, kt, kn, kc = col("kinetics/steps", "side"), h["kinetics/steps/t_strike"][()], \
            h["kinetics/steps/n_samples"][()], h["kinetics/steps/clean"][()]
        bw = float(h["kinetics"].attrs["body_weight_n"])
        assert all(bool(h["kinetics"].attrs[f"belt_{p}_applied"]) for p in ("fp1", "fp2"))
        for s in ("left", "right"):
            m = side == s
            have = [np.any(kc & (ks == s) & (np.abs(kt - t) < 0.1) & (kn > 0)) for t in strike[m]]
            assert m.sum() >= 15 and np.mean(have) >= 0.8, (s, int(np.sum(have)), int(m.sum()))
            grf, con = h[f"kinetics/{s}/grf"][()], h[f"kinetics/{s}/contact"][()]
            peaks = np.array([np.nanmax(grf[con == c, 1]) for c in np.unique(con[con >= 0])]) / bw
            assert np.all((peaks > 0.9) & (peaks < 1.5)), peaks


@pytest.mark.parametrize("rel", TREADMILL_WALKS)
def test_belt_cop_lies_under_the_foot(rel, tmp_path):
    """On the accepted belt stances the corrected COP (frames at >= 20 % of the stance peak) stays under the foot:
    median distance from the heel-toe segment <= 3 cm per stance, and 90 % of the stances within 6 cm at worst.
    Before the correction: per-stance worst 15-22 cm (median), 33 cm at most; measured after: 2.4-2.9 cm (median),
    8.9 cm at most (vanderzee's toe marker is the lateral 5th metatarsal head)."""
    from slippipe.gait.contacts import (
        _foot_points,
        _segment_distance,
        assign_plate_contacts,
        belt_corrected_trial,
    )

    trial = read_public_trial(rel, tmp_path)
    fixed, corr = belt_corrected_trial(trial)
    assert set(corr) == {"fp1", "fp2"} and all(c.applied for c in corr.values())
    feet = _foot_points(fixed, None)
    at, pt = fixed.analog.time, fixed.points.time
    worst, med = [], []
    for c in assign_plate_contacts(trial):
        if not c.clean:
            continue
        p = fixed.forceplates[c.plate_index]
        k = np.flatnonzero((pt >= c.t_on) & (pt < c.t_off))
        ia = np.clip(np.searchsorted(at, pt[k]), c.i_on, c.i_off - 1)
        r = p.force[ia, 1] >= 0.2 * np.nanmax(p.force[c.i_on:c.i_off, 1])
        d = _segment_distance(p.cop[ia][r][:, [0, 2]], feet[c.side]["heel"][k[r]][:, [0, 2]],
                              feet[c.side]["toe"][k[r]][:, [0, 2]])
        worst.append(np.nanmax(d))
        med.append(np.nanmedian(d))
    assert len(med) >= 30
    assert np.max(med) <= 0.03 and np.percentile(worst, 90) <= 0.06 and np.max(worst) <= 0.10, (
        np.max(med), np.percentile(worst, 90), np.max(worst))
