"""Kinematics figures: joint angles q1..q7 (Figs. 4, 7, 9), slip distance (Fig. 7h), stick figures (Fig. 6)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ._base import (Q_LABELS, SIDE_COLOR, _broken, _el, _figure_axes, _handles_with_phases, _legend_right, _note,
                    _styled, _time_panel, place_labels, shade_phases)


# ------------------------------------------------------------------------------------------------
# Figs. 4, 7, 9: joint angles
# ------------------------------------------------------------------------------------------------

@_styled
def plot_joint_angles(time: np.ndarray, q: np.ndarray, *, intervals=(), model_time=None, model_q=None,
                      strikes: Sequence[float] = (), model_breaks: Sequence[float] | None = None) -> Figure:
    """q1..q7 measured (dashed) and predicted by the model (solid), over the trial.

    Parameters
    ----------
    time : ndarray, shape (n,)
        s.
    q : ndarray, shape (n, 7)
        Measured coordinates in rad, model conventions (model.md §1.2), stance/swing
        relabelled at each step.
    intervals : sequence of (str, float, float), default ()
        Phase intervals to shade.
    model_time : ndarray, shape (m,), optional
        s.
    model_q : ndarray, shape (m, 7), optional
        Model prediction, rad.
    strikes : sequence of float, default ()
        Foot-strike times (s), drawn as thin vertical lines (the relabelling instants).
    model_breaks : sequence of float, optional
        Times (s) where the model curve is interrupted (its own phase switches and relabelling,
        gaps); default: the strikes.

    Returns
    -------
    Figure
    """
    q = np.asarray(q, dtype=float)
    fig, axes = _figure_axes("joint_angles", 7.0, 7.2, dict(left=0.6, bottom=0.45, top=0.25, wspace=0.3, hspace=0.42),
                             nrows=4, ncols=2, sharex=True)
    axes = axes.ravel()
    for j in range(7):
        ax = axes[j]
        shade_phases(ax, intervals)
        for ts in strikes:
            _el(ax.axvline(ts, color="0.5", lw=0.4, zorder=1), "strikes")
        _el(ax.plot(*_broken(time, np.degrees(q[:, j]), strikes), "--", color="k", lw=1.0, label="experiment"),
            "measured_q")
        if model_q is not None and model_time is not None:
            _el(ax.plot(*_broken(model_time, np.degrees(np.asarray(model_q, float)[:, j]),
                                 strikes if model_breaks is None else model_breaks), "-",
                        color="#1f77b4", lw=1.2, label="model"), "model_q")
        ax.set_ylabel(f"{Q_LABELS[j]} (deg)")
        ax.set_title(f"({chr(ord('a') + j)}) q{j + 1}", loc="left")
    leg = axes[7]
    leg.axis("off")
    handles, labels = _handles_with_phases(axes[0], intervals)
    if model_q is None:
        labels.append("model: not available")
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="none"))
    leg.legend(handles, labels, loc="center", frameon=False)
    for ax in axes[5:7]:
        ax.set_xlabel("time (s)")
        ax.tick_params(labelbottom=True)
    return fig



# ------------------------------------------------------------------------------------------------
# Fig. 7(h): slip distance
# ------------------------------------------------------------------------------------------------

@_styled
def plot_slip_distance(stances: Sequence[dict], *, intervals=(), slips: Sequence[dict] = (),
                       model: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                       events_detected: bool | None = None) -> Figure:
    """Slip distance x_s(t) - x_s(t_strike) of each stance foot (paper Fig. 7h).

    Parameters
    ----------
    stances : sequence of dict
        One per stance: ``side``, ``time`` (n,) s, ``distance`` (n,) m (x_s minus its value at
        the strike, model.md §1.3).
    intervals : sequence of (str, float, float), default ()
        Phase intervals to shade.
    slips : sequence of dict, default ()
        Detected slips: ``side``, ``t_start``, ``t_end``, ``distance`` (m).
    model : mapping of side to (time, distance), optional
        Model slip distance per foot, m (``/model/predicted/slip_distance``: how far the contact
        point slid, not the model's rolling contact coordinate ``x_s``).
    events_detected : bool, optional
        Whether the events stage detected a slip (the title says so); default: ``bool(slips)``.

    Returns
    -------
    Figure
    """
    fig, ax = _time_panel(2.7, intervals, "slip_distance")
    labelled = set()
    for st in stances:
        side = st["side"]
        lab = f"{side} stance foot (experiment)" if side not in labelled else None
        labelled.add(side)
        _el(ax.plot(st["time"], np.asarray(st["distance"], float) * 100, "--", color=SIDE_COLOR.get(side, "0.3"),
                    lw=1.0, label=lab), "measured_slip")
    for side, (t, d) in (model or {}).items():
        _el(ax.plot(t, np.asarray(d, float) * 100, "-", color=SIDE_COLOR.get(side, "0.3"), lw=1.2,
                    label=f"{side} model slip distance"), "model_slip_distance")
    ann = []
    for s in slips:
        _el(ax.axvspan(s["t_start"], s["t_end"], ymin=0.0, ymax=0.04, color="k"), "slip_bars")
        d = s["distance"] * 100
        ann.append(ax.annotate(f"slip {s['side']}" + (f": {d:.1f} cm" if np.isfinite(d) else ""), (s["t_end"], 0),
                                  fontsize=7, xytext=(3, 8), textcoords="offset points"))
    if not stances:
        _note(ax, "no stance with a slip coordinate (needs events and kinematics)")
    ax.axhline(0, color="0.4", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("slip distance (cm)")
    detected = bool(slips) if events_detected is None else bool(events_detected)
    ax.set_title("(a) slip distance of the stance foot: " + (f"{len(slips) or 'a'} slip(s) detected by the events stage"
                                                              if detected else "no slip detected by the events stage"),
                 loc="left")
    _legend_right(ax, intervals)
    if len(ann) > 1:
        place_labels(ax, ann)
    return fig


# ------------------------------------------------------------------------------------------------
# Fig. 6: stick figures
# ------------------------------------------------------------------------------------------------

#: Absolute segment angles beta = A q (model.md §1.2): rows SS, ST, HAT, WT, WS, WF, SF.
_A = np.array([
    [1, 0, 0, 0, 0, 0, 0],
    [1, 1, 0, 0, 0, 0, 0],
    [1, 1, -1, 0, 0, 0, 0],
    [1, 1, -1, 1, 0, 0, 0],
    [1, 1, -1, 1, -1, 0, 0],
    [1, 1, -1, 1, -1, 1, 0],
    [1, 0, 0, 0, 0, 0, 1],
], dtype=float)


def model_pose(q: np.ndarray, *, ankle_st: np.ndarray, shank_length_m: float, thigh_length_m: float,
               hat_length_m: float, foot_length_m: float = 0.2) -> dict:
    """Joint positions of the 7-link model for one configuration, anchored at the stance ankle.

    Parameters
    ----------
    q : ndarray, shape (7,)
        q1..q7 in rad (model.md §1.2; counter-clockwise positive, x forward, y up).
    ankle_st : ndarray, shape (2,)
        Stance ankle position (x, y), m, sagittal world frame.
    shank_length_m, thigh_length_m, hat_length_m : float
        Segment lengths, m.
    foot_length_m : float, default 0.2
        Length drawn for the foot (ankle to toe, along the foot's +x), m.

    Returns
    -------
    dict of str to ndarray, shape (2,)
        ``ankle_st, knee_st, hip, shoulder, knee_sw, ankle_sw, toe_st, toe_sw``, m.
    """
    q = np.asarray(q, dtype=float)
    b = _A @ q
    up = lambda beta: np.array([-np.sin(beta), np.cos(beta)])  # noqa: E731  e(beta), model.md §1.1
    fwd = lambda beta: np.array([np.cos(beta), np.sin(beta)])  # noqa: E731  Rot(beta) (1, 0)
    a = np.asarray(ankle_st, dtype=float)
    knee_st = a + shank_length_m * up(b[0])
    hip = knee_st + thigh_length_m * up(b[1])
    shoulder = hip + hat_length_m * up(b[2])
    knee_sw = hip - thigh_length_m * up(b[3])
    ankle_sw = knee_sw - shank_length_m * up(b[4])
    return {"ankle_st": a, "knee_st": knee_st, "hip": hip, "shoulder": shoulder, "knee_sw": knee_sw,
            "ankle_sw": ankle_sw, "toe_st": a + foot_length_m * fwd(b[6]),
            "toe_sw": ankle_sw + foot_length_m * fwd(b[5])}


def _measured_stick(snap: dict) -> list:
    """Lines of one measured pose: (points (k, 2), True stance / False swing / "trunk")."""
    m = snap["measured"]
    lines = []
    for side in ("left", "right"):
        pts = [m.get(f"{side}_{j}") for j in ("toe", "heel", "ankle", "knee", "hip")]
        pts = [p for p in pts if p is not None and np.all(np.isfinite(p))]
        if len(pts) >= 2:
            lines.append((np.array(pts), snap.get("stance") == side))
    hips = [m.get(f"{s}_hip") for s in ("left", "right")]
    hips = [h for h in hips if h is not None and np.all(np.isfinite(h))]
    top = m.get("trunk_top")
    if hips and top is not None and np.all(np.isfinite(top)):
        lines.append((np.array([np.mean(hips, axis=0), top]), "trunk"))
    return lines


def _model_stick(p: dict) -> list:
    """Lines of one model pose (the output of :func:`model_pose` or the model's forward kinematics)."""
    if "heel_st" in p:                 # heel - toe (sole), toe - ankle, ankle - heel: the foot closed
        st = [p["ankle_st"], p["heel_st"], p["toe_st"], p["ankle_st"], p["knee_st"], p["hip"]]
    else:
        st = [p["toe_st"], p["ankle_st"], p["knee_st"], p["hip"]]
    sw = [p["hip"], p["knee_sw"], p["ankle_sw"]] + ([p["heel_sw"], p["toe_sw"], p["ankle_sw"]]
                                                   if "heel_sw" in p else [p["toe_sw"]])
    return [(np.array(st), True), (np.array(sw), False), (np.array([p["hip"], p["shoulder"]]), "trunk")]


def _stick_panels(snapshots, has_model: bool) -> list[list]:
    """What each panel draws: per snapshot, (its number - 1, its lines)."""
    panels: list[list] = [[] for _ in range(2 if has_model else 1)]
    for k, snap in enumerate(snapshots):
        panels[0].append((k, _measured_stick(snap)))
        if has_model and snap.get("model") is not None:
            panels[1].append((k, _model_stick(snap["model"])))
    return panels


def _frame_with_labels(ax, labels, x0: float, x1: float, y0: float, y1: float) -> None:
    """Equal-aspect limits from the drawn data, raised until the placed snapshot numbers fit inside."""
    top = y1
    for _ in range(4):
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, top)
        ax.set_aspect("equal", adjustable="box")
        ax.apply_aspect()
        boxes = place_labels(ax, labels)
        if not boxes:
            return
        inv = ax.transData.inverted()
        need = max(inv.transform((0.0, b.y1))[1] for b in boxes) + 0.03
        if need <= ax.get_ylim()[1]:
            return
        top = top + (need - ax.get_ylim()[1]) + 0.02


@_styled
def plot_stick_figures(snapshots: Sequence[dict], *, slip_points: Sequence[tuple[float, float]] = ()) -> Figure:
    """Stick figures of the measured and the model pose at key instants (paper Fig. 6).

    Parameters
    ----------
    snapshots : sequence of dict
        One per instant: ``time`` (s), ``label`` (str), ``measured`` (dict of joint name to (x, y) m:
        ``left_/right_`` ``hip, knee, ankle, heel, toe`` and ``trunk_top``, any subset),
        ``stance`` (``"left"``/``"right"``/``""``), and optionally ``model`` (the output of
        :func:`model_pose`).
    slip_points : sequence of (x_m, y_m), default ()
        Where a foot started slipping (red triangles).

    Returns
    -------
    Figure
    """
    has_model = any(s.get("model") is not None for s in snapshots)
    nrow = 2 if has_model else 1
    panels = _stick_panels(snapshots, has_model)
    allpts = [ln for pan in panels for _, lines in pan for ln, _ in lines]
    allpts = np.concatenate(allpts) if allpts else np.zeros((0, 2))
    if len(allpts):
        x0, x1 = float(np.min(allpts[:, 0])) - 0.15, float(np.max(allpts[:, 0])) + 0.15
        y0, y1 = min(0.0, float(np.min(allpts[:, 1]))) - 0.05, float(np.max(allpts[:, 1])) + 0.12
    else:
        x0, x1, y0, y1 = -0.5, 0.5, -0.05, 1.9
    width_ax = 7.0 - 0.68 - 0.15
    h_ax = float(np.clip(width_ax * (y1 - y0 + 0.25) / max(x1 - x0, 1e-6), 1.3, 3.6))
    fig, axes = _figure_axes("stick_figures", 7.0, nrow * (h_ax + 0.75) + 0.2,
                             dict(left=0.68, bottom=0.45, top=0.3, hspace=0.75 / (h_ax + 0.05)), nrows=nrow, ncols=1,
                             squeeze=False)
    axes = axes[:, 0]
    labels: list[list] = [[] for _ in range(nrow)]
    for r, pan in enumerate(panels):
        ax = axes[r]
        for k, lines in pan:
            for arr, kind in lines:
                name = "measured_pose" if r == 0 else "model_pose"
                if kind == "trunk":
                    _el(ax.plot(arr[:, 0], arr[:, 1], "-", color="#1f77b4", lw=1.6), name)
                else:
                    _el(ax.plot(arr[:, 0], arr[:, 1], "-" if kind else "--", color="#1f77b4" if kind else "k",
                                lw=1.3 if kind else 1.0, marker="o", ms=2.5, mfc="white"), name)
            if lines:
                pts = np.concatenate([a for a, _ in lines])
                # the snapshot's number above its highest point; the instants are listed in the caption table
                labels[r].append(ax.text(float(np.mean(pts[:, 0])), float(np.max(pts[:, 1])) + 0.03, str(k + 1),
                                         ha="center", va="bottom", fontsize=7, fontweight="bold"))
    for x, y in slip_points:
        for ax in axes:
            _el(ax.plot([x], [y], "^", color="red", ms=7), "slip_onset")
    axes[0].set_title("(a) measured (motion capture): stance leg and trunk solid blue, swing leg dashed black",
                      loc="left")
    if has_model:
        axes[1].set_title("(b) model pose from the predicted q1..q7, stance foot on the floor", loc="left")
    if not snapshots:
        _note(axes[0], "no joint centres (kinematics missing)")
    for r, ax in enumerate(axes):
        ax.set_xlabel("x, walking direction (m)")
        ax.set_ylabel("y, up (m)")
        _el(ax.axhline(0, color="0.5", lw=0.8), "floor")
        _frame_with_labels(ax, labels[r], x0, x1, y0, y1)
    fig._slippipe_instants = [(k + 1, str(sn.get("label", "")), float(sn["time"])) for k, sn in enumerate(snapshots)]
    return fig


