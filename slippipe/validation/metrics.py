"""The model against the experiment: joint angles, GRF, RCOF, slip and timing (issue 12, step 5; model.md §5).

All functions take plain arrays in SI units (rad, N, s, m) and return plain numbers; degrees
appear only in the names of the returned quantities (``*_deg``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["pearson", "rmse", "resample_window", "q_metrics", "force_metrics", "rcof_window_stats",
           "N_NORMALIZED"]

#: Points of normalized stance (0, 1, ..., 100 %).
N_NORMALIZED = 101


def pearson(a, b) -> float:
    """Pearson correlation over the finite pairs (NaN with fewer than 3 or a constant signal)."""
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    m = np.isfinite(a) & np.isfinite(b)
    if m.sum() < 3:
        return float("nan")
    a, b = a[m] - a[m].mean(), b[m] - b[m].mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b / den) if den > 0 else float("nan")


def rmse(a, b) -> float:
    """Root mean square of ``a - b`` over the finite pairs (NaN when none)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d**2))) if d.size else float("nan")


def resample_window(t, x, t0: float, t1: float, n: int = N_NORMALIZED) -> np.ndarray:
    """Resample ``x(t)`` on ``n`` points of the normalized window ``[t0, t1]`` (linear; NaN outside the data).

    Parameters
    ----------
    t : array_like, shape (m,)
        Increasing times, s.
    x : array_like, shape (m,) or (m, k)
    t0, t1 : float
        Window, s.
    n : int

    Returns
    -------
    numpy.ndarray, shape (n,) or (n, k)
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    grid = np.linspace(t0, t1, n)
    x2 = x.reshape(len(t), -1)
    out = np.full((n, x2.shape[1]), np.nan)
    if t.size >= 2:
        inside = (grid >= t[0] - 1e-9) & (grid <= t[-1] + 1e-9)
        for j in range(x2.shape[1]):
            ok = np.isfinite(x2[:, j])
            if ok.sum() >= 2:
                out[inside, j] = np.interp(grid[inside], t[ok], x2[ok, j], left=np.nan, right=np.nan)
    return out[:, 0] if x.ndim == 1 else out


def q_metrics(model_windows, exp_windows) -> dict:
    """Joint-angle errors over normalized stance.

    Parameters
    ----------
    model_windows, exp_windows : list of numpy.ndarray, shape (101, 7)
        Matching windows (rad) of the model and the experiment, resampled on normalized
        stance (:func:`resample_window`).

    Returns
    -------
    dict
        ``q_rmse_deg`` (7), ``q_nrmse`` (7; RMSE over the experimental range), ``q_r`` (7),
        ``q_peak_timing_pct`` (7; mean absolute difference of the time of each window's
        maximum, % of stance), ``q_mean_rmse_deg`` (mean over joints), ``n_windows``.
    """
    if not model_windows:
        nan7 = [float("nan")] * 7
        return {"q_rmse_deg": nan7, "q_nrmse": nan7, "q_r": nan7, "q_peak_timing_pct": nan7,
                "q_mean_rmse_deg": float("nan"), "n_windows": 0}
    M = np.concatenate(model_windows)
    X = np.concatenate(exp_windows)
    rm = [rmse(M[:, j], X[:, j]) for j in range(7)]
    rng = [float(np.nanmax(X[:, j]) - np.nanmin(X[:, j])) if np.isfinite(X[:, j]).any() else np.nan for j in range(7)]
    peaks = []
    for mw, xw in zip(model_windows, exp_windows):
        row = []
        for j in range(7):
            a, b = mw[:, j], xw[:, j]
            if np.isfinite(a).sum() > N_NORMALIZED // 2 and np.isfinite(b).all():
                row.append(abs(int(np.nanargmax(a)) - int(np.argmax(b))) * 100.0 / (N_NORMALIZED - 1))
            else:
                row.append(np.nan)
        peaks.append(row)
    peaks = np.array(peaks)
    return {
        "q_rmse_deg": [math.degrees(v) for v in rm],
        "q_nrmse": [v / r if r and np.isfinite(r) and r > 0 else float("nan") for v, r in zip(rm, rng)],
        "q_r": [pearson(M[:, j], X[:, j]) for j in range(7)],
        "q_peak_timing_pct": [float(np.nanmean(peaks[:, j])) if np.isfinite(peaks[:, j]).any() else float("nan")
                              for j in range(7)],
        "q_mean_rmse_deg": float(np.mean([math.degrees(v) for v in rm if np.isfinite(v)]))
        if np.isfinite(rm).any() else float("nan"),
        "n_windows": len(model_windows),
    }


def force_metrics(pred, meas, *, weight_n: float) -> tuple[float, float, int]:
    """RMSE in body weights, Pearson r and the number of compared samples."""
    pred = np.asarray(pred, dtype=float)
    meas = np.asarray(meas, dtype=float)
    m = np.isfinite(pred) & np.isfinite(meas)
    return rmse(pred[m], meas[m]) / weight_n, pearson(pred[m], meas[m]), int(m.sum())


def rcof_window_stats(t, fx, fn, t0: float, t1: float, *, fn_min: float) -> tuple[float, float]:
    """Mean and peak (largest magnitude, signed) of ``F_x / F_n`` over ``[t0, t1]`` where ``F_n > fn_min``."""
    t = np.asarray(t, dtype=float)
    fx = np.asarray(fx, dtype=float)
    fn = np.asarray(fn, dtype=float)
    m = (t >= t0) & (t <= t1) & np.isfinite(fx) & np.isfinite(fn) & (fn > fn_min)
    if m.sum() < 2:
        return float("nan"), float("nan")
    r = fx[m] / fn[m]
    return float(np.mean(r)), float(r[np.argmax(np.abs(r))])
