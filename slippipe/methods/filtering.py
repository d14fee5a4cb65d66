"""Zero-lag Butterworth low-pass filtering and gap filling of marker data.

Filter order convention
-----------------------
``order`` is the order of the whole zero-lag filter, as in Winter (2009,
*Biomechanics and Motor Control of Human Movement*, 4th ed., §3.4.4): a
"4th-order zero-lag Butterworth" is a 2nd-order Butterworth run forwards and
then backwards. So each pass has order ``n = order // 2`` and ``order`` must
be even. (``scipy.signal.butter(N=4)`` with ``sosfiltfilt`` would be
``order=8`` here.) The default is ``order=4``, ``cutoff_hz=6``.

Cutoff correction for two passes
--------------------------------
One pass of an n-th order digital Butterworth designed (bilinear transform
with prewarping) for a cutoff ``f_d`` has the squared magnitude response
``|H|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi f_d / fs))^(2n))``, so its
-3 dB point is ``f_d``. Running it ``p`` times multiplies the attenuation:
``|H|^p = 2^(-1/2)`` where ``(tan(pi f / fs) / tan(pi f_d / fs))^(2n) =
2^(1/p) - 1``. To put the -3 dB point of the whole filter at the requested
``cutoff_hz`` = f_c, the single pass is designed at

    tan(pi f_d / fs) = tan(pi f_c / fs) / C,    C = (2^(1/p) - 1)^(1 / (2n))

(Winter 2009, Eq. 3.23 uses C = (2^(1/p) - 1)^(1/4) for his n = 2; Robertson
& Dowling 2003, *J Electromyogr Kinesiol* 13:569-573). For ``p = 2`` and
``n = 2``, ``C = 0.802``: a 6 Hz zero-lag filter at 100 Hz uses a 7.43 Hz
single-pass design, and the combined filter is at -3 dB (amplitude
1/sqrt(2)) exactly at 6 Hz (up to the finite length of the signal).

Gaps
----
Gaps are NaN. :func:`fill_gaps` fills interior gaps of at most ``max_gap``
frames (default 10) of each marker with a cubic spline through all its
visible frames (:class:`scipy.interpolate.CubicSpline`, not-a-knot ends);
longer gaps and gaps at the start or end of the recording stay NaN.
:func:`lowpass` then filters each contiguous run of finite samples
separately (a filter must not run across a gap). A run too short for the
filter's edge padding (``<= padlen`` samples, 9 for ``order=4``) cannot be
filtered: with ``short_runs="nan"`` (default) it is set to NaN, with
``"keep"`` it is left unfiltered. Both counts are in the gap report.

Cutoff by residual analysis
---------------------------
``cutoff_hz="residual"`` chooses the cutoff of each marker from its own data
by Winter's residual analysis (Winter 2009, §3.4.4.3; Winter, Sidwall &
Hobson 1974). The residual ``R(f) = sqrt(mean((x - x_f)^2))`` between the
marker and its filtered version is computed for cutoffs ``f`` on a grid. At
cutoffs well above the signal's bandwidth only (white) noise is removed and
``R`` falls on a straight line; its intercept ``a`` at ``f = 0`` estimates
the noise RMS. The chosen cutoff is the lowest grid frequency with
``R(f) <= a``: the distortion of the signal then equals the noise that is
let through (found by bisection on a 0.25 Hz grid). The line is fitted over ``0.2 fs .. 0.4 fs`` (20-40 Hz at
100 Hz, well above the 6-10 Hz bandwidth of gait markers: Winter 2009
§3.4.4.3). The residual of a marker is taken over its three coordinates
together, so the cutoff does not change when the lab frame is turned. A
fixed 6 Hz cutoff suits the slow markers of the trunk and pelvis, but it
distorts the fast ones (heel, toe, ankle and knee in swing and at the
impacts: on simulated walks with known truth it loses up to 1.2 degrees of
swing knee flexion on noise-free markers). Each marker's cutoff and noise
estimate are in the gap report (``cutoff_hz``, ``noise_rms``).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShapeError, SlippipeError
from ..trial import Table

__all__ = [
    "FilterParams",
    "design_cutoff_hz",
    "lowpass",
    "fill_gaps",
    "clean_markers",
    "valid_runs",
    "estimate_cutoff_residual",
    "estimate_cutoffs_residual",
    "parse_cutoff",
    "ResidualCutoff",
    "FilterParameterError",
]

#: Value of ``FilterParams.cutoff_hz`` that selects the per-marker residual analysis.
RESIDUAL = "residual"


class FilterParameterError(SlippipeError, ValueError):
    """A filter parameter is out of its allowed range."""


@dataclass(frozen=True)
class FilterParams:
    """Filtering and gap-filling parameters.

    Parameters
    ----------
    cutoff_hz : float, "residual" or None, default 6.0
        -3 dB frequency of the whole zero-lag filter, Hz; ``"residual"``
        chooses it per marker by Winter's residual analysis
        (:func:`estimate_cutoff_residual`, bounded by
        ``residual_bounds_hz``); None disables filtering.
    order : int, default 4
        Order of the whole zero-lag filter (even; each pass has ``order//2``).
    n_passes : int, default 2
        Passes (forward + backward = 2); only 2 is zero-lag and supported.
    max_gap : int, default 10
        Longest gap (frames) filled by cubic spline.
    short_runs : {"nan", "keep"}, default "nan"
        What to do with runs too short to filter.
    residual_bounds_hz : tuple of float, default (4.0, 15.0)
        With ``cutoff_hz="residual"``, the per-marker cutoff is clipped to
        this range, Hz: below 4 Hz the residual's crossing is found for
        markers that barely move (the signal is then mostly offset and
        noise), above 15 Hz for markers whose signal reaches the noise
        region; both bounds are outside the 5.5-12.5 Hz that the analysis gives
        for the markers of the simulated walks (0.5 mm noise).
    """

    cutoff_hz: float | str | None = 6.0
    order: int = 4
    n_passes: int = 2
    max_gap: int = 10
    short_runs: str = "nan"
    residual_bounds_hz: tuple[float, float] = (4.0, 15.0)

    def __post_init__(self):
        c = self.cutoff_hz
        if isinstance(c, str):
            if c != RESIDUAL:
                raise FilterParameterError(f"cutoff_hz must be a frequency in Hz, {RESIDUAL!r} or None, got {c!r}")
        elif c is not None and not (float(c) > 0):
            raise FilterParameterError(f"cutoff_hz must be > 0 Hz, {RESIDUAL!r} or None, got {c!r}")
        lo, hi = (float(v) for v in self.residual_bounds_hz)
        if not (0 < lo <= hi):
            raise FilterParameterError(f"residual_bounds_hz must be (low, high) with 0 < low <= high, "
                                       f"got {self.residual_bounds_hz!r}")

    @property
    def residual(self) -> bool:
        """True when the cutoff is chosen per marker by residual analysis."""
        return isinstance(self.cutoff_hz, str)

    def to_attrs(self, *, fs_hz: float | None = None) -> dict[str, object]:
        """Parameters as a dict for HDF5 attributes.

        Parameters
        ----------
        fs_hz : float, optional
            Sampling rate (Hz); when given, the single-pass design cutoff is
            included as ``cutoff_design_hz``.

        Returns
        -------
        dict
        """
        out: dict[str, object] = {
            "filter": "butterworth low-pass, zero-lag (forward-backward, scipy sosfiltfilt)",
            "cutoff_hz": float("nan") if self.cutoff_hz is None or self.residual else float(self.cutoff_hz),
            "cutoff_method": "none" if self.cutoff_hz is None else ("residual" if self.residual else "fixed"),
            "order_total": int(self.order),
            "order_per_pass": int(self.order // 2),
            "n_passes": int(self.n_passes),
            "cutoff_correction": "C=(2**(1/n_passes)-1)**(1/(2*order_per_pass)); tan(pi f_d/fs)=tan(pi f_c/fs)/C",
            "gap_fill": "cubic spline (scipy CubicSpline, not-a-knot) over visible frames",
            "max_gap_frames": int(self.max_gap),
            "short_runs": self.short_runs,
        }
        if self.residual:
            out["residual_analysis"] = ("Winter 2009 3.4.4.3: per marker (3 coordinates pooled), noise line fitted "
                                        "over 0.2-0.4 fs, lowest cutoff on a 0.25 Hz grid with residual <= its "
                                        "intercept; per-marker cutoff_hz and noise_rms in the gap report")
            out["residual_bounds_hz"] = [float(v) for v in self.residual_bounds_hz]
        if fs_hz is not None and self.cutoff_hz is not None and not self.residual:
            out["fs_hz"] = float(fs_hz)
            out["cutoff_design_hz"] = design_cutoff_hz(self.cutoff_hz, fs_hz=fs_hz, order=self.order,
                                                       n_passes=self.n_passes)
        return out


def parse_cutoff(value) -> float | str | None:
    """A cutoff option as given on a command line or in a config file, for ``FilterParams(cutoff_hz=...)``.

    Parameters
    ----------
    value : str, float or None
        ``"residual"`` (any case), a positive frequency in Hz (number or
        text), or None / ``"none"`` for no filtering.

    Returns
    -------
    float, "residual" or None

    Raises
    ------
    FilterParameterError
        If `value` is none of these, with the allowed forms.
    """
    if value is None:
        return None
    if isinstance(value, str):
        v = value.strip().lower()
        if v == RESIDUAL:
            return RESIDUAL
        if v == "none":
            return None
        try:
            value = float(v)
        except ValueError:
            raise FilterParameterError(f"cutoff: expected {RESIDUAL!r}, a frequency in Hz (e.g. 6) or 'none', "
                                       f"got {value!r}") from None
    f = float(value)
    if not (np.isfinite(f) and f > 0):
        raise FilterParameterError(f"cutoff: a frequency must be > 0 Hz, got {value!r}; or use {RESIDUAL!r}")
    return f


def _check(cutoff_hz: float, fs_hz: float, order: int, n_passes: int) -> None:
    if not (isinstance(order, (int, np.integer)) and order >= 2 and order % 2 == 0):
        raise FilterParameterError(
            f"order must be an even integer >= 2 (order of the whole zero-lag filter), got {order!r}"
        )
    if n_passes != 2:
        raise FilterParameterError(f"n_passes must be 2 (forward + backward), got {n_passes!r}")
    if not (fs_hz > 0):
        raise FilterParameterError(f"fs_hz must be > 0, got {fs_hz!r}")
    if not (0 < cutoff_hz < fs_hz / 2):
        raise FilterParameterError(
            f"cutoff_hz must be in (0, fs_hz/2) = (0, {fs_hz / 2:g}) Hz, got {cutoff_hz!r}"
        )


def design_cutoff_hz(cutoff_hz: float, *, fs_hz: float, order: int = 4, n_passes: int = 2) -> float:
    """Single-pass design cutoff that puts the zero-lag -3 dB point at ``cutoff_hz``.

    Parameters
    ----------
    cutoff_hz : float
        Wanted -3 dB frequency of the whole (multi-pass) filter, Hz.
    fs_hz : float
        Sampling rate, Hz.
    order : int, default 4
        Order of the whole zero-lag filter (each pass ``order // 2``).
    n_passes : int, default 2
        Number of passes.

    Returns
    -------
    float
        Cutoff (Hz) to give ``scipy.signal.butter`` for one pass; larger than
        ``cutoff_hz`` and below ``fs_hz / 2``.

    Raises
    ------
    FilterParameterError
        If a parameter is out of range.
    """
    _check(cutoff_hz, fs_hz, order, n_passes)
    n = order // 2
    c = (2.0 ** (1.0 / n_passes) - 1.0) ** (1.0 / (2.0 * n))
    return float(fs_hz / np.pi * np.arctan(np.tan(np.pi * cutoff_hz / fs_hz) / c))


def _sos(cutoff_hz: float, fs_hz: float, order: int, n_passes: int) -> np.ndarray:
    return _sos_cached(float(cutoff_hz), float(fs_hz), int(order), int(n_passes)).copy()


@functools.lru_cache(maxsize=512)
def _sos_cached(cutoff_hz: float, fs_hz: float, order: int, n_passes: int) -> np.ndarray:
    fd = design_cutoff_hz(cutoff_hz, fs_hz=fs_hz, order=order, n_passes=n_passes)
    from scipy.signal import butter   # scipy.signal is imported on first use (~0.5 s; not at CLI start-up)

    return butter(order // 2, fd, btype="low", fs=fs_hz, output="sos")


@functools.cache
def _sosfilt_kernel():
    """The compiled kernel of ``scipy.signal.sosfilt`` (the residual search calls it thousands of times), or
    None when this scipy has another layout (then the public function: the same numbers, slower).
    Imported on first use, like the rest of scipy.signal."""
    try:
        from scipy.signal._sosfilt import _sosfilt
    except ImportError:  # pragma: no cover - another scipy layout
        return None
    return _sosfilt


@functools.lru_cache(maxsize=512)
def _zi_cached(sos_bytes: bytes, n_sections: int) -> np.ndarray:
    from scipy.signal import sosfilt_zi

    return sosfilt_zi(np.frombuffer(sos_bytes, dtype=float).reshape(n_sections, 6))


def _filtfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, axis=0)`` (odd padding, default length) for float64 `x`.

    The same operations in the same order (odd extension, ``sosfilt_zi`` scaled by the first sample,
    forward pass, backward pass), so the same numbers bit for bit (tested against scipy); without
    re-solving ``sosfilt_zi`` and re-validating the arguments on every call, which is most of the cost
    for the short signals of the residual search.
    """
    kernel = _sosfilt_kernel()
    if kernel is None or x.dtype != np.float64 or x.ndim not in (1, 2):
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(sos, x, axis=0)
    sos = np.ascontiguousarray(sos, dtype=float)
    edge = _padlen(sos)
    if x.shape[0] <= edge:
        from scipy.signal import sosfiltfilt

        return sosfiltfilt(sos, x, axis=0)   # raises scipy's error
    zi = _zi_cached(sos.tobytes(), sos.shape[0])                       # (n_sections, 2)
    xt = x.reshape(x.shape[0], -1).T                                   # (k, n): signals along the last axis
    if edge > 0:
        ext = np.concatenate((2 * xt[:, :1] - xt[:, edge:0:-1], xt,
                              2 * xt[:, -1:] - xt[:, -2:-(edge + 2):-1]), axis=1)
    else:
        ext = xt
    y = np.array(ext, dtype=float, order="C")
    z = np.ascontiguousarray(zi[None, :, :] * y[:, :1, None])          # zi * x_0, per signal
    kernel(sos, y, z)
    y = np.array(y[:, ::-1], order="C")
    z = np.ascontiguousarray(zi[None, :, :] * y[:, :1, None])          # zi * y_0 of the reversed signal
    kernel(sos, y, z)
    y = y[:, ::-1]
    if edge > 0:
        y = y[:, edge:-edge]
    return np.ascontiguousarray(y.T).reshape(x.shape)


def _padlen(sos: np.ndarray) -> int:
    # scipy.signal.sosfiltfilt's default edge padding
    return 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))


def valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous runs of True as ``(start, stop)`` with ``stop`` exclusive.

    Parameters
    ----------
    valid : ndarray of bool, shape (n,)

    Returns
    -------
    list of tuple of int
    """
    v = np.asarray(valid, dtype=bool)
    d = np.diff(np.concatenate(([0], v.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def lowpass(data: np.ndarray, *, cutoff_hz: float, fs_hz: float, order: int = 4, n_passes: int = 2,
            short_runs: str = "nan") -> np.ndarray:
    """Zero-lag Butterworth low-pass along axis 0, run by run between NaN gaps.

    Parameters
    ----------
    data : ndarray, shape (n_samples, ...)
        Signals along axis 0 (any unit; returned in the same unit). Every
        trailing index (a marker coordinate, a channel) is filtered on its
        own; NaN marks missing samples.
    cutoff_hz : float
        -3 dB frequency of the whole zero-lag filter, Hz (corrected for the
        two passes, see the module docstring).
    fs_hz : float
        Sampling rate, Hz.
    order : int, default 4
        Order of the whole zero-lag filter (even; each pass ``order // 2``).
    n_passes : int, default 2
        Must be 2.
    short_runs : {"nan", "keep"}, default "nan"
        Runs of at most ``padlen`` finite samples cannot be filtered: set them
        to NaN or keep them unfiltered.

    Returns
    -------
    ndarray, same shape as ``data``
        Filtered signals; NaN where the input is NaN (and in short runs with
        ``short_runs="nan"``).

    Raises
    ------
    FilterParameterError
        If a parameter is out of range.
    """
    if short_runs not in ("nan", "keep"):
        raise FilterParameterError(f"short_runs must be 'nan' or 'keep', got {short_runs!r}")
    x = np.asarray(data, dtype=float)
    _sos(cutoff_hz, fs_hz, order, n_passes)   # checks the parameters
    flat = x.reshape(x.shape[0], -1)
    out = _lowpass_columns(flat, np.full(flat.shape[1], float(cutoff_hz)), fs_hz=fs_hz, order=order,
                           n_passes=n_passes, short_runs=short_runs)
    return out.reshape(x.shape)


def _lowpass_columns(flat: np.ndarray, cutoffs_hz: np.ndarray, *, fs_hz: float, order: int, n_passes: int,
                     short_runs: str) -> np.ndarray:
    """:func:`lowpass` of each column ``j`` of `flat` (n, c) at ``cutoffs_hz[j]``, run by run.

    Columns with the same cutoff and the same gaps are filtered together (one :func:`_filtfilt` per run):
    each column gets exactly the numbers it gets alone.
    """
    out = np.full_like(flat, np.nan)
    batches: dict[tuple, list[int]] = {}
    for j in range(flat.shape[1]):
        batches.setdefault((float(cutoffs_hz[j]), tuple(valid_runs(np.isfinite(flat[:, j])))), []).append(j)
    for (cutoff, runs), cols in batches.items():
        sos = _sos(cutoff, fs_hz, order, n_passes)
        pad = _padlen(sos)
        for a, b in runs:
            if b - a > pad:
                out[a:b, cols] = _filtfilt(sos, flat[a:b, cols])
            elif short_runs == "keep":
                out[a:b, cols] = flat[a:b, cols]
    return out


@dataclass(frozen=True)
class ResidualCutoff:
    """Result of :func:`estimate_cutoff_residual`.

    Attributes
    ----------
    cutoff_hz : float
        Chosen cutoff, Hz (clipped to the bounds); NaN when ``success`` is False.
    noise_rms : float
        Intercept of the noise line: the RMS of the noise, in the signal's unit.
    crossing_hz : float
        Where the residual meets the intercept before clipping, Hz (NaN if it
        does not within the bounds' grid).
    frequencies_hz, residuals : ndarray
        The residual ``R(f)`` where it was evaluated: the grid points the
        search visited and the noise-line fit (same unit as the signal).
    fit_range_hz : tuple of float
        Frequencies over which the noise line was fitted, Hz.
    success : bool
    message : str
    """

    cutoff_hz: float
    noise_rms: float
    crossing_hz: float
    frequencies_hz: np.ndarray
    residuals: np.ndarray
    fit_range_hz: tuple[float, float]
    success: bool
    message: str


def _residuals(x: np.ndarray, members: list[int], runs: list[tuple], f: float, fs_hz: float,
               order: int) -> dict[int, float]:
    """``R(f)`` of the signals ``x[:, i, :]`` for ``i`` in `members`, whose rows with a NaN are the same (`runs`).

    They are filtered together (one :func:`_filtfilt` per run, a column per component): each column gets
    exactly the numbers it gets alone, and each residual is reduced on its own, as for one signal.
    """
    sos = _sos(float(f), fs_hz, order, 2)
    pad = _padlen(sos)
    xs = x[:, members, :]
    y = np.full_like(xs, np.nan)
    for a, b in runs:
        if b - a > pad:
            y[a:b] = _filtfilt(sos, xs[a:b].reshape(b - a, -1)).reshape(xs[a:b].shape)
    # the rows filtered are the same for every member: each member's residuals as one contiguous block, reduced
    # over its block's rows and components together (the same sum, in the same order, as np.mean of the
    # member's own (rows, k) array)
    finite = np.all(np.isfinite(y), axis=2)
    rows = np.all(finite, axis=1)
    if not np.array_equal(finite, np.broadcast_to(rows[:, None], finite.shape)):   # a filter overflowed
        return {i: _residual(y[:, j, :], xs[:, j, :]) for j, i in enumerate(members)}
    d = np.ascontiguousarray((y - xs)[rows].transpose(1, 0, 2))
    if not d[0].size:
        return {i: np.nan for i in members}
    r = np.sqrt(np.sum(d ** 2, axis=(1, 2)) / d[0].size)
    return {i: float(r[j]) for j, i in enumerate(members)}


def _residual(y: np.ndarray, x: np.ndarray) -> float:
    """``R`` of one signal `x` (n, k) from its filtered `y`, over the rows where `y` is finite."""
    d = (y - x)[np.all(np.isfinite(y), axis=1)]
    return float(np.sqrt(np.mean(d ** 2))) if d.size else np.nan


def _residuals_at(x: np.ndarray, runs_of: list[tuple], wanted: dict[int, float], fs_hz: float,
                  order: int) -> dict[int, float]:
    """``R`` of signal ``i`` at ``wanted[i]`` Hz for every ``i``: signals wanting the same frequency and
    having the same gaps in one batch."""
    batches: dict[tuple, list[int]] = {}
    for i, f in wanted.items():
        batches.setdefault((f, runs_of[i]), []).append(i)
    out: dict[int, float] = {}
    for (f, runs), members in batches.items():
        out.update(_residuals(x, members, list(runs), f, fs_hz, order))
    return out


def estimate_cutoff_residual(data: np.ndarray, *, fs_hz: float, order: int = 4,
                             bounds_hz: tuple[float, float] = (4.0, 15.0), step_hz: float = 0.25,
                             fit_range_frac: tuple[float, float] = (0.2, 0.4)) -> ResidualCutoff:
    """Low-pass cutoff of one signal by Winter's residual analysis.

    ``R(f) = sqrt(mean((x - x_f)^2))`` over all finite samples and all
    components, with ``x_f`` the zero-lag filter of :func:`lowpass` at ``f``.
    A straight line is fitted to ``R`` over ``fit_range_frac * fs_hz``; its
    intercept ``a`` is the noise RMS. The cutoff is the lowest grid frequency
    in ``bounds_hz`` with ``R(f) <= a`` (Winter 2009, §3.4.4.3), found by
    bisection (``R`` falls as ``f`` rises), or the upper bound when ``R``
    stays above ``a`` there.

    Parameters
    ----------
    data : ndarray, shape (n_samples,) or (n_samples, k)
        One signal (k components filtered with the same cutoff, e.g. a
        marker's x, y, z in m); rows with a NaN are gaps.
    fs_hz : float
        Sampling rate, Hz.
    order : int, default 4
        Order of the whole zero-lag filter.
    bounds_hz : tuple of float, default (4.0, 15.0)
        Range the cutoff is searched in and clipped to, Hz.
    step_hz : float, default 0.25
        Grid step of the search, Hz.
    fit_range_frac : tuple of float, default (0.2, 0.4)
        Range of the noise-line fit as fractions of ``fs_hz``.

    Returns
    -------
    ResidualCutoff

    Raises
    ------
    FilterParameterError
        If a parameter is out of range.
    """
    x = np.asarray(data, dtype=float)
    return estimate_cutoffs_residual(x.reshape(x.shape[0], 1, -1), fs_hz=fs_hz, order=order, bounds_hz=bounds_hz,
                                     step_hz=step_hz, fit_range_frac=fit_range_frac)[0]


def estimate_cutoffs_residual(signals: np.ndarray, *, fs_hz: float, order: int = 4,
                              bounds_hz: tuple[float, float] = (4.0, 15.0), step_hz: float = 0.25,
                              fit_range_frac: tuple[float, float] = (0.2, 0.4)) -> list[ResidualCutoff]:
    """:func:`estimate_cutoff_residual` of many signals at once, with the same results bit for bit.

    The signals are searched in step: at each frequency, the signals that need it and have the same
    gaps are filtered together, which saves the per-call cost of many short filters (issue 28).

    Parameters
    ----------
    signals : ndarray, shape (n_samples, n_signals, k)
        ``signals[:, i, :]`` is one signal of k components (a marker's x, y, z in m); rows with a
        NaN are its gaps.
    fs_hz, order, bounds_hz, step_hz, fit_range_frac
        As for :func:`estimate_cutoff_residual`.

    Returns
    -------
    list of ResidualCutoff
        One per signal, in order.

    Raises
    ------
    FilterParameterError
        If a parameter is out of range.
    """
    x = np.asarray(signals, dtype=float)
    if x.ndim != 3:
        raise ShapeError(f"signals must be (n_samples, n_signals, k), got shape {x.shape}")
    lo, hi = (float(v) for v in bounds_hz)
    f0, f1 = (float(v) * fs_hz for v in fit_range_frac)
    if not (0 < lo <= hi and step_hz > 0 and 0 < f0 < f1):
        raise FilterParameterError(f"bounds_hz {bounds_hz!r}, step_hz {step_hz!r} and fit_range_frac "
                                   f"{fit_range_frac!r} must be increasing and positive")
    f1 = min(f1, 0.45 * fs_hz)
    hi_grid = min(hi, f0)
    fit_f = np.linspace(f0, f1, 9)
    grid = np.arange(lo, hi_grid + 1e-9, step_hz)
    m = x.shape[1]
    runs_of = [tuple(valid_runs(np.all(np.isfinite(x[:, i, :]), axis=1))) for i in range(m)]
    r_fit = np.full((m, fit_f.size), np.nan)
    for q, f in enumerate(fit_f):
        for i, r in _residuals_at(x, runs_of, {i: f for i in range(m)}, fs_hz, order).items():
            r_fit[i, q] = r
    fitted = [i for i in range(m) if np.all(np.isfinite(r_fit[i]))]
    intercepts = {i: np.polyfit(fit_f, r_fit[i], 1)[1] for i in fitted}
    caches, below = _bisect_in_step(x, runs_of, grid, intercepts, fs_hz, order)
    return [_residual_result(r_fit[i].copy(), fit_f, (f0, f1), grid, hi_grid, lo, hi, intercepts.get(i),
                             caches.get(i, {}), below.get(i)) for i in range(m)]


def _bisect_in_step(x: np.ndarray, runs_of: list[tuple], grid: np.ndarray, intercepts: dict[int, float],
                    fs_hz: float, order: int) -> tuple[dict[int, dict], dict[int, int | None]]:
    """For each signal ``i`` of `intercepts`: the lowest grid index with ``R <= intercepts[i]`` (None when
    ``R`` stays above it at the top of the grid), by bisection (``R`` falls as ``f`` rises), and the ``R``
    evaluated on the way (``{grid index: R}``). The signals bisect together, one step each per round."""
    caches: dict[int, dict] = {i: {} for i in intercepts}
    below: dict[int, int | None] = {}
    # per signal: [lo, hi, started]; a signal starts by evaluating the top of the grid
    state = {i: [0, grid.size - 1, False] for i in intercepts} if grid.size else {}
    for i in intercepts:
        if not grid.size:
            below[i] = None
    while state:
        wanted: dict[int, int] = {}
        for i in list(state):
            idx = _next_index(state[i], caches[i], intercepts[i], below, i)
            if idx is None:
                del state[i]
            else:
                wanted[i] = idx
        if not wanted:
            break
        got = _residuals_at(x, runs_of, {i: float(grid[k]) for i, k in wanted.items()}, fs_hz, order)
        for i, k in wanted.items():
            caches[i][k] = got[i]
    return caches, below


def _next_index(st: list, cache: dict, intercept: float, below: dict, i: int) -> int | None:
    """Advance one signal's bisection through what is known; the next grid index to evaluate, or None
    when it is done (its answer then in ``below[i]``)."""
    lo_i, hi_i, started = st
    if not started:
        if hi_i not in cache:
            return hi_i
        st[2] = True
        if cache[hi_i] > intercept:
            below[i] = None
            return None
    while lo_i < hi_i:
        mid = (lo_i + hi_i) // 2
        if mid not in cache:
            st[0], st[1] = lo_i, hi_i
            return mid
        if cache[mid] <= intercept:
            hi_i = mid
        else:
            lo_i = mid + 1
    st[0], st[1] = lo_i, hi_i
    below[i] = lo_i
    return None


def _residual_result(r_fit: np.ndarray, fit_f: np.ndarray, fit_range: tuple[float, float], grid: np.ndarray,
                     hi_grid: float, lo: float, hi: float, intercept: float | None, cache: dict,
                     below: int | None) -> ResidualCutoff:
    """One signal's :class:`ResidualCutoff` from its noise line and its bisection."""
    nan = float("nan")
    if intercept is None:
        return ResidualCutoff(nan, nan, nan, fit_f, r_fit, fit_range, False,
                              "too few samples between gaps to filter")
    idx = np.array(sorted(cache), dtype=int)
    freqs = np.concatenate([grid[idx], fit_f])
    res = np.concatenate([np.array([cache[i] for i in idx]), r_fit])
    if not intercept > 0:
        return ResidualCutoff(nan, float(intercept), nan, freqs, res, fit_range, False,
                              f"noise line has a non-positive intercept ({intercept:.3g}): no noise estimate")
    if below is not None:
        crossing = float(grid[below])
        msg = f"residual meets the noise RMS {intercept:.3g} at {crossing:g} Hz"
    else:
        crossing = nan
        msg = f"residual above the noise RMS {intercept:.3g} up to {hi_grid:g} Hz: upper bound used"
    cutoff = float(np.clip(crossing, lo, hi)) if np.isfinite(crossing) else hi
    return ResidualCutoff(cutoff, float(intercept), crossing, freqs, res, fit_range, True, msg)


def _gaps(valid: np.ndarray) -> list[tuple[int, int]]:
    return valid_runs(~np.asarray(valid, dtype=bool))


def fill_gaps(data: np.ndarray, *, max_gap: int = 10, time: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fill short interior NaN gaps with a cubic spline.

    A sample of a marker is missing when any of its trailing components is
    NaN (for ``(n, 3)`` data: a marker frame), and a gap is a run of missing
    samples. Interior gaps of at most ``max_gap`` samples are filled with a
    cubic spline (not-a-knot) through all visible samples of that signal;
    longer gaps and gaps touching the first or last sample stay NaN. Signals
    with fewer than 4 visible samples are not filled.

    Parameters
    ----------
    data : ndarray, shape (n_samples, ...) or (n_samples, n_signals, k)
        Signals along axis 0. With 3 dimensions each ``data[:, i, :]`` is one
        signal of ``k`` components (a marker).
    max_gap : int, default 10
        Longest gap filled, in samples.
    time : ndarray, shape (n_samples,), optional
        Sample times (s); default ``arange(n_samples)``.

    Returns
    -------
    filled : ndarray, same shape as ``data``
        Copy with the short gaps filled.
    filled_mask : ndarray of bool, shape (n_samples, n_signals)
        True at samples that were filled.

    Raises
    ------
    ShapeError
        If ``time`` does not match ``data``.
    """
    x = np.array(data, dtype=float, copy=True)
    n = x.shape[0]
    t = np.arange(n, dtype=float) if time is None else np.asarray(time, dtype=float)
    if t.shape != (n,):
        raise ShapeError(f"time must be ({n},), got {t.shape}")
    if max_gap < 0:
        raise FilterParameterError(f"max_gap must be >= 0, got {max_gap!r}")
    from scipy.interpolate import CubicSpline   # imported on first use (~0.4 s; not when a cutoff is checked)

    sig = x.reshape(n, -1, x.shape[-1]) if x.ndim == 3 else x.reshape(n, -1, 1)
    filled = np.zeros((n, sig.shape[1]), dtype=bool)
    for i in range(sig.shape[1]):
        valid = np.all(np.isfinite(sig[:, i, :]), axis=1)
        if valid.sum() < 4 or valid.all():
            continue
        fill_idx = [np.arange(a, b) for a, b in _gaps(valid) if a > 0 and b < n and b - a <= max_gap]
        if not fill_idx:
            continue
        idx = np.concatenate(fill_idx)
        spline = CubicSpline(t[valid], sig[valid, i, :], axis=0)
        sig[idx, i, :] = spline(t[idx])
        filled[idx, i] = True
    return sig.reshape(x.shape), filled


def clean_markers(
    xyz: np.ndarray,
    labels: Sequence[str],
    *,
    fs_hz: float,
    params: FilterParams = FilterParams(),
    time: np.ndarray | None = None,
) -> tuple[np.ndarray, Table]:
    """Fill short gaps, then low-pass filter, marker trajectories.

    Parameters
    ----------
    xyz : ndarray, shape (n_frames, n_markers, 3)
        Marker positions in m, lab frame; NaN where not seen.
    labels : sequence of str
        One label per marker (for the report).
    fs_hz : float
        Frame rate, Hz.
    params : FilterParams, default FilterParams()
        Cutoff, order, maximum gap, short-run policy.
    time : ndarray, shape (n_frames,), optional
        Frame times (s), for the spline.

    Returns
    -------
    xyz_clean : ndarray, shape (n_frames, n_markers, 3)
        Gap-filled, filtered positions in m, lab frame.
    report : Table
        One row per marker: ``marker``, ``n_frames``, ``n_missing`` (before),
        ``n_gaps``, ``n_gaps_filled``, ``n_frames_filled``,
        ``n_gaps_unfilled`` (too long or at an edge), ``longest_gap_frames``,
        ``n_frames_short_run`` (set NaN or kept unfiltered, too short to
        filter), ``n_missing_after``, ``cutoff_hz`` (the marker's cutoff, Hz;
        NaN unfiltered) and ``noise_rms`` (residual analysis's noise
        estimate, m, pooled over the 3 coordinates; NaN otherwise).

    Raises
    ------
    ShapeError
        If ``xyz`` is not (n_frames, n_markers, 3) with one label per marker.
    """
    x = np.asarray(xyz, dtype=float)
    if x.ndim != 3 or x.shape[2] != 3 or x.shape[1] != len(labels):
        raise ShapeError(f"xyz must be (n_frames, {len(labels)}, 3), got {x.shape}")
    n = x.shape[0]
    valid0 = np.all(np.isfinite(x), axis=2)
    filled, fmask = fill_gaps(x, max_gap=params.max_gap, time=time)
    valid1 = np.all(np.isfinite(filled), axis=2)
    cutoffs = np.full(x.shape[1], np.nan)
    noise = np.full(x.shape[1], np.nan)
    if params.residual:
        rcs = estimate_cutoffs_residual(filled, fs_hz=fs_hz, order=params.order, bounds_hz=params.residual_bounds_hz)
        for i, rc in enumerate(rcs):
            noise[i] = rc.noise_rms
            # a marker too short or too gappy for the analysis gets the upper bound (the least smoothing)
            cutoffs[i] = rc.cutoff_hz if rc.success else float(params.residual_bounds_hz[1])
        out = _lowpass_columns(filled.reshape(n, -1), np.repeat(cutoffs, x.shape[2]), fs_hz=fs_hz,
                               order=params.order, n_passes=params.n_passes,
                               short_runs=params.short_runs).reshape(filled.shape)
        pad = _padlen(_sos(float(params.residual_bounds_hz[1]), fs_hz, params.order, params.n_passes))
    elif params.cutoff_hz is not None:
        out = lowpass(filled, cutoff_hz=params.cutoff_hz, fs_hz=fs_hz, order=params.order,
                      n_passes=params.n_passes, short_runs=params.short_runs)
        pad = _padlen(_sos(params.cutoff_hz, fs_hz, params.order, params.n_passes))
        cutoffs[:] = float(params.cutoff_hz)
    else:
        out = filled
        pad = -1
    valid2 = np.all(np.isfinite(out), axis=2)
    cols: dict[str, list] = {k: [] for k in (
        "marker", "n_frames", "n_missing", "n_gaps", "n_gaps_filled", "n_frames_filled", "n_gaps_unfilled",
        "longest_gap_frames", "n_frames_short_run", "n_missing_after", "cutoff_hz", "noise_rms")}
    for i, lab in enumerate(labels):
        gaps = _gaps(valid0[:, i])
        n_short = sum(b - a for a, b in valid_runs(valid1[:, i]) if b - a <= pad)
        n_filled_gaps = sum(1 for a, b in gaps if fmask[a, i])
        cols["marker"].append(str(lab))
        cols["n_frames"].append(n)
        cols["n_missing"].append(int((~valid0[:, i]).sum()))
        cols["n_gaps"].append(len(gaps))
        cols["n_gaps_filled"].append(n_filled_gaps)
        cols["n_frames_filled"].append(int(fmask[:, i].sum()))
        cols["n_gaps_unfilled"].append(len(gaps) - n_filled_gaps)
        cols["longest_gap_frames"].append(max((b - a for a, b in gaps), default=0))
        cols["n_frames_short_run"].append(int(n_short))
        cols["n_missing_after"].append(int((~valid2[:, i]).sum()))
        cols["cutoff_hz"].append(float(cutoffs[i]))
        cols["noise_rms"].append(float(noise[i]))
    floats = ("cutoff_hz", "noise_rms")
    table = Table(
        columns={k: (np.array(v, dtype=str) if k == "marker" else
                     np.array(v, dtype=float if k in floats else np.int64)) for k, v in cols.items()},
        units={k: ("" if k == "marker" else "Hz" if k == "cutoff_hz" else "m" if k == "noise_rms" else "1")
               for k in cols},
        attrs=params.to_attrs(fs_hz=fs_hz),
    )
    return out, table
