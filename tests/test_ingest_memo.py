"""Work shared between the ingest stages of one trial: the belt correction computed once (issue 28)."""

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.gait import contacts
from slippipe.gait.contacts import belt_corrected_trial, belt_correction_memo

FUKUCHI = "gaitkit/fukuchi_WBDS19walkT01.c3d"


def _same_plates(a, b) -> bool:
    """Every array of every plate of two trials, bit for bit."""
    fields = ("force", "moment", "cop", "free_moment")
    return len(a.forceplates) == len(b.forceplates) and all(
        np.asarray(getattr(p, f)).tobytes() == np.asarray(getattr(q, f)).tobytes()
        for p, q in zip(a.forceplates, b.forceplates) for f in fields)


def _same_corrections(a: dict, b: dict) -> bool:
    """Two dicts of BeltCorrection with the same fields, arrays bit for bit."""
    return a.keys() == b.keys() and all(
        np.asarray(getattr(a[k], f.name)).tobytes() == np.asarray(getattr(b[k], f.name)).tobytes()
        for k in a for f in dataclasses.fields(a[k]))


def _feet_swapped(name: str):
    """Built-in marker set `name` with the left and right heel and toe markers swapped."""
    from slippipe.gait.markersets import load_markerset

    ms = load_markerset(name)
    e = dict(ms.entries)
    for m in ("heel", "toe"):
        e[f"left.{m}"], e[f"right.{m}"] = ms.entries[f"right.{m}"], ms.entries[f"left.{m}"]
    return dataclasses.replace(ms, entries=e)


def _with_heels_moved(trial, dz: float):
    """The trial with every marker moved `dz` m along lab z (the belt fit's foot positions change)."""
    xyz = trial.points.channels["xyz"].data.copy()
    xyz[..., 2] += dz
    ch = dataclasses.replace(trial.points.channels["xyz"], data=xyz)
    return dataclasses.replace(trial, points=dataclasses.replace(trial.points, channels={**trial.points.channels,
                                                                                          "xyz": ch}))


def test_belt_memo_computes_once_and_gives_the_computed_correction(tmp_path, monkeypatch):
    """Inside the memo a repeated call (also with a marker set that resolves to the same heels and toes) reuses
    the first result; another threshold, other foot positions or another trial object are computed; the result
    is bit for bit the one computed outside the memo, where nothing is reused."""
    trial = read_public_trial(FUKUCHI, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain, plain_corr = belt_corrected_trial(trial)
        plain25, _ = belt_corrected_trial(trial, threshold_n=25.0)
        calls = []
        compute = contacts._belt_corrected
        monkeypatch.setattr(contacts, "_belt_corrected", lambda *a: calls.append(a[2]) or compute(*a))
        moved = _with_heels_moved(trial, 0.01)
        with belt_correction_memo():
            first, corr = belt_corrected_trial(trial)
            again, corr_again = belt_corrected_trial(trial, markers="ior")   # fukuchi's marker set
            other, _ = belt_corrected_trial(trial, threshold_n=25.0)
            shifted, _ = belt_corrected_trial(moved)
            copy, _ = belt_corrected_trial(dataclasses.replace(trial))
            belt_corrected_trial(trial, markers=_feet_swapped("ior"))       # the same trial, other feet
        assert calls == [20.0, 25.0, 20.0, 20.0, 20.0]
        assert again is first and _same_corrections(corr_again, corr) and corr_again is not corr
        assert _same_plates(first, plain) and _same_corrections(corr, plain_corr)
        assert _same_plates(other, plain25) and not _same_plates(other, plain)
        assert not _same_plates(shifted, plain) and _same_plates(copy, plain)
        belt_corrected_trial(trial)                                        # outside the memo: computed
        assert len(calls) == 6


@pytest.mark.slow
def test_ingest_corrects_a_treadmill_trials_belts_once(tmp_path, monkeypatch):
    """The events stage and the kinetics stage's two frames share one belt correction per ingested trial."""
    from conftest import SHARED_PUBLIC

    from slippipe.runner import IngestOptions, ingest_file

    src = SHARED_PUBLIC / FUKUCHI
    if not src.exists():
        pytest.skip(f"{FUKUCHI} absent")
    calls = []
    compute = contacts._belt_corrected
    monkeypatch.setattr(contacts, "_belt_corrected", lambda *a: calls.append(a[0].trial_id) or compute(*a))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = ingest_file(src, tmp_path / "t_trial.h5", trial_id="t", options=IngestOptions())
    assert res.status == "ok", res.error
    assert {"events", "kinetics"} <= set(res.stages)
    assert len(calls) == 1, calls
