"""Anti-aliased resampling of a force log onto motion-capture frame times through a clock mapping.

Zero-phase Butterworth low-pass (order 8, ``sosfiltfilt``), then linear interpolation at the logger
times of the frames (the mapping has a fractional offset and a drift, so ``resample_poly`` does not
apply even for integer-related rates). Each finite run of the log is filtered separately; long gaps
stay NaN.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["resample_to_mocap"]


def _finite_runs(ok: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def resample_to_mocap(t_log: np.ndarray, values: np.ndarray, t_mocap: np.ndarray, sync, *,
                      cutoff_hz: float, order: int = 8) -> np.ndarray:
    """Anti-alias a log signal and sample it at motion-capture times.

    Parameters
    ----------
    t_log : ndarray, shape (n,)
        Uniform logger-clock times, s.
    values : ndarray, shape (n, ...)
        Signal on ``t_log`` (any unit); NaN in gaps.
    t_mocap : ndarray, shape (m,)
        Target times on the mocap clock, s.
    sync : SyncResult
        Clock mapping (anything with ``to_log``).
    cutoff_hz : float
        Low-pass cutoff, Hz (no filtering when it is at or above the log's
        Nyquist frequency).
    order : int, default 8
        Butterworth order (applied forward and backward: zero phase).

    Returns
    -------
    ndarray, shape (m, ...)
        Samples at ``t_mocap``; NaN outside the log, in long gaps, and in
        finite runs too short to filter.
    """
    t_log = np.asarray(t_log, dtype=float)
    x = np.asarray(values, dtype=float)
    shape = x.shape
    x2 = x.reshape(shape[0], -1)
    rate = 1.0 / float(np.median(np.diff(t_log)))
    ok = np.all(np.isfinite(x2), axis=1)
    y = np.full_like(x2, np.nan)
    if cutoff_hz < 0.5 * rate:
        sos = signal.butter(order, cutoff_hz, fs=rate, output="sos")
        padlen = 3 * (2 * len(sos) + 1)
        for a, b in _finite_runs(ok):
            if b - a > padlen:
                y[a:b] = signal.sosfiltfilt(sos, x2[a:b], axis=0)
    else:
        y[ok] = x2[ok]
    u = sync.to_log(t_mocap)
    out = np.full((u.size, x2.shape[1]), np.nan)
    valid = np.all(np.isfinite(y), axis=1)
    bad = np.interp(u, t_log, (~valid).astype(float), left=1.0, right=1.0) > 0
    yz = np.where(valid[:, None], y, 0.0)
    for j in range(x2.shape[1]):
        out[:, j] = np.interp(u, t_log, yz[:, j])
    out[bad] = np.nan
    return out.reshape((u.size,) + shape[1:])
