"""Slip figure: per slide of ``/slips``, the foot markers' track and velocity along the walking direction."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from ._base import SIDE_COLOR, _el, _figure_axes, _styled

#: Marker styles of slip start (SS) and peak sliding speed (PSS), Iraqi et al. 2018.
SS_STYLE = {"marker": "v", "color": "k", "ms": 6, "ls": "none", "zorder": 5}
PSS_STYLE = {"marker": "*", "color": "#d62728", "ms": 9, "ls": "none", "zorder": 5}


def _at(t: np.ndarray, y: np.ndarray, t0: float) -> float:
    """``y`` at time ``t0`` (linear interpolation over the finite samples; NaN outside them)."""
    ok = np.isfinite(t) & np.isfinite(y)
    if ok.sum() < 2 or not np.isfinite(t0) or t0 < t[ok][0] or t0 > t[ok][-1]:
        return float("nan")
    return float(np.interp(t0, t[ok], y[ok]))


def _slip_row(ax_x, ax_v, s: dict, letter: str) -> None:
    """One slide: track (cm from its value at SS) and velocity (m/s) of the slipping marker (and the heel)."""
    t = np.asarray(s["time"], dtype=float)
    col = SIDE_COLOR.get(s["side"], "0.3")
    markers = [("toe", "-"), ("heel", "--")] if s["contact"] == "toe" else [("heel", "-")]
    for ax in (ax_x, ax_v):
        _el(ax.axvspan(s["onset_s"], s["end_s"], color="#f4a6a6", alpha=0.45, lw=0, zorder=0), "slip_extent")
        for t0, t1, _d in s["fragments"] if len(s["fragments"]) > 1 else ():
            _el(ax.axvspan(t0, t1, ymin=0.0, ymax=0.05, color="k", lw=0), "fragments")
    lead = markers[0][0]
    for name, ls in markers:
        x = np.asarray(s[f"{name}_x"], dtype=float)
        x0 = _at(t, x, s["onset_s"])
        _el(ax_x.plot(t, (x - x0) * 100, ls, color=col, lw=1.2, label=name), f"{name}_track")
        _el(ax_v.plot(t, np.asarray(s[f"{name}_v"], dtype=float), ls, color=col, lw=1.2, label=name),
            f"{name}_velocity")
    xl = (np.asarray(s[f"{lead}_x"], float) - _at(t, np.asarray(s[f"{lead}_x"], float), s["onset_s"])) * 100
    vl = np.asarray(s[f"{lead}_v"], dtype=float)
    for ax, y in ((ax_x, xl), (ax_v, vl)):
        _el(ax.plot([s["onset_s"]], [_at(t, y, s["onset_s"])], **SS_STYLE, label="SS"), "slip_start")
        _el(ax.plot([s["peak_velocity_s"]], [_at(t, y, s["peak_velocity_s"])], **PSS_STYLE, label="PSS"),
            "peak_speed")
    _el(ax_v.plot([s["peak_velocity_s"]], [s["peak_velocity_m_s"]], "x", color="k", ms=6, zorder=6,
                  label="contact point's peak speed (/slips)"), "contact_peak")
    for ax in (ax_x, ax_v):
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_xlim(float(t[0]), float(t[-1]))
    ax_x.set_ylabel("from SS (cm)")
    ax_v.set_ylabel("velocity (m/s)")
    frag = f", {len(s['fragments'])} fragments" if len(s["fragments"]) > 1 else ""
    ax_x.set_title(f"({letter}) {s['side']} {s['contact']}, {s['direction']}, {s['phase']}: {s['class']}, "
                   f"{100 * s['distance_m']:.1f} cm{frag}", loc="left")


@_styled
def plot_slips(slips: Sequence[dict]) -> Figure:
    """Track and velocity of the slipping foot's markers around each slide (docs/slips.md).

    Parameters
    ----------
    slips : sequence of dict
        One per slide drawn: ``side``, ``contact`` (``"heel"``/``"toe"``), ``direction``, ``phase``,
        ``class``, ``distance_m`` (m, signed), ``onset_s`` (SS), ``end_s``, ``peak_velocity_s`` (PSS),
        ``peak_velocity_m_s`` (m/s, the contact point's, signed), ``fragments`` (list of (onset_s,
        end_s, distance_m)), ``time`` (k,) s, ``heel_x``, ``toe_x`` (k,) marker position along the
        walking direction (m; belt-relative on a treadmill), ``heel_v``, ``toe_v`` (k,) its velocity (m/s).

    Returns
    -------
    Figure
        One row per slide: (left) the track in cm from its value at SS, (right) the velocity in m/s;
        SS (triangle) and PSS (star) on the slipping marker's curves, the slide shaded.
    """
    n = max(len(slips), 1)
    fig, axes = _figure_axes("slips", 7.0, 0.35 + 1.55 * n,
                             dict(left=0.62, right=0.15, bottom=0.45, top=0.3, wspace=0.32, hspace=0.75 / 1.2),
                             nrows=n, ncols=2, squeeze=False)
    for k, s in enumerate(slips):
        _slip_row(axes[k, 0], axes[k, 1], s, chr(ord("a") + k))
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    shown = None
    for k, s in enumerate(slips):     # a legend on the first row, and on each row whose markers differ
        if s["contact"] != shown:
            h, lab = axes[k, 1].get_legend_handles_labels()
            axes[k, 1].legend(h, lab, loc="upper left", frameon=False, fontsize=6)
            shown = s["contact"]
    return fig
