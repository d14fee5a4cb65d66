"""Event and angle accuracy on the public walks with C3D events (the figures of docs/accuracy.md).

Thresholds are the measured values (benchmarks/bench_events.py, December 2026) with the slack named at each.
"""

import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.errors import SlippipeWarning
from slippipe.gait.events import EventParams, _normalise_c3d_event, compute_events
from slippipe.gait.eventscore import match_events
from slippipe.gait.sagittal import compute_sagittal
from slippipe.trial import Event

# trial: (events matched by --events auto within 60 ms, by kinematic, of n; mean |error| ms auto, kinematic;
#         centred hip/knee/ankle RMSE against Plug-in Gait in deg, mean of both sides, or None)
MEASURED = {
    "btkdata/PiG_Motion3_FF.c3d": (10, 10, 12, 7.2, 9.0, None),
    "c3dorg/PlugInC3D.c3d": (8, 8, 8, 10.5, 16.7, (1.1, 1.5, 2.4)),
    "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d": (16, 16, 17, 23.8, 25.2, (0.5, 0.8, 1.9)),
    "ktk/walk.c3d.zip": (8, 8, 8, 7.8, 14.4, (1.3, 1.5, 1.6)),
    "biomechzoo/HC002D06.c3d": (11, 11, 12, 16.9, 23.2, (1.8, 1.9, 1.3)),
    "biomechzoo/HC002D25.c3d": (10, 10, 11, 17.2, 22.0, (1.5, 1.7, 1.7)),
    "ezc3d/Qualisys.c3d": (7, 6, 7, 10.0, 5.4, None),
    # 62 C3D events since the reader reads events coded in EVENT:CONTEXTS (82b567b; 61 before)
    "gaitkit/fukuchi_WBDS19walkT01.c3d": (62, 62, 62, 10.3, 11.0, None),
}


def _reference(trial):
    t0, t1 = float(trial.points.time[0]), float(trial.points.time[-1])
    out = {}
    for e in trial.events:
        ne = _normalise_c3d_event(e)
        if ne is not None and t0 <= ne.time <= t1:
            out[(round(ne.time, 4), ne.kind, ne.side)] = ne  # files with two detectors repeat every event
    return list(out.values())


def test_match_events_greedy_one_to_one():
    ref = [Event(1.00, "foot_strike", "left"), Event(1.50, "foot_off", "left"), Event(2.0, "foot_strike", "left")]
    det = [Event(0.98, "foot_strike", "left"), Event(1.01, "foot_strike", "left"),  # two near one reference
           Event(1.58, "foot_off", "left"), Event(1.50, "foot_off", "right"),      # too late; wrong side
           Event(5.0, "foot_strike", "left")]                                      # outside the annotated span
    sc = match_events(det, ref, tolerance_s=0.06)
    assert (sc.n_reference, sc.n_matched) == (3, 1)
    np.testing.assert_allclose(sc.errors_s["foot_strike"], [0.01])
    # extras inside the span [0.94, 2.06]: the second strike near 1.0, the late off, the right off
    assert sc.n_extra == 3
    assert sc.mean_abs_error_s == pytest.approx(0.01)


#: Known misses, each with what was measured (strict: the test fails when the trial passes again, so that the
#: threshold and this note are brought up to date).
KNOWN = {
    "gaitkit/fukuchi_WBDS19walkT01.c3d": (
        "open since eaa6d66 (belt contacts of instrumented treadmills): the auto events of this walk take the belts' "
        "contacts, 14.8 ms mean |error| against the C3D's (10.3 ms before): strikes -0.4 ms signed, 3.2 ms |error|; "
        "foot offs +25.9 ms late on average (sd 9.1 ms, 31 offs), the belts' contact end against the C3D's"),
}


@pytest.mark.slow
@pytest.mark.parametrize("rel", [pytest.param(r, marks=pytest.mark.xfail(strict=True, reason=KNOWN[r]))
                                 if r in KNOWN else r for r in MEASURED])
def test_event_and_angle_accuracy(rel, tmp_path):
    n_auto, n_kin, n_ref, mae_auto, mae_kin, rmse = MEASURED[rel]
    trial = read_public_trial(rel, tmp_path)
    ref = _reference(trial)
    assert len(ref) == n_ref
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        sag = compute_sagittal(trial)
    auto = match_events(compute_events(trial, sagittal=sag).events, ref)
    kin = match_events(compute_events(trial, sagittal=sag, params=EventParams(source="kinematic")).events, ref)
    print(f"\n{rel}: auto {auto.n_matched}/{n_ref} {1000 * auto.mean_abs_error_s:.1f} ms +{auto.n_extra}; kinematic "
          f"{kin.n_matched}/{n_ref} {1000 * kin.mean_abs_error_s:.1f} ms +{kin.n_extra}")
    assert auto.n_matched >= n_auto and kin.n_matched >= n_kin
    # mean |error|: the measured value + 1 ms (a frame is 7-17 ms here; 1 ms covers rounding of refactors)
    assert 1000 * auto.mean_abs_error_s <= mae_auto + 1.0
    assert 1000 * kin.mean_abs_error_s <= mae_kin + 1.0
    assert auto.n_extra <= 2 and kin.n_extra <= 2
    if rmse is not None:
        ch = trial.points.channels["angles"]
        labels = [lab.rsplit(":", 1)[-1] for lab in ch.attrs["labels"]]
        for joint, bound in zip(("hip", "knee", "ankle"), rmse):
            sd = []
            for side, s in (("left", "L"), ("right", "R")):
                pig = ch.data[:, labels.index(f"{s}{joint.capitalize()}Angles"), 0]
                mine = sag.flexion[f"{side}_{joint}"]
                ok = np.isfinite(pig) & np.isfinite(mine) & (pig != 0)
                sd.append(np.std(np.degrees(mine[ok] - pig[ok])))
            # measured (rounded to 0.1 deg) + 0.1 deg
            assert np.mean(sd) <= bound + 0.1, (joint, np.mean(sd))


def test_kinematic_vs_plate_bias_is_reported(tmp_path):
    trial = read_public_trial("biomechzoo/HC002D06.c3d", tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        ev = compute_events(trial, sagittal=compute_sagittal(trial))
    chk = ev.kinematic_check
    assert chk is not None and chk.n_reference == 4 and chk.n_matched == 4
    attrs = ev.to_groups()["events"].attrs["kinematic_vs_plate"]
    assert attrs["n_matched"] == 4 and abs(attrs["foot_strike"]["bias_s"]) < 0.03
    print(f"\nkinematic - plate: strikes {1000 * chk.bias_s('foot_strike'):+.1f} ms, offs "
          f"{1000 * chk.bias_s('foot_off'):+.1f} ms")
