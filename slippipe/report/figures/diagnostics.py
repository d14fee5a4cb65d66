"""Diagnostic figures: clock sync of the shoe force log and the gait-event timeline per foot and source."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from ._base import SIDE_COLOR, _el, _figure_axes, _note, _styled, shade_phases


# ------------------------------------------------------------------------------------------------
# sync diagnostics and event timeline
# ------------------------------------------------------------------------------------------------

@_styled
def plot_sync(info: Mapping, *, matches: Mapping[str, np.ndarray] | None = None,
              lag_s: np.ndarray | None = None, correlation: np.ndarray | None = None) -> Figure:
    """Clock-sync diagnostics: the correlation peak and the residuals of the matched events.

    Parameters
    ----------
    info : mapping
        /sync attributes: ``method``, ``offset_s``, ``drift_ppm``, ``offset_uncertainty_s``, ``quality``,
        ``success``, ``message``.
    matches : mapping of str to ndarray, optional
        Matched events: ``t_mocap`` (s), ``residual`` (s), optionally ``correlation``, ``foot``.
    lag_s, correlation : ndarray, shape (k,), optional
        A stored cross-correlation curve (lag in s, normalized correlation).

    Returns
    -------
    Figure
    """
    xcorr = lag_s is not None and correlation is not None and len(lag_s)
    peaks = not xcorr and matches is not None and "correlation" in matches and len(matches["correlation"])
    # one kept figure per kind of panel (a): only the peaks' panel slants its tick labels
    fig, (ax1, ax2) = _figure_axes(f"sync/{'xcorr' if xcorr else 'peaks' if peaks else 'none'}", 7.0, 2.8,
                                   dict(left=0.62, bottom=0.75, top=0.5, wspace=0.3), nrows=1, ncols=2)
    off = float(info.get("offset_s", np.nan))
    unc = float(info.get("offset_uncertainty_s", np.nan))
    if xcorr:
        _el(ax1.plot(lag_s, correlation, "-", color="k", lw=1.0), "xcorr")
        if np.isfinite(off):
            ax1.axvline(off, color="#d62728", lw=1.0, label=f"offset {off:+.4f} s")
        ax1.set_xlabel("lag (s)")
        ax1.set_ylabel("correlation (1)")
        ax1.legend(frameon=False)
        ax1.set_title("(a) cross-correlation", loc="left")
    elif peaks:
        c = np.asarray(matches["correlation"], float)
        feet = [str(x) for x in matches.get("foot", [""] * len(c))]
        _el(list(ax1.bar(np.arange(len(c)), c, width=0.5, color=[SIDE_COLOR.get(f, "0.4") for f in feet])),
            "correlation_peaks")
        ax1.set_xticks(np.arange(len(c)), [f"{i + 1} {f}" for i, f in enumerate(feet)], rotation=45, ha="right")
        ax1.set_ylim(min(0.0, float(np.nanmin(c)) - 0.05), 1.02)
        ax1.set_ylabel("correlation peak (1)")
        ax1.set_xlabel("matched contact")
        ax1.set_title("(a) correlation peak per matched contact", loc="left")
    else:
        ax1.axis("off")
        _note(ax1, "no correlation stored")
    if matches is not None and "residual" in matches and len(matches["residual"]):
        t = np.asarray(matches["t_mocap"], float)
        r = np.asarray(matches["residual"], float) * 1000
        _el(ax2.plot(t, r, "o", color="k", ms=4), "residuals")
        if np.isfinite(unc):
            _el(ax2.axhspan(-unc * 1000, unc * 1000, color="#1f77b4", alpha=0.15, lw=0,
                            label=f"offset uncertainty \u00b1{unc * 1000:.2f} ms"), "offset_uncertainty")
            ax2.legend(frameon=False, loc="upper right")
        ax2.axhline(0, color="0.4", lw=0.5)
        ax2.set_xlabel("matched event time, mocap clock (s)")
        ax2.set_ylabel("residual (ms)")
        ax2.set_title("(b) residuals of the matched events", loc="left")
    else:
        ax2.axis("off")
        _note(ax2, "no matched events stored")
    ok = bool(info.get("success", False))
    fig.suptitle(f"sync {'accepted' if ok else 'REFUSED'}: {info.get('method', '?')}, "
                 f"offset {off:+.4f} s, drift {float(info.get('drift_ppm', np.nan)):.1f} ppm, "
                 f"quality {float(info.get('quality', np.nan)):.3f}", fontsize=8)
    return fig


_KIND_MARKER = {"foot_strike": "v", "foot_off": "^", "slip_start": "*", "slip_end": "X"}
_SOURCE_ORDER = ("force", "shoe", "kinematic", "c3d")


@_styled
def plot_event_timeline(events, *, t_range: tuple[float, float] | None = None, intervals=()) -> Figure:
    """Gait events per foot and source on one time axis, so that disagreements show.

    Parameters
    ----------
    events : pandas.DataFrame
        Columns ``time`` (s), ``kind``, ``side``, ``source``.
    t_range : (float, float), optional
        Time axis limits, s.
    intervals : sequence of (str, float, float), default ()
        Phase intervals to shade.

    Returns
    -------
    Figure
    """
    rows = []
    sources = [s for s in _SOURCE_ORDER if s in set(events["source"])] + sorted(
        set(events["source"]) - set(_SOURCE_ORDER))
    for side in ("left", "right", ""):
        for src in sources:
            if ((events["side"] == side) & (events["source"] == src)).any():
                rows.append((side, src))
    fig, ax = _figure_axes("event_timeline", 7.0, 0.9 + 0.28 * max(len(rows), 2),
                           dict(left=1.15, right=1.55, bottom=0.45, top=0.25))
    ax.grid(False)
    shade_phases(ax, intervals)
    kinds_seen = set()
    for i, (side, src) in enumerate(rows):
        sel = events[(events["side"] == side) & (events["source"] == src)]
        for kind, grp in sel.groupby("kind"):
            mk = _KIND_MARKER.get(kind, "D")
            lab = (kind.replace("_", " ") if kind in _KIND_MARKER
                   else f"C3D '{kind[:12]}{'...' if len(kind) > 12 else ''}'")
            _el(ax.plot(grp["time"], np.full(len(grp), i), mk, color=SIDE_COLOR.get(side, "0.3"), ms=6,
                        mfc="none" if kind == "foot_off" else SIDE_COLOR.get(side, "0.3"),
                        label=lab if lab not in kinds_seen else None),
                kind if kind in _KIND_MARKER else "c3d_event")
            kinds_seen.add(lab)
        ax.axhline(i, color="0.85", lw=0.5, zorder=0)
    ax.set_yticks(range(len(rows)), [f"{side or 'general'} / {src}" for side, src in rows])
    ax.set_ylim(len(rows) - 0.3, -0.7)
    if t_range is not None:
        ax.set_xlim(*t_range)
    ax.set_xlabel("time, mocap clock (s)")
    ax.set_title("gait events per foot and source", loc="left")
    if not rows:
        _note(ax, "no events")
    else:
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    return fig


