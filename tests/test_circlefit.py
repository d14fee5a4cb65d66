"""Tests of slippipe.methods.circlefit: algebraic and robust geometric circle fits, bootstrap over steps."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from slippipe.methods.circlefit import (
    CircleFit,
    arc_span,
    bootstrap_circle_ci,
    fit_circle,
    fit_circle_kasa,
    fit_circle_pooled,
    fit_circle_pratt,
    fit_circle_steps,
)
from slippipe.errors import ShapeError, SlippipeError, SlippipeWarning

R = 0.22
C = np.array([0.015, 0.096])


def arc(rng, *, span_deg=70.0, n=400, noise=0.0, mid_deg=-90.0, radius=R, centre=C):
    """Points on an arc around the lowest point of the circle (the sole), with white noise."""
    th = np.deg2rad(rng.uniform(mid_deg - span_deg / 2, mid_deg + span_deg / 2, n))
    p = centre + radius * np.column_stack([np.cos(th), np.sin(th)])
    return p + rng.normal(0.0, noise, p.shape) if noise else p


def radial_outliers(rng, p, *, fraction, lo=0.02, hi=0.05, two_sided=True, centre=C):
    """Move a fraction of the points radially by lo..hi m (inwards, or both ways)."""
    q = p.copy()
    k = rng.random(len(q)) < fraction
    u = (q[k] - centre) / np.linalg.norm(q[k] - centre, axis=1)[:, None]
    sign = rng.choice([-1.0, 1.0], k.sum()) if two_sided else -np.ones(k.sum())
    q[k] += u * (sign * rng.uniform(lo, hi, k.sum()))[:, None]
    return q


# ---------------------------------------------------------------------------
# algebraic fits


@pytest.mark.parametrize("fit", [fit_circle_kasa, fit_circle_pratt])
@pytest.mark.parametrize("span_deg", [15.0, 60.0, 359.0])
def test_algebraic_fits_exact_on_noise_free_arcs(fit, span_deg):
    rng = np.random.default_rng(1)
    p = arc(rng, span_deg=span_deg, n=50, radius=0.3, centre=np.array([-1.2, 4.5]))
    centre, radius = fit(p)
    # exact data: only rounding, amplified by the short arc's conditioning (15 deg: ~1e-12 relative)
    assert radius == pytest.approx(0.3, rel=1e-9)
    np.testing.assert_allclose(centre, [-1.2, 4.5], atol=1e-9)


def test_pratt_is_unbiased_where_kasa_is_not():
    # 40 deg arc, 3 mm noise, 200 points, 100 replications: Kasa's radius is known to be biased low on
    # short arcs (here by ~7 cm); Pratt's mean is within its standard error (1.3 mm) of the truth.
    rng = np.random.default_rng(0)
    kasa, pratt = [], []
    for _ in range(100):
        p = arc(rng, span_deg=40.0, n=200, noise=0.003)
        kasa.append(fit_circle_kasa(p)[1])
        pratt.append(fit_circle_pratt(p)[1])
    assert np.mean(kasa) < R - 0.05
    assert abs(np.mean(pratt) - R) < 3 * np.std(pratt) / np.sqrt(100) + 1e-3


def test_algebraic_fits_degenerate_inputs():
    line = np.column_stack([np.linspace(0, 1, 20), 2 * np.linspace(0, 1, 20)])
    for fit in (fit_circle_kasa, fit_circle_pratt):
        c, r = fit(line)
        assert np.isnan(r) and np.all(np.isnan(c))
        c, r = fit(line[:2])
        assert np.isnan(r)
        c, r = fit(np.ones((5, 2)))
        assert np.isnan(r)
    with pytest.raises(ShapeError, match=r"\(n, 2\)"):
        fit_circle_pratt(np.zeros((5, 3)))


# ---------------------------------------------------------------------------
# geometric fit


def test_geometric_fit_matches_brute_force_least_squares():
    # independent reference: Nelder-Mead on the plain sum of squared geometric distances
    rng = np.random.default_rng(4)
    p = arc(rng, span_deg=50.0, n=150, noise=0.004)
    fit = fit_circle(p, loss="linear")

    def cost(x):
        return np.sum((np.hypot(p[:, 0] - x[0], p[:, 1] - x[1]) - x[2]) ** 2)

    ref = minimize(cost, x0=[0.0, 0.0, 0.3], method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000, "maxfev": 40000})
    # both minimise the same smooth function; Nelder-Mead stops at ~1e-7 m here
    np.testing.assert_allclose([*fit.center_m, fit.radius_m], ref.x, atol=1e-6)
    assert fit.cost == pytest.approx(0.5 * cost(ref.x), rel=1e-6)
    assert fit.success and fit.n_iter >= 1 and fit.method == "pratt+geometric(linear)"


def test_robust_fit_recovers_circle_with_outliers_within_2mm():
    # 1 mm noise on a 70 deg arc of 1000 points (one stance at 1 kHz), 5 % radial outliers 2-5 cm either
    # way; 10 seeds. Measured: largest error 0.9 mm (1.9 mm over 30 seeds); least squares median 2.9 mm.
    errs, errs_ls = [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        p = radial_outliers(rng, arc(rng, n=1000, noise=0.001), fraction=0.05)
        for loss, out in (("soft_l1", errs), ("linear", errs_ls)):
            f = fit_circle(p, loss=loss)
            out.append(max(abs(f.radius_m - R), *np.abs(f.center_m - C)))
    assert max(errs) < 0.002
    # and the robust loss matters: ordinary least squares is several times worse
    assert np.median(errs_ls) > 3 * np.median(errs)


def test_robust_fit_beats_least_squares_with_one_sided_outliers():
    # 5 % outliers all 2-5 cm inside the circle (the worst case for a non-redescending loss): measured
    # radius errors over 20 seeds, soft-L1 median 0.6 mm (max 1.2 mm), least squares median 2.9 mm
    errs, errs_ls = [], []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        p = radial_outliers(rng, arc(rng, n=1000, noise=0.001), fraction=0.05, two_sided=False)
        errs.append(abs(fit_circle(p).radius_m - R))
        errs_ls.append(abs(fit_circle(p, loss="linear").radius_m - R))
    assert max(errs) < 0.002 and np.median(errs_ls) > 3 * np.median(errs)


def test_fit_result_fields_and_nan_rows():
    rng = np.random.default_rng(2)
    p = arc(rng, noise=0.001)
    p_nan = np.vstack([p, [[np.nan, 0.0], [0.1, np.inf]]])
    f = fit_circle(p_nan)
    assert isinstance(f, CircleFit) and f.success and f.n_samples == len(p)
    assert f.rms_m == pytest.approx(0.001 * np.sqrt(1.0), rel=0.25)  # radial part of 2-D noise: ~sigma
    assert f.median_abs_residual_m < f.rms_m
    assert np.degrees(f.arc_span_rad) == pytest.approx(70.0, abs=2.0)
    attrs = f.to_attrs()
    for key in ("radius_m", "center_m", "rms_m", "n_samples", "success", "message", "n_iter", "cost",
                "arc_span_rad", "radius_ci_m", "center_ci_m"):
        assert key in attrs
    assert attrs["success"] == 1 and isinstance(attrs["n_samples"], int) and attrs["center_m"].shape == (2,)


def test_poorly_conditioned_fits_warn_and_name_the_option():
    rng = np.random.default_rng(3)
    short = arc(rng, span_deg=20.0, n=200, noise=0.0005)
    # the text holds the limit, not the fit's own numbers: it becomes a problem line of the trial
    with pytest.warns(SlippipeWarning, match=r"^circle fit poorly conditioned \(arc span below 30 deg\); radius "
                      r"flagged as unreliable\. .*warn_poorly_conditioned=False") as rec:
        f = fit_circle(short)
    assert not any(ch.isdigit() for ch in str(rec[0].message).replace("30 deg", ""))
    assert f.success and not f.well_conditioned and f.conditioning == "poorly_conditioned"
    few = arc(rng, span_deg=90.0, n=8)
    with pytest.warns(SlippipeWarning, match=r"poorly conditioned \(8 samples, fewer than 20\)"):
        g = fit_circle(few)
    assert g.success and not g.well_conditioned and g.radius_m == pytest.approx(R, rel=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit_circle(short, warn_poorly_conditioned=False)
        fit_circle(short, min_arc_rad=np.deg2rad(10.0))  # a looser limit also silences it
    with pytest.warns(SlippipeWarning, match="at least 3 finite samples"):
        bad = fit_circle(np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert not bad.success and np.isnan(bad.radius_m) and np.all(np.isnan(bad.center_m))
    with pytest.warns(SlippipeWarning, match="collinear"):
        line = fit_circle(np.column_stack([np.linspace(0, 1, 30), np.zeros(30)]))
    assert not line.success and line.conditioning == "failed" and line.reason.startswith("failed: ")


def test_far_outliers_bounded_influence_and_arc_span():
    # a 60 deg arc and two far outliers (12 cm inside the circle, 80-110 deg beyond the arc). They have
    # high leverage: least squares is pulled by 6 cm (measured), soft-L1 only bounds their influence
    # (9 mm), Cauchy's redescending loss nearly rejects them (0.6 mm). They never count in the arc span.
    rng = np.random.default_rng(5)
    p = arc(rng, span_deg=60.0, n=300, noise=0.0005)
    far = C + 0.10 * np.array([[np.cos(0.3), np.sin(0.3)], [np.cos(-3.0), np.sin(-3.0)]])
    pts = np.vstack([p, far])
    soft, cauchy, ls = (fit_circle(pts, loss=loss) for loss in ("soft_l1", "cauchy", "linear"))
    assert abs(ls.radius_m - R) > 0.04
    assert abs(soft.radius_m - R) < 0.012
    assert abs(cauchy.radius_m - R) < 0.002
    assert np.degrees(soft.arc_span_rad) < 65.0 and np.degrees(cauchy.arc_span_rad) < 61.0
    assert np.degrees(arc_span(pts, soft.center_m)) > 180.0


def test_arc_span_wraps_around():
    c = np.zeros(2)
    ang = np.deg2rad([170.0, -170.0, 175.0])
    p = np.column_stack([np.cos(ang), np.sin(ang)])
    assert np.degrees(arc_span(p, c)) == pytest.approx(20.0)
    assert np.isnan(arc_span(p[:1], c))


def test_option_errors():
    p = arc(np.random.default_rng(0))
    with pytest.raises(SlippipeError, match="Did you mean 'soft_l1'"):
        fit_circle(p, loss="soft_11")
    with pytest.raises(SlippipeError, match="start"):
        fit_circle(p, start="taubin")
    with pytest.raises(SlippipeError, match="f_scale_m"):
        fit_circle(p, f_scale_m=-1.0)
    with pytest.raises(SlippipeError, match="min_samples"):
        fit_circle(p, min_samples=2)
    with pytest.raises(SlippipeError, match="ci_level"):
        fit_circle_steps([p, p], ci_level=95)
    with pytest.raises(ShapeError, match="sequence"):
        fit_circle_steps(p)


@settings(max_examples=25, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), dx=st.floats(-5, 5), dy=st.floats(-5, 5))
def test_fit_is_equivariant_under_rigid_motions(angle, dx, dy):
    rng = np.random.default_rng(7)
    p = radial_outliers(rng, arc(rng, n=200, noise=0.002), fraction=0.05)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    q = p @ rot.T + [dx, dy]
    a, b = fit_circle(p), fit_circle(q)
    # the fit is geometric: the circle moves with the points (solver tolerance ~1e-8 m)
    assert b.radius_m == pytest.approx(a.radius_m, abs=1e-7)
    np.testing.assert_allclose(b.center_m, rot @ a.center_m + [dx, dy], atol=1e-7)


# ---------------------------------------------------------------------------
# steps, pooling, bootstrap


def _steps(seed, n_steps, *, noise=0.002):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_steps):
        offset = rng.normal(0.0, 0.001, 2)  # step-to-step shift of the whole path (marker placement, sway)
        out.append(arc(rng, n=200, noise=noise, mid_deg=-90.0 + rng.normal(0.0, 5.0)) + offset)
    return out


def test_bootstrap_over_steps_is_reproducible_and_brackets_the_fit():
    steps = _steps(0, 8)
    f = fit_circle_steps(steps, n_boot=100, seed=3)
    assert f.n_steps == 8 and f.n_boot == 100 and f.ci_level == 0.95
    assert f.radius_ci_m[0] < f.radius_m < f.radius_ci_m[1]
    assert np.all(f.center_ci_m[:, 0] < f.center_m) and np.all(f.center_m < f.center_ci_m[:, 1])
    again = fit_circle_steps(steps, n_boot=100, seed=3)
    np.testing.assert_array_equal(again.radius_ci_m, f.radius_ci_m)
    other = fit_circle_steps(steps, n_boot=100, seed=4)
    assert not np.array_equal(other.radius_ci_m, f.radius_ci_m)
    ci = bootstrap_circle_ci(steps, n_boot=100, seed=3)
    np.testing.assert_array_equal(ci["radius_ci_m"], f.radius_ci_m)


def test_bootstrap_resamples_steps_not_samples():
    # The step-to-step offset (1 mm) makes samples within a step correlated; the step bootstrap sees
    # that spread, a per-sample bootstrap of 1600 samples would not. Reference: the spread of radii of
    # fits to independent 8-step data sets (30 replications) against the bootstrap interval width.
    widths, radii = [], []
    for seed in range(30):
        steps = _steps(50 + seed, 8)
        radii.append(fit_circle_steps(steps, n_boot=0).radius_m)
        if seed < 5:
            f = fit_circle_steps(steps, n_boot=100, seed=seed)
            widths.append(np.diff(f.radius_ci_m)[0])
    # a 95 % interval spans about 4 standard deviations; allow a factor 2 either way
    sd = np.std(radii)
    assert 2.0 * sd < np.median(widths) < 8.0 * sd


def test_bootstrap_needs_two_steps():
    steps = _steps(1, 1)
    f = fit_circle_steps(steps + [np.empty((0, 2))], n_boot=50)
    assert f.success and f.n_steps == 1 and f.n_boot == 0
    assert np.all(np.isnan(f.radius_ci_m)) and "at least 2 non-empty steps" in f.message


def test_pooled_fit_over_trials_equals_fit_over_all_steps():
    a, b = _steps(2, 3), _steps(3, 4)
    pooled = fit_circle_pooled({"trial-1": a, "trial-2": b}, n_boot=30, seed=0)
    flat = fit_circle_steps(a + b, n_boot=30, seed=0)
    assert pooled.n_steps == 7
    assert pooled.radius_m == flat.radius_m
    np.testing.assert_array_equal(pooled.radius_ci_m, flat.radius_ci_m)
    as_list = fit_circle_pooled([a, b], n_boot=30, seed=0)
    assert as_list.radius_m == flat.radius_m
    assert abs(pooled.radius_m - R) < 0.002


def test_pooled_fit_warns_from_the_callers_line():
    short = [arc(np.random.default_rng(k), span_deg=15.0, n=100, noise=0.0005) for k in range(3)]
    with pytest.warns(SlippipeWarning, match="over 3 steps poorly conditioned") as rec:
        fit_circle_pooled([short], n_boot=0)
    assert rec[0].filename == __file__


@pytest.mark.parametrize("loss", ["linear", "soft_l1", "huber", "cauchy", "arctan"])
def test_irls_replicate_fit_equals_least_squares(loss):
    """The bootstrap's IRLS Gauss-Newton reaches the least_squares minimum of the same robust cost."""
    from slippipe.methods.circlefit.fit import _fit_core, _fit_irls

    rng = np.random.default_rng(7)
    phi = rng.uniform(-0.5, 0.6, 400)
    pts = np.column_stack([0.015 + 0.22 * np.sin(phi), 0.096 - 0.22 * np.cos(phi)])
    pts += rng.normal(0, 0.001, pts.shape)
    pts[:12] += rng.normal(0, 0.02, (12, 2))  # outliers
    ref = _fit_core(pts, loss=loss, f_scale_m=0.002, start="pratt", max_nfev=1000, min_arc_rad=0.0, min_samples=3)
    start = np.array([ref.center_m[0] + 0.01, ref.center_m[1] - 0.01, ref.radius_m + 0.01])
    c, ok = _fit_irls(pts[:, 0], pts[:, 1], start, loss=loss, f_scale_m=0.002)
    assert ok
    # both stop at the same stationary point; least_squares' default tolerances (1e-8 relative) bound it
    assert np.allclose(c, [*ref.center_m, ref.radius_m], atol=2e-6)



def _loop_replicates(pts, x0, n_boot, seed, loss):
    """The previous bootstrap: one IRLS fit per replicate, least_squares where it fails (the reference)."""
    from slippipe.methods.circlefit.fit import _fit_core, _fit_irls

    rng = np.random.default_rng(seed)
    draws, irls_ok = [], []
    for _ in range(n_boot):
        sample = np.concatenate([pts[i] for i in rng.integers(0, len(pts), size=len(pts))])
        c, ok = _fit_irls(sample[:, 0], sample[:, 1], x0, loss=loss, f_scale_m=0.002)
        if not ok:
            fit = _fit_core(sample, loss=loss, f_scale_m=0.002, start="pratt", max_nfev=200, min_arc_rad=0.0,
                            min_samples=3, x0=x0)
            c = np.array([*fit.center_m, fit.radius_m])
        draws.append((c[2], c[0], c[1]))
        irls_ok.append(ok)
    return np.asarray(draws), np.asarray(irls_ok)


@pytest.mark.parametrize(("n_steps", "loss"), [(2, "soft_l1"), (3, "soft_l1"), (7, "soft_l1"), (4, "cauchy"),
                                               (5, "linear")])
def test_batched_bootstrap_equals_the_per_replicate_loop(n_steps, loss):
    """Same draws, same minimum per replicate: the batched fit of the distinct multisets equals the old loop."""
    from slippipe.methods.circlefit.bootstrap import _replicate_circles
    from slippipe.methods.circlefit.fit import _fit_core

    rng = np.random.default_rng(11)
    pts = [arc(rng, span_deg=60.0, n=300, noise=0.001) + rng.normal(0, 0.003, 2) for _ in range(n_steps)]
    full = _fit_core(np.concatenate(pts), loss=loss, f_scale_m=0.002, start="pratt", max_nfev=200,
                     min_arc_rad=0.0, min_samples=3)
    x0 = np.array([*full.center_m, full.radius_m])
    ref, irls_ok = _loop_replicates(pts, x0, 120, 5, loss)
    new = _replicate_circles(pts, x0, n_boot=120, seed=5, loss=loss, f_scale_m=0.002, start="pratt", max_nfev=200)
    assert new.shape == ref.shape
    # where the old IRLS converged (tol 1e-10 on the step) both stop at the same stationary point: 1e-8 m
    # covers IRLS's linear convergence (rate up to ~0.9: ~10 steps of 1e-11 m left); where it did not,
    # least_squares stopped at its default 1e-8 relative cost tolerance: 1e-4 m (~1 % of a CI width)
    np.testing.assert_allclose(new[irls_ok], ref[irls_ok], rtol=0, atol=1e-8)
    np.testing.assert_allclose(new[~irls_ok], ref[~irls_ok], rtol=0, atol=1e-4)


def test_bootstrap_draws_are_those_of_the_replicate_loop():
    """The (n_boot, K) block of draws is numpy's stream drawn K at a time, so a seed gives the old replicates."""
    from slippipe.methods.circlefit.bootstrap import _draw_counts

    rng = np.random.default_rng(9)
    loop = np.array([np.bincount(rng.integers(0, 4, size=4), minlength=4) for _ in range(50)])
    np.testing.assert_array_equal(_draw_counts(4, 50, 9), loop)


def _arc_steps(n_steps, seed=11, n=300):
    rng = np.random.default_rng(seed)
    return [arc(rng, span_deg=60.0, n=n, noise=0.001) + rng.normal(0, 0.003, 2) for _ in range(n_steps)]


@pytest.mark.parametrize("n_steps", [3, 4])
def test_exact_bootstrap_is_the_limit_of_the_drawn_one(n_steps):
    """With C(2K-1, K) <= n_boot every distinct replicate is fitted once, with its multinomial probability:
    the interval is where 40000 drawn replicates' percentiles go (their Monte-Carlo error, 0.68 / sqrt(B)
    of the width for a smooth distribution, is 0.3 %; 3 % allowed), and it does not depend on the seed."""
    from slippipe.methods.circlefit.bootstrap import _draw_counts, _fit_multisets

    pts = _arc_steps(n_steps)
    exact = bootstrap_circle_ci(pts, n_boot=200, seed=1)
    n_distinct = {3: 10, 4: 35}[n_steps]
    assert exact["exact"] and exact["n_distinct"] == n_distinct and exact["n_boot"] == 200
    assert "exact percentile bootstrap" in exact["message"]
    np.testing.assert_array_equal(bootstrap_circle_ci(pts, n_boot=200, seed=2)["radius_ci_m"], exact["radius_ci_m"])
    full = fit_circle_steps(pts, n_boot=0)
    x0 = np.array([*full.center_m, full.radius_m])
    counts = _draw_counts(n_steps, 40000, 0)
    unique, inverse = np.unique(counts, axis=0, return_inverse=True)
    fits, ok = _fit_multisets(pts, x0, unique, loss="soft_l1", f_scale_m=0.002, start="pratt", max_nfev=200)
    assert ok.all()
    drawn = np.percentile(fits[inverse.ravel()], [2.5, 97.5], axis=0)   # (2, 3): radius, cx, cy
    width = np.diff(exact["radius_ci_m"])[0]
    assert width > 0
    np.testing.assert_allclose(exact["radius_ci_m"], drawn[:, 0], rtol=0, atol=0.03 * width)
    np.testing.assert_allclose(exact["center_ci_m"], drawn[:, 1:].T, rtol=0, atol=0.03 * width)
    # one more replicate than there are distinct ones is needed for the exact case
    mc = bootstrap_circle_ci(pts, n_boot=n_distinct - 1, seed=1)
    assert not mc["exact"] and mc["n_boot"] == n_distinct - 1


def test_exact_quantile_of_a_discrete_distribution():
    """inf{v: F(v) >= q}, as np.percentile of draws in the same proportions; the midpoint where F = q."""
    from slippipe.methods.circlefit.bootstrap import _exact_quantile

    v, p = np.array([3.0, 1.0, 2.0]), np.array([0.48, 0.02, 0.5])
    sample = np.repeat(v, (p * 10000).astype(int))
    for q in (0.025, 0.5, 0.975):
        assert _exact_quantile(v, p, q) == np.percentile(sample, 100 * q)
    assert _exact_quantile(v, p, 0.01) == 1.0
    assert _exact_quantile(v, np.array([0.5, 0.025, 0.475]), 0.025) == 1.5   # F(1) = q exactly
    assert np.isnan(_exact_quantile(np.array([1.0, np.nan]), np.array([0.5, 0.5]), 0.025))


@pytest.mark.parametrize("loss", ["linear", "soft_l1", "huber", "cauchy", "arctan"])
def test_compiled_derivatives_equal_the_numpy_ones(loss):
    """The kernel sums what _derivatives sums (count-weighted samples, undrawn steps skipped): 1e-12 relative."""
    from slippipe.methods.circlefit._kernels import LOSS_CODES, step_derivatives
    from slippipe.methods.circlefit.bootstrap import _derivatives, _draw_counts

    pts = _arc_steps(6, seed=3, n=150)
    p = np.concatenate(pts)
    step_of = np.repeat(np.arange(6), 150)
    counts = _draw_counts(6, 40, 0)
    c = np.array([0.015, 0.096, 0.22]) + np.random.default_rng(0).normal(0, 0.003, (40, 3))
    ref = _derivatives(p[:, 0], p[:, 1], counts[:, step_of].astype(float), c, loss=loss, f_scale_m=0.002)
    got = step_derivatives(p[:, 0].copy(), p[:, 1].copy(), np.arange(0, 901, 150), counts, c, LOSS_CODES[loss],
                           0.002)
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))


def test_compiled_and_numpy_bootstraps_agree(monkeypatch):
    """Same draws and minima whether the derivatives are compiled or not (both stop at tol 1e-10 on the step)."""
    import slippipe.methods.circlefit.bootstrap as boot

    pts = _arc_steps(7)
    monkeypatch.setattr(boot, "_KERNEL_MIN_ELEMENTS", 0)
    compiled = boot.bootstrap_circle_ci(pts, n_boot=60, seed=4)
    monkeypatch.setattr(boot, "_KERNEL_MIN_ELEMENTS", 10**15)
    plain = boot.bootstrap_circle_ci(pts, n_boot=60, seed=4)
    assert not compiled["exact"] and compiled["n_boot"] == plain["n_boot"] == 60
    np.testing.assert_allclose(compiled["radius_ci_m"], plain["radius_ci_m"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled["center_ci_m"], plain["center_ci_m"], rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------------------------
# conditioning: flat arcs store NaN, short arcs are flagged, the standard error grows like 1/span^2
# ----------------------------------------------------------------------------------------------
NOISE = 0.0001   # 0.1 mm white noise on each coordinate (see test_arc_of_known_radius_conditioning)
N_ARC = 400


def _chernov_rel_se(span_rad, *, noise=NOISE, n=N_ARC, radius=R):
    """Small-arc relative standard error of the radius: sqrt(720) sigma / (sqrt(n) R span^2).

    Fitting y = a + b x + (k/2) x^2 to n points spread evenly over a chord of half-length h = R span/2
    gives var(k) = 45 sigma^2 / (n h^4) = 720 sigma^2 / (n R^4 span^4), and sigma_R / R = sigma_k R.
    """
    return np.sqrt(720.0) * noise / (np.sqrt(n) * radius * span_rad ** 2)


def _check_attrs_consistent(fit):
    a = fit.to_attrs()
    from slippipe.methods.circlefit import CONDITIONING

    assert a["conditioning"] in CONDITIONING
    assert a["well_conditioned"] == int(a["conditioning"] == "well_conditioned")
    assert a["arc_span_deg"] == pytest.approx(np.degrees(a["arc_span_rad"]), rel=1e-12)
    assert (a["reason"] == "") == bool(a["well_conditioned"])
    assert not any(ch.isdigit() for ch in a["reason"].replace("30 deg", "").replace("5 deg", "")
                   .replace("2 standard errors", ""))
    if a["conditioning"] in ("flat", "failed"):
        for key in ("radius_m", "center_m", "start_radius_m", "start_center_m", "radius_se_m", "center_se_m",
                    "radius_ci_m", "center_ci_m"):
            assert np.all(np.isnan(a[key])), key
    else:
        assert np.isfinite(a["radius_m"]) and np.all(np.isfinite(a["center_m"])) and a["radius_se_m"] > 0
    return a


@pytest.mark.parametrize("span_deg", [2.0, 10.0, 45.0, 120.0])
def test_arc_of_known_radius_conditioning(span_deg):
    """R = 0.22 m arcs with 0.1 mm noise: 2 deg is flat (NaN, with the reason), the others recover R.

    On a short arc the noise bends the fitted circle either way: the curvature k = 1/R has the standard
    error sqrt(720) sigma / (sqrt(n) R^2 span^2) (formula below), 2.3 /m here for 2 deg (k = 4.5 /m),
    so the arc span measured at the fitted centre, span * R * k, scatters by +-1 deg around 2 deg and
    stays below the 5 deg limit (3 standard errors). With 0.5 mm it would scatter by +-5 deg: such an
    arc is as often bent into a short "determined" circle as not, which is why a fit's own arc span is
    only an estimate of how flat its samples are.

    The tolerance on the radius is 4 standard errors. The standard error is checked against the
    spread of the radius over 20 noise draws (the radius_se_m the fit reports must be within a factor
    0.6-1.6 of it: 20 draws estimate a standard deviation to +-16 %, so +-2.5 of their errors), and on
    the short arcs (10 and 45 deg) also against the analytic small-arc formula within 25 %.
    """
    fits = [fit_circle(arc(np.random.default_rng(100 + k), span_deg=span_deg, n=N_ARC, noise=NOISE),
                       warn_poorly_conditioned=False) for k in range(20)]
    for f in fits:
        _check_attrs_consistent(f)
    f = fits[0]
    if span_deg < 5.0:
        # the sagitta of a 2 deg arc of 0.22 m is 0.03 mm, a third of the noise: no radius is determined
        assert all(g.conditioning == "flat" for g in fits)
        assert f.success and f.reason.startswith("flat (") and "radius and centre undetermined" in f.reason
        assert np.isnan(f.radius_m) and np.all(np.isnan(f.center_m)) and np.isnan(f.start_radius_m)
        assert np.isfinite(f.arc_span_rad) and np.isfinite(f.rms_m) and f.rms_m < 2 * NOISE
        # its residuals are those of the straight line, not of wherever the solver stopped along the valley
        g = fit_circle(arc(np.random.default_rng(100), span_deg=span_deg, n=N_ARC, noise=NOISE), start="kasa",
                       warn_poorly_conditioned=False)
        assert g.conditioning == "flat" and g.reason == f.reason
        assert (g.rms_m, g.median_abs_residual_m, g.cost) == pytest.approx(
            (f.rms_m, f.median_abs_residual_m, f.cost), rel=1e-9)
        with pytest.warns(SlippipeWarning, match=r"^circle fit flat \("):
            fit_circle(arc(np.random.default_rng(100), span_deg=span_deg, n=N_ARC, noise=NOISE))
        return
    want = "poorly_conditioned" if span_deg < 30.0 else "well_conditioned"
    assert all(g.conditioning == want for g in fits)
    radii = np.array([g.radius_m for g in fits])
    se = np.array([g.radius_se_m for g in fits])
    assert np.all(np.abs(radii - R) < 4.0 * se), (radii, se)
    spread = np.std(radii, ddof=1)
    assert 0.6 < np.median(se) / spread < 1.6, (np.median(se), spread)
    if span_deg <= 45.0:
        assert np.median(se) / R == pytest.approx(_chernov_rel_se(np.deg2rad(span_deg)), rel=0.25)
    # the arc length (span times radius) is well determined even where the radius is not (uniform random
    # angles: the extreme samples lie within ~1 % of the arc's ends)
    assert f.arc_span_rad * f.radius_m == pytest.approx(np.deg2rad(span_deg) * R, rel=0.03)


def test_flat_limit_is_the_stated_arc_span():
    """Noise-free arcs: 4.9 deg is flat by the limit alone (the data would fix R), 5.1 deg is kept."""
    from slippipe.methods.circlefit import FLAT_ARC_RAD, MIN_ARC_RAD

    assert np.degrees(FLAT_ARC_RAD) == pytest.approx(5.0) and np.degrees(MIN_ARC_RAD) == pytest.approx(30.0)
    th = np.deg2rad(np.linspace(-90 - 2.45, -90 + 2.45, 200))
    below = fit_circle(C + R * np.column_stack([np.cos(th), np.sin(th)]), warn_poorly_conditioned=False)
    assert below.conditioning == "flat" and np.isnan(below.radius_m)
    assert below.reason == "flat (arc span below 5 deg); radius and centre undetermined, stored as NaN"
    th = np.deg2rad(np.linspace(-90 - 2.55, -90 + 2.55, 200))
    above = fit_circle(C + R * np.column_stack([np.cos(th), np.sin(th)]), warn_poorly_conditioned=False)
    assert above.conditioning == "poorly_conditioned" and above.radius_m == pytest.approx(R, rel=1e-6)
    # the limit is an option; 0 keeps every determined fit
    kept = fit_circle(C + R * np.column_stack([np.cos(th), np.sin(th)]), warn_poorly_conditioned=False,
                      flat_arc_rad=np.deg2rad(6.0))
    assert kept.conditioning == "flat"
    with pytest.raises(SlippipeError, match="flat_arc_rad"):
        fit_circle(C + R * np.column_stack([np.cos(th), np.sin(th)]), flat_arc_rad=-1.0)


def test_standard_error_grows_like_one_over_span_squared():
    """Same noise and sample count, span 10 -> 20 deg: the radius standard error drops by 4 (+-15 %)."""
    se = {}
    for span in (10.0, 20.0):
        se[span] = np.median([fit_circle(arc(np.random.default_rng(k), span_deg=span, n=N_ARC, noise=NOISE),
                                         warn_poorly_conditioned=False).radius_se_m for k in range(5)])
    assert se[10.0] / se[20.0] == pytest.approx(4.0, rel=0.15)


def test_flat_steps_have_no_bootstrap_interval():
    steps = [arc(np.random.default_rng(k), span_deg=2.0, n=200, noise=NOISE) for k in range(4)]
    f = fit_circle_steps(steps, n_boot=50, warn_poorly_conditioned=False)
    a = _check_attrs_consistent(f)
    assert a["conditioning"] == "flat" and f.n_boot == 0 and "bootstrap skipped: fit flat" in f.message
    # a poorly conditioned fit keeps its radius but is not bootstrapped either (its replicates would be flat)
    steps = [arc(np.random.default_rng(k), span_deg=15.0, n=200, noise=NOISE) for k in range(4)]
    g = fit_circle_steps(steps, n_boot=50, warn_poorly_conditioned=False)
    assert g.conditioning == "poorly_conditioned" and np.isfinite(g.radius_m) and np.all(np.isnan(g.radius_ci_m))
    # a well-conditioned one is
    steps = [arc(np.random.default_rng(k), span_deg=60.0, n=200, noise=NOISE) for k in range(4)]
    h = fit_circle_steps(steps, n_boot=50)
    assert h.well_conditioned and h.n_boot == 50 and h.radius_ci_m[0] < h.radius_m < h.radius_ci_m[1]
    _check_attrs_consistent(h)


# ----------------------------------------------------------------------------------------------
# the foot circle needs a foot-fixed origin (slippipe.gait.kinetics.foot_fixed_ankle)
# ----------------------------------------------------------------------------------------------
def _rolling_foot(n=300, marker_offset_shank=(0.0, 0.003)):
    """A circular foot (R, C in the foot frame: origin ankle, x heel->toe) rolling without slip on y = 0.

    Returns the lab COP (the contact point), the true ankle centre, heel and toe markers, and an ankle
    estimate that carries a static offset in the *shank* frame (as a malleolus marker's skin offset does),
    the shank turning 0.4 rad relative to the foot over the stance.
    """
    phi = np.linspace(0.35, -0.45, n)  # foot pitch, toes up positive: heel strike to push-off
    x_c = 0.5 - R * (phi - phi[0])     # rolling: the circle centre advances by R per radian
    centre = np.column_stack([x_c, np.full(n, R), np.zeros(n)])
    cop = np.column_stack([x_c, np.zeros(n), np.zeros(n)])

    def rot(a, v):
        v = np.asarray(v, dtype=float)
        return np.column_stack([np.cos(a) * v[0] - np.sin(a) * v[1], np.sin(a) * v[0] + np.cos(a) * v[1],
                                np.full(np.shape(a), v[2] if v.size > 2 else 0.0)])

    ankle = centre - rot(phi, (C[0], C[1], 0.0))
    heel = ankle + rot(phi, (-0.07, -0.05, 0.0))
    toe = ankle + rot(phi, (0.17, -0.05, 0.0))
    shank = phi * 0.5 + np.linspace(-0.2, 0.2, n)  # shank angle: the ankle flexes by 0.4 rad over stance
    ankle_est = ankle + rot(shank, (*marker_offset_shank, 0.0))
    return cop, ankle, heel, toe, ankle_est


def _radius_in_foot_frame(cop, ankle, heel, toe):
    from slippipe.frames import foot_frames, to_local

    return fit_circle(to_local(foot_frames(ankle, heel, toe), cop)[:, :2]).radius_m


def test_foot_circle_with_a_foot_fixed_ankle_is_exact_despite_a_shank_borne_offset():
    from slippipe.gait.kinetics import foot_fixed_ankle

    cop, ankle, heel, toe, est = _rolling_foot()
    # the true centre gives the circle exactly (noise-free: rounding and the fit's tolerance only)
    assert _radius_in_foot_frame(cop, ankle, heel, toe) == pytest.approx(R, abs=1e-6)
    # a 3 mm offset along the shank, riding on it, used as the foot's origin, stretches the COP path: +3.0 mm
    r_est = _radius_in_foot_frame(cop, est, heel, toe)
    assert abs(r_est - R) > 0.002
    # the same estimate made foot-fixed (its median in the heel-toe frame): a rigid frame, the exact radius
    fixed = foot_fixed_ankle(est, heel, toe)
    assert _radius_in_foot_frame(cop, fixed, heel, toe) == pytest.approx(R, abs=1e-6)
    # the fixed point lies within the offset (3 mm) of the true centre, and is the truth when there is none
    assert np.max(np.linalg.norm(fixed - ankle, axis=1)) <= 0.003 + 1e-9
    _, ankle0, heel0, toe0, est0 = _rolling_foot(marker_offset_shank=(0.0, 0.0))
    assert np.allclose(foot_fixed_ankle(est0, heel0, toe0), ankle0, atol=1e-12)


def test_foot_fixed_ankle_gaps_and_shapes():
    from slippipe.gait.kinetics import foot_fixed_ankle

    _, ankle, heel, toe, est = _rolling_foot(n=50)
    est[10:20] = np.nan  # the ankle estimate is missing: the fixed point still exists where heel and toe do
    heel[40:] = np.nan
    out = foot_fixed_ankle(est, heel, toe)
    assert np.all(np.isfinite(out[:40])) and np.all(np.isnan(out[40:]))
    assert np.all(np.isnan(foot_fixed_ankle(np.full_like(est, np.nan), heel, toe)))
    with pytest.raises(ShapeError):
        foot_fixed_ankle(est[:, :2], heel, toe)
