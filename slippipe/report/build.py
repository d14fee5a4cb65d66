"""One trial's report (``slippipe report``): read the file, gather its sections, write the HTML page or the PDF.

:func:`build_trial_report` reads one trial file (through :mod:`slippipe.report._access`), gathers the
sections its stages allow (:mod:`slippipe.report.sections`) and writes one self-contained HTML page
(:mod:`slippipe.report.page`: figures embedded once, as base64 PNG; no external resource, opens
offline) or, with ``fmt="pdf"``, one multi-page PDF. Each figure's SVG is written beside the page
only on request (``svg=True``). A stage that is missing gets a note saying why; a stale stage is
flagged. :func:`build_index` (:mod:`slippipe.report.index`) writes the dataset page.

The functions take paths and return results; they print nothing. Matplotlib draws with Agg
(``Figure.savefig`` picks the file format's own backend; no pyplot state is used).
"""

from __future__ import annotations

import json
import math
import os
import textwrap
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import ParameterError
from ..io.hdf5 import utc_now
from ._access import TrialView, jsonable, num, truthy
from .facts import (KEY_FIGURES, STAGE_GROUPS, available_cof, calibration_info, format_value, key_figures,
                    missing_reasons, participant, rollover_fits, stage_state)
from .figures import reuse_figures
from .html import PNG_DPI, atomic_write, safe_name, write_svg
from .index import build_index
from .page import trial_page
from .results import ReportResult
from .sections import FIGURE_KEYS, trial_sections

__all__ = ["ReportResult", "build_trial_report", "build_index", "KEY_FIGURES", "FORMATS", "FIGURE_KEYS"]

#: Output formats of a trial report.
FORMATS = ("html", "pdf")

_PNG_DPI = PNG_DPI   # the name the tests and older callers use


def build_trial_report(trial_path, out_dir, *, fmt: str = "html", figures=None, svg: bool = False,
                       stale: dict | None = None) -> ReportResult:
    """Write the report of one trial.

    Parameters
    ----------
    trial_path : str or os.PathLike
        A slippipe trial file (``*_desc-slippipe_trial.h5``).
    out_dir : str or os.PathLike
        Output folder; the page is ``<out_dir>/<trial_id>.html`` (or ``.pdf``).
    fmt : {"html", "pdf"}, default "html"
        Page format. ``"html"``: one self-contained page, each figure embedded once (PNG). ``"pdf"``:
        one multi-page PDF (matplotlib's PDF backend): a summary page, the captions, then one figure per page.
    figures : iterable of str or None, default None
        Draw only these figures (names in :data:`FIGURE_KEYS`); None: every figure the file allows.
    svg : bool, default False
        Also write each figure as SVG, ``<out_dir>/<trial_id>/<figure>.svg`` (``slippipe report --svg``).
    stale : dict or None, default None
        The file's stale groups and why (:func:`slippipe.io.trialfile.find_stale`) when the caller has
        them already (``slippipe report``: the runner's check), so the inputs are hashed once; None:
        computed here.

    Returns
    -------
    ReportResult
        Page path, key figures for the index row, what is missing and stale.

    Raises
    ------
    InputFileError
        If the file is not a readable slippipe trial file.
    ParameterError
        If ``fmt`` or a figure name is unknown.
    """
    t0 = time.perf_counter()
    trial_path = Path(trial_path)
    _check_choice("--format", fmt, FORMATS)
    only = None
    if figures is not None:
        only = set()
        for name in figures:
            _check_choice("--figures", name, FIGURE_KEYS)
            only.add(name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with TrialView(trial_path, stale=stale) as view:
        res = _result(view, trial_path)
        secs = trial_sections(view, res.missing, only)
        name = safe_name(res.trial_id)
        if fmt == "pdf":
            page = out_dir / f"{name}.pdf"
            res.figures = _write_pdf(page, view, res, secs, fig_dir=out_dir / name, svg=svg)
        else:
            page = out_dir / f"{name}.html"
            with reuse_figures():      # one figure at a time: each kind redraws the axes of the last page's
                text, res.figures = trial_page(view, res.trial_id, res.subject, res.row, secs, res.missing,
                                               fig_dir=out_dir / name, svg=svg)
            atomic_write(page, text)
    res.page, res.status = str(page), "ok"
    res.seconds = time.perf_counter() - t0
    return res


def _check_choice(option: str, value, allowed) -> None:
    if value in allowed:
        return
    from difflib import get_close_matches

    hint = get_close_matches(str(value), allowed, n=1)
    raise ParameterError(f"{option}: {value!r} is not one of {', '.join(allowed)}."
                         + (f" Did you mean {hint[0]!r}?" if hint else ""))


def _result(view: TrialView, trial_path: Path) -> ReportResult:
    """The trial's index row: identity, participant, calibration links, key figures, per-step RCOF, roll-over."""
    trial_id = str(view.root.get("trial_id") or trial_path.stem)
    missing = missing_reasons(view)
    cal = calibration_info(view)
    res = ReportResult(source=str(trial_path), trial_id=trial_id,
                       subject=str(view.root.get("subject", "") or view.root.get("subject_name", "") or ""),
                       participant=participant(view), calibration_role=cal["role"],
                       calibration_used_by=cal["used_by"], calibration_uses=cal["uses"],
                       row=key_figures(view), missing=missing, stale=dict(view.stale))
    steps = view.steps
    if steps is not None and "peak_rcof" in steps:
        sl = steps["slip"].astype(int) if "slip" in steps else np.zeros(len(steps), int)
        res.step_rcof = [(str(s), float(p), bool(x)) for s, p, x in zip(steps["side"], steps["peak_rcof"].astype(float), sl)
                         if math.isfinite(float(p))]
    for gname in ("kinetics/rollover", "kinetics/shoe/rollover"):
        r = num(view.attrs(gname).get("radius_m"))
        if math.isfinite(r):
            res.rollover_radius_m = r
            res.rollover_well_conditioned = truthy(view.attrs(gname).get("well_conditioned", False))
            break
    res.rollover_fits = rollover_fits(view)
    res.available_cof = available_cof(view)
    return res


# ------------------------------------------------------------------------------------------------
# PDF
# ------------------------------------------------------------------------------------------------

def _text_pages(lines: list[str], *, width: int = 100, per_page: int = 95):
    """Monospace A4 pages holding ``lines`` (wrapped)."""
    from matplotlib.figure import Figure

    wrapped = []
    for ln in lines:
        wrapped += textwrap.wrap(ln, width, subsequent_indent="      ") or [""]
    for k in range(0, max(len(wrapped), 1), per_page):
        fig = Figure(figsize=(8.27, 11.69))
        fig.text(0.06, 0.96, "\n".join(wrapped[k:k + per_page]), va="top", family="monospace", fontsize=7)
        yield fig


def _cover_lines(view: TrialView, res: ReportResult) -> list[str]:
    lines = [f"slippipe report: {res.trial_id}", ""]
    if res.calibration_role:
        lines += [f"calibration trial: {res.calibration_role}; no gait figures.",
                  "used by: " + (", ".join(res.calibration_used_by) or "no walk of this dataset"), ""]
    else:
        lines += [f"{t:>16}: {format_value(k, res.row.get(k))}" for k, t, *_ in KEY_FIGURES]
    lines += ["", "stages:"]
    for g in STAGE_GROUPS:
        state, _, why = stage_state(view, g, res.missing)
        lines.append(f"  /{g}: {state}" + (f" ({why})" if why and state != "present" else ""))
    lines += ["", f"report by slippipe {__version__} on {utc_now()}", "input files:"]
    src = view.root.get("source_files", []) or []
    for s in src if isinstance(src, list) else []:
        if isinstance(s, dict):
            lines.append(f"  {s.get('path', '')}  sha256 {s.get('sha256', '')}")
    for g in view.top:
        lines.append(f"/{g} params: {json.dumps(jsonable(view.group_params(g)))[:300]}")
    return lines


def _write_pdf(page: Path, view: TrialView, res: ReportResult, secs, *, fig_dir: Path, svg: bool) -> dict:
    """Cover page, the captions (a missing part said there, never on a figure), then one figure per page."""
    from matplotlib.backends.backend_pdf import PdfPages

    drawn = [(s, s.draw()) for s in secs if s.draw is not None]
    captions = ["", "Figures (one per page after the captions):"]
    for k, (s, fig) in enumerate(drawn, 1):
        captions.append(f"Figure {k}. {s.title}. " + "".join(t for _, t in s.caption_parts(fig)))
    for s in secs:
        if s.draw is None and s.note:
            captions.append(f"{s.title}: {s.note_prefix}{s.note}")
        if s.text is not None:
            captions += [f"{s.title}:"] + s.text()
    files = {}
    tmp = page.with_name(page.name + f".{os.getpid()}.tmp")
    with PdfPages(tmp, metadata={"Title": f"slippipe report {res.trial_id}", "Creator": f"slippipe {__version__}"}) as pdf:
        for fig in _text_pages(_cover_lines(view, res) + captions):
            pdf.savefig(fig)
        for s, fig in drawn:
            pdf.savefig(fig)
            files[s.key] = [write_svg(fig, fig_dir / f"{s.key}.svg")] if svg else []
        os.replace(tmp, page)
    return files
