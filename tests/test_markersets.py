"""Built-in marker sets, automatic choice and label matching (slippipe.gait.markersets, slippipe.io.markersets)."""

import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.errors import InputFileError, MarkerSetError, SlippipeWarning
from slippipe.gait.markersets import (
    BUILTIN_MARKERSETS,
    KEYS_KINEMATICS,
    choose_markerset,
    find_label,
    load_markerset,
    resolve_markers,
)
from slippipe.gait.sagittal import KinematicsParams, compute_sagittal
from slippipe.io.markersets import read_builtin_markerset, read_markerset
from slippipe.methods.filtering import FilterParams
from tests.test_kinematics import build_markers, make_trial, random_betas

NOFILTER = FilterParams(cutoff_hz=None)


def test_every_builtin_set_loads_and_defines_the_required_keys():
    for name in BUILTIN_MARKERSETS:
        ms = read_builtin_markerset(name)
        assert ms.name == name and ms.source == f"builtin:{name}"
        for key in KEYS_KINEMATICS:
            if key.endswith("_medial") or key == "trunk.top":
                assert key in ms.optional or key in ms.entries
            else:
                assert ms.entries.get(key), (name, key)
    assert load_markerset("pig").name == "plug-in-gait" and load_markerset("cast").name == "ior"
    with pytest.raises(InputFileError, match="Did you mean 'cluster'"):
        load_markerset("clustr")


def test_label_matching_ignores_separators_and_case():
    labels = ["Subj:L_ASIS", "l asis extra", "R-ASIS", "LKNE"]
    assert find_label(labels, "L.ASIS") == 0
    assert find_label(labels, "R.ASIS") == 2
    assert find_label(labels, "lkne") == 3
    assert find_label(labels, "L.Knee") is None


# Label renamings of the synthetic Plug-in Gait walk (tests.test_kinematics.build_markers) into each set's names.
RENAME = {
    "ior": {"LASI": "L.ASIS", "RASI": "R.ASIS", "LPSI": "L.PSIS", "RPSI": "R.PSIS", "LKNE": "L.Knee",
            "LKNM": "L.Knee.Medial", "LANK": "L.Ankle", "LMED": "L.Ankle.Medial", "LHEE": "L.Heel", "LTOE": "L.MT2",
            "RKNE": "R.Knee", "RKNM": "R.Knee.Medial", "RANK": "R.Ankle", "RMED": "R.Ankle.Medial",
            "RHEE": "R.Heel", "RTOE": "R.MT2"},
    "cluster": {"LKNE": "LLFC", "LKNM": "LMFC", "LANK": "LLMAL", "LMED": "LMMAL", "LHEE": "LCAL", "LTOE": "LMT2",
                "RKNE": "RLFC", "RKNM": "RMFC", "RANK": "RLMAL", "RMED": "RMMAL", "RHEE": "RCAL", "RTOE": "RMT2"},
    "helen-hayes": {"LPSI": None, "RPSI": None, "LKNE": "L.Knee", "LKNM": None, "LANK": "L.Ankle", "LMED": None,
                    "LHEE": "L.Heel", "LTOE": "L.Toe", "RKNE": "R.Knee", "RKNM": None, "RANK": "R.Ankle", "RMED": None,
                    "RHEE": "R.Heel", "RTOE": "R.Toe"},
}


@pytest.mark.parametrize("name", ["ior", "cluster", "helen-hayes"])
def test_renamed_synthetic_walk_chooses_the_set_and_gives_the_same_angles(name):
    beta = random_betas(40, seed=11)
    medial = name != "helen-hayes"
    markers = build_markers(beta, medial=medial, psis=name != "helen-hayes")
    ref = compute_sagittal(make_trial(markers), params=KinematicsParams(filter=NOFILTER))
    renamed = {}
    for k, v in markers.items():
        new = RENAME[name].get(k, k)
        if new is not None:
            renamed[new] = v
    if name == "helen-hayes":
        renamed["V.Sacral"] = renamed.pop("SACR")
    sag = compute_sagittal(make_trial(renamed), params=KinematicsParams(filter=NOFILTER))
    assert sag.resolved.markerset.name == name, sag.info["markerset_choice"]
    assert sag.info["markerset_choice"]["reason"].startswith(f"auto: {name}")
    for k in ref.angles:
        np.testing.assert_allclose(sag.angles[k], ref.angles[k], atol=1e-12, err_msg=k)
        np.testing.assert_allclose(sag.angles[k], beta[k], atol=1e-9, err_msg=k)


def test_no_set_fits_names_the_closest_and_its_missing_markers():
    markers = build_markers(random_betas(10, seed=3))
    cut = {k.replace("LHEE", "L_HEEL_X"): v for k, v in markers.items() if k not in ("RHEE",)}
    with pytest.raises(MarkerSetError, match=r"no built-in marker set fits .*the closest, marker set "
                                             r"'plug-in-gait' .*missing markers: left\.heel needs LHEE; "
                                             r"right\.heel needs RHEE"):
        compute_sagittal(make_trial(cut, trial_id="t7"))


def test_choice_prefers_the_set_finding_more_optional_markers():
    labels = ["LASI", "RASI", "SACR", "LLFC", "LMFC", "LLMAL", "LMMAL", "LCAL", "LMT2",
              "RLFC", "RMFC", "RLMAL", "RMMAL", "RCAL", "RMT2", "LKNE", "RKNE", "LANK", "RANK", "LHEE", "RHEE",
              "LTOE", "RTOE"]
    ms, choice = choose_markerset(labels)
    # Plug-in Gait fits too, but without medial markers; the cluster set finds all four
    assert ms.name == "cluster" and "plug-in-gait" in choice.reason
    assert choice.candidates["plug-in-gait"]["missing"] == [] and choice.candidates["cluster"]["optional_found"] == 4
    # an explicitly given set is used as given
    res = resolve_markers(labels, "plug-in-gait")
    assert res.markerset.name == "plug-in-gait" and res.choice is None


def test_read_markerset_file_errors(tmp_path):
    with pytest.raises(InputFileError, match="suffix"):
        p = tmp_path / "set.yaml"
        p.write_text("x")
        read_markerset(p)
    bad = tmp_path / "bad.json"
    bad.write_text('{"pelvis": {"asis_left": 3}}')
    with pytest.raises(InputFileError, match=r"bad\.json: pelvis\.asis_left: expected a label"):
        read_markerset(bad)
    with pytest.raises(InputFileError, match="no such file"):
        read_markerset(tmp_path / "missing.toml")


@pytest.mark.parametrize("rel, expected", [
    ("gaitkit/fukuchi_WBDS19walkT01.c3d", "ior"),           # L.ASIS, L.Knee, L.Ankle, L.Heel, L.MT1/MT5
    ("gaitkit/vanderzee_p10_trial3.c3d", "cluster"),        # LCAL, L5TH, LLML/LMML, LLEP/LMEP, clusters
    ("ezc3d/Qualisys.c3d", "ior"),                          # CAST: L_IAS, L_FLE, L_FAL, L_FCC, L_FM1/FM5
    ("c3dorg/Walk1.c3d", "helen-hayes"),                    # Motion Analysis: VSAC, R.TO
    ("c3dorg/codamotion_gaitwands_20150204.c3d", "helen-hayes"),  # L.ASIS, L.Knee, L.Heel, L.Toe
    ("btkdata/PiG_Motion-FlatFoot-Full.c3d", "plug-in-gait"),
])
def test_public_trials_choose_their_set(rel, expected, tmp_path):
    trial = read_public_trial(rel, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        sag = compute_sagittal(trial)
    assert sag.resolved.markerset.name == expected, sag.info["markerset_choice"]
    # plausible walking kinematics: the knee flexes 40-75 deg in swing, the heading is steady
    for side in ("left", "right"):
        knee = np.degrees(sag.flexion[f"{side}_knee"])
        assert 40.0 < np.nanpercentile(knee, 99) < 80.0 and np.nanpercentile(knee, 1) > -15.0
    assert not sag.flags["out_of_plane"].any()


def test_label_index_gives_the_answers_of_testing_every_label():
    """find_label through the index built once equals the four tests applied label by label."""
    from slippipe.gait.markersets import _normalise, _strip

    def naive(labels, name, xyz=None):
        norm = _normalise(name)
        for test in (lambda lab: lab == name, lambda lab: _strip(lab) == name,
                     lambda lab: _strip(lab).lower() == name.lower(), lambda lab: _normalise(_strip(lab)) == norm):
            hits = [i for i, lab in enumerate(labels) if test(lab)]
            if hits:
                if len(hits) > 1 and xyz is not None:
                    counts = [int(np.sum(np.all(np.isfinite(xyz[:, i, :]), axis=1))) for i in hits]
                    return hits[int(np.argmax(counts))]
                return hits[0]
        return None

    rng = np.random.default_rng(2)
    pool = ["LASI", "lasi", "Sub:LASI", "A22:L_ASI", "L.ASI", "RASI", "RKNE", "rkne", "X:RKNE", "LHEE", "l hee", "*5"]
    for _ in range(200):
        labels = list(rng.choice(pool, size=rng.integers(1, 9)))
        xyz = rng.normal(size=(6, len(labels), 3))
        xyz[rng.random(xyz.shape) < 0.4] = np.nan
        for name in ("LASI", "RKNE", "LHEE", "L_ASI", "rkne", "NONE"):
            assert find_label(labels, name, xyz=xyz) == naive(labels, name, xyz)
            assert find_label(labels, name) == naive(labels, name)
