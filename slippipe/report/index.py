"""The dataset page ``index.html``: trials grouped by participant (sortable), and the dataset figures."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .. import __version__
from ..io.hdf5 import utc_now
from ._access import num
from .facts import KEY_FIGURES, data_value, format_value
from .figures import plot_dataset_rcof, plot_dataset_rollover
from .html import SORT_JS, atomic_write, esc, figure_png, img_tag, page, write_svg
from .page import cell_flag, cell_star
from .results import ReportResult

__all__ = ["build_index", "dataset_rollover"]

_UNKNOWN = "participant unknown"


def _as_result(r):
    if isinstance(r, ReportResult):
        return r
    if isinstance(r, dict):
        known = {k: v for k, v in r.items() if k in ReportResult.__dataclass_fields__}
        known.setdefault("source", r.get("source", r.get("output", "")))
        res = ReportResult(**known)
        res.rollover_radius_m = num(res.rollover_radius_m)
        res.available_cof = num(res.available_cof)
        return res
    raise TypeError(f"index row must be a ReportResult or a dict, got {type(r).__name__}")


def _group(r) -> str:
    return r.participant or r.subject or _UNKNOWN


def _strip_unit(key: str, text: str) -> str:
    """Index cells show the unit in the column header, not in each cell."""
    unit = {k: u for k, _, u, *_ in KEY_FIGURES}.get(key, "")
    return text[: -len(unit) - 1] if unit and text.endswith(" " + unit) else text


def _notes(r) -> str:
    notes = []
    if r.status != "ok":
        notes.append(f"<span class=\"bad\">failed: {esc(r.error)}</span>")
    if r.calibration_role:
        notes.append(f"calibration trial: {esc(r.calibration_role)}; used by "
                     + (esc(", ".join(r.calibration_used_by)) if r.calibration_used_by else "no walk"))
    elif r.calibration_uses:
        notes.append("calibration: " + esc(", ".join(Path(u).name for u in r.calibration_uses)))
    if r.stale:
        notes.append("<span class=\"bad\">stale: " + esc(", ".join("/" + g for g in r.stale)) + "</span>")
    if r.missing and not r.calibration_role:
        notes.append("missing: " + esc(", ".join("/" + g for g in r.missing)))
    return "; ".join(notes)


def _row(r, out_dir: Path) -> str:
    link = Path(os.path.relpath(r.page, out_dir)).as_posix() if r.page else ""
    first = (f"<td data-value=\"{esc(r.trial_id)}\"><a href=\"{esc(link)}\">{esc(r.trial_id)}</a></td>"
             if link else f"<td data-value=\"{esc(r.trial_id)}\">{esc(r.trial_id)}</td>")
    if r.calibration_role:     # no gait figures for a calibration trial
        cells = "".join(f"<td class=\"num\" data-key=\"{k}\" data-value=\"\"></td>" for k, *_ in KEY_FIGURES)
    else:
        cells = "".join(
            f"<td class=\"num\" data-key=\"{k}\" data-value=\"{esc(data_value(r.row.get(k)))}\"{cell_flag(k, r.row)}>"
            f"{esc(_strip_unit(k, format_value(k, r.row.get(k))))}{cell_star(k, r.row)}</td>" for k, *_ in KEY_FIGURES)
    kind = "calibration" if r.calibration_role else "walk"
    return (f"<tr data-trial=\"{esc(r.trial_id)}\" data-participant=\"{esc(_group(r))}\" data-kind=\"{kind}\">"
            f"{first}<td>{esc(r.subject)}</td>{cells}<td>{_notes(r)}</td></tr>")


def _table(results: list, out_dir: Path) -> str:
    """One tbody per participant (its header row first); a click on a column sorts within each participant."""
    head = "<th>trial</th><th>subject</th>" + "".join(
        f"<th>{esc(t)}{(' (' + u + ')') if u else ''}</th>" for _, t, u, *_ in KEY_FIGURES) + "<th>notes</th>"
    groups: dict[str, list] = {}
    for r in results:
        groups.setdefault(_group(r), []).append(r)
    bodies = []
    for name in sorted(groups, key=lambda g: (g == _UNKNOWN, g)):
        rows = groups[name]
        n_cal = sum(1 for r in rows if r.calibration_role)
        what = f"{len(rows) - n_cal} walk(s)" + (f", {n_cal} calibration trial(s)" if n_cal else "")
        label = name if name == _UNKNOWN else f"participant {name}"
        bodies.append(f"<tbody data-participant=\"{esc(name)}\"><tr class=\"group\"><th colspan=\"{len(KEY_FIGURES) + 3}\">"
                      f"{esc(label)}: {what}</th></tr>" + "".join(_row(r, out_dir) for r in rows) + "</tbody>")
    return f"<table class=\"sortable\" id=\"trials\"><thead><tr>{head}</tr></thead>{''.join(bodies)}</table>"


def dataset_rollover(results) -> tuple[list, list, list, dict]:
    """The well-conditioned shank-frame roll-over radii of the walks, and the fits left out by why.

    Returns
    -------
    (participants, radius_m, sides, left_out)
        One entry per well-conditioned foot fit (``/kinetics/<side>/rollover``); ``left_out`` maps a
        conditioning (``poorly_conditioned``, ``flat``, ``failed``, ...) to (count, first stored reason).
    """
    groups, radii, sides, left = [], [], [], {}
    for r in results:
        if r.status != "ok" or r.calibration_role:
            continue
        for fit in r.rollover_fits or []:
            rad = num(fit.get("radius_m"))
            if fit.get("well_conditioned") and math.isfinite(rad):
                groups.append(_group(r))
                radii.append(rad)
                sides.append(str(fit.get("side", "")))
                continue
            why = str(fit.get("conditioning") or ("no finite radius" if not math.isfinite(rad) else "not well conditioned"))
            n, reason = left.get(why, (0, ""))
            left[why] = (n + 1, reason or str(fit.get("reason", "") or "").split(";")[0])
    return groups, radii, sides, left


def _rollover_caption(n_shown: int, left: dict) -> str:
    cap = (f"Shank-frame roll-over radius (Hansen 2004) of each foot whose fit is well conditioned "
           f"(/kinetics/&lt;side&gt;/rollover), {n_shown} fit(s); bar: the participant's median.")
    if left:
        total = sum(n for n, _ in left.values())
        why = "; ".join(f"{n} {c.replace('_', ' ')}" + (f" ({r})" if r else "")
                        for c, (n, r) in sorted(left.items(), key=lambda kv: -kv[1][0]))
        cap += f" Left out: {total} fit(s) \u2014 {why}."
    return cap


def _dataset_figures(ok: list, fig_dir: Path, svg: bool) -> list[str]:
    walks = [r for r in ok if not r.calibration_role]
    mus = [r.available_cof for r in walks if math.isfinite(num(r.available_cof))]
    groups, radii, sides, left = dataset_rollover(walks)
    figs = [
        ("dataset_rcof", "RCOF per step across trials",
         esc("Peak RCOF (weight-acceptance window) of every step with a force measurement; crosses: steps with a slip."),
         lambda: plot_dataset_rcof([r.trial_id for r in walks], [r.step_rcof for r in walks],
                                   available_cof=float(np.median(mus)) if mus else None)),
        ("dataset_rollover", "Roll-over radius per participant", _rollover_caption(len(radii), left),
         lambda: plot_dataset_rollover(groups, radii, sides)),
    ]
    parts = []
    for key, title, cap, draw in figs:
        fig = draw()
        png = figure_png(fig)
        link = ""
        if svg:
            write_svg(fig, fig_dir / f"{key}.svg")
            link = f"<div class=\"links\"><a href=\"{fig_dir.name}/{key}.svg\">SVG</a></div>"
        parts.append(f"<h2>{esc(title)}</h2><div class=\"figure\" data-figure=\"{key}\">"
                     f"{img_tag(key, title, fig.get_figwidth(), png)}{link}<p class=\"caption\">{cap}</p></div>")
    return parts


def _summary_link(out_dir: Path) -> list[str]:
    """A link to the study summary (``slippipe summary``) when one was written beside or inside the reports."""
    for rel in ("summary/summary.html", "../summary/summary.html"):
        if (out_dir / rel).is_file():
            return [f'<p>Study summary (curves over the gait cycle, spatiotemporal tables, SPM between conditions): '
                    f'<a href="{esc(rel)}">{esc(rel)}</a>.</p>']
    return []


def build_index(rows, out_dir, *, svg: bool = False) -> Path:
    """Write the dataset page ``<out_dir>/index.html``.

    Parameters
    ----------
    rows : iterable of ReportResult or dict
        One per trial, as returned by :func:`~slippipe.report.build_trial_report` (or its ``to_dict()``);
        failed trials (``status != "ok"``) are listed with their error. Trials are grouped by participant.
    out_dir : str or os.PathLike
        The folder holding the trial pages.
    svg : bool, default False
        Also write the dataset figures as SVG under ``<out_dir>/index_files/``.

    Returns
    -------
    Path
        ``index.html``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = sorted((_as_result(r) for r in rows), key=lambda r: r.trial_id)
    ok = [r for r in results if r.status == "ok"]
    n_part = len({_group(r) for r in results})
    body = [f"<h1>slippipe report: {len(results)} trial(s), {n_part} participant(s)</h1>",
            f"<p>{len(ok)} reported, {len(results) - len(ok)} failed. Trials are grouped by participant; click a "
            "column header to sort within each participant. roll-over radius: the shank-frame roll-over circle "
            "(Hansen 2004), shown only when its fit is finite and well conditioned; \u2020 not shown (hover for the "
            "reason). Calibration trials have no gait figures.</p>", _table(results, out_dir)]
    body += _dataset_figures(ok, out_dir / "index_files", svg)
    body += _summary_link(out_dir)
    body.append(f"<footer><p>Index by slippipe {esc(__version__)} on {esc(utc_now())}. Each trial page lists its "
                "input files with their SHA-256 and the parameters of every stage.</p></footer>")
    index = out_dir / "index.html"
    atomic_write(index, page("slippipe report: dataset index", "\n".join(body), script=SORT_JS))
    return index
