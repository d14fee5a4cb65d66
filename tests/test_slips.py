"""The slip detector on real walks: silent on normal walking, exact on a simulated slip."""

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import SHARED_PUBLIC, read_public_trial

from slippipe.errors import MarkerSetError, SlippipeError, SlippipeWarning
from slippipe.gait.events import compute_events
from slippipe.gait.sagittal import compute_sagittal
from slippipe.trial import Channel, Stream, Trial
from tests.test_treadmill import emulate_treadmill

SLIP_TRIALS = ["btkdata/FunctionalWalk.c3d", "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d", "ktk/walk.c3d.zip",
               "biomechzoo/HC002D06.c3d"]


def _walks():
    if not SHARED_PUBLIC.exists():
        return []
    return sorted(str(p.relative_to(SHARED_PUBLIC)) for p in SHARED_PUBLIC.rglob("*") if p.suffix.lower() in (".c3d", ".zip"))


def simulate_slip(trial, sag, *, side, t0, distance_m=0.10, duration_s=0.20):
    """The foot's markers (heel, toe, malleoli of `side`) and the COP of every plate slide forwards by
    `distance_m` over `duration_s` from `t0` on (raised-cosine profile, peak 0.79 m/s), and stay displaced.

    The slide is along the walker's heading at t0 (the body plane's x axis)."""
    xyz = trial.points.channels["xyz"].data.copy()
    used = [i for key, idx in sag.resolved.indices.items() if key.startswith(f"{side}.")
            and key.split(".")[1] in ("heel", "toe", "ankle_lateral", "ankle_medial") for i in idx]
    k0 = int(np.searchsorted(sag.time, t0))
    u = sag.rotation[k0, 0, :]  # heading unit vector, lab frame

    def shift(t):
        tau = np.clip((np.asarray(t) - t0) / duration_s, 0.0, 1.0)
        return distance_m * 0.5 * (1 - np.cos(np.pi * tau))

    xyz[:, sorted(set(used)), :] += (shift(trial.points.time)[:, None] * u)[:, None, :]
    pts = trial.points
    ch = pts.channels["xyz"]
    channels = dict(pts.channels)
    channels["xyz"] = Channel(xyz, ch.unit, ch.frame, ch.components, ch.attrs)
    plates = tuple(dataclasses.replace(p, cop=p.cop + shift(trial.analog.time)[:, None] * u)
                   for p in trial.forceplates)
    return Trial(trial.trial_id + "_slip", Stream(pts.time, channels, pts.rate_hz, pts.attrs), trial.analog, plates,
                 trial.events, trial.subject, trial.lab_rotation, trial.provenance)


@pytest.mark.parametrize("rel", SLIP_TRIALS)
@pytest.mark.parametrize("belt", [False, True])
def test_simulated_slip_found_at_heel_strike(rel, belt, tmp_path):
    trial = read_public_trial(rel, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        sag = compute_sagittal(trial)
        ev = compute_events(trial, sagittal=sag)
    assert ev.slips == ()
    # the slip starts at a heel strike of the original walk (a plate's where there is one: the true landing)
    strikes = [e for e in ev.events if e.kind == "foot_strike" and e.time > sag.time[0] + 0.3
               and e.time < sag.time[-1] - 0.6]
    hs = ([e for e in strikes if e.source == "force"] or strikes)[0]
    if belt:  # the same slip on the emulated treadmill: it is a slip relative to the belt
        trial, _ = emulate_treadmill(trial, 1.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SlippipeWarning)
            sag = compute_sagittal(trial)
            assert compute_events(trial, sagittal=sag).slips == ()
    slipped = simulate_slip(trial, sag, side=hs.side, t0=hs.time)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        sag2 = compute_sagittal(slipped)
        ev2 = compute_events(slipped, sagittal=sag2)
    assert len(ev2.slips) == 1, ev2.slips
    sl = ev2.slips[0]
    dt = 1.0 / trial.points.rate_hz
    print(f"\n{rel}{' (belt)' if belt else ''}: {hs.side} strike {hs.time:.3f} s ({hs.source}); slip onset "
          f"{sl.t_start:.3f} s ({(sl.t_start - hs.time) / dt:+.1f} frames), heel distance {sl.distance_heel_m:.4f} m, "
          f"peak {sl.peak_velocity_m_s:.2f} m/s")
    print(f"slip distance x_s {sl.distance_xs_m:.4f} m")
    assert sl.side == hs.side
    assert abs(sl.t_start - hs.time) <= 2 * dt + 1e-9
    # The distance of the contact point: the model's slip coordinate x_s (docs/model.md §5), which a foot rolling
    # without slipping keeps constant. The heel marker alone moves 0-2 cm more: after the plate's strike it still
    # rolls and settles forwards (measured 9.6-12.0 cm here), which is not slip.
    assert abs(sl.distance_xs_m - 0.10) <= 0.01
    assert 0.09 <= sl.distance_heel_m <= 0.125
    assert 0.6 < sl.peak_velocity_m_s < 1.0  # the slide's peak: pi/2 x 0.1 m / 0.2 s = 0.79 m/s
    assert bool(ev2.steps.to_pandas()["slip"].sum() == 1)


def test_no_slip_in_the_normal_walks_sampled(tmp_path):
    """A fast subset of the slow test below."""
    for rel in ("btkdata/PiG_Motion3_FF.c3d", "gaitkit/fukuchi_WBDS19walkT01.c3d", "biomechzoo/HC002D25.c3d"):
        trial = read_public_trial(rel, tmp_path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SlippipeWarning)
            sag = compute_sagittal(trial)
            ev = compute_events(trial, sagittal=sag)
        assert ev.slips == (), (rel, ev.slips)
        # the two-way detector (issue 26): no model slip among its rows, and on the straight walks no slide of 3 cm or
        # more and fewer microslips than strikes (measured 2026-12-24: PiG_Motion3_FF 5 backward push-off microslips of
        # 1.0-1.4 cm in 5 strikes, fukuchi none in 31; the turn HC002D25 has two 3-4 cm backward "slides" at strikes
        # of the turning foot, a transverse pivot seen in the sagittal plane, and is not held to this)
        assert not any(mp for sd, mp, m in ev.slides), rel
        if "HC002D25" not in rel:
            classes = [sd.slip_class for sd, mp, m in ev.slides if sd is not None]
            n_strikes = sum(e.kind == "foot_strike" for e in ev.events)
            assert not {"slide", "slip"} & set(classes), (rel, [(sd.onset_s, sd.distance_m) for sd, _, _ in ev.slides])
            assert classes.count("microslip") <= n_strikes, (rel, classes.count("microslip"), n_strikes)


@pytest.mark.slow
@pytest.mark.parametrize("rel", _walks())
def test_no_slip_in_any_public_walk(rel, tmp_path):
    """Every public trial slippipe can compute kinematics for (the normal walks, the treadmill trials, the turn,
    the gait termination and the static trials) has no slip."""
    try:
        trial = read_public_trial(rel, tmp_path)
    except SlippipeError:
        pytest.skip("unreadable file (reader errors are tested in test_c3d_public.py)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SlippipeWarning)
            sag = compute_sagittal(trial)
    except MarkerSetError:
        pytest.skip("no marker set fits")
    ev = compute_events(trial, sagittal=sag)
    assert ev.slips == (), ev.slips
