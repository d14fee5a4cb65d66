"""Shared machinery of the report figures: style, element marks, caption notes, label placement, phase shading."""

from __future__ import annotations

import functools
import threading
from collections.abc import Sequence
from contextlib import contextmanager

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure


#: Matplotlib settings of every report figure (publication quality at 1 column = 3.5 in).
STYLE = {
    "font.size": 8.0,
    "axes.titlesize": 8.5,
    "axes.titley": 1.0,            # titles at a fixed height: no search of the tick labels above (no top ticks)
    "axes.labelsize": 8.0,
    "legend.fontsize": 7.0,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "lines.linewidth": 1.1,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.25,
    "grid.linewidth": 0.5,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "figure.dpi": 100.0,
}

#: Shading of the gait phases (paper Fig. 2): S1 single stance is left blank.
PHASE_STYLE = {
    "S2": {"color": "0.82", "label": "S2 double stance"},
    "S3": {"color": "#f4a6a6", "label": "S3 single-stance slip"},
    "S4": {"color": "#f7cf9c", "label": "S4 double-stance slip"},
}

#: The paper's foot circle (Fig. 4a), drawn for reference.
PAPER_FOOT_RADIUS_M = 0.22
PAPER_FOOT_CENTRE_M = (0.015, 0.096)

SIDE_COLOR = {"left": "#1f77b4", "right": "#d62728", "": "0.3"}
Q_LABELS = ("q1 stance shank", "q2 stance knee", "q3 stance hip", "q4 swing hip", "q5 swing knee",
            "q6 swing ankle", "q7 stance ankle")


def _el(artists, name: str):
    """Mark artists as drawing the element ``name`` (read back by :func:`drawn_elements`)."""
    for a in artists if isinstance(artists, (list, tuple)) else [artists]:
        a.set_gid(f"el:{name}")
    return artists


def _has_data(a) -> bool:
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.text import Text

    if isinstance(a, Line2D):
        x, y = (np.asarray(v, dtype=float) for v in a.get_data())
        return bool(x.size and np.any(np.isfinite(x) & np.isfinite(y)))
    if isinstance(a, Collection):
        return bool(len(a.get_paths()) or len(a.get_offsets()))
    if isinstance(a, Text):
        return bool(a.get_text())
    if isinstance(a, Patch):
        return True
    return True


def drawn_elements(fig: Figure) -> list[str]:
    """Names of the elements drawn on a report figure, in drawing order.

    Every function of this module marks the artists that draw data (``gid = "el:<name>"``); an
    element counts as drawn only when one of its artists holds finite data (an empty line does not).

    Parameters
    ----------
    fig : Figure
        A figure returned by this module.

    Returns
    -------
    list of str
        Element names without repetition (e.g. ``["measured_portrait", "fixed_point"]``).
    """
    out: list[str] = []
    for a in _marked(fig):
        name = a.get_gid()[3:]
        if name not in out and _has_data(a):
            out.append(name)
    return out


def _marked(artist) -> list:
    """The artists marked by :func:`_el` under ``artist``, in ``findobj`` order (children first, then itself).

    The axis objects (ticks, tick labels, grid lines: most of a figure's artists) are not searched: the
    figures mark data artists only, which are children of an axes, never of its axis.
    """
    from matplotlib.axis import Axis

    out = []
    for c in artist.get_children():
        if not isinstance(c, Axis):
            out += _marked(c)
    gid = artist.get_gid()
    if isinstance(gid, str) and gid.startswith("el:"):
        out.append(artist)
    return out


def figure_notes(fig: Figure) -> list[str]:
    """Notes a figure leaves for its caption (drawn nowhere on the axes, so nothing overlaps)."""
    return list(getattr(fig, "_slippipe_notes", []))


def _add_note(fig: Figure, text: str) -> None:
    notes = getattr(fig, "_slippipe_notes", None)
    if notes is None:
        notes = []
        fig._slippipe_notes = notes
    if text not in notes:
        notes.append(text)


def _overlaps(b, others, pad: float = 1.0) -> bool:
    return any(b.x0 < o.x1 + pad and o.x0 < b.x1 + pad and b.y0 < o.y1 + pad and o.y0 < b.y1 + pad for o in others)


def place_labels(ax, texts, *, direction: int = 1, step_pt: float | None = None, max_rows: int = 12) -> list:
    """Move text labels apart so that their bounding boxes do not intersect.

    Each label keeps its anchor x; a label that overlaps one placed before it is moved by one
    label height (``direction`` +1: up, -1: down) until it is free. The axes limits must be final
    (call after setting them); the offsets are in points, so they survive later rescaling of the
    data limits only approximately (call again after).

    Parameters
    ----------
    ax : Axes
        Axes holding the texts.
    texts : sequence of matplotlib.text.Text
        The labels, in priority order (earlier ones keep their place).
    direction : {1, -1}, default 1
        Which way a label moves when it collides.
    step_pt : float, optional
        Move per try, points; default: the label's own height.
    max_rows : int, default 12
        Largest number of moves of one label.

    Returns
    -------
    list of matplotlib.transforms.Bbox
        The final display-space bounding boxes.
    """
    from matplotlib.transforms import offset_copy

    fig = ax.figure
    renderer = fig._get_renderer()
    placed = []
    for t in texts:
        base = t.get_transform()
        t._slippipe_base = getattr(t, "_slippipe_base", base)
        base = t._slippipe_base
        t.set_transform(base)
        b = t.get_window_extent(renderer)
        h_pt = b.height * 72.0 / fig.dpi
        step = step_pt if step_pt is not None else h_pt + 1.0
        k = 0
        while _overlaps(b, placed) and k < max_rows:
            k += 1
            t.set_transform(offset_copy(base, fig=fig, x=0.0, y=direction * k * step, units="points"))
            b = t.get_window_extent(renderer)
        placed.append(b)
    return placed


def _styled(func):
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with mpl.rc_context(STYLE):
            return func(*args, **kwargs)

    return wrapper


def _figure(width_in: float, height_in: float, *, left: float = 0.62, right: float = 0.15, bottom: float = 0.45,
            top: float = 0.28, wspace: float = 0.0, hspace: float = 0.0) -> Figure:
    """A Figure with fixed margins in inches (a fixed layout is ~2x faster to draw than a solved one)."""
    fig = Figure(figsize=(width_in, height_in))
    _layout(fig, width_in, height_in, left=left, right=right, bottom=bottom, top=top, wspace=wspace, hspace=hspace)
    return fig


def _layout(fig: Figure, width_in: float, height_in: float, *, left: float = 0.62, right: float = 0.15,
            bottom: float = 0.45, top: float = 0.28, wspace: float = 0.0, hspace: float = 0.0) -> None:
    """Give ``fig`` the size and the margins (inches) of :func:`_figure`; its subplots are moved to their new places."""
    fig.set_size_inches(width_in, height_in, forward=False)
    fig.subplots_adjust(left=left / width_in, right=1 - right / width_in, bottom=bottom / height_in,
                        top=1 - top / height_in, wspace=wspace, hspace=hspace)


# ------------------------------------------------------------------------------------------------
# figure reuse: the axes and their ticks built once per kind and grid, redrawn for each trial
# ------------------------------------------------------------------------------------------------

#: Figures kept while :func:`reuse_figures` is active, per thread: (kind, grid) -> (fig, axes, state, spare axes).
_POOL = threading.local()
#: Largest number of figures kept (a report draws about 15 kinds, a few layouts each).
_POOL_MAX = 32


@contextmanager
def reuse_figures():
    """Within the block, a figure kind drawn again with the same grid of axes redraws its last Figure.

    Building the axes and their ticks is about a third of a report figure's cost, and every trial page
    draws the same kinds. Inside the block, a figure function that allows it (``kind`` given to
    :func:`_figure_axes`) takes the Figure it returned last time for that kind and grid, removes
    every artist it drew, resets each axes to its state when built (limits, autoscale, titles, labels,
    locators, aspect, property cycle) and draws the new data into it: the same image as a Figure built
    afresh (``tests/test_report_reuse.py``). The kept Figure is given the call's size and margins, and a
    grid of another number of rows where :func:`_figure_axes` allows it. The figures are kept per thread
    and across blocks.

    A figure returned inside the block is valid until the next call of the same function: render it
    (and read its captions) first. Outside the block every call builds a new Figure.
    """
    depth = getattr(_POOL, "depth", 0)
    _POOL.depth = depth + 1
    try:
        yield
    finally:
        _POOL.depth = depth


def clear_figure_pool() -> None:
    """Forget the figures kept for reuse (the next figure of each kind is built afresh)."""
    _POOL.figures = {}


def _axes_state(ax) -> tuple:
    """What :func:`_reset_axes` restores: each axis' locators, formatters and their default flags."""
    return tuple((axis, axis.get_major_locator(), axis.get_major_formatter(), axis.get_minor_locator(),
                  axis.get_minor_formatter(), axis.isDefault_majloc, axis.isDefault_majfmt, axis.isDefault_minloc,
                  axis.isDefault_minfmt) for axis in (ax.xaxis, ax.yaxis))


def _reset_axes(ax, state: tuple) -> None:
    """Take every artist off a 2-D axes and give it back its state when built; the axis ticks are kept."""
    from matplotlib.transforms import Bbox

    for artists in (ax.lines, ax.collections, ax.patches, ax.texts, ax.images, ax.tables, ax.artists):
        for a in list(artists):
            a.remove()
    if ax.legend_ is not None:
        ax.legend_.remove()
    ax.containers.clear()
    for loc in ("center", "left", "right"):
        ax.set_title("", loc=loc)
    ax.set_xlabel("")
    ax.set_ylabel("")
    ax.dataLim.set_points(Bbox.null().get_points())
    ax.ignore_existing_data_limits = True
    ax.viewLim.set_points(Bbox.unit().get_points())
    ax.set_autoscalex_on(True)
    ax.set_autoscaley_on(True)
    ax.set_aspect("auto")
    ax.set_axis_on()
    ax.set_prop_cycle(None)
    for axis, majloc, majfmt, minloc, minfmt, *flags in state:
        if axis.get_major_locator() is not majloc:
            axis.set_major_locator(majloc)
        if axis.get_major_formatter() is not majfmt:
            axis.set_major_formatter(majfmt)
        if axis.get_minor_locator() is not minloc:
            axis.set_minor_locator(minloc)
        if axis.get_minor_formatter() is not minfmt:
            axis.set_minor_formatter(minfmt)
        axis.isDefault_majloc, axis.isDefault_majfmt, axis.isDefault_minloc, axis.isDefault_minfmt = flags


def _reset_figure(fig: Figure, state: list) -> bool:
    """Make a kept figure as built (see :func:`_reset_axes`); False when it cannot be (axes added since)."""
    from matplotlib.backend_bases import FigureCanvasBase

    if len(fig.axes) != len(state) or any(ax.child_axes for ax in fig.axes):
        return False
    FigureCanvasBase(fig)                # as a new Figure: no renderer kept from the last PNG
    for name in ("_slippipe_notes", "_slippipe_instants"):
        fig.__dict__.pop(name, None)
    for artists in (fig.texts, fig.legends, fig.lines, fig.patches, fig.images, fig.artists):
        for a in list(artists):
            a.remove()
    if hasattr(fig, "_suptitle"):
        fig._suptitle = None
    for ax, st in zip(fig.axes, state):
        _reset_axes(ax, st)
    return True


#: ``subplots`` arguments a kept figure can be given another number of rows under (no shared axes, no ratios).
_REGRID_ARGS = {"nrows", "ncols", "squeeze"}


def _rows_key(subplots: dict):
    """The part of ``subplots`` that a figure with another number of rows shares, or None when it cannot be regridded.

    Only a grid returned unsqueezed (``squeeze=False``: always 2-D, so the caller indexes it the same way whatever
    the rows) with no other argument is regridded: shared axes (``sharex``) group and hide tick labels by position.
    """
    if subplots.get("squeeze", True) is not False or "nrows" not in subplots or set(subplots) - _REGRID_ARGS:
        return None
    return tuple(sorted((k, v) for k, v in subplots.items() if k != "nrows"))


def _regrid(fig: Figure, state: list, spares: list, nrows: int, ncols: int) -> np.ndarray:
    """Give a kept (reset) figure an ``nrows`` x ``ncols`` grid; return its axes as :meth:`Figure.subplots` does.

    The axes kept are placed row by row on a new grid; surplus rows are taken off the figure into ``spares``
    (reset, as built), and missing ones come back from ``spares`` or are built. ``fig.axes`` stays in row-major
    order (axes are drawn in that order), as in a Figure built afresh. ``state`` follows ``fig.axes``.
    """
    from matplotlib.gridspec import GridSpec

    need = nrows * ncols
    axes = list(fig.axes)
    while len(axes) > need:                       # the last rows go first: spares stay in row-major order
        ax = axes.pop()
        spares.insert(0, (ax, state.pop()))
        fig.delaxes(ax)
    gs = GridSpec(nrows, ncols, figure=fig)
    while len(axes) < need:
        i = len(axes)
        if spares:
            ax, st = spares.pop(0)
            fig.add_axes(ax)
        else:
            ax = fig.add_subplot(gs[i // ncols, i % ncols])
            st = _axes_state(ax)
        axes.append(ax)
        state.append(st)
    for i, ax in enumerate(axes):
        ax.set_subplotspec(gs[i // ncols, i % ncols])
    return np.array(axes, dtype=object).reshape(nrows, ncols)


def _figure_axes(kind: str | None, width_in: float, height_in: float, margins: dict | None = None, **subplots):
    """``(fig, fig.subplots(**subplots))`` of a :func:`_figure`; inside :func:`reuse_figures`, the kept one.

    ``kind`` names the figure function (None: never reused); the figure is kept per kind and ``subplots``
    arguments, so a different grid builds (and keeps) another figure, except a grid of another number of rows
    returned unsqueezed (``squeeze=False``, no other argument: the slips, one row per slide), which regrids the
    kept figure (:func:`_regrid`). A kept figure is given this call's size and margins (:func:`_layout`):
    figures whose height follows the data (stick figures, event timeline, slips) are reused too.
    """
    margins = margins or {}
    rows = _rows_key(subplots)
    key = (kind, "rows", rows) if rows is not None else (kind, tuple(sorted(subplots.items())))
    pool = getattr(_POOL, "figures", None)
    if pool is None:
        pool = _POOL.figures = {}
    active = kind is not None and getattr(_POOL, "depth", 0) > 0
    if active and key in pool:
        fig, axes, state, spares = pool.pop(key)
        if _reset_figure(fig, state):
            if rows is not None and axes.shape[0] != subplots["nrows"]:
                axes = _regrid(fig, state, spares, subplots["nrows"], subplots.get("ncols", 1))
            _layout(fig, width_in, height_in, **margins)
            pool[key] = fig, axes, state, spares          # most recently used last
            return fig, axes
    fig = _figure(width_in, height_in, **margins)
    axes = fig.subplots(**subplots)
    if active:
        if len(pool) >= _POOL_MAX:
            pool.pop(next(iter(pool)))
        pool[key] = fig, axes, [_axes_state(ax) for ax in fig.axes], []
    return fig, axes


def _note(ax, text, *, loc="center"):
    """Write a note into an axes (a missing panel says why)."""
    xy = {"center": (0.5, 0.5), "top": (0.5, 0.95)}[loc]
    ax.text(*xy, text, transform=ax.transAxes, ha="center", va="center" if loc == "center" else "top",
            fontsize=7.5, color="0.25", wrap=True)


def _broken(t, y, breaks):
    """Insert NaN between samples that straddle a break time (no line across a relabelling)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    br = np.asarray([b for b in breaks if np.isfinite(b)], dtype=float)
    if br.size == 0 or t.size < 2:
        return t, y
    idx = np.unique(np.searchsorted(t, br))
    idx = idx[(idx > 0) & (idx < t.size)]
    return np.insert(t, idx, np.nan), np.insert(y, idx, np.nan)


def _thin(n: int, max_points: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / max_points))))


def shade_phases(ax, intervals: Sequence[tuple[str, float, float]], *, labels: bool = False) -> None:
    """Shade S2-S4 phase intervals of a time axis.

    Parameters
    ----------
    ax : matplotlib Axes
        Axes with time (s) on x.
    intervals : sequence of (str, float, float)
        ``(phase, t_start_s, t_end_s)``; S1 and unknown phases are not shaded.
    labels : bool, default False
        Label the first span of each phase (for a legend).
    """
    from matplotlib.collections import PolyCollection

    spans: dict[str, list] = {}
    for phase, t0, t1 in intervals:
        if phase in PHASE_STYLE and np.isfinite(t0) and np.isfinite(t1):
            spans.setdefault(phase, []).append([(t0, 0.0), (t1, 0.0), (t1, 1.0), (t0, 1.0)])
    for phase, polys in spans.items():
        st = PHASE_STYLE[phase]
        # one collection per phase, in axes-height units (y from 0 to 1 whatever the data limits)
        pc = PolyCollection(polys, facecolors=st["color"], edgecolors="none", alpha=0.55, zorder=0,
                            transform=ax.get_xaxis_transform(), label=st["label"] if labels else None)
        pc.set_gid(f"el:phase_{phase}")
        ax.add_collection(pc, autolim=False)
        xs = [p[0][0] for p in polys] + [p[1][0] for p in polys]
        ax.update_datalim([(min(xs), np.nan), (max(xs), np.nan)], updatey=False)


def _phase_legend_handles(intervals):
    from matplotlib.patches import Patch

    present = []
    for phase, _, _ in intervals:
        if phase in PHASE_STYLE and phase not in present:
            present.append(phase)
    return [Patch(color=PHASE_STYLE[p]["color"], alpha=0.55, label=PHASE_STYLE[p]["label"]) for p in sorted(present)]


def _handles_with_phases(ax, intervals) -> tuple[list, list]:
    """The axes' legend entries followed by one patch per phase shaded."""
    handles, labels = ax.get_legend_handles_labels()
    phases = _phase_legend_handles(intervals)
    return handles + phases, labels + [h.get_label() for h in phases]


def _legend_right(ax, intervals) -> None:
    """The legend beside the axes (upper left outside), with the phases shaded."""
    handles, labels = _handles_with_phases(ax, intervals)
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)


def _time_panel(height_in: float, intervals, kind: str | None = None) -> tuple:
    """A 7-in wide figure with one time axes (room for the legend on the right), its phases shaded.

    ``kind``: the figure function's name, to reuse the figure inside :func:`reuse_figures`.
    """
    fig, ax = _figure_axes(kind, 7.0, height_in, dict(left=0.62, right=2.05, top=0.25))
    shade_phases(ax, intervals)
    return fig, ax


def _category_axis(ax, names, *, rotation: int, fontsize=None, xlabel: str = "") -> None:
    """Categories along x, one tick each, labels slanted."""
    ax.set_xticks(range(len(names)), names, rotation=rotation, ha="right", fontsize=fontsize)
    ax.set_xlim(-0.6, len(names) - 0.4)
    if xlabel:
        ax.set_xlabel(xlabel)


def _circle_xy(center, radius, n=361):
    a = np.linspace(0, 2 * np.pi, n)
    return center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)

