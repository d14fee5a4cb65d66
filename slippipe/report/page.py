"""One trial's HTML page: header, key figures, stages, then its figures section by section, and provenance."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .. import __version__
from ..io.hdf5 import utc_now
from ._access import TrialView, finite, json_list, jsonable, num
from .facts import (KEY_FIGURES, STAGE_GROUPS, calibration_info, data_value, event_agreement, format_value, problems,
                    stage_state)
from .html import esc, figure_png, img_tag, page, write_svg
from .figures import drawn_elements
from .sections import Section

__all__ = ["trial_page", "cell_flag", "cell_star", "calibration_block"]

#: The group whose staleness a figure shows.
_STALE_FIGURE = {"cop_circle": "kinetics", "joint_angles": "coordinates", "grf": "kinetics", "rcof": "kinetics",
                 "plate_forces": "raw", "slip_distance": "coordinates", "slips": "slips", "stick_figures": "kinematics",
                 "sync": "sync",
                 "events": "events", "hzd_portrait_2d": "hzd", "hzd_portrait_3d": "hzd", "poincare": "hzd",
                 "recovery_sweep": "hzd"}
#: Figures that draw the model too (stale when /model is).
_MODEL_FIGURES = {"joint_angles", "grf", "rcof", "slip_distance", "stick_figures"}


def _header(view: TrialView, trial_id: str, subject: str, row: dict, missing: dict) -> list[str]:
    parts = [f"<h1>{esc(trial_id)}</h1>", _subject_line(view, subject)]
    cal = calibration_block(view)
    if cal:
        parts.append(cal)
    else:
        parts += ["<h2>Key figures</h2>", _key_table(row),
                  (f"<p class=\"caption\" data-note=\"rollover_radius_m\">\u2020 roll-over radius not shown: "
                   f"{esc(row.get('rollover_reason', ''))}.</p>" if cell_flag("rollover_radius_m", row) else ""),
                  (f"<div class=\"note\" data-note=\"model_status\">* validate failed (the model RMSE is over the "
                   f"phases that completed): {esc(row.get('model_failure', ''))}</div>"
                   if cell_flag("model_rmse_deg", row) else "")]
    parts += ["<h2>Stages</h2>", _stage_table(view, missing)]
    for g, why in view.stale.items():
        parts.append(f"<div class=\"stale\" data-stale=\"{esc(g)}\"><b>/{esc(g)} is stale</b>: {esc(why)}. "
                     "Its figures below show the stored, out-of-date results; rerun the stage with --force.</div>")
    probs = problems(view)
    if probs:
        parts.append("<details><summary>Problems found and handled at ingest "
                     f"({len(probs)})</summary><ul>" + "".join(f"<li>{esc(p)}</li>" for p in probs) + "</ul></details>")
    return parts


def calibration_block(view: TrialView) -> str:
    """What a calibration trial is and which walks used it ("" for a walk)."""
    cal = calibration_info(view)
    if not cal["role"]:
        return ""
    used = cal["used_by"]
    links = ", ".join(f"<a href=\"{esc(u)}.html\" data-used-by=\"{esc(u)}\">{esc(u)}</a>" for u in used)
    return (f"<div class=\"calibration\" data-calibration=\"{esc(cal['role'])}\"><p>Calibration trial: "
            f"{esc(cal['role'])}. A calibration trial has no gait figures (its motion is not walking); its numbers "
            "enter the walks that used it.</p><p>"
            + (f"Used by {len(used)} walk(s): {links}." if used else
               "No walk of this dataset used it (the file stores no <code>calibration_used_by</code>).")
            + "</p></div>")


def _figure_block(view: TrialView, s: Section, fig_dir: Path, svg: bool, files: dict) -> str:
    """Draw one section's figure, caption it from its own artists, embed its PNG (and write its SVG), release it."""
    fig = s.draw()       # no pyplot: the figure is freed with its last reference, when this returns
    png = figure_png(fig)
    files[s.key] = [write_svg(fig, fig_dir / f"{s.key}.svg")] if svg else []
    elements = drawn_elements(fig)
    drawn = " ".join(elements)
    caption = "".join(f"<span data-element=\"{esc(el)}\">{esc(t)}</span>" if el else esc(t)
                      for el, t in s.caption_parts(fig, elements))
    link = (f"<div class=\"links\"><a href=\"{esc(fig_dir.name)}/{s.key}.svg\">SVG</a></div>" if svg else "")
    return (f"<figure class=\"figure\" data-figure=\"{s.key}\" data-drawn=\"{esc(drawn)}\">"
            f"{img_tag(s.key, s.title, fig.get_figwidth(), png)}{link}"
            f"<figcaption class=\"caption\">{caption}</figcaption>{_instants_table(fig)}</figure>")


def _figure_blocks(view: TrialView, secs: list, fig_dir: Path, svg: bool, files: dict) -> list[str]:
    """The figures of the page; panels without data that share a reason say it once."""
    by_reason: dict[str, list] = {}
    for s in secs:
        if s.draw is None and s.note and s.html is None:
            by_reason.setdefault(s.note, []).append(s)
    parts = []
    for s in secs:
        if s.html is not None:          # a section with its own tables: its note is its own, never shared
            parts.append(f"<h2 id=\"{s.key}\">{esc(s.title)}</h2>")
            parts += _stale_notes(view, s.key)
            if s.draw is not None:
                parts.append(_figure_block(view, s, fig_dir, svg, files))
            elif s.note:
                parts.append(f"<div class=\"note\" data-note=\"{s.key}\">{esc(s.note_prefix + s.note)}</div>")
            parts.append(s.html())
            continue
        if s.draw is None and s.note:
            group = by_reason[s.note]
            if group[0] is s:
                parts.append(f"<h2 id=\"{s.key}\">{esc(', '.join(x.title for x in group))}</h2>")
                parts.append(f"<div class=\"note\" data-note=\"{s.key}\" "
                             f"data-panels=\"{' '.join(x.key for x in group)}\">not drawn: {esc(s.note)}</div>")
            continue
        parts.append(f"<h2 id=\"{s.key}\">{esc(s.title)}</h2>")
        parts += _stale_notes(view, s.key)
        if s.draw is not None:
            parts.append(_figure_block(view, s, fig_dir, svg, files))
        if s.key == "events":
            parts.append(_agreement_table(event_agreement(view.events)))
    return parts


def _stale_notes(view: TrialView, key: str) -> list[str]:
    """A line per stale group a figure shows (its stage's, and /model's for a figure that draws the model)."""
    return [f"<div class=\"stale\">stale: /{esc(g)} \u2014 {esc(view.stale[g])}</div>"
            for g in (_STALE_FIGURE.get(key), "model" if key in _MODEL_FIGURES else None) if g and g in view.stale]


def trial_page(view: TrialView, trial_id: str, subject: str, row: dict, secs: list, missing: dict, *,
               fig_dir: Path, svg: bool = False) -> tuple[str, dict]:
    """The HTML of one trial's page and the files written per figure (its SVG with ``svg``, else none).

    Figures are drawn one at a time, embedded as PNG and released (see :class:`Section`).
    """
    files: dict = {}
    parts = _header(view, trial_id, subject, row, missing)
    parts += _figure_blocks(view, secs, fig_dir, svg, files)
    parts.append(_provenance(view))
    return page(f"slippipe report: {trial_id}", "\n".join(parts)), files


def _agreement_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    body = "".join(
        f"<tr data-agreement=\"{r['side']}/{r['kind']}/{r['source']}\"><td>{r['side']}</td><td>{r['kind']}</td>"
        f"<td>{esc(r['source'])} - {esc(r['reference'])}</td><td class=\"num\">{r['n_matched']}</td>"
        f"<td class=\"num\">{r['n_unmatched']}</td>"
        f"<td class=\"num\" data-value=\"{data_value(r['median_ms'])}\">{_fmt(r['median_ms'], 0)}</td>"
        f"<td class=\"num\" data-value=\"{data_value(r['max_abs_ms'])}\">{_fmt(r['max_abs_ms'], 0)}</td></tr>"
        for r in rows)
    return ("<p>Agreement of the event sources (matched within 150 ms of the reference):</p>"
            "<table class=\"agreement\"><thead><tr><th>side</th><th>event</th><th>source - reference</th>"
            "<th>matched</th><th>unmatched</th><th>median (ms)</th><th>max |diff| (ms)</th></tr></thead><tbody>"
            + body + "</tbody></table>")


def _fmt(v, dec: int) -> str:
    return f"{v:.{dec}f}" if finite(v) else "n/a"


def cell_flag(key: str, row: dict) -> str:
    """The title attribute of a key-figure cell that is not shown or not trusted ("" otherwise)."""
    if key == "rollover_radius_m" and row.get(key) is None and row.get("rollover_reason"):
        return f" title=\"not shown: {esc(row['rollover_reason'])}\""
    if key == "model_rmse_deg" and row.get("model_status", "ok") != "ok":
        return f" title=\"validate failed: {esc(row.get('model_failure', ''))}\""
    return ""


def cell_star(key: str, row: dict) -> str:
    """The mark after such a cell: \u2020 for a roll-over radius not shown, * for a failed validate."""
    if key == "rollover_radius_m":
        return "\u2020" if cell_flag(key, row) else ""
    return "*" if cell_flag(key, row) else ""


def _key_table(row: dict) -> str:
    head = "".join(f"<th>{esc(t)}</th>" for _, t, *_ in KEY_FIGURES)
    cells = "".join(f"<td class=\"num\" data-key=\"{k}\" data-value=\"{esc(data_value(row.get(k)))}\"{cell_flag(k, row)}>"
                    f"{esc(format_value(k, row.get(k)))}{cell_star(k, row)}</td>" for k, *_ in KEY_FIGURES)
    return f"<table class=\"keys\"><thead><tr>{head}</tr></thead><tbody><tr>{cells}</tr></tbody></table>"


def _stage_table(view: TrialView, missing: dict) -> str:
    rows = []
    for g in STAGE_GROUPS:
        state, cls, why = stage_state(view, g, missing)
        rows.append(f"<tr data-group=\"{g}\" data-state=\"{state}\"><td>/{g}</td><td class=\"{cls}\">{state}</td>"
                    f"<td>{esc(why)}</td></tr>")
    return ("<table class=\"stages\"><thead><tr><th>group</th><th>state</th><th>details</th></tr></thead><tbody>"
            + "".join(rows) + "</tbody></table>")


def _provenance(view: TrialView) -> str:
    """Footer: versions, dates, input files with their SHA-256 and every stage's parameters."""
    src = [s if isinstance(s, dict) else {"path": s} for s in json_list(view.root.get("source_files", []))]
    rows = "".join(f"<tr><td>{esc(s.get('path', ''))}</td><td>{esc(s.get('kind', ''))}</td>"
                   f"<td class=\"num\">{esc(s.get('bytes', ''))}</td><td><code>{esc(s.get('sha256', ''))}</code></td></tr>"
                   for s in (src or []) if isinstance(s, dict))
    params = []
    for g in view.top:
        a = view.attrs(g)
        p = view.group_params(g)
        meta = {k: a[k] for k in ("stage", "stage_version", "slippipe_version", "created", "inputs") if k in a}
        params.append(f"<details><summary>/{esc(g)}" + (" (stale)" if g in view.stale else "") +
                      f"</summary><pre>{esc(json.dumps(jsonable({**meta, 'params': p}), indent=1))}</pre></details>")
    return ("<footer><h3>Provenance</h3>"
            f"<p>Report by slippipe {esc(__version__)} on {esc(utc_now())}; trial file "
            f"<code>{esc(view.path.name)}</code> written by slippipe {esc(view.root.get('slippipe_version', '?'))} "
            f"on {esc(view.root.get('created', '?'))}"
            + (f", modified {esc(view.root['modified'])}" if view.root.get("modified") else "") + ".</p>"
            "<table><thead><tr><th>input file</th><th>kind</th><th>bytes</th><th>sha256</th></tr></thead>"
            f"<tbody>{rows or '<tr><td colspan=4>no source files recorded</td></tr>'}</tbody></table>"
            "<p>Parameters of each stage:</p>" + "".join(params) + "</footer>")


def _subject_line(view: TrialView, subject: str) -> str:
    """Header line: subject, mass with its source (from /subject, else the fallback, said so), height."""
    sj = view.subject()
    m = num(sj["mass_kg"])
    if math.isfinite(m):
        unc = num(sj["mass_uncertainty_kg"])
        mass = f"{m:.1f} kg" + (f" \u00b1 {unc:.1f} kg" if math.isfinite(unc) and unc > 0 else "")
        mass += " (estimate)" if sj["mass_is_estimate"] else ""
        mass += f", source: {sj['mass_source'] or 'not stored'}"
    else:
        mass = "unknown"
    h = num(sj["height_m"])
    height = f"{h:.2f} m" + (f" ({sj['height_source']})" if sj["height_source"] else "") if math.isfinite(h) else "unknown"
    pm = num(view.attrs("model/params").get("mass_kg")) if view.has("model/params") else float("nan")
    model_mass = ""
    if math.isfinite(pm) and not (math.isfinite(m) and abs(pm - m) < 0.05):
        model_mass = (f"; the model used {pm:.1f} kg ({view.attrs('model/params').get('source_mass', 'source not stored')})")
    fb = f" <span class=\"missing\" data-fallback=\"1\">({esc(sj['fallback'])})</span>" if sj["fallback"] else ""
    return (f"<p data-subject=\"1\">subject {esc(sj['participant_id'] or subject or 'unknown')}, "
            f"mass <span data-mass-kg=\"{data_value(m)}\">{esc(mass)}</span>{esc(model_mass)}, "
            f"height {esc(height)}{fb}; <a href=\"index.html\">dataset index</a></p>")


def _instants_table(fig) -> str:
    inst = getattr(fig, "_slippipe_instants", None)
    if not inst:
        return ""
    rows = "".join(f"<tr><td class=\"num\">{k}</td><td>{esc(lab or 'evenly spaced')}</td>"
                   f"<td class=\"num\">{t:.2f}</td></tr>" for k, lab, t in inst)
    return ("<table class=\"instants\"><thead><tr><th>#</th><th>instant</th><th>t (s)</th></tr></thead>"
            f"<tbody>{rows}</tbody></table>")
