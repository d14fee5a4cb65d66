"""HTML of the report: escaping, the page template (inline CSS and script), figures rendered and embedded."""

from __future__ import annotations

import base64
import html
import io
import os
from pathlib import Path

__all__ = ["PNG_DPI", "esc", "safe_name", "figure_png", "img_tag", "write_svg", "atomic_write", "page", "SORT_JS"]

#: Resolution of the embedded PNG of every figure.
PNG_DPI = 150

#: zlib level of the embedded PNGs: 3 deflates the 81 figures of the sample trials in a third of level 6's time
#: (0.44 s against 1.3 s) for 19 % more bytes (2.75 against 2.31 MB; docs/performance.md, "report").
_PNG_COMPRESS_LEVEL = 3

#: Display width of a figure, pixels per inch of the figure (the text shows at the same size on every figure).
_PX_PER_IN = 130


def esc(s) -> str:
    """Text escaped for HTML content and attribute values."""
    return html.escape(str(s), quote=True)


def safe_name(trial_id: str) -> str:
    """A file name for a trial id (letters, digits and -_. kept, others replaced by _)."""
    keep = "".join(c if c.isalnum() or c in "-_." else "_" for c in trial_id)
    return keep or "trial"


def _canvas(fig):
    """Agg with each text laid out and rasterized once per process (report/_agg.py), or Agg's own canvas on a
    matplotlib without the private text API that needs (same pixels)."""
    try:
        from ._agg import ReportCanvas, supported
    except ImportError:          # matplotlib < 3.10: no ft2font.RenderMode
        supported = None
    if supported is not None and supported():
        return ReportCanvas(fig)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return FigureCanvasAgg(fig)


def figure_png(fig) -> bytes:
    """The figure as an 8-bit palette PNG at :data:`PNG_DPI`, drawn once by Agg; its layout is then frozen.

    A report figure has a few flat colours and their anti-aliased edges: 256 palette colours (no
    dither) keep it visually identical to the RGBA image at about a third of the bytes, and the
    RGBA buffer is quantized directly (no intermediate PNG).
    """
    from PIL import Image

    canvas = _canvas(fig)
    dpi = fig.dpi
    fig.dpi = PNG_DPI
    try:
        canvas.draw()
        w, h = canvas.get_width_height(physical=True)
        rgb = Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")
    finally:
        fig.dpi = dpi
    # the layout is solved once (for the PNG); a vector copy drawn after it reuses it
    fig.set_layout_engine("none")
    buf = io.BytesIO()
    rgb.quantize(colors=256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE).save(
        buf, format="PNG", compress_level=_PNG_COMPRESS_LEVEL, dpi=(PNG_DPI, PNG_DPI))
    return buf.getvalue()


def write_svg(fig, path: Path) -> str:
    """Write the figure as SVG (text kept as text); return the path written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg")
    return str(path)


def img_tag(key: str, title: str, width_in: float, png: bytes) -> str:
    """An <img> with the PNG embedded (base64), shown at a width proportional to the figure's (same text size)."""
    width_px = int(round(width_in * _PX_PER_IN))
    return (f"<img alt=\"{esc(title)}\" data-figure=\"{key}\" style=\"width:{width_px}px\" "
            f"src=\"data:image/png;base64,{base64.b64encode(png).decode('ascii')}\">")


def atomic_write(path: Path, text: str) -> None:
    """Write a text file so that a reader never sees it half-written (temporary file, then rename)."""
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


_CSS = """
body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:1.5em auto;max-width:1100px;
color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.25em .55em;
text-align:left;vertical-align:top}th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
.figure img{max-width:100%;height:auto;border:1px solid #eee}.caption{font-size:.88em;color:#444}
.note{background:#fff6d6;border-left:4px solid #e0b000;padding:.3em .7em;margin:.4em 0;font-size:.9em}
.stale{background:#ffe3e3;border-left:4px solid #d00000;padding:.3em .7em;margin:.4em 0}
.ok{color:#17702b}.missing{color:#8a5a00}.bad{color:#b00000;font-weight:bold}
footer{margin-top:2.5em;border-top:1px solid #ccc;font-size:.8em;color:#555}
footer pre{white-space:pre-wrap;background:#f8f8f8;padding:.4em;font-size:.95em}
th.sortable{cursor:pointer}th.sortable:after{content:' \\2195';color:#999}
.links a{font-size:.85em;margin-right:.8em}
tr.group th{background:#e4ecf5;text-align:left}
.calibration{background:#eef4ff;border-left:4px solid #3b6fb6;padding:.3em .7em;margin:.4em 0}
"""

SORT_JS = """
(function(){
  function key(td){var v=td.getAttribute('data-value');if(v===null)v=td.textContent;return v;}
  document.querySelectorAll('table.sortable').forEach(function(tab){
    var ths=tab.querySelectorAll('thead th');
    ths.forEach(function(th,ci){
      th.classList.add('sortable');
      th.addEventListener('click',function(){
        var asc=th.getAttribute('data-dir')!=='asc';
        ths.forEach(function(h){h.removeAttribute('data-dir');});th.setAttribute('data-dir',asc?'asc':'desc');
        Array.prototype.forEach.call(tab.tBodies,function(body){
          var rows=Array.prototype.filter.call(body.rows,function(r){return !r.classList.contains('group');});
          rows.sort(function(a,b){
            var x=key(a.cells[ci]),y=key(b.cells[ci]);
            if(x===''&&y==='')return 0;if(x==='')return 1;if(y==='')return -1;
            var fx=parseFloat(x),fy=parseFloat(y);
            var c=(!isNaN(fx)&&!isNaN(fy)&&isFinite(x)&&isFinite(y))?fx-fy:x.localeCompare(y);
            return asc?c:-c;});
          rows.forEach(function(r){body.appendChild(r);});
        });
      });
    });
  });
})();
"""


def page(title: str, body: str, *, script: str = "") -> str:
    """A whole HTML document: the template with its inline CSS, ``body`` and an optional inline script."""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{esc(title)}</title>"
            f"<style>{_CSS}</style></head><body>\n{body}\n"
            + (f"<script>{script}</script>" if script else "") + "</body></html>\n")
