"""The Agg canvas of the report's PNGs: each text laid out once and each glyph rasterized once per process.

Matplotlib's Agg renderer lays out every string (HarfBuzz shaping) and rasterizes every glyph each
time a text is drawn, and its cache of text extents lives with one renderer, i.e. one figure. A
report draws the same strings (axis labels, titles, legend entries, tick labels) on every page, so
:class:`ReportRenderer` keeps four process-wide caches:

* the extent (width, height, descent) of a string in a font at a resolution;
* the glyphs of a string in a font at a resolution (its layout);
* a font's line metrics (ascent, descent, line gap) at a size and resolution, which every text's
  layout reads from the font file's tables;
* the bitmap of a glyph in a font, size, resolution and rotation, at a sub-pixel offset (the 1/64
  pixel fraction of its position: FreeType renders a glyph translated by whole pixels to the same
  bitmap, shifted).

The images are identical to Agg's own, pixel for pixel (``tests/test_report_agg.py``): only the
repeated work is skipped. Mathtext and TeX strings go through Agg unchanged.

Within one draw, :class:`ReportCanvas` also places each axis' ticks once (:func:`ticks_once`) and
measures each legend once (:func:`legends_once`), where Agg asks again for what it has just computed
(``tests/test_report_agg.py``, ``tests/test_report_legend.py``).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import (
    FigureCanvasAgg,
    RendererAgg,
    get_hinting_flag,
)
from matplotlib.ft2font import RenderMode

__all__ = ["ReportCanvas", "ReportRenderer", "clear_text_caches", "legends_once", "supported", "ticks_once"]

#: Entries kept per cache before it is emptied (a report uses a few thousand).
_MAX_ENTRIES = 50_000

_EXTENTS: dict = {}
_LAYOUTS: dict = {}
_GLYPHS: dict = {}
_HEIGHTS: dict = {}


def supported() -> bool:
    """Whether this matplotlib has the private text API the renderer uses (matplotlib 3.10 and 3.11 do).

    The renderer calls ``FT2Font._layout``, ``_set_transform`` and ``_render_glyph`` and
    ``RendererAgg._prepare_font``, which matplotlib may change in any release. When one is missing,
    :func:`slippipe.report.html.figure_png` draws with Agg's own canvas: the same pixels, slower.
    """
    from matplotlib.ft2font import FT2Font

    return (all(hasattr(FT2Font, name) for name in ("_layout", "_set_transform", "_render_glyph"))
            and hasattr(RendererAgg, "_prepare_font"))


def clear_text_caches() -> None:
    """Empty the text caches (e.g. after the fonts or ``text.hinting`` change)."""
    for c in (_EXTENTS, _LAYOUTS, _GLYPHS, _HEIGHTS):
        c.clear()


def _put(cache: dict, key, value):
    if len(cache) >= _MAX_ENTRIES:
        cache.clear()
    cache[key] = value
    return value


def _hashable(v):
    """A text's font features or language as a dict key (lists become tuples)."""
    if isinstance(v, list):
        return tuple(_hashable(x) for x in v)
    return v


def _font_height_metrics(prop, dpi: float) -> tuple:
    """A font's ascent, descent and line gap in pixels, as ``Text._get_layout`` reads them (OS/2, else hhea)."""
    from matplotlib.font_manager import fontManager, get_font

    font = get_font(fontManager._find_fonts_by_props(prop))
    for table_name, gap, ascent, descent in (("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
                                             ("hhea", "lineGap", "ascent", "descent")):
        table = font.get_sfnt_table(table_name)
        if table is None:
            continue
        scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * prop.get_size_in_points() * dpi / 72
        return table[ascent] * scale, -table[descent] * scale, table[gap] * scale
    return None, None, None


class ReportRenderer(RendererAgg):
    """:class:`~matplotlib.backends.backend_agg.RendererAgg` with process-wide text caches (module docstring)."""

    def _get_font_height_metrics(self, prop):
        """The line metrics ``Text._get_layout`` asks a renderer for (matplotlib >= 3.11), once per font, size and
        resolution; without this hook it looks up the font and reads two of its tables for every text it lays out."""
        key = (prop.copy(), self.dpi)
        hit = _HEIGHTS.get(key)
        return hit if hit is not None else _put(_HEIGHTS, key, _font_height_metrics(prop, self.dpi))

    def get_text_width_height_descent(self, s, prop, ismath):
        if ismath:
            return super().get_text_width_height_descent(s, prop, ismath)
        key = (s, prop.copy(), self.dpi, mpl.rcParams["text.hinting"], mpl.rcParams["text.hinting_factor"])
        hit = _EXTENTS.get(key)
        return hit if hit is not None else _put(_EXTENTS, key, super().get_text_width_height_descent(s, prop, ismath))

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if ismath:
            return super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        flags = get_hinting_flag()
        key = (s, prop.copy(), self.dpi, flags, mpl.rcParams["text.hinting_factor"], _hashable(features),
               _hashable(language))
        items = _LAYOUTS.get(key)
        if items is None:
            font = self._prepare_font(prop)
            items = _put(_LAYOUTS, key, tuple((it.ft_object, it.glyph_index, it.x, it.y) for it in
                                              font._layout(s, flags=flags, features=features, language=language)))
        self._draw_glyphs(gc, x, y, angle, prop.get_size_in_points(), items, flags)

    def _draw_glyphs(self, gc, x, y, angle, size, items, flags) -> None:
        """Agg's ``_draw_text_glyphs_and_boxes`` (no boxes, no slant) with each glyph bitmap rasterized once."""
        cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        matrix = (0x10000 * np.array([[cos, -sin], [sin, cos]])).round().astype(int)
        mkey = tuple(matrix.ravel().tolist())
        aa = bool(gc.get_antialiased())
        height = self.height
        for font, glyph_index, dx, dy in items:               # dy is upwards
            px = round(0x40 * (x + dx * cos - dy * sin))        # 26.6 fixed point; FreeType's y is upwards
            py = round(0x40 * (height - y + dx * sin + dy * cos))
            key = (font, size, self.dpi, glyph_index, mkey, px & 63, py & 63, flags, aa)
            hit = _GLYPHS.get(key)
            if hit is None:
                font.set_size(size, self.dpi)
                font._set_transform(matrix, [px & 63, py & 63])   # the sub-pixel part only
                bitmap = font._render_glyph(glyph_index, flags, RenderMode.NORMAL if aa else RenderMode.MONO)
                buf = np.array(bitmap.buffer, copy=True)
                if not aa:
                    buf *= 0xff
                hit = _put(_GLYPHS, key, (buf, bitmap.left, bitmap.top))
            buf, left, top = hit
            # draw_text_image's y is downwards and names the bitmap's bottom side
            self._renderer.draw_text_image(buf, left + (px >> 6), int(height) - (top + (py >> 6)) + buf.shape[0],
                                           0, gc)


def _axes_axis(fig) -> list:
    """Every axis (x, y and, on a 3-D axes, z) of every axes of a figure, its subfigures' and child axes' included."""
    out = []
    stack = list(fig.get_axes())
    while stack:
        ax = stack.pop()
        out += list(getattr(ax, "_axis_map", {}).values())
        stack += list(getattr(ax, "child_axes", []))
    return out


@contextmanager
def ticks_once(fig):
    """Within the block, each axis of ``fig`` places its ticks and measures their labels once.

    Agg's draw of an axis asks for its ticks (locator, formatter, tick positions and labels:
    ``Axis._update_ticks``) and their labels' boxes (``_get_ticklabel_bboxes``) once to draw them and
    again to place the axis label beside them (``_update_label_position`` through
    ``_get_tick_boxes_siblings``); nothing moves the view or the ticks in between. The block answers
    the repeated questions with the first answer: the same image (``tests/test_report_agg.py``).
    Meant for one draw of the figure (the view limits must not change inside the block). A figure with a
    layout engine (constrained, tight) is left alone: the engine measures the ticks, moves the axes, and
    the ticks placed before the move are not those drawn after it.
    """
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    engine = fig.get_layout_engine()
    axes_axis = _axes_axis(fig) if engine is None or isinstance(engine, PlaceHolderLayoutEngine) else []
    patched = []
    for axis in axes_axis:
        if "_update_ticks" in axis.__dict__ or "_get_ticklabel_bboxes" in axis.__dict__:
            continue                              # nested block: the outer one answers
        ticks_memo: list = []
        boxes_memo: dict = {}

        def update_ticks(_orig=axis._update_ticks, _memo=ticks_memo):
            if not _memo:
                _memo.append(_orig())
            return _memo[0]

        def ticklabel_bboxes(ticks, renderer, _orig=axis._get_ticklabel_bboxes, _memo=boxes_memo):
            key = (id(ticks), id(renderer))
            hit = _memo.get(key)
            if hit is None or hit[0] is not ticks:
                hit = _memo[key] = (ticks, _orig(ticks, renderer))
            return hit[1]

        axis._update_ticks = update_ticks
        axis._get_ticklabel_bboxes = ticklabel_bboxes
        patched.append(axis)
    try:
        yield
    finally:
        for axis in patched:
            del axis._update_ticks
            del axis._get_ticklabel_bboxes


def _legend_boxes(fig) -> list:
    """The packers and text areas of every legend of a figure (its axes' and child axes' included).

    A legend in ``mode="expand"`` is left out: its draw sets the width of its box before measuring it.
    """
    from matplotlib.offsetbox import OffsetBox, PackerBase, PaddedBox, TextArea

    legends = list(getattr(fig, "legends", []))
    stack = list(fig.get_axes())
    while stack:
        ax = stack.pop()
        if ax.get_legend() is not None:
            legends.append(ax.get_legend())
        stack += list(getattr(ax, "child_axes", []))
    out = []
    for lg in legends:
        if getattr(lg, "_mode", None) == "expand" or getattr(lg, "_legend_box", None) is None:
            continue
        boxes = [lg._legend_box]
        while boxes:
            b = boxes.pop()
            if isinstance(b, (PackerBase, PaddedBox, TextArea)):
                out.append(b)
            boxes += [c for c in b.get_children() if isinstance(c, OffsetBox)]
    return out


@contextmanager
def legends_once(fig):
    """Within the block, each box of the legends of ``fig`` is measured once per renderer.

    Agg's draw of a legend measures its box tree (``VPacker``/``HPacker`` offsets, each entry's text
    extent: ``_get_bbox_and_child_offsets``, ``TextArea.get_bbox``) once to place the legend and
    again at each level of the tree it draws (a box draws its children after measuring them, and each
    child measures its own children again): an entry's text is measured five times. Nothing changes a
    box's size in between (a legend in ``mode="expand"`` is left alone: its draw resizes its box), so
    the block answers the repeated questions with the first answer: the same image
    (``tests/test_report_legend.py``). Meant for one draw of the figure.
    """
    from matplotlib.offsetbox import TextArea

    patched = []
    for box in _legend_boxes(fig):
        name = "get_bbox" if isinstance(box, TextArea) else "_get_bbox_and_child_offsets"
        if name in box.__dict__:
            continue                              # nested block: the outer one answers
        memo: list = []

        def measured(renderer, _orig=getattr(box, name), _memo=memo):
            if not _memo or _memo[0] is not renderer:
                _memo[:] = [renderer, _orig(renderer)]
            return _memo[1]

        setattr(box, name, measured)
        patched.append((box, name))
    try:
        yield
    finally:
        for box, name in patched:
            delattr(box, name)


class ReportCanvas(FigureCanvasAgg):
    """An Agg canvas drawing with :class:`ReportRenderer`; per draw, each axis' ticks are placed once
    (:func:`ticks_once`) and each legend is measured once (:func:`legends_once`)."""

    def draw(self):
        with ticks_once(self.figure), legends_once(self.figure):
            super().draw()

    def get_renderer(self):
        w, h = self.get_width_height(physical=True)
        key = w, h, self.figure.dpi
        if self._lastKey != key:
            self.renderer = ReportRenderer(w, h, self.figure.dpi)
            self._lastKey = key
        return self.renderer
