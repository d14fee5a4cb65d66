"""Kinetics figures: COP path and rolling circle (Fig. 4a), GRF (Figs. 5, 8a-b), plate forces, RCOF (Fig. 8c)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ._base import (PAPER_FOOT_CENTRE_M, PAPER_FOOT_RADIUS_M, SIDE_COLOR, _add_note, _broken, _circle_xy, _el,
                    _figure_axes, _legend_right, _note, _styled, _thin, _time_panel, shade_phases)


# ------------------------------------------------------------------------------------------------
# Fig. 4(a): COP and the rolling circle
# ------------------------------------------------------------------------------------------------

def _cop_fits(ax, fits, frame: str) -> bool:
    """The fitted circles of one panel (dotted and starred when poorly conditioned); whether any was drawn."""
    drawn = False
    for key, fit in fits.items():
        r = float(fit.get("radius_m", np.nan))
        c = np.asarray(fit.get("center_m", [np.nan, np.nan]), dtype=float)
        if not (np.isfinite(r) and np.all(np.isfinite(c))):
            continue
        wc = bool(fit.get("well_conditioned", True))
        x, y = _circle_xy(c * 100, r * 100)
        color = "k" if key == "pooled" else SIDE_COLOR.get(key, "0.3")
        rtxt = f"{r * 100:.1f} cm" if r < 10.0 else f"{r:.3g} m"
        kind = ("circle_fit" if frame == "ankle" else "rollover_fit") + ("" if wc else "_poor")
        _el(ax.plot(x, y, "-" if wc else ":", color=color, lw=1.2, label=f"fit {key}: R = {rtxt}" + ("" if wc else "*")),
            kind)
        drawn = True
    return drawn


def _cop_panel(ax, cops, fits, frame: str, title: str, max_points: int) -> None:
    """One COP panel: the paths per foot, their circles, the ankle, limits framing the COP (not the circles)."""
    drawn = False
    for side, cop in cops.items():
        cop = np.asarray(cop, dtype=float)
        ok = np.all(np.isfinite(cop), axis=1)
        if not ok.any():
            continue
        xy = cop[ok][_thin(int(ok.sum()), max_points)] * 100.0
        _el(ax.plot(xy[:, 0], xy[:, 1], ".", ms=1.8, color=SIDE_COLOR.get(side, "0.3"), alpha=0.6),
            "cop" if frame == "ankle" else "rollover_cop")
        ax.plot([], [], "o", ms=3, color=SIDE_COLOR.get(side, "0.3"), label=f"COP {side}")
        drawn = True
    drawn = _cop_fits(ax, fits, frame) or drawn
    if frame == "ankle":
        x, y = _circle_xy(np.asarray(PAPER_FOOT_CENTRE_M) * 100, PAPER_FOOT_RADIUS_M * 100)
        _el(ax.plot(x, y, "--", color="0.6", lw=0.8, label="paper: R = 22 cm"), "paper_circle")
    ax.plot([0], [0], "k+", ms=9, mew=1.5)
    ax.plot([], [], "k+", ms=5, mew=1.2, label="ankle")
    if not drawn:
        _note(ax, "no COP samples in stance")
    ax.set_xlabel(f"x, {frame} frame (cm)")
    ax.set_ylabel(f"y, {frame} frame (cm)")
    ax.set_title(title)
    pts = [np.asarray(c, float) for c in cops.values()]
    pts = np.concatenate([p[np.all(np.isfinite(p), axis=1)] for p in pts]) * 100 if pts else np.zeros((0, 2))
    if len(pts):
        lo, hi = np.minimum(np.nanmin(pts, axis=0), 0.0), np.maximum(np.nanmax(pts, axis=0), 0.0)
        pad = 0.15 * float(max(hi - lo)) + 2.0
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.24), frameon=False, ncols=2, fontsize=6.5,
              handlelength=1.6, columnspacing=1.0)


@_styled
def plot_cop_circle(cop_ankle: Mapping[str, np.ndarray], circles: Mapping[str, Mapping],
                    *, cop_shank: Mapping[str, np.ndarray] | None = None,
                    rollover: Mapping[str, Mapping] | None = None, source: str = "plates",
                    max_points: int = 1500) -> Figure:
    """COP path in the ankle frame with the fitted circle (paper Fig. 4a), and the rollover shape.

    Parameters
    ----------
    cop_ankle : mapping of side to ndarray, shape (n, 2)
        COP in the ankle frame of that foot (x toward the toes, y up), m; NaN outside stance.
    circles : mapping of side to mapping
        Circle fit per side (and optionally ``"pooled"``): ``radius_m``, ``center_m`` (2,),
        ``rms_m``, ``well_conditioned``; a missing or failed fit has a NaN radius.
    cop_shank : mapping of side to ndarray, shape (n, 2), optional
        COP in the shank-based frame (Hansen 2004), m. Adds panel (b).
    rollover : mapping of side to mapping, optional
        Rollover circle per side (and ``"pooled"``), same keys as ``circles``.
    source : str, default "plates"
        Where the COP came from, for the title (``"plates"``, ``"shoe"``).
    max_points : int, default 1500
        COP samples drawn per side (the path is thinned evenly beyond that).

    Returns
    -------
    Figure
    """
    two = cop_shank is not None
    fig, axes = _figure_axes("cop_circle", 7.0 if two else 3.6, 3.7, dict(bottom=1.35, top=0.3, wspace=0.3), nrows=1,
                             ncols=2 if two else 1, squeeze=False)
    axes = axes[0]
    _cop_panel(axes[0], cop_ankle, circles, "ankle", f"(a) COP in the ankle frame [{source}]", max_points)
    if two:
        _cop_panel(axes[1], cop_shank, rollover or {}, "shank", f"(b) rollover shape, shank frame [{source}]",
                   max_points)
    return fig



# ------------------------------------------------------------------------------------------------
# Figs. 5, 8(a-b): GRF
# ------------------------------------------------------------------------------------------------

_GRF_LS = {"plates": "--", "shoe": ":"}


def _grf_model(ax, tm, gm, comp: int, scale: float, measured, bw, breaks) -> None:
    """The model's force on one panel; samples far outside the measured range drawn as crosses at the axis edge."""
    ym = np.asarray(gm, float)[:, 1 if comp == 1 else 0] * scale
    meas = [np.asarray(g, float)[:, comp] * scale for per in measured.values() for _, (_, g) in per.items()]
    meas = np.concatenate(meas) if meas else np.zeros(0)
    meas = meas[np.isfinite(meas)]
    ref = meas if meas.size else ym[np.isfinite(ym)]
    if not ref.size:
        _el(ax.plot(*_broken(tm, ym, breaks), "-", color="k", lw=1.1), "model_grf")
        return
    lo, hi = float(np.percentile(ref, 0.5)), float(np.percentile(ref, 99.5))
    span = max(hi - lo, 0.2 if bw else 50.0)
    lo, hi = lo - 0.6 * span, hi + 0.6 * span
    off = np.isfinite(ym) & ((ym < lo) | (ym > hi))
    _el(ax.plot(*_broken(tm, np.where(off, np.nan, ym), breaks), "-", color="k", lw=1.1), "model_grf")
    if off.any():
        _el(ax.plot(tm[off], np.clip(ym[off], lo, hi), "x", color="k", ms=5, clip_on=False), "model_off_scale")
    ax.set_ylim(min(lo, ax.get_ylim()[0]) if not meas.size else lo, hi)


def _grf_legend(fig, axes, sides, sources) -> None:
    """One legend below the panels: line styles in neutral grey (the source), then one colour per foot."""
    from matplotlib.lines import Line2D

    drawn = {a.get_gid() for ax in axes.ravel() for a in ax.get_lines()}
    handles = [Line2D([], [], ls=_GRF_LS.get(s, "-."), color="0.35", label=f"measured ({s})") for s in sources]
    if "el:model_grf" in drawn:
        handles.append(Line2D([], [], ls="-", color="k", lw=1.1, label="model"))
    if "el:model_off_scale" in drawn:
        handles.append(Line2D([], [], ls="none", marker="x", color="k", label="model off scale (at the axis edge)"))
    handles += [Line2D([], [], color=SIDE_COLOR[s], lw=2.5, label=f"{s} foot") for s in sides]
    fig.legend(handles=handles, loc="lower center", ncols=min(4, len(handles)), frameon=False,
               bbox_to_anchor=(0.5, 0.0))


@_styled
def plot_grf(measured: Mapping[str, Mapping[str, tuple[np.ndarray, np.ndarray]]], *,
             body_weight_n: float | None = None, intervals=(),
             model: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
             model_breaks: Sequence[float] = ()) -> Figure:
    """Normal and tangential ground reaction force per foot, model against measurement.

    Parameters
    ----------
    measured : mapping of source to (mapping of side to (time, grf))
        Per source (``"plates"``, ``"shoe"``): time (n,) s; grf (n, 3) N, lab frame (x forward, y up):
        F_n = y, F_x = x; NaN where that source does not see the foot.
    body_weight_n : float, optional
        Body weight in N; forces are shown in body weights when given, else in N.
    intervals : sequence of (str, float, float), default ()
        Phase intervals to shade.
    model : mapping of side to (time, grf), optional
        Model forces per foot: time (m,) s, grf (m, 2) N as (F_x, F_n); NaN where that
        foot is in the air. Model samples far outside the measured range (a failing phase's
        last sample) are drawn as markers at the axis edge, with their value.
    model_breaks : sequence of float, default ()
        Times (s) where the model curve is interrupted (phase switches, gaps).

    Returns
    -------
    Figure
    """
    bw = float(body_weight_n) if body_weight_n and np.isfinite(body_weight_n) and body_weight_n > 0 else None
    scale, unit = (1.0 / bw, "BW") if bw else (1.0, "N")
    sides = [s for s in ("left", "right") if any(s in m for m in measured.values()) or (model and s in model)]
    sides = sides or ["left", "right"]
    fig, axes = _figure_axes("grf", 7.0, 4.8, dict(left=0.62, bottom=0.95, top=0.25, wspace=0.28, hspace=0.3), nrows=2,
                             ncols=len(sides), sharex=True, squeeze=False)
    letters = iter("abcdefgh")
    for k, side in enumerate(sides):
        only_model = not any(side in m for m in measured.values())
        if only_model:
            # said in the caption, not on the axes (where it would cover the legend)
            _add_note(fig, f"no measured force for the {side} foot")
        for row, (comp, name) in enumerate(((1, "F_n normal"), (0, "F_x tangential"))):
            ax = axes[row, k]
            shade_phases(ax, intervals)
            for source, per_side in measured.items():
                if side in per_side:
                    t, grf = per_side[side]
                    _el(ax.plot(t, np.asarray(grf, float)[:, comp] * scale, _GRF_LS.get(source, "-."),
                                color=SIDE_COLOR[side], lw=1.0 if source == "plates" else 0.9,
                                alpha=1.0 if source == "plates" else 0.7), f"measured_grf_{source}")
            if model and side in model:
                _grf_model(ax, *model[side], comp, scale, measured, bw, model_breaks)
            elif only_model:
                _note(ax, f"no force for the {side} foot")
            ax.set_ylabel(f"{name} ({unit})")
            if row == 0:
                ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
            else:
                ax.set_xlabel("time (s)")
                ax.axhline(0, color="0.4", lw=0.5)
    _grf_legend(fig, axes, sides, list(measured))
    for row in range(2):                       # (a), (b) along the top row, then the bottom row
        for k, side in enumerate(sides):
            only_model = not any(side in m for m in measured.values())
            axes[row, k].set_title(f"({next(letters)}) {'F_n' if row == 0 else 'F_x'}, {side} foot"
                                   + (" (model only)" if only_model else ""), loc="left")
    return fig


@_styled
def plot_plate_forces(time: np.ndarray, plates: Mapping[str, np.ndarray], *,
                      body_weight_n: float | None = None) -> Figure:
    """Force of each plate (feet not assigned): vertical and forward component against time.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Analog time, s.
    plates : mapping of str to ndarray, shape (n, 3)
        Ground reaction force on the subject per plate, N, lab frame (x forward, y up).
    body_weight_n : float, optional
        Body weight, N; forces in body weights when given.

    Returns
    -------
    Figure
    """
    bw = float(body_weight_n) if body_weight_n and np.isfinite(body_weight_n) and body_weight_n > 0 else None
    scale, unit = (1.0 / bw, "BW") if bw else (1.0, "N")
    fig, (ax1, ax2) = _figure_axes("plate_forces", 7.0, 3.6, dict(left=0.62, right=1.2, bottom=0.45, top=0.25,
                                                                   hspace=0.3), nrows=2, ncols=1, sharex=True)
    sl = _thin(len(time), 4000)
    for k, (name, f) in enumerate(plates.items()):
        f = np.asarray(f, float)
        _el(ax1.plot(time[sl], f[sl, 1] * scale, lw=0.9, color=f"C{k}", label=name), "plate_force")
        _el(ax2.plot(time[sl], f[sl, 0] * scale, lw=0.9, color=f"C{k}"), "plate_force")
    ax1.set_ylabel(f"F vertical ({unit})")
    ax2.set_ylabel(f"F forward ({unit})")
    ax2.set_xlabel("time (s)")
    ax1.set_title("(a) vertical force per plate (no foot contact assigned)", loc="left")
    ax2.set_title("(b) forward force per plate", loc="left")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax2.axhline(0, color="0.4", lw=0.5)
    return fig


# ------------------------------------------------------------------------------------------------
# Fig. 8(c): RCOF
# ------------------------------------------------------------------------------------------------

@_styled
def plot_rcof(series: Mapping[str, tuple[np.ndarray, np.ndarray]], *, available_cof: float | None = None,
              step_peaks: Sequence[tuple[str, float, float]] = (), intervals=(),
              model: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None, source: str = "plates",
              extra: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None, extra_source: str = "shoe") -> Figure:
    """Required coefficient of friction F_x/F_n per foot, with the available friction marked.

    Parameters
    ----------
    series : mapping of side to (time, rcof)
        time (n,) s; signed RCOF (n,) (NaN where F_n is below the threshold).
    available_cof : float, optional
        Available friction coefficient; drawn as +-mu. Missing or NaN: a note says so.
    step_peaks : sequence of (side, time_s, peak_rcof), default ()
        Peak |RCOF| of each step in the weight-acceptance window.
    intervals : sequence of (str, float, float), default ()
        Phase intervals to shade.
    model : mapping of side to (time, rcof), optional
        Model RCOF per foot.
    source : str, default "plates"
        Source of the measurement.
    extra : mapping of side to (time, rcof), optional
        A second measurement (e.g. the shoe sensors, over the whole trial), dotted.
    extra_source : str, default "shoe"
        Its name.

    Returns
    -------
    Figure
    """
    fig, ax = _time_panel(2.9, intervals, "rcof")
    any_data = False
    extra = {k: v for k, v in (extra or {}).items() if v[0] is not None and v[1] is not None}
    for side, (t, r) in series.items():
        r = np.asarray(r, float)
        if not np.isfinite(r).any():
            continue
        any_data = True
        _el(ax.plot(t, r, "--", color=SIDE_COLOR.get(side, "0.3"), lw=1.0, label=f"{side} measured ({source})"),
            f"measured_rcof_{source}")
    for side, (t, r) in (extra or {}).items():
        r = np.asarray(r, float)
        if np.isfinite(r).any():
            any_data = True
            _el(ax.plot(t, r, ":", color=SIDE_COLOR.get(side, "0.3"), lw=0.9, alpha=0.7,
                        label=f"{side} measured ({extra_source})"), f"measured_rcof_{extra_source}")
    for side, (t, r) in (model or {}).items():
        _el(ax.plot(t, r, "-", color=SIDE_COLOR.get(side, "0.3"), lw=1.2, label=f"{side} model"), "model_rcof")
    for side, ts, pk in step_peaks:
        if np.isfinite(pk):
            _el(ax.plot([ts], [pk], "v", color=SIDE_COLOR.get(side, "0.3"), ms=5, mfc="none"), "step_peaks")
    if step_peaks:
        ax.plot([], [], "v", color="0.3", mfc="none", label="step peak (weight acceptance)")
    mu = float(available_cof) if available_cof is not None else np.nan
    if np.isfinite(mu):
        _el(ax.axhline(mu, color="k", lw=1.0, ls="-.", label=f"available friction mu = {mu:.2f}"), "available_cof")
        _el(ax.axhline(-mu, color="k", lw=1.0, ls="-."), "available_cof")
    else:
        _add_note(fig, "available friction not given (ingest --available-cof)")
    if not any_data:
        _note(ax, "no RCOF: no foot contact with normal force above the threshold")
    ax.axhline(0, color="0.4", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("RCOF F_x / F_n (1)")
    ax.set_title("(c) required coefficient of friction", loc="left")
    _legend_right(ax, intervals)
    finite = np.concatenate([np.asarray(r, float)[np.isfinite(r)] for _, r in list(series.values()) +
                             list((extra or {}).values())] + [np.zeros(1)])
    lim = max(0.3, 1.15 * float(np.max(np.abs(finite))), 1.15 * mu if np.isfinite(mu) else 0.0)
    ax.set_ylim(-lim, lim)
    return fig


