"""Tests of slippipe.methods.filtering: zero-lag Butterworth, cutoff correction, gap filling."""

import numpy as np
import pytest
from scipy.signal import sosfreqz

from slippipe.methods.filtering import (
    FilterParameterError,
    FilterParams,
    _sos,
    clean_markers,
    design_cutoff_hz,
    fill_gaps,
    lowpass,
    valid_runs,
)

FS = 100.0


def _amplitude(y, f, t):
    """Least-squares amplitude of the f-Hz component of y."""
    a = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def test_design_cutoff_matches_winter_correction():
    # Winter (2009): C = (2**(1/2) - 1)**(1/4) = 0.802 for a 2nd-order pass run twice, applied to the
    # prewarped frequency. Closed form, so only rounding error is allowed.
    c = (2 ** 0.5 - 1) ** 0.25
    expected = FS / np.pi * np.arctan(np.tan(np.pi * 6.0 / FS) / c)
    assert design_cutoff_hz(6.0, fs_hz=FS) == pytest.approx(expected, rel=1e-12)
    assert design_cutoff_hz(6.0, fs_hz=FS) == pytest.approx(7.4309, abs=1e-4)
    # higher per-pass order needs less correction
    assert 6.0 < design_cutoff_hz(6.0, fs_hz=FS, order=8) < design_cutoff_hz(6.0, fs_hz=FS, order=4)


@pytest.mark.parametrize("order", [2, 4, 8])
@pytest.mark.parametrize("cutoff", [3.0, 6.0, 15.0])
def test_two_pass_minus_3db_exactly_at_cutoff(order, cutoff):
    # The forward-backward filter's magnitude is |H|^2 of one pass; at the requested cutoff it must be
    # 1/sqrt(2) (-3.01 dB). Evaluated from the exact frequency response: tolerance is rounding only.
    sos = _sos(cutoff, FS, order, 2)
    _, h = sosfreqz(sos, worN=[cutoff], fs=FS)
    assert abs(h[0]) ** 2 == pytest.approx(2 ** -0.5, rel=1e-9)


def test_two_pass_minus_3db_on_a_signal():
    # A long 6 Hz sinusoid through lowpass(): amplitude 1/sqrt(2). The fit excludes 1 s at each end
    # (edge transients); 0.2 % covers the residual edge effect and the finite-length fit.
    t = np.arange(0, 20, 1 / FS)
    y = lowpass(np.sin(2 * np.pi * 6.0 * t), cutoff_hz=6.0, fs_hz=FS)
    mid = slice(100, -100)
    assert _amplitude(y[mid], 6.0, t[mid]) == pytest.approx(2 ** -0.5, rel=2e-3)


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0])
def test_sinusoid_below_cutoff_passes_within_one_percent(f):
    # Gait signals (< 2 Hz fundamental) must pass a 6 Hz filter with < 1 % amplitude error.
    t = np.arange(0, 10, 1 / FS)
    x = 0.3 * np.sin(2 * np.pi * f * t + 0.4)
    y = lowpass(x, cutoff_hz=6.0, fs_hz=FS)
    mid = slice(100, -100)
    amp = _amplitude(y[mid], f, t[mid])
    assert abs(amp / 0.3 - 1) < 0.01
    # zero lag: the filtered signal is in phase (max abs difference ~ amplitude error only)
    assert np.max(np.abs(y[mid] - x[mid])) < 0.01 * 0.3


def test_lowpass_removes_noise_and_keeps_shape():
    rng = np.random.default_rng(1)
    t = np.arange(0, 5, 1 / FS)
    clean = 0.2 * np.sin(2 * np.pi * 1.0 * t)
    noisy = clean + rng.normal(0, 0.002, t.size)
    y = lowpass(noisy, cutoff_hz=6.0, fs_hz=FS)
    # white noise of sd 2 mm is cut to about sqrt(2*6/100) of its power -> ~0.7 mm; 1 mm bound
    assert np.std((y - clean)[50:-50]) < 0.001


def test_lowpass_nan_runs_are_filtered_separately():
    t = np.arange(0, 4, 1 / FS)
    x = np.sin(2 * np.pi * 1.0 * t)
    x[150:160] = np.nan  # gap
    x[300:305] = np.nan
    y = lowpass(x, cutoff_hz=6.0, fs_hz=FS)
    assert np.all(np.isnan(y[150:160])) and np.all(np.isnan(y[300:305]))
    assert np.all(np.isfinite(y[:150])) and np.all(np.isfinite(y[160:300]))
    # a run of 5 samples (<= padlen 9) is too short: NaN by default, kept with "keep"
    z = np.full(50, np.nan)
    z[10:15] = 1.0
    assert np.all(np.isnan(lowpass(z, cutoff_hz=6.0, fs_hz=FS)))
    kept = lowpass(z, cutoff_hz=6.0, fs_hz=FS, short_runs="keep")
    assert np.array_equal(kept[10:15], z[10:15])


def test_lowpass_multichannel_shape():
    x = np.random.default_rng(2).normal(size=(200, 4, 3))
    y = lowpass(x, cutoff_hz=6.0, fs_hz=FS)
    assert y.shape == x.shape
    assert np.allclose(y[:, 2, 1], lowpass(x[:, 2, 1], cutoff_hz=6.0, fs_hz=FS))


def test_filter_parameter_errors():
    with pytest.raises(FilterParameterError, match="even"):
        lowpass(np.zeros(100), cutoff_hz=6.0, fs_hz=FS, order=3)
    with pytest.raises(FilterParameterError, match="fs_hz/2"):
        lowpass(np.zeros(100), cutoff_hz=60.0, fs_hz=FS)
    with pytest.raises(FilterParameterError, match="n_passes"):
        design_cutoff_hz(6.0, fs_hz=FS, n_passes=1)
    with pytest.raises(FilterParameterError, match="short_runs"):
        lowpass(np.zeros(100), cutoff_hz=6.0, fs_hz=FS, short_runs="drop")


def test_fill_gaps_reproduces_a_cubic_exactly():
    # A not-a-knot cubic spline reproduces a cubic polynomial exactly: only rounding error.
    t = np.arange(100) / FS
    x = np.stack([1 + t - 2 * t ** 2 + 0.5 * t ** 3, -t ** 3, 0.2 * t], axis=1)[:, None, :]
    gappy = x.copy()
    gappy[40:47, 0, :] = np.nan  # 7 frames: filled
    gappy[60:72, 0, 1] = np.nan  # 12 frames (> 10): stays NaN (one component missing = marker missing)
    gappy[:3, 0, :] = np.nan     # at the start: stays NaN
    filled, mask = fill_gaps(gappy, max_gap=10, time=t)
    assert np.allclose(filled[40:47], x[40:47], atol=1e-9)
    assert mask[40:47, 0].all() and not mask[60:72, 0].any() and not mask[:3, 0].any()
    assert np.all(np.isnan(filled[60:72, 0, 1])) and np.all(np.isnan(filled[:3]))


def test_clean_markers_report():
    t = np.arange(300) / FS
    xyz = np.zeros((300, 2, 3))
    xyz[:, 0, 0] = np.sin(t)
    xyz[:, 1, 0] = np.cos(t)
    xyz[50:55, 0] = np.nan       # filled
    xyz[100:130, 0] = np.nan     # too long
    xyz[200:205, 1] = np.nan     # filled
    xyz[295:, 1] = np.nan        # edge
    out, rep = clean_markers(xyz, ["A", "B"], fs_hz=FS, params=FilterParams(), time=t)
    df = rep.to_pandas().set_index("marker")
    assert df.loc["A", "n_gaps"] == 2 and df.loc["A", "n_gaps_filled"] == 1 and df.loc["A", "n_frames_filled"] == 5
    assert df.loc["A", "longest_gap_frames"] == 30 and df.loc["A", "n_missing_after"] == 30
    assert df.loc["B", "n_gaps_unfilled"] == 1 and df.loc["B", "n_missing_after"] == 5
    assert rep.attrs["cutoff_hz"] == 6.0 and rep.attrs["order_per_pass"] == 2 and rep.attrs["max_gap_frames"] == 10
    assert rep.attrs["cutoff_design_hz"] == pytest.approx(design_cutoff_hz(6.0, fs_hz=FS))
    assert np.all(np.isfinite(out[50:55, 0])) and np.all(np.isnan(out[100:130, 0]))


def test_valid_runs():
    assert valid_runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert valid_runs(np.zeros(3, bool)) == []
