"""Work done once instead of twice in an ingest (issue 28): the belt correction of a trial, the pooled circle fit."""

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


@pytest.mark.parametrize("n_steps", [4, 8])
def test_step_fit_gives_its_circle_to_the_bootstrap(n_steps, monkeypatch):
    """fit_circle_steps fits the pooled steps once (the bootstrap starts at that circle, not at a second fit of
    the same samples), and its intervals are bit for bit those of bootstrap_circle_ci, which makes its own fit:
    exact enumeration (4 steps) and Monte-Carlo draws (8 steps). With another flat-arc limit the bootstrap
    fits again (its own limit is the default)."""
    from test_circlefit import _steps

    from slippipe.methods.circlefit import bootstrap, bootstrap_circle_ci, fit_circle_steps

    steps = _steps(5, n_steps)
    calls = []
    core = bootstrap._fit_core
    monkeypatch.setattr(bootstrap, "_fit_core", lambda p, **kw: calls.append(p.shape[0]) or core(p, **kw))
    fit = fit_circle_steps(steps, n_boot=200, seed=3)
    assert calls == [sum(s.shape[0] for s in steps)]
    ci = bootstrap_circle_ci(steps, n_boot=200, seed=3)
    assert len(calls) == 2 and ci["exact"] == (n_steps == 4)
    assert fit.radius_ci_m.tobytes() == ci["radius_ci_m"].tobytes()
    assert fit.center_ci_m.tobytes() == ci["center_ci_m"].tobytes() and fit.n_boot == ci["n_boot"]
    assert np.all(np.isfinite(fit.radius_ci_m))
    fit_circle_steps(steps, n_boot=200, seed=3, flat_arc_rad=0.05)
    assert len(calls) == 4


def test_ankle_frames_resampled_only_where_the_stances_read_them():
    """The kinetics resample a side's ankle frame onto the analog clock at its clean stances' samples only: there
    the numbers of the whole resampling bit for bit, NaN elsewhere (other sides', unclean stances', between)."""
    from slippipe.frames import Transform
    from slippipe.gait.kinetics.assemble import StanceSpan
    from slippipe.gait.kinetics.plates import _frames_on_analog

    rng = np.random.default_rng(7)
    ftime = np.arange(120) / 100.0
    atime = np.arange(1210) / 1000.0 - 0.003          # starts before and ends after the frames: NaN there
    ang = np.cumsum(rng.normal(0.0, 0.02, 120))
    rot = np.zeros((120, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = (np.cos(ang), -np.sin(ang), np.sin(ang),
                                                                          np.cos(ang), 1.0)
    rot[50] = np.nan                                   # a missing frame
    frames = {s: Transform(f"ankle_{s}", "lab", rot + 0.01 * k, rng.normal(size=(120, 3)))
              for k, s in enumerate(("left", "right"))}

    def span(side, lo, hi, clean=True):
        return StanceSpan(side=side, clean=clean, sl=slice(lo, hi), time=atime, force=None, cop=None, t_strike=0.0,
                          t_off=0.0, ids={})
    stances = [span("left", 0, 300), span("right", 250, 700), span("left", 450, 620), span("left", 800, 1000, False),
               span("", 1000, 1100), span("right", 1100, 1210)]
    whole = _frames_on_analog(frames, ftime, atime)
    part = _frames_on_analog(frames, ftime, atime, stances)
    for side in ("left", "right"):
        need = np.zeros(atime.size, dtype=bool)
        for st in stances:
            if st.clean and st.side == side:
                need[st.sl] = True
        for key in ("rotation", "translation"):
            w, p = getattr(whole[side], key), getattr(part[side], key)
            assert w.shape == p.shape and w[need].tobytes() == p[need].tobytes()
            assert np.all(np.isnan(p[~need]))
        assert part[side].src == whole[side].src
    assert np.isnan(part["left"].rotation[0]).all() and np.isfinite(part["left"].rotation[460]).all()
