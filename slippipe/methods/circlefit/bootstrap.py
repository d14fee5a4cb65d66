"""Circle fits pooled over steps, with percentile-bootstrap intervals that resample whole steps."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from ...errors import ShapeError, SlippipeError
from .fit import (_LOSS_D2, _LOSS_RHO, _LOSS_WEIGHT, _NAN2, FLAT_ARC_RAD, MIN_ARC_RAD, CircleFit, _check_fit_options, _check_points, _fit_core,
                  _warn_conditioning)

__all__ = ["bootstrap_circle_ci", "fit_circle_steps", "fit_circle_pooled"]


def _check_steps(steps) -> list[np.ndarray]:
    if isinstance(steps, np.ndarray):
        raise ShapeError("steps must be a sequence of (n_i, 2) arrays, one per stance, not a single array")
    out = []
    for k, s in enumerate(steps):
        out.append(_check_points(s, name=f"steps[{k}]"))
    return out


def bootstrap_circle_ci(steps: Sequence[np.ndarray], *, n_boot: int = 200, ci_level: float = 0.95, seed: int = 0,
                        loss: str = "soft_l1", f_scale_m: float = 0.002, start: str = "pratt",
                        max_nfev: int = 200) -> dict:
    """Percentile bootstrap confidence intervals of a circle fit, resampling steps.

    A replicate draws ``K = len(steps)`` steps with replacement, pools their samples and refits the
    same robust geometric cost, started at the full-sample fit. It depends only on how often it drew
    each step, so there are ``C(2K - 1, K)`` distinct replicates (3 for K = 2, 10 for 3, 35 for 4,
    126 for 5, 462 for 6), each with its multinomial probability ``K! / (prod k_i! K^K)``.

    * When ``C(2K - 1, K) <= n_boot`` (K <= 5 at the default 200), every distinct replicate is fitted
      once and the interval is the exact percentile interval of that discrete distribution: the
      limit of the Monte-Carlo percentiles as the number of draws grows (lower quantile
      ``inf{v: F(v) >= q}``, the midpoint where F meets q exactly). No Monte-Carlo error, fewer fits
      than draws, and `seed` is not used.
    * Otherwise ``n_boot`` replicates are drawn (``np.random.default_rng(seed)``, the stream of the
      former per-replicate loop) and the interval is ``np.percentile`` of their circles.

    The fits are Newton steps on all replicates at once (:func:`_newton_batch`); with more than
    :data:`_KERNEL_MIN_ELEMENTS` samples x replicates the derivatives are compiled
    (:mod:`._kernels`); ``least_squares`` refits any replicate that fails.

    **n_boot = 200.** The Monte-Carlo standard error of a 2.5 % percentile from B draws is
    ``sqrt(p (1 - p) / B) / f(q_p)``; for a normal shape that is ``0.68 / sqrt(B)`` of the 95 %
    width: 4.8 % of the width at B = 200 (2.2 % at 1000), below the 5 % asked of it. Measured over
    20 seeds on 15-step treadmill fits: docs/performance.md, "kinetics".

    Parameters
    ----------
    steps : sequence of ndarray, each shape (n_i, 2)
        COP path of each stance in m, one frame for all (e.g. ankle frame).
    n_boot : int, default 200
        Number of bootstrap replicates drawn (the Monte-Carlo case); also the largest number of
        distinct replicates enumerated exactly.
    ci_level : float, default 0.95
        Confidence level, in (0, 1).
    seed : int, default 0
        Seed of the random generator (Monte-Carlo case only).
    loss : str, default "soft_l1"
        Robust loss (see :func:`fit_circle`).
    f_scale_m : float, default 0.002
        Soft margin of the robust loss, m.
    start : {"pratt", "kasa"}, default "pratt"
        Algebraic starting fit.
    max_nfev : int, default 200
        Maximum number of residual evaluations per fit.

    Returns
    -------
    dict
        ``radius_ci_m`` (2,), ``center_ci_m`` (2, 2) (rows x, y; columns
        lower, upper), ``n_boot`` (replicates that converged; in the exact case `n_boot` times the
        probability of the converged ones), ``ci_level``, ``message``, ``exact`` (bool),
        ``n_distinct`` (distinct replicates fitted). Intervals are NaN with fewer than 2 non-empty
        steps.

    Raises
    ------
    ShapeError
        If a step is not (n_i, 2).
    SlippipeError
        If an option is invalid.
    """
    return _bootstrap_ci(steps, n_boot=n_boot, ci_level=ci_level, seed=seed, loss=loss, f_scale_m=f_scale_m,
                         start=start, max_nfev=max_nfev)


def _bootstrap_ci(steps, *, n_boot, ci_level, seed, loss, f_scale_m, start, max_nfev, full=None) -> dict:
    """:func:`bootstrap_circle_ci`; `full`, when given, is the circle (cx, cy, R) of its full-sample fit.

    That fit is ``_fit_core`` on the pooled steps with the same loss, scale, start and `max_nfev`:
    ``least_squares`` is deterministic, so a caller that has just made it passes its circle instead of
    having it made twice (:func:`_fit_steps`).
    """
    f_scale_m, _, _, max_nfev = _check_fit_options(loss, f_scale_m, start, 0.0, 3, max_nfev)
    level = float(ci_level)
    if not 0.0 < level < 1.0:
        raise SlippipeError(f"ci_level must be in (0, 1), got {ci_level!r}")
    if int(n_boot) < 1:
        raise SlippipeError(f"n_boot must be >= 1, got {n_boot!r}")
    pts = [s for s in _check_steps(steps) if s.shape[0] > 0]
    if len(pts) < 2:
        return _percentile_ci(np.empty((0, 3)), level, len(pts), int(n_boot))
    if full is not None:
        x0 = np.asarray(full, dtype=float)
    else:
        fit = _fit_core(np.concatenate(pts), loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev,
                        min_arc_rad=0.0, min_samples=3)
        x0 = None if not fit.success else np.array([*fit.center_m, fit.radius_m])
    kw = dict(loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev)
    if math.comb(2 * len(pts) - 1, len(pts)) <= int(n_boot):
        counts, prob = _all_multisets(len(pts))
        fits, ok = _fit_multisets(pts, x0, counts, **kw)
        return _exact_ci(fits[ok], prob[ok], level, len(pts), int(n_boot), counts.shape[0])
    draws = _replicate_circles(pts, x0, n_boot=int(n_boot), seed=seed, **kw)
    return _percentile_ci(draws, level, len(pts), int(n_boot))


#: Longest Newton step taken, in IRLS steps (IRLS's steps shrink by 0.6-0.9 per iteration near the minimum)
_NEWTON_RATIO = 10.0

#: Points x replicates evaluated at once by the batched Gauss-Newton (bounds its memory to ~10 arrays of 8 MB).
_BATCH_ELEMENTS = 1_000_000

#: From this many samples x distinct replicates on, the derivatives are compiled (``_kernels``: no (m, n)
#: temporaries, steps not drawn skipped; ~10-20 x faster on a 15-step treadmill fit). Below it numpy
#: is as fast and numba is not imported.
_KERNEL_MIN_ELEMENTS = 200_000


def _draw_counts(n_steps: int, n_boot: int, seed: int) -> np.ndarray:
    """How often each step is drawn in each replicate, (n_boot, n_steps).

    The draws are those of the per-replicate loop this replaces (``rng.integers(0, K, size=K)`` once per
    replicate: numpy's generator gives the same stream drawn as one (n_boot, K) block).
    """
    idx = np.random.default_rng(seed).integers(0, n_steps, size=(n_boot, n_steps))
    counts = np.zeros((n_boot, n_steps), dtype=np.int64)
    np.add.at(counts, (np.arange(n_boot)[:, None], idx), 1)
    return counts


def _all_multisets(n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Every distinct replicate of `n_steps` steps drawn `n_steps` times: counts (C(2K-1, K), K) and probabilities."""
    rows = [np.bincount(c, minlength=n_steps) for c in
            itertools.combinations_with_replacement(range(n_steps), n_steps)]
    counts = np.asarray(rows, dtype=np.int64)
    log_p = (math.lgamma(n_steps + 1) - np.sum([[math.lgamma(k + 1) for k in r] for r in rows], axis=1)
             - n_steps * math.log(n_steps))
    return counts, np.exp(log_p)


def _replicate_circles(pts: list[np.ndarray], x0, *, n_boot: int, seed: int, loss: str, f_scale_m: float,
                       start: str, max_nfev: int) -> np.ndarray:
    """(radius, cx, cy) of each converged drawn replicate, in draw order, (n_ok, 3).

    Each distinct multiset among the draws is fitted once (:func:`_fit_multisets`) and the draws are
    expanded back in order.
    """
    counts = _draw_counts(len(pts), n_boot, seed)
    unique, inverse = np.unique(counts, axis=0, return_inverse=True)
    fits, ok = _fit_multisets(pts, x0, unique, loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev)
    return fits[inverse.ravel()][ok[inverse.ravel()]]


def _fit_multisets(pts: list[np.ndarray], x0, unique: np.ndarray, *, loss: str, f_scale_m: float, start: str,
                   max_nfev: int) -> tuple[np.ndarray, np.ndarray]:
    """(radius, cx, cy) of the resample of each row of step counts `unique`, (u, 3), and which converged.

    The fits are the robust cost started at the full-sample circle, by Newton steps on all rows at
    once (:func:`_newton_batch`, the samples weighted by how often their step was drawn, which is the
    cost of the pooled resample); ``least_squares`` (:func:`_fit_core`) where that fails.
    """
    fits = np.full((unique.shape[0], 3), np.nan)
    ok = np.zeros(unique.shape[0], dtype=bool)
    if x0 is not None:
        p = np.concatenate(pts)
        step_of = np.repeat(np.arange(len(pts)), [s.shape[0] for s in pts])
        if p.shape[0] * unique.shape[0] >= _KERNEL_MIN_ELEMENTS:
            chunks = [slice(0, unique.shape[0])]
            offsets = np.concatenate([[0], np.cumsum([s.shape[0] for s in pts])]).astype(np.int64)
        else:
            chunk = max(1, _BATCH_ELEMENTS // p.shape[0])
            chunks = [slice(lo, lo + chunk) for lo in range(0, unique.shape[0], chunk)]
            offsets = None
        for rows in chunks:
            starts = _one_step_starts(p[:, 0], p[:, 1], step_of, unique[rows], x0, loss=loss,
                                      f_scale_m=f_scale_m)
            if offsets is None:
                mult = unique[rows][:, step_of].astype(float)
                c, good = _newton_batch(p[:, 0], p[:, 1], mult, starts, loss=loss, f_scale_m=f_scale_m)
            else:
                c, good = _newton_batch(p[:, 0], p[:, 1], None, starts, loss=loss, f_scale_m=f_scale_m,
                                        deriv=_kernel_deriv(p, offsets, unique[rows], loss, f_scale_m))
            fits[rows] = c[:, [2, 0, 1]]
            ok[rows] = good
    for u in np.flatnonzero(~ok):
        sample = np.concatenate([np.repeat(s, k, axis=0) for s, k in zip(pts, unique[u]) if k])
        fit = _fit_core(sample, loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev, min_arc_rad=0.0,
                        min_samples=3, x0=x0)
        if fit.success:
            fits[u], ok[u] = (fit.radius_m, *fit.center_m), True
    return fits, ok


def _kernel_deriv(p: np.ndarray, offsets: np.ndarray, counts: np.ndarray, loss: str, f_scale_m: float):
    """The derivatives of rows `rows` of `counts` at circles `c`, by the compiled kernel (numba imported here)."""
    from ._kernels import LOSS_CODES, step_derivatives

    x, y = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    code = LOSS_CODES[loss]

    def deriv(rows, c):
        return step_derivatives(x, y, offsets, np.ascontiguousarray(counts[rows]), np.ascontiguousarray(c),
                                code, float(f_scale_m))
    return deriv


def _newton_batch(x: np.ndarray, y: np.ndarray, mult: np.ndarray | None, x0: np.ndarray, *, loss: str,
                  f_scale_m: float, max_iter: int = 100, tol: float = 1e-10,
                  deriv=None) -> tuple[np.ndarray, np.ndarray]:
    """The robust geometric circle fit of many resamples at once, by safeguarded Newton steps from `x0` ((3,) or (m, 3)).

    `mult` (m, n) holds how often each of the n samples is in each of the m resamples: row j's cost
    ``0.5 f² sum_i mult_ji rho(r_i² / f²)`` is that of its pooled resample. The gradient is exact, so
    the fit stops at the stationary point that :func:`~slippipe.methods.circlefit.fit._fit_irls` (the
    per-resample IRLS Gauss-Newton it replaces) and ``least_squares`` reach. The Newton Hessian adds
    to Gauss-Newton's ``sum rho' J Jᵀ`` the loss curvature ``2 rho'' z J Jᵀ`` (clipped so that no
    sample's term turns negative) and the residual curvature ``rho' r d²r``, so it converges in a few
    steps where IRLS, linear, takes 15-40; a Newton step that does not lower a row's cost is replaced
    by that row's IRLS step (the step of ``_fit_irls``). Same stopping rule as ``_fit_irls``
    (step <= tol (1 + |c|)), per row. `deriv(rows, c)`, when given, replaces `mult`: the derivatives
    of rows `rows` at circles `c` (the compiled kernel). Returns ((m, 3) circles (cx, cy, R), (m,)
    converged with R > 0).
    """
    if deriv is None:
        def deriv(rows, c):
            return _derivatives(x, y, mult[rows], c, loss=loss, f_scale_m=f_scale_m)
    m = np.shape(x0)[0] if np.ndim(x0) == 2 else mult.shape[0]
    c = np.broadcast_to(np.asarray(x0, dtype=float), (m, 3)).copy()
    ok = np.zeros(m, dtype=bool)
    back = np.full((m, 3), np.nan)       # each row's previous circle plus its IRLS step there
    last_cost = np.full(m, np.inf)       # each row's cost at its previous circle
    active = np.arange(m)
    for _ in range(max_iter):
        if active.size == 0:
            break
        ca = c[active]
        newton, irls, cost, solved = _steps(deriv(active, ca))
        # the last Newton step raised the cost: take the IRLS step from the previous circle instead
        uphill = np.flatnonzero(~(cost <= last_cost[active]))
        if uphill.size:
            rows = active[uphill]
            c[rows], last_cost[rows] = back[rows], np.inf
            newton[uphill], irls[uphill], cost[uphill], solved[uphill] = _steps(deriv(rows, back[rows]))
            newton[uphill] = irls[uphill]
            ca = c[active]
        last_cost[active] = cost
        back[active] = ca + irls
        # Newton only inside the basin: where its step is at most NEWTON_RATIO times the IRLS step (IRLS
        # shrinking its steps by a factor q leaves ~1/(1 - q) steps to go; far out Newton's model is wrong)
        trust = np.all(np.isfinite(newton), axis=1) & (
            np.linalg.norm(newton, axis=1) <= _NEWTON_RATIO * np.linalg.norm(irls, axis=1))
        step = np.where(trust[:, None], newton, irls)
        ca = ca + step
        good = solved & np.all(np.isfinite(ca), axis=1)
        c[active] = ca
        done = good & (np.linalg.norm(step, axis=1) <= tol * (1.0 + np.linalg.norm(ca, axis=1)))
        ok[active[done]] = ca[done, 2] > 0
        active = active[good & ~done]   # a singular or non-finite row has failed; a converged one stops
    return c, ok


def _rowdot(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", p, q)


def _derivatives(x, y, mult, c, *, loss: str, f_scale_m: float):
    """(Newton Hessian, Gauss-Newton matrix, minus the gradient, cost / (0.5 f²)) of each row at its circle `c`."""
    dx, dy = x[None, :] - c[:, 0:1], y[None, :] - c[:, 1:2]
    d = np.maximum(np.hypot(dx, dy), 1e-12)
    ux, uy = dx / d, dy / d
    r = d - c[:, 2:3]
    z = (r / f_scale_m) ** 2
    w1 = _LOSS_WEIGHT[loss](z) * mult                                   # Gauss-Newton (IRLS) weight rho'
    wg = w1 + np.maximum(2.0 * _LOSS_D2[loss](z) * z * mult, -w1)      # + loss curvature, kept >= 0
    wc = w1 * r / d                                                     # residual curvature (I - u uᵀ) / d
    wr = w1 * r
    grad = np.stack([_rowdot(wr, ux), _rowdot(wr, uy), wr.sum(axis=1)], axis=1)   # minus the gradient
    gauss = _normal_matrix(w1, ux, uy)
    newton = _normal_matrix(wg, ux, uy)
    newton[:, 0, 0] += _rowdot(wc, uy * uy)
    newton[:, 1, 1] += _rowdot(wc, ux * ux)
    newton[:, 0, 1] -= _rowdot(wc, ux * uy)
    newton[:, 1, 0] = newton[:, 0, 1]
    return newton, gauss, grad, _rowdot(_LOSS_RHO[loss](z), mult)


def _steps(derivatives):
    """(Newton step, IRLS step, cost / (0.5 f²), IRLS system solved) of each row, from its `derivatives`."""
    newton, gauss, grad, cost = derivatives
    irls_step, solved = _solve3(gauss, grad)
    newton_step, _ = _solve3(newton, grad)
    return newton_step, irls_step, cost, solved


def _one_step_starts(x, y, step_of, counts, x0, *, loss: str, f_scale_m: float) -> np.ndarray:
    """Each resample's first Newton step from `x0`, from per-step sums: (m, 3) starting circles.

    At `x0` a resample's Hessian and gradient are the count-weighted sums of its steps' (the cost is a
    sum over samples), so one pass over the samples gives every resample's first step; from there the
    batched Newton steps need 2-3 passes instead of 5-10. Rows whose step is not finite start at `x0`.
    """
    ind = (step_of[None, :] == np.arange(counts.shape[1])[:, None]).astype(float)
    h, gauss, grad, _ = _derivatives(x, y, ind, np.asarray(x0, dtype=float)[None, :], loss=loss, f_scale_m=f_scale_m)
    cf = counts.astype(float)
    step, solved = _solve3(np.einsum("uk,kij->uij", cf, h), cf @ grad)
    irls, _ = _solve3(np.einsum("uk,kij->uij", cf, gauss), cf @ grad)
    # as in _newton_batch: a Newton step longer than _NEWTON_RATIO IRLS steps is outside its basin
    ok = solved & np.all(np.isfinite(step), axis=1) & (
        np.linalg.norm(step, axis=1) <= _NEWTON_RATIO * np.linalg.norm(irls, axis=1))
    return np.where(ok[:, None], np.asarray(x0, dtype=float)[None, :] + np.where(ok[:, None], step, 0.0), x0)


def _normal_matrix(w: np.ndarray, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
    """``sum_i w_i J_i J_iᵀ`` per row, with the circle residual's Jacobian ``J = -(ux, uy, 1)``."""
    wx, wy = w * ux, w * uy
    a = np.empty((w.shape[0], 3, 3))
    a[:, 0, 0], a[:, 1, 1], a[:, 2, 2] = _rowdot(wx, ux), _rowdot(wy, uy), w.sum(axis=1)
    a[:, 0, 1] = a[:, 1, 0] = _rowdot(wx, uy)
    a[:, 0, 2] = a[:, 2, 0] = wx.sum(axis=1)
    a[:, 1, 2] = a[:, 2, 1] = wy.sum(axis=1)
    return a


def _solve3(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve stacked 3 x 3 systems; rows whose matrix is singular get NaN and False."""
    try:
        return np.linalg.solve(a, b[:, :, None])[:, :, 0], np.ones(a.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        out, solved = np.full(b.shape, np.nan), np.zeros(a.shape[0], dtype=bool)
        for i in range(a.shape[0]):
            try:
                out[i], solved[i] = np.linalg.solve(a[i], b[i]), True
            except np.linalg.LinAlgError:
                pass
        return out, solved


def _percentile_ci(draws: np.ndarray, level: float, n_steps: int, n_boot: int) -> dict:
    """The result dict of :func:`bootstrap_circle_ci` from the replicates' (radius, cx, cy)."""
    out = {"radius_ci_m": np.array(_NAN2), "center_ci_m": np.full((2, 2), np.nan), "n_boot": 0,
           "ci_level": level, "message": "", "exact": False, "n_distinct": 0}
    if n_steps < 2:
        out["message"] = f"bootstrap over steps needs at least 2 non-empty steps, got {n_steps}"
        return out
    if draws.shape[0] == 0:
        out["message"] = "no bootstrap replicate converged"
        return out
    q = 100.0 * np.array([(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    lo_hi = np.percentile(draws, q, axis=0)  # (2, 3)
    out["radius_ci_m"] = lo_hi[:, 0].copy()
    out["center_ci_m"] = lo_hi[:, 1:].T.copy()
    out["n_boot"] = int(draws.shape[0])
    out["message"] = f"percentile bootstrap over {n_steps} steps, {draws.shape[0]}/{n_boot} replicates converged"
    out["n_distinct"] = int(np.unique(draws, axis=0).shape[0])
    return out


def _exact_quantile(values: np.ndarray, prob: np.ndarray, q: float) -> float:
    """The q-quantile of a discrete distribution: ``inf{v: F(v) >= q}``, the midpoint of the two atoms where F = q.

    That is the limit of ``np.percentile`` (linear) of B draws from it as B grows; NaN when a value
    is NaN (as ``np.percentile``: a replicate whose fit came out flat has no radius).
    """
    if np.isnan(values).any():
        return float("nan")
    order = np.argsort(values, kind="stable")
    v, cdf = values[order], np.cumsum(prob[order]) / np.sum(prob)
    i = min(int(np.searchsorted(cdf, q - 1e-12)), v.size - 1)
    if abs(cdf[i] - q) <= 1e-12 and i + 1 < v.size:
        return 0.5 * (v[i] + v[i + 1])
    return float(v[i])


def _exact_ci(fits: np.ndarray, prob: np.ndarray, level: float, n_steps: int, n_boot: int, n_distinct: int) -> dict:
    """The result dict of :func:`bootstrap_circle_ci` from every distinct replicate's (radius, cx, cy) and probability."""
    out = _percentile_ci(np.empty((0, 3)), level, n_steps, n_boot)
    out["exact"], out["n_distinct"] = True, int(n_distinct)
    if fits.shape[0] == 0:
        return out
    q = [(1.0 - level) / 2.0, (1.0 + level) / 2.0]
    lo_hi = np.array([[_exact_quantile(fits[:, j], prob, qq) for j in range(3)] for qq in q])  # (2, 3)
    out["radius_ci_m"] = lo_hi[:, 0].copy()
    out["center_ci_m"] = lo_hi[:, 1:].T.copy()
    mass = float(np.sum(prob))
    out["n_boot"] = int(round(n_boot * mass))
    out["message"] = (f"exact percentile bootstrap over {n_steps} steps: all {n_distinct} distinct replicates, "
                      f"{fits.shape[0]}/{n_distinct} converged ({100 * mass:.1f} % of the probability)")
    return out


def fit_circle_steps(steps: Sequence[np.ndarray], *, n_boot: int = 200, ci_level: float = 0.95, seed: int = 0,
                     loss: str = "soft_l1", f_scale_m: float = 0.002, start: str = "pratt",
                     min_arc_rad: float = MIN_ARC_RAD, min_samples: int = 20, max_nfev: int = 200,
                     warn_poorly_conditioned: bool = True, flat_arc_rad: float = FLAT_ARC_RAD) -> CircleFit:
    """Pooled circle fit over several steps, with bootstrap intervals over steps.

    Parameters
    ----------
    steps : sequence of ndarray, each shape (n_i, 2)
        COP path of each stance in m, all in the same frame (the ankle
        frame); NaN rows are ignored; empty steps are allowed.
    n_boot : int, default 200
        Bootstrap replicates (0 skips the bootstrap; intervals stay NaN).
    ci_level : float, default 0.95
        Confidence level of the intervals.
    seed : int, default 0
        Seed of ``np.random.default_rng``.
    loss : str, default "soft_l1"
        Robust loss (see :func:`fit_circle`).
    f_scale_m : float, default 0.002
        Soft margin of the robust loss, m.
    start : {"pratt", "kasa"}, default "pratt"
        Algebraic starting fit.
    min_arc_rad : float, default 30 deg (0.5236 rad)
        Shortest well-conditioned arc, rad.
    min_samples : int, default 20
        Fewest samples of a well-conditioned fit.
    max_nfev : int, default 200
        Maximum number of residual evaluations per fit.
    warn_poorly_conditioned : bool, default True
        Warn when the pooled fit fails or is poorly conditioned.
    flat_arc_rad : float, default 5 deg (0.0873 rad)
        Arcs shorter than this are flat: radius, centre and intervals are
        NaN (see the module docstring, "Conditioning").

    Returns
    -------
    CircleFit
        The pooled fit, with ``n_steps`` (non-empty steps), ``radius_ci_m``,
        ``center_ci_m``, ``ci_level`` and ``n_boot``.

    Raises
    ------
    ShapeError
        If a step is not (n_i, 2).
    SlippipeError
        If an option is invalid.

    Warns
    -----
    SlippipeWarning
        If the pooled fit failed or is poorly conditioned.
    """
    return _fit_steps(steps, n_boot=n_boot, ci_level=ci_level, seed=seed, loss=loss, f_scale_m=f_scale_m,
                      start=start, min_arc_rad=min_arc_rad, min_samples=min_samples, max_nfev=max_nfev,
                      warn_poorly_conditioned=warn_poorly_conditioned, stacklevel=4, flat_arc_rad=flat_arc_rad)


def _fit_steps(steps, *, n_boot, ci_level, seed, loss, f_scale_m, start, min_arc_rad, min_samples, max_nfev,
               warn_poorly_conditioned, stacklevel, flat_arc_rad=FLAT_ARC_RAD) -> CircleFit:
    """Implementation of :func:`fit_circle_steps`; `stacklevel` points warnings at the public caller."""
    if not 0.0 < float(ci_level) < 1.0:
        raise SlippipeError(f"ci_level must be in (0, 1), got {ci_level!r}")
    f_scale_m, min_arc_rad, min_samples, max_nfev = _check_fit_options(
        loss, f_scale_m, start, min_arc_rad, min_samples, max_nfev, flat_arc_rad)
    if int(n_boot) < 0:
        raise SlippipeError(f"n_boot must be >= 0, got {n_boot!r}")
    pts = [s for s in _check_steps(steps) if s.shape[0] > 0]
    pooled = np.concatenate(pts) if pts else np.empty((0, 2))
    fit = _fit_core(pooled, loss=loss, f_scale_m=f_scale_m, start=start, max_nfev=max_nfev,
                    min_arc_rad=min_arc_rad, min_samples=min_samples, flat_arc_rad=float(flat_arc_rad))
    fit = replace(fit, n_steps=len(pts), ci_level=float(ci_level))
    if fit.success and int(n_boot) > 0 and not fit.well_conditioned:
        # an arc too short to fix the radius has no meaningful interval (replicates wander along the
        # nearly flat valley of the cost); say so instead of spending the bootstrap on it
        what = "flat" if fit.conditioning == "flat" else "poorly conditioned"
        fit = replace(fit, message=fit.message + f"; bootstrap skipped: fit {what}")
    elif fit.success and int(n_boot) > 0:
        # the bootstrap's start is this fit's circle: its own fit of the pooled steps differs only in the
        # limits that classify it (min_arc_rad 0, min_samples 3, flat_arc_rad the default), and a well
        # conditioned fit is not flat under the default limit either
        same = float(flat_arc_rad) == FLAT_ARC_RAD
        ci = _bootstrap_ci(pts, n_boot=n_boot, ci_level=ci_level, seed=seed, loss=loss, f_scale_m=f_scale_m,
                           start=start, max_nfev=max_nfev,
                           full=np.array([*fit.center_m, fit.radius_m]) if same else None)
        msg = fit.message + ("; " + ci["message"] if ci["message"] else "")
        fit = replace(fit, radius_ci_m=ci["radius_ci_m"], center_ci_m=ci["center_ci_m"], n_boot=ci["n_boot"],
                      message=msg)
    if warn_poorly_conditioned:
        _warn_conditioning(fit, f" over {len(pts)} steps", stacklevel=stacklevel)
    return fit


def fit_circle_pooled(groups: Mapping[str, Sequence[np.ndarray]] | Sequence[Sequence[np.ndarray]], *,
                      n_boot: int = 200, ci_level: float = 0.95, seed: int = 0, loss: str = "soft_l1",
                      f_scale_m: float = 0.002, start: str = "pratt", min_arc_rad: float = MIN_ARC_RAD,
                      min_samples: int = 20, max_nfev: int = 200,
                      warn_poorly_conditioned: bool = True, flat_arc_rad: float = FLAT_ARC_RAD) -> CircleFit:
    """Circle fit pooled over trials (and feet): the subject's foot geometry.

    All steps of all groups are pooled; the bootstrap resamples steps (not
    trials), as in :func:`fit_circle_steps`. Left and right COP paths can be
    pooled because both ankle frames have x toward the toes and y up.

    Parameters
    ----------
    groups : mapping of str to sequence of ndarray, or sequence of sequences
        Per trial (or per trial and foot), the COP path of each stance, each
        of shape (n_i, 2), m, ankle frame.
    **options
        ``n_boot``, ``ci_level``, ``seed``, ``loss``, ``f_scale_m``, ``start``, ``min_arc_rad``,
        ``min_samples``, ``max_nfev``, ``warn_poorly_conditioned``, ``flat_arc_rad``: as in
        :func:`fit_circle_steps` (same defaults).

    Returns
    -------
    CircleFit
        The pooled fit with bootstrap intervals.

    Raises
    ------
    ShapeError, SlippipeError
        As :func:`fit_circle_steps` (and the same warning).
    """
    values = groups.values() if isinstance(groups, Mapping) else groups
    steps = [s for g in values for s in g]
    return _fit_steps(steps, n_boot=n_boot, ci_level=ci_level, seed=seed, loss=loss, f_scale_m=f_scale_m,
                      start=start, min_arc_rad=min_arc_rad, min_samples=min_samples, max_nfev=max_nfev,
                      warn_poorly_conditioned=warn_poorly_conditioned, stacklevel=4, flat_arc_rad=flat_arc_rad)
