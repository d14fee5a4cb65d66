"""Clock synchronization of shoe logs, on synthetic logs built from real public walking trials.

What is identifiable, and which test checks it:

* offset, on every short public trial (2-5 s, 1-2 clean plate contacts): ``test_xcorr_recovers_offset``;
* drift: not on a short trial (200 ppm x 3 s = 0.6 ms, far below a motion frame): those tests check that
  the drift is *not* claimed; it is checked on 60 s treadmill-like logs built from the real stances
  (``test_drift_on_long_log``), where 50-200 ppm move the clock by 3-12 ms;
* COP from the shoe against the plate during single support: ``test_cop_from_shoe_matches_plate``;
* refusal of periodic-gait ambiguity: ``test_periodic_gait_is_refused``;
* property (hypothesis): any offset inside the search window is recovered.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import public_file
from generators.shoelog import add_trigger_channel, repeat_gait, synthesize_forcelog
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import signal

from slippipe.errors import SyncError
from slippipe.frames import Transform
from slippipe.gait.events import assign_plate_contacts
from slippipe.io.forcelog import read_forcelog, write_forcelog
from slippipe.shoe.sync import (
    SyncResult,
    compute_shoe_cop,
    estimate_sync,
    find_trigger_edges,
    forces_group,
    raw_forcelog_group,
    resample_to_mocap,
)
from slippipe.trial import Trial

# gait-pig has no heel markers (PiG-LB 12/16): its foot frames use ankle -> toe
NOHEEL = {"name": "pig-noheel",
          "pelvis": {"asis_left": "LASI", "asis_right": "RASI", "posterior": [["LPSI", "RPSI"], ["SACR"]]},
          "left": {"knee_lateral": "LKNE", "ankle_lateral": "LANK", "heel": "LANK", "toe": "LTOE"},
          "right": {"knee_lateral": "RKNE", "ankle_lateral": "RANK", "heel": "RANK", "toe": "RTOE"},
          "optional": ["trunk.top", "left.knee_medial", "left.ankle_medial", "right.knee_medial",
                       "right.ankle_medial"]}

# trial, marker set, (log rate Hz, offset s, drift ppm) of its synthetic log
TRIALS = {
    "btkdata/PiG_Motion-FlatFoot-Full.c3d": (None, (1000.0, 1.73, 50.0)),
    "c3dorg/gait-pig.c3d": (NOHEEL, (500.0, -1.9, 200.0)),
    "biomechzoo/HC002D06.c3d": (None, (1000.0, 0.45, 120.0)),
    "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d": (None, (500.0, -0.6, 80.0)),
    "ktk/walk.c3d.zip": (None, (1000.0, 1.99, 180.0)),
}


@functools.lru_cache(maxsize=None)
def _load(rel: str):
    from slippipe.io.c3d import read_trial

    trial = read_trial(public_file(rel))
    markers = TRIALS[rel][0]
    return trial, assign_plate_contacts(trial, markers=markers), markers


def _labels(markers):
    """The generator's own label map for a marker set of these tests (its ankle stands in for a missing heel)."""
    if markers is NOHEEL:
        return {"left": {"heel": "LANK"}, "right": {"heel": "RANK"}}
    return None


def _roundtrip(tmp_path: Path, syn, name: str = "t_forcelog.csv"):
    return read_forcelog(write_forcelog(tmp_path / name, **syn.write_kwargs()))


def _mapping_error(res: SyncResult, syn, t_mocap: np.ndarray) -> np.ndarray:
    """Error (s) of the estimated mapping at the trial's frame times."""
    t_log = (t_mocap - syn.offset_s) / (1 + syn.drift_ppm * 1e-6)
    return res.to_mocap(t_log) - t_mocap


@pytest.mark.parametrize("rel", list(TRIALS))
def test_xcorr_recovers_offset(tmp_path, rel):
    trial, contacts, markers = _load(rel)
    rate, off, drift = TRIALS[rel][1]
    syn = synthesize_forcelog(trial, labels=_labels(markers), rate_hz=rate, offset_s=off, drift_ppm=drift,
                              noise_force_n=2.0, noise_moment_nm=0.05, gain_error=0.03, seed=7)
    log = _roundtrip(tmp_path, syn)
    assert any("dropped samples" in p for p in log.problems)
    res = estimate_sync(trial, log, contacts=contacts, markers=markers)
    frame = 1.0 / trial.points.rate_hz
    err = _mapping_error(res, syn, np.asarray(trial.points.time))
    print(f"{rel}: offset error {1e3 * (res.offset_s - off):+.3f} ms (+-{1e3 * res.offset_uncertainty_s:.3f}), "
          f"max mapping error {1e3 * np.max(np.abs(err)):.3f} ms, q={res.quality:.3f}")
    assert res.method == "xcorr" and res.success
    # the requirement: within one motion-capture frame
    assert abs(res.offset_s - off) < frame
    assert np.max(np.abs(err)) < frame
    # in fact far better (sub-millisecond); 5 sigma: the reported uncertainty is honest, not tiny
    assert abs(res.offset_s - off) < 5 * res.offset_uncertainty_s
    # drift is not identifiable on a 3-s trial and must not be claimed
    assert not res.drift_estimated and res.drift_ppm == 0.0 and res.drift_uncertainty_ppm == 200.0
    assert "drift fixed at 0" in res.message
    assert 0.9 < res.quality <= 1.0 and res.ambiguity < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("rel", list(TRIALS))
def test_drift_on_long_log(tmp_path, rel):
    """60 s of real stances on a split-belt treadmill: drift is identifiable and recovered within 20 ppm."""
    trial, contacts, markers = _load(rel)
    long_trial, long_contacts = repeat_gait(trial, duration_s=60.0, labels=_labels(markers), seed=3)
    assert len(long_contacts) > 90  # about one contact per foot per stride
    drift = {"biomechzoo/HC002D06.c3d": 170.0, "ktk/walk.c3d.zip": 200.0}.get(rel, 60.0)
    syn = synthesize_forcelog(long_trial, contacts=long_contacts, rate_hz=1000.0, offset_s=-1.3, drift_ppm=drift,
                              noise_force_n=2.0, gain_error=0.02, n_long_gaps=5, seed=11)
    log = _roundtrip(tmp_path, syn)
    res = estimate_sync(long_trial, log, contacts=long_contacts)
    print(f"{rel} (60 s): drift {res.drift_ppm:.2f} ppm (true {drift}, +-{res.drift_uncertainty_ppm:.2f}), "
          f"offset error {1e3 * (res.offset_s + 1.3):+.4f} ms")
    assert res.drift_estimated and res.method == "xcorr"
    assert abs(res.drift_ppm - drift) < 20.0
    assert abs(res.drift_ppm - drift) < 5 * res.drift_uncertainty_ppm + 0.5
    err = _mapping_error(res, syn, np.asarray(long_trial.points.time))
    assert np.max(np.abs(err)) < 1.0 / long_trial.points.rate_hz
    # without the drift the mapping would be off by drift * 30 s at the ends (5-10 ms): fixing it at 0 is worse
    res0 = estimate_sync(long_trial, log, contacts=long_contacts, estimate_drift=False)
    assert np.max(np.abs(_mapping_error(res0, syn, np.asarray(long_trial.points.time)))) > 10 * np.max(np.abs(err))


def _filtered_plate(trial: Trial, plate, cutoff_hz: float):
    """Plate force, moment and COP after the same anti-aliasing as the shoe, at the frame times."""
    sos = signal.butter(8, cutoff_hz, fs=trial.analog.rate_hz, output="sos")
    F = signal.sosfiltfilt(sos, plate.force, axis=0)
    M = signal.sosfiltfilt(sos, plate.moment, axis=0)
    c = np.asarray(plate.centre)
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = np.column_stack([c[0] + M[:, 2] / F[:, 1], np.full(len(F), c[1]), c[2] - M[:, 0] / F[:, 1]])
    tm, ta = np.asarray(trial.points.time), np.asarray(trial.analog.time)
    at = lambda x: np.column_stack([np.interp(tm, ta, x[:, k]) for k in range(3)])  # noqa: E731
    return at(F), at(M), at(cop), at(np.asarray(plate.cop))


@pytest.mark.parametrize("rel", list(TRIALS))
def test_cop_from_shoe_matches_plate(tmp_path, rel):
    trial, contacts, markers = _load(rel)
    rate, off, drift = TRIALS[rel][1]
    syn = synthesize_forcelog(trial, labels=_labels(markers), rate_hz=rate, offset_s=off, drift_ppm=drift,
                              noise_force_n=2.0, noise_moment_nm=0.05, seed=5)
    log = _roundtrip(tmp_path, syn)
    res = estimate_sync(trial, log, contacts=contacts, markers=markers)
    g = forces_group(trial, log, res, markers=markers)
    tm = np.asarray(trial.points.time)
    np.testing.assert_array_equal(g["left/time"].data, tm)
    n_checked = 0
    # contacts that the generator also took from the plate (its own contact rule may set one aside)
    truth_plate = [a for a, _, k in syn.stances["left"] + syn.stances["right"] if k == "plate"]
    for c in (c for c in contacts if c.clean and any(abs(c.t_on - a) < 0.01 for a in truth_plate)):
        foot, other = c.side, ("right" if c.side == "left" else "left")
        plate = trial.forceplates[c.plate_index]
        Fp, Mp, cop_p, cop_raw = _filtered_plate(trial, plate, g.attrs["cutoff_hz"])
        # single support: on the plate, the other foot in swing (its stances from the generator's truth)
        ss = (tm >= c.t_on) & (tm < c.t_off)
        for a, b, _ in syn.stances[other]:
            ss &= ~((tm >= a - 0.02) & (tm < b + 0.02))
        cop = g[f"{foot}/cop"].data
        ok = ss & np.all(np.isfinite(cop), axis=1)
        assert ok.sum() >= 0.6 * ss.sum() >= 5  # a long dropout may blank a few frames
        e = np.linalg.norm((cop - cop_p)[ok][:, [0, 2]], axis=1)
        e_raw = np.linalg.norm((cop - cop_raw)[ok][:, [0, 2]], axis=1)
        print(f"{rel} {foot}: COP error max {1e3 * e.max():.2f} mm (vs unfiltered plate COP {1e3 * e_raw.max():.2f} mm)"
              f", sole h={g[foot].attrs['sole_height_m']:.4f} m")
        # the 5 mm; the reference is the plate COP after the same 0.4 x mocap-rate low-pass
        assert e.max() < 5e-3
        # force in the lab: noise 2 N per axis and a 1-sample sync error at ~10 kN/s rates: < 2 % of body weight
        F = g[f"{foot}/force"].data
        bw = np.nanmax(Fp[:, 1])
        assert np.nanmax(np.abs(F - Fp)[ok]) < 0.02 * bw
        # moment about the lab origin moved to the plate centre equals the plate moment: M_c = M_O - c x F
        Mc = g[f"{foot}/moment"].data - np.cross(np.asarray(plate.centre), F)
        assert np.nanmax(np.abs(Mc - Mp)[ok]) < 0.01 * bw  # N*m: 1 % of body weight times 1 m
        n_checked += 1
    assert n_checked >= 1


def test_periodic_gait_is_refused(tmp_path):
    """A perfectly periodic gait (8 s of one real stance per foot repeated with no stride variability, every stance
    on a plate), no coverage constraint: a stride shift fits exactly as well, and is refused."""
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    per, per_contacts = repeat_gait(trial, duration_s=8.0, stride_cv=0.0, seed=1)
    syn = synthesize_forcelog(per, contacts=per_contacts, rate_hz=1000.0, offset_s=0.3, drift_ppm=0.0, pre_s=0.2,
                              post_s=0.2, stride_cv=0.0, stance_variability=0.0, noise_force_n=0.5, seed=2)
    log = _roundtrip(tmp_path, syn)
    for method in ("xcorr", "events", "auto"):
        with pytest.raises(SyncError, match="ambiguous"):
            estimate_sync(per, log, contacts=per_contacts, method=method, log_covers_trial=False,
                          offset_guess_s=0.0, search_s=2.5)
    # a window narrower than half a stride does not make it unique: the sync also looks beyond the window,
    # finds the stride-shifted matches as good, and refuses rather than pick the one inside
    with pytest.raises(SyncError, match="outside the search window|ambiguous"):
        estimate_sync(per, log, contacts=per_contacts, log_covers_trial=False, offset_guess_s=0.5, search_s=0.4)
    # what does make it unique: the log covers the trial by only 0.2 s on each side (the logger ran just around
    # the capture), so no stride shift keeps the trial inside the log
    res = estimate_sync(per, log, contacts=per_contacts)
    assert abs(res.offset_s - 0.3) < 1e-3


def test_real_gait_variability_resolves_the_stride_shift(tmp_path):
    """Genuine logs longer than the trial by strides: with stride-to-stride variability (2 % stride time, 4 % stance
    shape) the plate stances match their own shoe stance far better than a neighbour's, and the sync is accepted."""
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    syn = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=0.3, drift_ppm=100.0, pre_s=3.0, post_s=3.0, seed=2)
    log = _roundtrip(tmp_path, syn)
    res = estimate_sync(trial, log, contacts=contacts, log_covers_trial=False, offset_guess_s=0.0, search_s=2.5)
    assert abs(res.offset_s - 0.3) < 1e-3 and res.offset_s - 0.3 < 3 * res.offset_uncertainty_s
    assert res.params["rival_residual_fraction"] > 4 * res.params["residual_fraction"]


def test_events_method(tmp_path):
    """Force onsets/offsets vs kinematic events: coarser; within 2 frames (Zeni events carry ~1 frame bias)."""
    for rel in TRIALS:
        trial, contacts, markers = _load(rel)
        rate, off, drift = TRIALS[rel][1]
        syn = synthesize_forcelog(trial, labels=_labels(markers), rate_hz=rate, offset_s=off,
                                  drift_ppm=drift, seed=4)
        log = _roundtrip(tmp_path, syn)
        res = estimate_sync(trial, log, method="events", markers=markers)
        frame = 1.0 / trial.points.rate_hz
        print(f"{rel}: events offset error {1e3 * (res.offset_s - off):+.2f} ms, {res.n_matches} events")
        assert res.method == "events" and res.n_matches >= 6
        # the generator's off-plate stances come from its own (marker-speed) rule, not from the pipeline's
        # kinematic events: the events method shows its real bias, 1-3 frames, and reports it
        assert abs(res.offset_s - off) < 3 * frame
        assert abs(res.offset_s - off) < 3 * res.offset_uncertainty_s
        assert res.offset_uncertainty_s >= 0.015  # the kinematic-event bias floor is reported
    # a trial without plates: auto falls back to the events (the log made while the plates were there)
    trial, _, _ = _load("biomechzoo/HC002D06.c3d")
    bare = Trial(trial.trial_id, trial.points, trial.analog, (), trial.events, trial.subject, trial.lab_rotation, {})
    syn = synthesize_forcelog(trial, offset_s=0.5, drift_ppm=100.0, seed=1)
    res = estimate_sync(bare, _roundtrip(tmp_path, syn, "bare_forcelog.csv"))
    assert res.method == "events" and abs(res.offset_s - 0.5) < 3 * res.offset_uncertainty_s
    # without any plate the generator makes parametric stances (double hump, 1.0-1.4 body weights)
    par = synthesize_forcelog(bare, offset_s=0.5, drift_ppm=100.0, noise_force_n=0.0, seed=1)
    assert not any((v == 1).any() for v in par.source.values())  # nothing came from a plate
    peak = np.max(np.linalg.norm(par.wrench_ankle["left"][:, :3], axis=1))
    # a walking stance peak: the template's 1.2138 BW times a smooth gain of sd 0.04 (4 sd either side)
    assert 1.2138 * (1 - 4 * 0.04) < peak / (9.81 * trial.subject.mass_kg) < 1.2138 * (1 + 4 * 0.04)
    # without stance-to-stance variability every stance peaks at the template's maximum |F|, 1.21385 BW
    # (max over s of the double hump): the foot rotation keeps |F|, and sampling a 0.5-0.7 s stance at
    # 1 kHz misses the peak by under 1e-4 BW (curvature ~130 BW per unit s^2, half-step 1e-3)
    flat = synthesize_forcelog(bare, offset_s=0.5, drift_ppm=100.0, noise_force_n=0.0, stance_variability=0.0,
                               seed=1)
    for foot in ("left", "right"):
        pk = np.max(np.linalg.norm(flat.wrench_ankle[foot][:, :3], axis=1)) / (9.81 * trial.subject.mass_kg)
        assert abs(pk - 1.213850) < 5e-4, (foot, pk)


def test_trigger_method(tmp_path):
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    t0 = float(trial.points.time[0])
    edges = [t0 + 0.3, t0 + 1.1, t0 + 2.0]
    syn = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=-1.234, drift_ppm=150.0,
                              trigger_times=edges, drop_fraction=0.0, n_long_gaps=0, seed=3)
    log = _roundtrip(tmp_path, syn)
    trial_t = add_trigger_channel(trial, edges)
    res = estimate_sync(trial_t, log, contacts=contacts)
    # both sides sample the edge at 1 kHz: the crossing is interpolated, the error is below 2 samples
    assert res.method == "trigger" and res.n_matches == 3
    assert abs(res.offset_s + 1.234) < 2e-3 / 1.0
    assert not res.drift_estimated  # 3 edges over 1.7 s: +-300 ppm predicted, not identifiable
    forced = estimate_sync(trial_t, log, contacts=contacts, estimate_drift=True)
    assert forced.drift_estimated and forced.drift_uncertainty_ppm > 100.0
    # one edge: drift 0, stated
    syn1 = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=-1.234, drift_ppm=150.0,
                               trigger_times=edges[:1], seed=3)
    res1 = estimate_sync(add_trigger_channel(trial, edges[:1]), _roundtrip(tmp_path, syn1, "one_forcelog.csv"),
                         contacts=contacts, method="trigger")
    assert res1.drift_ppm == 0.0 and "at least 2 are needed" in res1.message
    # a periodic pulse train running through both records cannot be paired uniquely in a wide window
    train = list(t0 - 3.0 + 0.4 * np.arange(25))
    synp = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=-1.234, drift_ppm=150.0,
                               trigger_times=train, seed=3)
    logp = _roundtrip(tmp_path, synp, "train_forcelog.csv")
    with pytest.raises(SyncError, match="trigger: ambiguous"):
        estimate_sync(add_trigger_channel(trial, train), logp, contacts=contacts, method="trigger",
                      log_covers_trial=False)
    # no trigger on the mocap side
    with pytest.raises(SyncError, match="no trigger analog channel"):
        estimate_sync(trial, log, method="trigger")


@settings(max_examples=12, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(offset=st.floats(-2.0, 2.0), guess_error=st.floats(-1.9, 1.9), pre=st.floats(0.1, 0.6),
       rate=st.sampled_from([500.0, 1000.0]))
def test_any_offset_in_window_is_recovered(tmp_path_factory, offset, guess_error, pre, rate):
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    syn = synthesize_forcelog(trial, rate_hz=rate, offset_s=offset, drift_ppm=100.0, pre_s=pre,
                              post_s=0.7 - pre, seed=int(1000 * pre))
    log = _roundtrip(tmp_path_factory.mktemp("prop"), syn)
    # the truth lies inside offset_guess_s +- search_s
    res = estimate_sync(trial, log, contacts=contacts, offset_guess_s=offset + guess_error, search_s=2.0)
    assert abs(res.offset_s - offset) < 1.0 / trial.points.rate_hz


def test_sync_group_and_errors(tmp_path):
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    syn = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=0.2, drift_ppm=60.0, seed=1)
    log = _roundtrip(tmp_path, syn)
    res = estimate_sync(trial, log, contacts=contacts)
    g = res.to_group()
    for key in ("method", "offset_s", "drift_ppm", "offset_uncertainty_s", "drift_uncertainty_ppm", "quality",
                "n_matches", "message", "success"):
        assert key in g.attrs
    assert g.attrs["method"] == "xcorr" and g["matches"].n_rows == res.n_matches == 2
    assert g["matches"].units["lag"] == "s"
    with pytest.raises(ValueError, match="Did you mean 'xcorr'"):
        estimate_sync(trial, log, method="xcor")
    no_plates = Trial(trial.trial_id, trial.points, trial.analog, (), trial.events, trial.subject,
                      trial.lab_rotation, {})
    with pytest.raises(SyncError, match="no force plates"):
        estimate_sync(no_plates, log, method="xcorr")
    assert estimate_sync(no_plates, log).method == "events"  # auto falls back when the evidence is absent
    short = synthesize_forcelog(trial, rate_hz=1000.0, offset_s=0.2, pre_s=-1.0, post_s=-0.5)
    with pytest.raises(SyncError, match="cannot cover the trial"):
        estimate_sync(trial, _roundtrip(tmp_path, short, "short_forcelog.csv"), contacts=contacts)
    # raw group: untouched rows, logger clock
    raw = raw_forcelog_group(log)
    assert raw["left/time"].data.size == syn.time.size
    np.testing.assert_allclose(raw["left/force"].data, syn.sensors["left"][0], rtol=1e-7, atol=1e-6)
    # forces group: units and frames
    f = forces_group(trial, log, res)
    assert f["right/force"].unit == "N" and f["right/force"].frame == "lab"
    assert f["right/moment"].unit == "N*m" and f["right/cop"].unit == "m"
    assert f["right/cop_ankle"].frame == "ankle_right" and f["right/time"].unit == "s"


def test_compute_shoe_cop_is_exact():
    """M = p x F + T n on a tilted sole plane: COP and free moment come back exactly."""
    rng = np.random.default_rng(0)
    b, h = -0.2, 0.075
    n = np.array([math.sin(b), math.cos(b), 0.0])
    u = np.array([math.cos(b), -math.sin(b), 0.0])  # in the plane, towards the toes
    k = np.array([0.0, 0.0, 1.0])
    p = -h * n + rng.uniform(-0.1, 0.2, (50, 1)) * u + rng.uniform(-0.05, 0.05, (50, 1)) * k
    F = rng.normal(0, 60, (50, 3)) + 700 * n
    T = rng.normal(0, 2, 50)
    M = np.cross(p, F) + T[:, None] * n
    cop, free = compute_shoe_cop(F, M, sole_height_m=h, sole_pitch_rad=b)
    np.testing.assert_allclose(cop, p, atol=1e-12)
    np.testing.assert_allclose(free, T, atol=1e-9)
    F[3] = [0.0, 5.0, 0.0]  # below 20 N normal force: NaN
    cop, _ = compute_shoe_cop(F, M, sole_height_m=h, sole_pitch_rad=b)
    assert np.isnan(cop[3]).all() and np.isfinite(cop[4]).all()


def test_resampling_antialiases():
    """A 5 Hz component passes (< 1 % change), a 70 Hz one (above the 50 Hz mocap Nyquist) is removed (< 2 %)."""
    t_log = np.arange(0, 6, 1e-3)
    x = np.sin(2 * np.pi * 5 * t_log) + np.sin(2 * np.pi * 70 * t_log)
    sync = SyncResult("trigger", 0.0123, 0.0, 0.0, 0.0, 1.0, 1, "")
    t_m = np.arange(1.0, 5.0, 0.01)
    y = resample_to_mocap(t_log, x, t_m, sync, cutoff_hz=40.0)
    ref = np.sin(2 * np.pi * 5 * (t_m - 0.0123))
    assert np.max(np.abs(y - ref)) < 0.02
    # without the filter the 70 Hz tone aliases to 30 Hz at full amplitude
    naive = np.interp(t_m - 0.0123, t_log, x)
    assert np.max(np.abs(naive - ref)) > 0.9


def test_mounting_is_undone(tmp_path):
    """The shoe sensor frame is rotated and offset; foot_wrench must return the generator's ankle-frame truth."""
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    mount = {f: Transform(f"sensor_{f}", f"ankle_{f}", R, np.array([0.05, -0.04, 0.02])) for f in ("left", "right")}
    syn = synthesize_forcelog(trial, mounting=mount, noise_force_n=0.0, noise_moment_nm=0.0,
                              drop_fraction=0.0, n_long_gaps=0, seed=0)
    log = _roundtrip(tmp_path, syn)
    f, m = log.foot_wrench("left")
    # 8 significant digits in the file
    np.testing.assert_allclose(f, syn.wrench_ankle["left"][:, :3], atol=1e-4)
    np.testing.assert_allclose(m, syn.wrench_ankle["left"][:, 3:], atol=1e-5)


def test_large_logger_clock_values(tmp_path):
    """A logger clock far from 0 (5000 s since boot): the in-trial mapping stays exact, the offset at t_log = 0
    is not identifiable without the drift, and its uncertainty says so (200 ppm x 5000 s = 1 s)."""
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    drift = 80.0
    t0 = float(trial.points.time[0]) - 0.4
    off = t0 - 5000.0 * (1 + drift * 1e-6)
    syn = synthesize_forcelog(trial, offset_s=off, drift_ppm=drift, t_log_start=5000.0, seed=9)
    log = _roundtrip(tmp_path, syn)
    assert abs(log.time[0] - 5000.0) < 1e-9
    res = estimate_sync(trial, log, contacts=contacts)
    err = _mapping_error(res, syn, np.asarray(trial.points.time))
    assert np.max(np.abs(err)) < 1e-3  # 1 ms, a tenth of a frame
    assert abs(res.offset_s - off) == pytest.approx(drift * 1e-6 * 5000.0, rel=0.01)  # absorbed drift
    assert res.offset_uncertainty_s > 0.9


def test_trigger_edges_are_interpolated():
    t = np.arange(0, 1, 1e-3)
    v = np.clip((t - 0.30037) / 0.004, 0, 1) * 5.0  # 4 ms ramp from 0 to 5 V starting at 0.30037 s
    v[(t > 0.6)] = 0.0
    e = find_trigger_edges(t, v)
    assert e.shape == (1,) and abs(e[0] - 0.30237) < 1e-9  # the 2.5 V crossing, exact for a linear ramp
    both = find_trigger_edges(t, v, edge="both")
    assert both.size == 2 and abs(both[1] - 0.6) < 1e-3
    assert find_trigger_edges(t, np.full_like(t, 3.3)).size == 0  # a flat line has no edges


@pytest.mark.slow
def test_trigger_drift_on_long_log(tmp_path):
    """Six irregular trigger pulses over 60 s identify the drift (edges timed to ~0.3 ms: +-10 ppm)."""
    trial, contacts, markers = _load("biomechzoo/HC002D06.c3d")
    long_trial, long_contacts = repeat_gait(trial, duration_s=60.0, seed=1)
    edges = [2.0, 9.5, 21.3, 33.0, 47.7, 58.1]
    syn = synthesize_forcelog(long_trial, contacts=long_contacts, offset_s=0.77, drift_ppm=130.0,
                              trigger_times=edges, seed=3)
    log = _roundtrip(tmp_path, syn)
    res = estimate_sync(add_trigger_channel(long_trial, edges), log, contacts=long_contacts)
    assert res.method == "trigger" and res.n_matches == 6 and res.drift_estimated
    assert abs(res.drift_ppm - 130.0) < 20.0
    assert abs(res.drift_ppm - 130.0) < 4 * res.drift_uncertainty_ppm
    assert np.max(np.abs(_mapping_error(res, syn, np.asarray(long_trial.points.time)))) < 1e-3
    # a trigger column holding only noise has no edges, and auto then uses the plates
    noisy = np.random.default_rng(0).normal(0.0, 0.01, syn.time.size)
    syn_n = type(syn)(**{**syn.__dict__, "trigger": noisy})
    log_n = _roundtrip(tmp_path, syn_n, "noise_forcelog.csv")
    assert estimate_sync(add_trigger_channel(long_trial, edges), log_n, contacts=long_contacts).method == "xcorr"


# ---------------------------------------------------------------------------------------------------
# slip trials: the perturbed foot offs around a slip are set aside, not held against the log
# ---------------------------------------------------------------------------------------------------

def test_recovery_step_foot_offs_are_set_aside_and_the_next_stride_is_checked():
    """The rule of ``kinematic_slips`` / ``_set_aside`` on known events: a left slip at 1.0 s; the right foot
    strikes at 1.45 s (the recovery step) and leaves at 2.0 s (Zeni's, late) or 1.9 s (the shoe's, early);
    both are set aside, and so is the slipping foot's own off; the right foot off a stride later (3.05 s) and
    the strikes after the slide are checked."""
    from slippipe.shoe.sync_events import _UNPAIRED_S, _recovery_off, _set_aside

    kin = {"left": (np.array([1.0, 2.1]), np.array([1.55, 2.65])),
           "right": (np.array([0.45, 1.45, 2.55]), np.array([0.95, 2.0, 3.05]))}
    assert _recovery_off(kin, "left", 1.0) == 2.0
    assert _recovery_off(kin, "right", 2.55) == math.inf     # no left strike after 2.55 s in the capture
    slips = [("left", 1.0, 1.2, 2.1, _recovery_off(kin, "left", 1.0))]
    offs = np.array([0.95, 1.1, 1.9, 2.0, 2.0 + _UNPAIRED_S - 1e-3, 3.05])
    np.testing.assert_array_equal(_set_aside(slips, "right", "foot_off", offs),
                                  [False, True, True, True, True, False])
    np.testing.assert_array_equal(_set_aside(slips, "right", "foot_strike", np.array([1.45, 2.55])), [False, False])
    np.testing.assert_array_equal(_set_aside(slips, "left", "foot_off", np.array([1.55, 2.65])), [True, False])
    np.testing.assert_array_equal(_set_aside(slips, "left", "foot_strike", np.array([2.1])), [False])


def _simulated_sync(tmp_path, scenario: str, **opts):
    from slippipe.io.c3d import read_trial
    from slippipe.simulate import simulate_trial

    sim = simulate_trial(scenario, tmp_path, **opts)
    trial, log = read_trial(sim.c3d), read_forcelog(sim.forcelog)
    return trial, log, sim.truth_data["clock"]["offset_s"]


@pytest.mark.slow   # about 30 s: two closed loops simulated afresh
@pytest.mark.parametrize("opts", [
    # a 2.1 cm slip: the heel marker slides 5.0 cm, and the slipping foot's kinematic off is 119 ms late
    dict(height_m=1.75, mass_kg=78.0, mu=0.1, seed=9102, subject="b9102"),
    # an 8 cm slip: the recovery step's right foot off is 47 ms late (Zeni) and 41 ms early (the shoe)
    dict(height_m=1.85, mass_kg=95.0, mu=0.03, seed=9114, subject="b9114"),
])
def test_slip_recovery_log_is_synced_at_its_true_offset(tmp_path, opts):
    """Two slip recoveries of the 2026-12-25 battery whose own logs were refused by the gait-event check
    (7 of 20 slip recoveries were synced; now 19): accepted, within 3 ms and 3 sigma of the simulator's clock."""
    trial, log, truth = _simulated_sync(tmp_path, "slip-recovery", **opts)
    res = estimate_sync(trial, log)
    err = res.offset_s - truth
    assert abs(err) <= 0.003 and abs(err) <= 3 * res.offset_uncertainty_s, (err, res.offset_uncertainty_s)
    check = res.params["event_check"]
    assert check["n_events_matched"] == check["n_events_checked"] >= 3
    assert "set aside at slips" in res.message


@pytest.mark.slow   # about 15 s
def test_short_slip_fall_is_refused_with_the_trigger_hint(tmp_path):
    """A slip-fall captured for 1.67 s (to the harness catch) leaves one gait event to check: refused (one
    plate contact and one event are not independent evidence), saying that a capture this short needs a
    trigger. (The correlation's offset is right, 0.5 ms from the truth: what is missing is the second,
    independent piece of evidence against a log of another trial.)"""
    trial, log, truth = _simulated_sync(tmp_path, "slip-fall", height_m=1.65, mass_kg=62.0, mu=0.06, seed=9101,
                                        subject="b9101")
    with pytest.raises(SyncError, match=r"capture lasts 1\.6\d s.*needs a sync trigger"):
        estimate_sync(trial, log)
