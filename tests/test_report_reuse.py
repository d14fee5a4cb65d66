"""A report figure redrawn into the Figure of another trial (``figures.reuse_figures``) has the pixels of one built afresh."""

from __future__ import annotations

import numpy as np
import pytest

from slippipe.report import figures as F
from slippipe.report._access import TrialView
from slippipe.report.facts import missing_reasons
from slippipe.report.html import PNG_DPI, _canvas
from slippipe.report.sections import trial_sections

from .test_report import write_synthetic

#: The figure kinds that draw into a kept Figure (``kind`` given to ``_figure_axes``); the 3-D portrait does not.
REUSED = {"cop_circle", "joint_angles", "grf", "plate_forces", "rcof", "slip_distance", "slips", "stick_figures",
          "hzd_portrait_2d", "poincare", "recovery_sweep", "sync", "events"}


def _rgba(fig) -> np.ndarray:
    """The figure drawn as the page draws it (report canvas at the PNG resolution), as an RGBA array."""
    canvas = _canvas(fig)
    dpi, fig.dpi = fig.dpi, PNG_DPI
    try:
        canvas.draw()
        return np.asarray(canvas.buffer_rgba()).copy()
    finally:
        fig.dpi = dpi


def _figures(path, reuse: bool) -> dict:
    """Each section's (figure, image, drawn elements, caption) of one trial file."""
    out = {}
    with TrialView(path) as view:
        for s in trial_sections(view, missing_reasons(view)):
            if s.draw is None:
                continue
            if reuse:
                with F.reuse_figures():
                    fig = s.draw()
            else:
                fig = s.draw()
            drawn = F.drawn_elements(fig)
            out[s.key] = fig, _rgba(fig), drawn, s.caption_parts(fig, drawn)
    return out


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    """Two synthetic trials that differ in data and in what is drawn: with the model and HZD, and without."""
    d = tmp_path_factory.mktemp("reuse")
    full = d / "sub-syn01_ses-01_task-walk_run-01_desc-slippipe_trial.h5"
    bare = d / "sub-syn01_ses-01_task-walk_run-02_desc-slippipe_trial.h5"
    write_synthetic(full, scale=1.3)
    write_synthetic(bare, model=False, hzd=False, sync="refused")
    return full, bare


@pytest.mark.parametrize("order", ["full_then_bare", "bare_then_full"])
def test_reused_figure_has_the_pixels_of_a_fresh_one(trials, order):
    first, second = trials if order == "full_then_bare" else trials[::-1]
    F.clear_figure_pool()
    try:
        fresh = _figures(second, reuse=False)
        kept = _figures(first, reuse=True)           # fills the pool with the first trial's figures
        again = _figures(second, reuse=True)         # the second trial drawn into them
    finally:
        F.clear_figure_pool()
    reused = {k for k in again if k in kept and again[k][0] is kept[k][0]}
    # the reuse happened (else this test compares fresh with fresh): every kind with the same layout in both
    assert reused >= {"joint_angles", "grf", "rcof", "events"}, sorted(reused)
    assert reused <= REUSED
    for key, (fig, img, drawn, caption) in again.items():
        _, ref, ref_drawn, ref_caption = fresh[key]
        assert fig is not fresh[key][0]
        assert img.shape == ref.shape, key
        # exact: the same artists drawn by the same Agg on a reset axes; a stale artist, limit or tick state of
        # the first trial moves pixels (measured on the 81 figures of the sample trials: 0 pixels differ)
        np.testing.assert_array_equal(img, ref, err_msg=f"{key} ({order})")
        assert drawn == ref_drawn, key
        assert caption == ref_caption, key


def test_figures_outside_the_block_are_new(trials):
    """Outside ``reuse_figures`` every call builds a Figure (the figure functions stay pure)."""
    F.clear_figure_pool()
    a = _figures(trials[0], reuse=False)
    b = _figures(trials[0], reuse=False)
    assert all(a[k][0] is not b[k][0] for k in a)
    F.clear_figure_pool()


def test_an_empty_panel_after_a_full_one_is_reset():
    """Axes limits, ticks and legend of the last trial do not survive into a panel with nothing to draw."""
    t = np.linspace(3.0, 9.0, 200)
    full = dict(series={"left": (t, 0.2 * np.sin(t))}, available_cof=0.4, intervals=[("S2", 4.0, 4.3)])
    empty = dict(series={"left": (t, np.full_like(t, np.nan))})
    ref = _rgba(F.plot_rcof(**empty))
    F.clear_figure_pool()
    try:
        with F.reuse_figures():
            first = F.plot_rcof(**full)
            _rgba(first)
            second = F.plot_rcof(**empty)
    finally:
        F.clear_figure_pool()
    assert second is first
    np.testing.assert_array_equal(_rgba(second), ref)


def _events(sources):
    import pandas as pd

    rows = [(0.5 + 0.9 * k + 0.1 * j, kind, side, src) for j, src in enumerate(sources) for k, (kind, side) in
            enumerate([("foot_strike", "left"), ("foot_off", "right"), ("foot_strike", "right")])]
    return pd.DataFrame(rows, columns=["time", "kind", "side", "source"])


def test_a_kept_figure_takes_the_height_of_the_new_one():
    """A kind whose height follows the data (event rows here; the stick figures' panels) redraws its kept figure at
    the new size and margins: the pixels of a fresh figure, exactly."""
    tall = dict(events=_events(["force", "shoe", "kinematic"]), t_range=(0.0, 3.5), intervals=[("S2", 1.0, 1.2)])
    short = dict(events=_events(["force"]), t_range=(0.2, 3.0))
    for first, second in ((tall, short), (short, tall)):
        ref = _rgba(F.plot_event_timeline(**second))
        F.clear_figure_pool()
        try:
            with F.reuse_figures():
                a = F.plot_event_timeline(**first)
                img_a = _rgba(a)
                b = F.plot_event_timeline(**second)
        finally:
            F.clear_figure_pool()
        assert b is a                            # reused although the height differs (2.58 against 1.46 in)
        assert img_a.shape != ref.shape
        np.testing.assert_array_equal(_rgba(b), ref)


def _slip(k: int, contact: str = "heel") -> dict:
    """One slide of ``plot_slips``: the marker slides ``2 + k`` cm forward from 0.3 s, faster for a later slide."""
    t = np.linspace(0.0, 1.0 + 0.2 * k, 120)
    x = 0.02 * (1 + 0.5 * k) / (1 + np.exp(-(t - 0.4) / 0.05))
    v = np.gradient(x, t)
    i = int(np.argmax(v))
    return dict(side="left" if k % 2 else "right", contact=contact, direction="forward", phase="S3", **{"class": "slip"},
                distance_m=float(x[-1] - x[0]), onset_s=0.3, end_s=0.6, peak_velocity_s=float(t[i]),
                peak_velocity_m_s=float(v[i]), fragments=[(0.3, 0.45, 0.01), (0.45, 0.6, 0.01)] if k == 1 else [],
                time=t, heel_x=x, toe_x=0.8 * x, heel_v=v, toe_v=0.8 * v)


def test_a_kept_figure_is_regridded_to_another_number_of_rows():
    """The slips figure (one row per slide) drawn with 3, 1, 2, 4 then 3 slides into one kept Figure: its axes are
    taken off and put back row by row, and every drawing has the pixels of a fresh figure; a grid of shared axes
    is not regridded."""
    runs = [[_slip(0), _slip(1, "toe"), _slip(2)], [_slip(3)], [_slip(1), _slip(0, "toe")],
            [_slip(k) for k in range(4)], [_slip(2), _slip(1), _slip(0)]]
    refs = [_rgba(F.plot_slips(slips)) for slips in runs]
    F.clear_figure_pool()
    try:
        with F.reuse_figures():
            figs = []
            for slips, ref in zip(runs, refs):
                fig = F.plot_slips(slips)
                figs.append(fig)
                assert len(fig.axes) == 2 * len(slips)
                np.testing.assert_array_equal(_rgba(fig), ref, err_msg=f"{len(slips)} slides")
    finally:
        F.clear_figure_pool()
    assert all(f is figs[0] for f in figs)
    from slippipe.report.figures._base import _rows_key

    assert _rows_key(dict(nrows=2, ncols=1, sharex=True, squeeze=False)) is None
    assert _rows_key(dict(nrows=2, ncols=2)) is None              # squeezed: 1 row is another shape
