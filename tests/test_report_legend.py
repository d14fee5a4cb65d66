"""The report canvas measures each legend once per draw (report/_agg.py, ``legends_once``) and draws what Agg draws."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.offsetbox import TextArea

from slippipe.report import _agg
from slippipe.report.html import PNG_DPI


def _rgba(fig, canvas_class) -> np.ndarray:
    canvas = canvas_class(fig)
    fig.dpi = PNG_DPI
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def _legend_figure(mode=None, layout=None) -> Figure:
    """Legends as the report draws them (outside the axes, no frame, small font) and harder ones: a title, two
    columns, a two-line entry, markers only, a figure legend, a legend on a child axes, one in expand mode."""
    fig = Figure(figsize=(5.0, 3.0), layout=layout)
    ax1, ax2 = fig.subplots(1, 2, gridspec_kw=None if layout else dict(wspace=1.1))   # room for ax1's legend
    ax1.plot([0, 1], [0, 1], "--", label="left measured (plates)")
    ax1.plot([0, 1], [1, 0], "v", mfc="none", label="step peak\n(weight acceptance)")
    ax1.axvspan(0.2, 0.4, color="0.8", label="S2 double stance")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False, fontsize=6, title="RCOF")
    for k in range(5):
        ax2.plot([0, 1], [k, k + 1], label=f"q{k + 1}")
    ax2.legend(ncols=2, loc="lower right", mode=mode, bbox_to_anchor=(0, 0, 1, 1) if mode else None)
    inset = ax2.inset_axes([0.1, 0.55, 0.35, 0.35])
    inset.plot([0, 1], [0, 1], label="inset")
    inset.legend(loc="best")
    fig.legend(handles=ax1.get_lines()[:1], labels=["figure legend"], loc="lower left")
    return fig


def test_legends_are_measured_once_per_draw(monkeypatch):
    """The same pixels as Agg's canvas; each entry's text area is measured once per draw (Agg: several times); a
    legend changed between two draws is drawn as changed; a legend in expand mode is left to Agg's way (its width
    follows its anchor's, which a layout engine moves after measuring the legend)."""
    calls = []
    orig = TextArea.get_bbox
    monkeypatch.setattr(TextArea, "get_bbox", lambda self, renderer: calls.append(self) or orig(self, renderer))
    fig = _legend_figure()
    ref = _rgba(fig, FigureCanvasAgg)
    n_agg = len(calls)
    calls.clear()
    np.testing.assert_array_equal(_rgba(fig, _agg.ReportCanvas), ref)
    n_areas = len(set(map(id, calls)))
    assert n_areas == 11                          # 4 legends: title + 3 entries, 5, 1, 1 (no title: not drawn)
    assert len(calls) == n_areas and n_agg >= 4 * n_areas
    assert not any("get_bbox" in vars(a) for a in calls)             # the instances are given back their methods
    lg = fig.axes[0].get_legend()                 # a longer entry: a wider legend
    lg.get_texts()[0].set_text("left measured (plates and shoe sensors)")
    lg.get_title().set_text("RCOF, both feet")
    fig.legends[0].get_texts()[0].set_text("a figure legend")
    ref2 = _rgba(fig, FigureCanvasAgg)
    assert not np.array_equal(ref2, ref)
    np.testing.assert_array_equal(_rgba(fig, _agg.ReportCanvas), ref2)
    for mode, layout in ((None, "constrained"), ("expand", None), ("expand", "constrained")):
        np.testing.assert_array_equal(_rgba(_legend_figure(mode, layout), _agg.ReportCanvas),
                                      _rgba(_legend_figure(mode, layout), FigureCanvasAgg), err_msg=f"{mode} {layout}")
