"""The slip detector on real walks (silent on normal walking, exact on a simulated slip) and its onsets."""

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


# ----------------------------------------------------------------------------------------------
# Onsets (issue 26): the rest speed, and the onset after a reversal from the less filtered markers
# ----------------------------------------------------------------------------------------------
def _lowpass(x, fc, fs=100.0):
    """Zero-lag low-pass (scipy's filtfilt of a 4th-order Butterworth, its design cutoff raised so that the -3 dB
    point of the two passes is near fc): the test's own filter, not the pipeline's."""
    from scipy.signal import butter, filtfilt

    b, a = butter(4, fc / (fs / 2) / 0.802, "low")
    return filtfilt(b, a, x, axis=0)


def _reversal_trial(seed, back_on, fwd_on, fs=100.0):
    """A heel-down foot (heel and toe 6 cm up, 20 cm apart) at rest, sliding 29 mm backwards from `back_on` over
    0.13 s (speed 0.45 m/s peak, starting at zero acceleration: the simulator's skating slides), at rest again, then
    18 mm forwards from `fwd_on` over 85 ms (half-sine speed, 0.33 m/s peak). Markers with 0.5 mm white noise, filtered
    at 8 Hz (what the kinematics' residual analysis chose on the simulated skating trials) and at 20 Hz (onset markers).
    """
    t = np.arange(0.0, 2.0, 1.0 / fs)

    def bump(t0, dur, dist, slow):
        tau = np.clip((t - t0) / dur, 0.0, 1.0)
        return dist * (tau - np.sin(2 * np.pi * tau) / (2 * np.pi)) if slow else dist * (1 - np.cos(np.pi * tau)) / 2

    x = 0.3 + bump(back_on, 0.13, -0.029, True) + bump(fwd_on, 0.085, 0.018, False)
    rng = np.random.default_rng(seed)
    heel = np.stack([x, np.full_like(t, 0.06)], axis=1) + rng.normal(0.0, 0.0005, (t.size, 2))
    toe = np.stack([x + 0.2, np.full_like(t, 0.06)], axis=1) + rng.normal(0.0, 0.0005, (t.size, 2))

    def phi(h, tt):
        return np.arctan2(tt[:, 1] - h[:, 1], tt[:, 0] - h[:, 0])

    fh, ft = _lowpass(heel, 8.0), _lowpass(toe, 8.0)
    oh, ot = _lowpass(heel, 20.0), _lowpass(toe, 20.0)
    x_s = np.where((t > 0.3) & (t < 1.7), fh[:, 0], np.nan)
    return t, x_s, fh, ft, phi(fh, ft), (oh, ot, phi(oh, ot))


@pytest.mark.parametrize("seed", range(6))
def test_onset_after_a_reversal_within_one_frame(seed):
    from slippipe.gait.slips import detect_slides

    back_on = 0.8 + 0.0069 * seed          # onsets between frames, at several phases
    fwd_on = back_on + 0.16 + 0.001 * seed  # after a 30 ms stop
    t, x_s, heel, toe, phi, onset = _reversal_trial(seed, back_on, fwd_on)
    dt = 0.01
    plain = detect_slides(t, x_s, heel, toe, phi, [0.3], [1.7])
    fixed = detect_slides(t, x_s, heel, toe, phi, [0.3], [1.7], onset_markers=onset)
    assert [s.direction for s in plain] == [s.direction for s in fixed] == ["backward", "forward"]
    # the slow start from rest: the last frame at rest is found on the filtered speed alone
    for s in (plain[0], fixed[0]):
        assert abs(s.onset_s - back_on) <= dt + 1e-9
        assert abs(s.distance_m + 0.029) <= 0.003
    # the 8 Hz filter fills the 30 ms stop: the filtered speed's zero crossing, 16-24 ms before the forward onset
    # (measured), is where the plain detector starts the forward slide
    assert plain[1].onset_s - fwd_on < -dt
    # the 20 Hz onset markers see the stop: the last frame within 1 mm of the turning point (measured -8 to +10 ms)
    assert abs(fixed[1].onset_s - fwd_on) <= dt + 1e-9
    assert abs(fixed[1].distance_m - 0.018) <= 0.003  # measured 17.1-18.8 mm


def test_onset_backs_up_only_while_the_speed_is_above_rest():
    """A start whose speed falls slowly towards the past (0.039, 0.0195, 0.0075, 0.0025 m/s before the first moving
    frame, central differences): the onset is the last frame at or below the rest speed (0.02 m/s), not 3 frames
    back along the fall (the rule before issue 26's fix, 20-24 ms early on the simulated skating)."""
    from slippipe.gait.slips import detect_slides

    fs = 100.0
    t = np.arange(0.0, 1.0, 1.0 / fs)
    v = np.zeros(t.size)
    k = 50
    v[k - 4:k + 1] = [0.002, 0.006, 0.016, 0.04, 0.06]
    v[k + 1:k + 15] = 0.3
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / fs)))
    heel = np.stack([x, np.full_like(t, 0.06)], axis=1)
    toe = heel + [0.2, 0.0]
    phi = np.zeros(t.size)
    x_s = np.where((t > 0.1) & (t < 0.9), x, np.nan)
    kw = {"signal": "x_s", "onset_backup_frames": 3}
    new = detect_slides(t, x_s, heel, toe, phi, [0.1], [0.9], **kw)
    old = detect_slides(t, x_s, heel, toe, phi, [0.1], [0.9], rest_velocity_m_s=float("-inf"), **kw)
    gv = np.gradient(x, t)
    assert len(new) == len(old) == 1
    i_new, i_old = new[0].i_onset, old[0].i_onset
    assert gv[i_new] <= 0.02 < gv[i_new + 1]
    assert i_old == i_new - 2  # without the rest speed: back to the third frame before the first moving one
