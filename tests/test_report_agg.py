"""The report's shortcuts give what matplotlib's plain way gives: its Agg canvas (report/_agg.py) draws every figure
pixel for pixel as Agg does, and its search of the marked artists finds what ``Figure.findobj`` finds."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slippipe.report import _agg
from slippipe.report import figures as F
from slippipe.report.figures._base import _has_data
from slippipe.report._access import TrialView
from slippipe.report.facts import missing_reasons
from slippipe.report.html import PNG_DPI
from slippipe.report.sections import trial_sections

from .test_report import write_synthetic


def _rgba(fig, canvas_class) -> np.ndarray:
    canvas = canvas_class(fig)
    fig.dpi = PNG_DPI
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def _text_figure() -> Figure:
    """Texts the page figures have, and harder ones: rotated, off the canvas, not anti-aliased, mathtext."""
    fig = Figure(figsize=(3.0, 2.0))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], label="line (m/s)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("F_n (BW)")
    ax.set_title("(a) q1 stance shank", loc="left")
    ax.legend()
    ax.set_xticks([0, 0.5, 1], ["left foot", "right foot", "pooled"], rotation=35, ha="right")
    fig.text(-0.02, 0.5, "half outside", fontsize=9)
    for aa in (False, True):                                # the same glyphs at the same place, (not) smoothed
        fig.text(0.5, 0.95, "aliased 0123456789", antialiased=aa, fontsize=6)
    for angle in (0, 90, 180):                              # the same glyphs at the same place, turned
        fig.text(0.3, 0.1, "turned", rotation=angle, rotation_mode="anchor")
    ax.text(0.2, 0.8, r"$\zeta = \xi_2^2 / 2$")
    return fig


def test_text_figure_is_identical_cold_and_warm():
    _agg.clear_text_caches()
    ref = _rgba(_text_figure(), FigureCanvasAgg)
    cold = _rgba(_text_figure(), _agg.ReportCanvas)
    warm = _rgba(_text_figure(), _agg.ReportCanvas)      # every string and glyph from the caches
    assert len(_agg._GLYPHS) > 50 and len(_agg._LAYOUTS) > 10
    # exact: the caches only skip repeated work, they must not move a pixel
    np.testing.assert_array_equal(cold, ref)
    np.testing.assert_array_equal(warm, ref)


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("agg") / "sub-syn01_ses-01_task-walk_run-01_desc-slippipe_trial.h5"
    write_synthetic(path)
    return path


def test_every_page_figure_is_identical(synthetic):
    _agg.clear_text_caches()
    n = 0
    with TrialView(synthetic) as view:
        for s in trial_sections(view, missing_reasons(view)):
            if s.draw is None:
                continue
            ref = _rgba(s.draw(), FigureCanvasAgg)
            for _ in range(2):                               # cold, then warm caches
                np.testing.assert_array_equal(_rgba(s.draw(), _agg.ReportCanvas), ref, err_msg=s.key)
            n += 1
    assert n >= 10                                           # the synthetic trial has every figure but a few


def _drawn_by_findobj(fig) -> list[str]:
    """``drawn_elements`` the plain way: every artist of the figure searched."""
    out = []
    for a in fig.findobj(lambda a: isinstance(a.get_gid(), str) and a.get_gid().startswith("el:")):
        if a.get_gid()[3:] not in out and _has_data(a):
            out.append(a.get_gid()[3:])
    return out


def test_drawn_elements_are_those_findobj_finds(synthetic):
    seen = set()
    with TrialView(synthetic) as view:
        for s in trial_sections(view, missing_reasons(view)):
            if s.draw is not None:
                fig = s.draw()
                drawn = F.drawn_elements(fig)
                assert drawn == _drawn_by_findobj(fig), s.key          # the same names in the same order
                seen.update(drawn)
    assert len(seen) >= 20


def test_figure_png_falls_back_to_agg_on_another_matplotlib(monkeypatch):
    """Without the private text API (a matplotlib release may change it) figure_png draws with Agg's own canvas:
    the same PNG bytes, and no error."""
    from slippipe.report import html

    assert _agg.supported()                 # the matplotlib installed here has it (the test above uses it)
    fast = html.figure_png(_text_figure())
    assert isinstance(html._canvas(Figure()), _agg.ReportCanvas)
    monkeypatch.setattr(_agg, "supported", lambda: False)
    assert type(html._canvas(Figure())) is FigureCanvasAgg
    assert html.figure_png(_text_figure()) == fast


def _ticks_figure(layout=None) -> Figure:
    """Two axes with default locators (their tick count follows the axes' length) and an offset formatter."""
    fig = Figure(figsize=(4.0, 3.0), layout=layout)
    ax1, ax2 = fig.subplots(2, 1)
    ax1.plot([0, 7.3], [1.0e4, 1.0e4 + 3.0])       # the y labels share an offset
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("force (N)")
    ax2.plot([-1, 1], [0.0, 2.0])
    ax2.set_ylabel("a long label (unit)")
    return fig


def test_ticks_are_placed_once_per_draw(monkeypatch):
    """The report canvas places each axis' ticks once per draw (Agg: twice), with the same image; a figure changed
    between two draws is drawn as changed, and a figure with a layout engine is left to Agg's way."""
    from matplotlib.axis import Axis

    calls = []
    orig = Axis._update_ticks
    monkeypatch.setattr(Axis, "_update_ticks", lambda self: calls.append(self) or orig(self))
    fig = _ticks_figure()
    ref = _rgba(fig, FigureCanvasAgg)
    n_agg = len(calls)
    calls.clear()
    np.testing.assert_array_equal(_rgba(fig, _agg.ReportCanvas), ref)
    assert len(calls) == 4 and n_agg >= 8            # 4 axes: once each (Agg asks again for the axis labels)
    for ax in fig.axes:                               # a new view: other ticks, other label positions
        ax.set_xlim(-20, 95)
        ax.set_ylim(ax.get_ylim()[0] - 5, ax.get_ylim()[1])
    ref2 = _rgba(_changed := fig, FigureCanvasAgg)
    assert not np.array_equal(ref2, ref)
    np.testing.assert_array_equal(_rgba(_changed, _agg.ReportCanvas), ref2)
    assert not any("_update_ticks" in axis.__dict__ for ax in fig.axes for axis in (ax.xaxis, ax.yaxis))
    for layout in ("constrained", "tight"):          # the engine moves the axes after measuring their ticks
        np.testing.assert_array_equal(_rgba(_ticks_figure(layout), _agg.ReportCanvas),
                                      _rgba(_ticks_figure(layout), FigureCanvasAgg), err_msg=layout)
