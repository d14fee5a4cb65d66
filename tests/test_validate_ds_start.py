"""The double stance's start state (momentum of a line after the strike) and the falls/catch judgement (issue 25)."""

from types import SimpleNamespace

import numpy as np
import pytest

from slippipe.control.hybrid import PhaseRecord
from slippipe.errors import ParameterError
from slippipe.methods.filtering import lowpass
from slippipe.model.params import from_height_mass
from slippipe.validation.ds_forces import _xi2
from slippipe.validation.ds_start import momentum_line_start
from slippipe.validation.falls import (
    CAUGHT,
    FELL,
    harness_catch_time,
    judge_falls,
    recorded_fall_time,
)
from slippipe.validation.phases import ValidateOptions
from slippipe.validation.run import _check_options

P = from_height_mass(1.75, 70.0)
FS = 100.0
#: A double-stance start of the 2026-12-24 battery (sub-b200 S2_00, truth): q (rad) and post-strike rates (rad/s).
Q0 = np.array([0.187, 0.379, 0.627, 0.206, 0.791, 0.194, 0.09])
V_POST = np.array([-3.17, 4.78, 1.65, 0.48, 2.28, -4.22, -1.17])
ACC = np.array([0.5, -3.0, 2.0, 1.0, -2.0, 1.0, 3.0])


def _strike(frac, jump=0.10, cutoff=11.0):
    """A rate jump of ``jump`` (all coordinates) at 0.5 s + frac frames, low-passed as the ingest filters markers."""
    t = np.arange(0.0, 1.0, 1.0 / FS)
    ts = 0.5 + frac / FS

    def traj(tt):
        d = (np.asarray(tt) - ts)[:, None]
        return Q0 + np.where(d < 0, V_POST * (1 + jump) * d, V_POST * d + 0.5 * ACC * d**2)

    qf = lowpass(traj(t), cutoff_hz=cutoff, fs_hz=FS)  # zero-lag Butterworth, order 4: the ingest's filter
    i0 = int(np.searchsorted(t, ts - 1e-12))
    idx = np.arange(i0, i0 + 10)
    x_true = _xi2(traj(t[i0:i0 + 1])[0], V_POST + ACC * (t[i0] - ts), P)
    qd_grad = np.gradient(qf[idx], t[idx], axis=0, edge_order=2)[0]
    return t[idx], qf[idx], qd_grad, x_true


@pytest.mark.parametrize("frac", [0.0, 0.3, 0.7])
def test_line_momentum_is_nearer_the_post_strike_momentum(frac):
    """A 10 % rate jump through the ingest's filter (11 Hz: the leg markers' residual cut-offs on the batteries).

    Measured: the strike frame's difference misses the post-strike xi2 by -2.8 to -5.2 %, the line by -2.4 to
    -3.5 % (the filter spreads the jump over both sides; the line recovers 13-33 % of the miss here, and is
    unbiased on the simulator's markers through the ingest: docs/validate.md "The double stance's start state").
    Bounds: the line within 4 % and nearer than the difference by at least 0.3 points.
    """
    t, q, qd_grad, x_true = _strike(frac)
    qd = momentum_line_start(t, q, qd_grad, P)
    err_line = (_xi2(q[0], qd, P) - x_true) / abs(x_true)
    err_grad = (_xi2(q[0], qd_grad, P) - x_true) / abs(x_true)
    assert abs(err_line) < 0.04
    assert abs(err_line) < abs(err_grad) - 0.003


def test_line_momentum_changes_only_q1_and_matches_the_line():
    """Only the q1 rate moves, and xi2 is the line's (an identity: 1e-9 relative)."""
    t, q, qd_grad, _ = _strike(0.3)
    qd = momentum_line_start(t, q, qd_grad, P)
    np.testing.assert_array_equal(qd[1:], qd_grad[1:])
    slope = np.polyfit(t[:4] - t[0], q[:4], 1)[0]
    assert _xi2(q[0], qd, P) == pytest.approx(_xi2(q[0], slope, P), rel=1e-9)


def test_line_momentum_exact_without_filter():
    """Unfiltered constant post-strike rates: the line's momentum is the truth's (1e-9 relative)."""
    t = np.arange(4) / FS
    q = Q0 + V_POST * t[:, None]
    qd = momentum_line_start(t, q, V_POST * 1.1, P)
    assert _xi2(Q0, qd, P) == pytest.approx(_xi2(Q0, V_POST, P), rel=1e-9)


def test_line_momentum_short_phase_keeps_rates():
    t = np.arange(3) / FS
    q = Q0 + V_POST * t[:, None]
    np.testing.assert_array_equal(momentum_line_start(t, q, V_POST * 1.1, P), V_POST * 1.1)


def test_ds_start_option_checked():
    assert ValidateOptions().ds_start == "momentum-line"
    _check_options(ValidateOptions(ds_start="gradient"))
    with pytest.raises(ParameterError, match="ds_start"):
        _check_options(ValidateOptions(ds_start="line"))


# --- falls and the harness catch ---------------------------------------------------------------------------
def _sim(t0, t1, t_fail, failure, q1_of_t):
    """One failed phase of a closed loop whose clock starts with the recording's."""
    rec = PhaseRecord(name="S2_05", kind="S2", mode="S2", t_start_recorded=t0, t_end_recorded=t1, t_start=t0,
                      t_end=t_fail, completed_fraction=0.3, status="failed", failure=failure,
                      failure_time=t_fail)
    ts = np.linspace(t0, t_fail, 50)
    q = np.zeros((ts.size, 9))
    q[:, 0] = q1_of_t(ts)
    return SimpleNamespace(phases=[rec], time=ts, q=q, phase_index=np.zeros(ts.size, dtype=int)), rec


def _recorded(rate=5.0, t_cross=1.30):
    t = np.arange(1.0, 1.6, 0.01)
    return t, 1.2 + rate * (t - t_cross)


def test_recorded_fall_time_interpolates():
    t, q1 = _recorded(t_cross=1.3037)
    assert recorded_fall_time(t, q1, 1.0, 1.6) == pytest.approx(1.3037, abs=1e-9)
    assert np.isnan(recorded_fall_time(t, q1, 1.0, 1.25))


def test_fall_where_the_recording_falls_is_not_a_failure():
    t, q1 = _recorded(t_cross=1.302)
    sims, rec = _sim(1.17, 1.5, 1.295, "fall: |q1| = 1.22 rad > 1.2 rad", lambda s: 0.0 * s)
    notes = judge_falls([sims], t, q1)
    assert rec.status == FELL and rec.failure == ""
    assert rec.completed_fraction == pytest.approx((1.295 - 1.17) / (1.302 - 1.17))  # 7 ms early: 0.947
    assert "falls where the recording falls" in notes[0]
    late, rec = _sim(1.17, 1.5, 1.309, "fall: |q1| = 1.22 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([late], t, q1)
    assert rec.status == FELL and rec.completed_fraction == 1.0  # 7 ms late: the whole compared part
    late, rec = _sim(1.17, 1.5, 1.323, "fall: |q1| = 1.22 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([late], t, q1)
    assert rec.status == "failed"  # 21 ms late: beyond the 20 ms


def test_fall_at_the_phase_start_is_complete():
    """The recording falls as the phase starts (sub-b6007, 2026-12-25: S1_06 from 1.570 s, fall at 1.570 s): no
    part of the phase is left to compare, so its completion is 1, not the 0 of an empty span."""
    t, q1 = _recorded(t_cross=1.302)
    sims, rec = _sim(1.301, 1.5, 1.3012, "fall: |q1| = 1.22 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([sims], t, q1)
    assert rec.status == FELL and rec.completed_fraction == 1.0
    # 25 ms of recording before its fall: the share the model covered, as for any fall (here 12/25)
    sims, rec = _sim(1.277, 1.5, 1.289, "fall: |q1| = 1.22 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([sims], t, q1)
    assert rec.status == FELL and rec.completed_fraction == pytest.approx(0.012 / 0.025, rel=1e-6)


def test_fall_later_than_the_recording_stays_a_failure():
    """537 ms late (sub-b3009 of the 2026-12-25 battery): a failure that says by how much."""
    t, q1 = _recorded(t_cross=1.401)
    sims, rec = _sim(1.09, 1.75, 1.938, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([sims], t, q1)
    assert rec.status == "failed" and "537 ms after the recording's fall at 1.401 s" in rec.failure


def test_fall_where_the_recording_does_not_fall():
    t = np.arange(1.0, 1.6, 0.01)
    sims, rec = _sim(1.1, 1.5, 1.3, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.0 * s)
    judge_falls([sims], t, np.full(t.size, 0.5))
    assert rec.status == "failed" and "the recording does not fall" in rec.failure


def test_harness_catch_time():
    t = np.arange(0.0, 2.0, 0.002)
    f = 1.0 + np.where(t > 1.31, 4000.0 * (t - 1.31), 0.0)  # offset 1 N, the rope taut at 1.31 s
    # 5 % of 686.7 N = 34.3 N above the offset: 1.31 + 34.3 / 4000 s, on the 2 ms grid
    assert harness_catch_time((t, f), 686.7) == pytest.approx(1.31 + 34.335 / 4000.0, abs=0.002)
    assert np.isnan(harness_catch_time((t, np.ones(t.size)), 686.7))
    assert np.isnan(harness_catch_time(None, 686.7))


def test_phase_after_the_catch_is_not_compared():
    t = np.arange(1.0, 1.6, 0.01)
    sims, rec = _sim(1.36, 1.55, 1.36, "stance foot F_n = -5756 N < 0 (lifts off)", lambda s: 0.0 * s)
    judge_falls([sims], t, np.full(t.size, 0.8), t_catch=1.312)
    assert rec.status == CAUGHT and np.isnan(rec.completed_fraction) and "not compared" in rec.end_reason


def test_failure_after_the_catch_needs_the_model_with_the_recording():
    """The model's q1 at the catch within 0.1 rad: the comparison ends there; 0.58 rad off: a failure."""
    t = np.arange(1.0, 2.0, 0.01)
    q1 = 0.2 + 2.0 * (t - 1.09)
    near, rec = _sim(1.09, 1.75, 1.938, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.09) - 0.05)
    judge_falls([near], t, q1, t_catch=1.37)
    assert rec.status == CAUGHT and rec.completed_fraction == 1.0
    far, rec = _sim(1.09, 1.75, 1.938, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.09) - 0.58)
    judge_falls([far], t, q1, t_catch=1.37)
    assert rec.status == "failed" and "0.58 rad from the recording's" in rec.failure


def test_unmodelled_slide_is_the_first_slip_class_slide_outside_the_model_slips():
    """sub-b9101 of the 2026-12-25 battery: a 2.6 cm microslip at the strike, the collapsing stance foot sliding
    back 20.5 cm from 1.04 s, a harness slide without a contact coordinate (NaN); a model slip of 12 cm is not one."""
    from slippipe.validation.falls import unmodelled_slide

    slides = ({"side": "left", "t_start": 0.87, "t_end": 1.03, "distance_m": 0.026},
              {"side": "left", "t_start": 1.04, "t_end": 1.36, "distance_m": -0.205},
              {"side": "left", "t_start": 1.37, "t_end": 1.66, "distance_m": float("nan")},
              {"side": "right", "t_start": 0.4, "t_end": 0.6, "distance_m": 0.12})
    t, what = unmodelled_slide(slides, ({"side": "right", "t_start": 0.4},))
    assert t == 1.04 and what.startswith("the recorded left foot slides -20.5 cm backward from 1.040 s")
    assert np.isnan(unmodelled_slide(slides[:1], ())[0])


def test_failure_after_an_unmodelled_slide_ends_the_comparison_there():
    """The model with the recording (0.005 rad) where the recorded foot starts sliding back: the comparison ends
    there (status unmodelled, complete); 0.3 rad off there: a failure that says so; the earlier of that slide and
    the harness catch is the cut; a phase that starts after the slide is not compared."""
    from slippipe.validation.falls import UNMODELLED

    t = np.arange(1.0, 2.0, 0.01)
    q1 = 0.2 + 2.0 * (t - 1.0)
    slide = (1.04, "the recorded left foot slides -20.5 cm backward from 1.040 s, outside the model's slip phases")
    near, rec = _sim(1.0, 1.42, 1.56, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.0) - 0.005)
    notes = judge_falls([near], t, q1, t_catch=1.27, slide=slide)
    assert rec.status == UNMODELLED and rec.completed_fraction == 1.0 and rec.failure == ""
    assert "the slide at 1.040 s" in rec.end_reason and "comparison ends there" in notes[0]
    far, rec = _sim(1.0, 1.42, 1.56, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.0) - 0.3)
    judge_falls([far], t, q1, t_catch=1.27, slide=slide)
    assert rec.status == "failed" and "at the slide at 1.040 s" in rec.failure and "0.30 rad" in rec.failure
    # the catch first: it is the cut (the model with the recording there)
    early, rec = _sim(1.0, 1.42, 1.56, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.0) - 0.005)
    judge_falls([early], t, q1, t_catch=1.02, slide=slide)
    assert rec.status == CAUGHT
    after, rec = _sim(1.1, 1.42, 1.3, "stance foot F_n = -50 N < 0 (lifts off)", lambda s: 0.0 * s)
    judge_falls([after], t, q1, slide=slide)
    assert rec.status == UNMODELLED and np.isnan(rec.completed_fraction) and "not compared" in rec.end_reason
    # without the slide the same phase stays failed
    plain, rec = _sim(1.0, 1.42, 1.56, "fall: |q1| = 1.21 rad > 1.2 rad", lambda s: 0.2 + 2.0 * (s - 1.0) - 0.005)
    judge_falls([plain], t, q1)
    assert rec.status == "failed"


# --- a sliding double stance is not pinned -----------------------------------------------------------------
def test_sliding_double_stance_is_named():
    """A 2.9 cm microslip over the S2 (sub-b3000 S2_02 of the 2026-12-25 battery) names the foot; 0.5 cm or a
    slide over less than half of the phase does not."""
    from slippipe.validation.ds_start import sliding_foot

    ph = SimpleNamespace(t0=0.84, t1=0.96)
    data = SimpleNamespace(slides=({"side": "left", "t_start": 0.84, "t_end": 1.02, "distance_m": 0.029},))
    assert sliding_foot(ph, data).startswith("the left foot slides 2.9 cm")
    data.slides = ({"side": "left", "t_start": 0.84, "t_end": 1.02, "distance_m": 0.005},)
    assert sliding_foot(ph, data) == ""
    data.slides = ({"side": "left", "t_start": 0.92, "t_end": 1.02, "distance_m": 0.029},)  # 40 ms of 120
    assert sliding_foot(ph, data) == ""
