"""``summary.html``: the study's page, self-contained (figures embedded as PNG, no external files).

Sections: the conditions and what was left out; mean ± SD curves per
condition and per participant (with the C3D's Plug-in Gait angles dashed, and
the lab's normative bands in grey, when present); the spatiotemporal table
(click a column header to sort); one SPM{t} figure per pair of conditions and
compared variable, with the critical threshold and the supra-threshold
clusters shaded.
"""

from __future__ import annotations

import base64
import html
import io
import warnings
from pathlib import Path

import numpy as np

from .. import __version__

__all__ = ["write_summary_page", "PANELS"]

#: Figure -> (phase, variables) of the curve figures.
PANELS = {
    "joint angles (gait cycle)": ("cycle", ("hip_flexion", "knee_flexion", "ankle_flexion")),
    "forces, COP and RCOF (stance)": ("stance", ("grf_normal", "grf_ap", "grf_ml", "rcof", "cop_x", "cop_y")),
    "model coordinates q1..q7 (gait cycle)": ("cycle", tuple(f"q{k}" for k in range(1, 8))),
    "model prediction (stance)": ("stance", ("model_q1", "model_q2", "model_q3", "model_grf_normal", "model_grf_ap")),
}

_LABELS = {"hip_flexion": "hip flexion", "knee_flexion": "knee flexion", "ankle_flexion": "ankle dorsiflexion",
           "grf_normal": "GRF normal", "grf_ap": "GRF anterior-posterior", "grf_ml": "GRF medio-lateral",
           "rcof": "RCOF (signed)", "cop_x": "COP x (toward the toes)", "cop_y": "COP y (up)"}

_CSS = """body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}
table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}
th{background:#eee;cursor:pointer}td.t{text-align:left}img{max-width:100%}h2{border-bottom:1px solid #aaa}
.note{color:#555;font-size:0.9em}"""

_SORT_JS = """document.querySelectorAll('table.sortable').forEach(function(t){
 t.querySelectorAll('thead th').forEach(function(h,i){h.addEventListener('click',function(){
  var b=t.tBodies[0],rows=Array.from(b.rows),asc=h.dataset.dir!=='asc';
  t.querySelectorAll('thead th').forEach(function(x){delete x.dataset.dir});h.dataset.dir=asc?'asc':'desc';
  rows.sort(function(r1,r2){var a=r1.cells[i].dataset.v,c=r2.cells[i].dataset.v,
   x=parseFloat(a),y=parseFloat(c);if(isNaN(x)&&isNaN(y))return asc?a.localeCompare(c):c.localeCompare(a);
   if(isNaN(x))return 1;if(isNaN(y))return -1;return asc?x-y:y-x;});
  rows.forEach(function(r){b.appendChild(r)});});});});"""


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=72)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(fig, ident: str, alt: str) -> str:
    return f'<img id="{ident}" class="fig" alt="{html.escape(alt)}" src="data:image/png;base64,{_png(fig)}">\n'


def _el(key: str, text: str) -> str:
    """A caption's name of one drawn element (the browser test checks it against ``data-drawn``)."""
    return f'<span data-element="{html.escape(key)}">{html.escape(text)}</span>'


def _figure(fig, ident: str, alt: str, caption: str, drawn) -> str:
    """A figure with its caption (HTML) and ``data-drawn``: the keys of what the figure draws."""
    keys = " ".join(html.escape(str(k)) for k in drawn)
    return (f'<figure data-figure="{ident}" data-drawn="{keys}">{_img(fig, ident, alt)}'
            f"<figcaption>{caption}</figcaption></figure>\n")


def _band(ax, wide, color, label, *, dashed=False) -> None:
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)    # percents without data (RCOF at the stance ends)
        m, s = np.nanmean(wide, axis=0), (np.nanstd(wide, axis=0, ddof=1) if len(wide) > 1 else None)
    pct = np.linspace(0, 100, wide.shape[1])
    ax.plot(pct, m, color=color, lw=1.6, ls="--" if dashed else "-", label=label)
    if s is not None and not dashed:
        ax.fill_between(pct, m - s, m + s, color=color, alpha=0.2, lw=0)


def _wide(sel):
    return sel.groupby(["trial", "side", "cycle", "percent"])["value"].first().unstack("percent").to_numpy(float)


def _curve_figure(curves, phase: str, variables, group: str, normative):
    import matplotlib.pyplot as plt

    present = [v for v in variables if ((curves["variable"] == v) & (curves["phase"] == phase)).any()]
    if not present:
        return None, {}
    drawn = {"variables": present, "levels": {}, "pig": [], "normative": []}
    n = len(present)
    ncol = min(n, 3)
    fig, axes = plt.subplots((n + ncol - 1) // ncol, ncol, figsize=(4.2 * ncol, 3.0 * ((n + ncol - 1) // ncol)),
                             squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.92, wspace=0.3, hspace=0.55)
    levels = sorted(curves[group].astype(str).unique())
    colors = plt.get_cmap("tab10")
    for ax, var in zip(axes.flat, present):
        sel = curves[(curves["variable"] == var) & (curves["phase"] == phase)]
        if normative is not None:
            nb = normative[(normative["variable"] == var) & (normative["phase"] == phase)].sort_values("percent")
            if len(nb):
                ax.fill_between(nb["percent"], nb["mean"] - nb["sd"], nb["mean"] + nb["sd"], color="0.75",
                                alpha=0.6, lw=0, label="normative")
                drawn["normative"].append(var)
        for k, lev in enumerate(levels):
            part = sel[sel[group].astype(str) == lev]
            if len(part):
                n_cyc = part.groupby(["trial", "side", "cycle"]).ngroups
                _band(ax, _wide(part), colors(k % 10), f"{lev} (n={n_cyc})")
                drawn["levels"].setdefault(lev, {})[var] = n_cyc
            pig = curves[(curves["variable"] == "pig_" + var) & (curves["phase"] == phase)
                         & (curves[group].astype(str) == lev)]
            if len(pig):
                _band(ax, _wide(pig), colors(k % 10), f"{lev}: Plug-in Gait (C3D)", dashed=True)
                drawn["pig"].append(var)
        ax.set_title(_LABELS.get(var, var), fontsize=9)
        ax.set_xlabel(f"% of {'gait cycle' if phase == 'cycle' else 'stance'}", fontsize=8)
        ax.set_ylabel(str(sel["unit"].iloc[0]), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    return fig, drawn


def _counts(per: dict) -> str:
    """``n = 4 cycles`` when every variable has the same number of cycles, else one count per variable."""
    if len(set(per.values())) == 1:
        return f"n = {next(iter(per.values()))} cycles"
    return ", ".join(f"{_LABELS.get(v, v)} n = {n}" for v, n in per.items()) + " cycles"


def _curve_caption(drawn: dict, phase: str, group: str) -> tuple[str, list]:
    """The caption of a curve figure from what it drew, and the keys of the drawn elements."""
    keys = [f"var:{v}" for v in drawn["variables"]] + [f"level:{lev}" for lev in drawn["levels"]]
    names = ", ".join(_el(f"var:{v}", _LABELS.get(v, v)) for v in drawn["variables"])
    levels = "; ".join(f"{_el(f'level:{lev}', str(lev))} ({_counts(per)})" for lev, per in drawn["levels"].items())
    text = (f"Mean ± SD over the {'gait cycle (strike to strike)' if phase == 'cycle' else 'stance (strike to off)'}"
            f", normalised to 101 points, of {names}, per {group}: {levels}.")
    if drawn["pig"]:
        keys.append("pig")
        text += " Dashed: " + _el("pig", "the Plug-in Gait angles stored in the C3D") + " (" + ", ".join(
            sorted(set(drawn["pig"]))) + ")."
    if drawn["normative"]:
        keys.append("normative")
        text += " Grey: " + _el("normative", "the lab's normative band (mean ± SD)") + " (" + ", ".join(
            sorted(set(drawn["normative"]))) + ")."
    return text, keys


def _spm_caption(c) -> tuple[str, list]:
    r = c["result"]
    keys = ["mean:a", "mean:b", "t", "threshold"] + (["cluster"] if r.clusters else [])
    var = _LABELS.get(c["variable"], c["variable"])
    text = (f"{html.escape(var)} ({c['phase']}): top, {_el('mean:a', c['condition_a'])} (n = {r.n_a}) and "
            f"{_el('mean:b', c['condition_b'])} (n = {r.n_b}) mean ± SD ({html.escape(c['observation'])} as "
            f"observations); bottom, {_el('t', 'the SPM{t} of ' + r.test)} with "
            f"{_el('threshold', f'the critical threshold t* = {r.t_critical:.3f}')} (alpha {r.alpha:g}, "
            f"{'two' if r.two_tailed else 'one'}-tailed, random field theory)")
    if r.clusters:
        spans = ", ".join(f"{cl['start_pct']:.1f}-{cl['end_pct']:.1f} % (p = {cl['p']:.3g})" for cl in r.clusters)
        text += f"; {_el('cluster', f'{len(r.clusters)} supra-threshold cluster(s) shaded')}: {spans}."
    else:
        text += "; no supra-threshold cluster."
    return text, keys


def _spm_figure(c):
    import matplotlib.pyplot as plt

    r = c["result"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.0, 5.0), sharex=True)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.1, top=0.93, hspace=0.15)
    for m, s, col, lab in ((r.mean_a, r.sd_a, "C0", c["condition_a"]), (r.mean_b, r.sd_b, "C1", c["condition_b"])):
        ax1.plot(r.percent, m, color=col, label=f"{lab} (n={r.n_a if col == 'C0' else r.n_b})")
        ax1.fill_between(r.percent, m - s, m + s, color=col, alpha=0.2, lw=0)
    ax1.set_ylabel(c.get("unit_of_value", ""), fontsize=8)
    ax1.legend(fontsize=7)
    ax1.set_title(f"{_LABELS.get(c['variable'], c['variable'])} ({c['phase']}): {c['condition_a']} vs "
                  f"{c['condition_b']}, {r.test}, observations: {c['observation']}", fontsize=8)
    ax2.plot(r.percent, r.t, color="k", lw=1.4)
    for sign in ((1, -1) if r.two_tailed else (1,)):
        ax2.axhline(sign * r.t_critical, color="r", ls="--", lw=1)
    ax2.text(r.percent[0], r.t_critical, f" t* = {r.t_critical:.2f} (alpha {r.alpha:g})", color="r", fontsize=7,
             va="bottom")
    for cl in r.clusters:
        ax2.axvspan(cl["start_pct"], cl["end_pct"], color="orange", alpha=0.35, lw=0)
        ax2.text(0.5 * (cl["start_pct"] + cl["end_pct"]), r.t_critical * cl["sign"] * 1.05, f"p = {cl['p']:.3g}",
                 ha="center", fontsize=7)
    ax2.set_ylabel("SPM{t}", fontsize=8)
    ax2.set_xlabel(f"% of {'gait cycle' if c['phase'] == 'cycle' else 'stance'}", fontsize=8)
    return fig


def _fmt(v) -> tuple[str, str]:
    if isinstance(v, (float, np.floating)):
        return ("" if not np.isfinite(v) else f"{v:.4g}"), ("" if not np.isfinite(v) else repr(float(v)))
    return html.escape(str(v)), html.escape(str(v))


def _table(df, ident: str, *, sortable: bool = True) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = []
    for row in df.itertuples(index=False):
        cells = []
        for v in row:
            text, key = _fmt(v)
            cls = ' class="t"' if not isinstance(v, (int, float, np.number)) else ""
            cells.append(f'<td{cls} data-v="{key}">{text}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    cls = ' class="sortable"' if sortable else ""
    return f'<table id="{ident}"{cls}><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>\n'


def _overview(res) -> str:
    import pandas as pd

    rows = []
    by = pd.Series(res.conditions)
    for lev in sorted(set(by)):
        trials = [t for t, c in res.conditions.items() if c == lev]
        cur = res.curves[res.curves["condition"] == lev] if len(res.curves) else res.curves
        rows.append({"condition": lev, "trials": len(trials),
                     "participants": int(cur["participant"].nunique()) if len(cur) else 0,
                     "cycles": int(cur.groupby(["trial", "side", "cycle"]).ngroups) if len(cur) else 0})
    out = [f"<p>{res.n_trials} trial(s); conditions from {html.escape(res.condition_rule)}.</p>",
           _table(pd.DataFrame(rows), "conditions", sortable=False)]
    if res.exclusions:
        exc = pd.DataFrame(sorted(res.exclusions.items()), columns=["reason", "curves left out"])
        out += ["<h3>Left out</h3>", _table(exc, "exclusions", sortable=False)]
    return "".join(out)


_CLASS_COLORS = {"microslip": "#9ecae1", "slide": "#fd8d3c", "slip": "#d62728"}
_OUTCOME_MARKERS = {"no slip": "o", "slip, recovered": "s", "fall": "X"}


def _slip_figure(slips_table, slip_rows):
    """Slips per trial by class per participant and condition (bars), and each slip's severity (scatter)."""
    import matplotlib.pyplot as plt

    from .slips import SLIP_CLASSES

    per = slips_table[slips_table["level"] == "participant"]
    if per.empty:
        return None, []
    drawn = []
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.0, 3.8))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.28, top=0.9, wspace=0.3)
    x = np.arange(len(per))
    bottom = np.zeros(len(per))
    for c in SLIP_CLASSES:
        h = per[f"n_{c}"].to_numpy(float) / per["n_trials"].to_numpy(float)
        ax1.bar(x, h, bottom=bottom, color=_CLASS_COLORS[c], label=c)
        bottom += h
        if (h > 0).any():
            drawn.append(f"class:{c}")
    ax1.set_xticks(x, [f"{p}\n{c} (n={n})" for p, c, n in zip(per["participant"], per["condition"], per["n_trials"])],
                   fontsize=7, rotation=30, ha="right")
    ax1.set_ylabel("slips per trial", fontsize=8)
    ax1.set_title("slip incidence per participant and condition, by class", fontsize=9)
    ax1.legend(fontsize=7)
    conds = sorted(slip_rows["condition"].astype(str).unique()) if len(slip_rows) else []
    for k, cond in enumerate(conds):
        part = slip_rows[slip_rows["condition"].astype(str) == cond]
        ax2.scatter(np.abs(part["distance_m"]) * 100, np.abs(part["peak_velocity_m_s"]), color=f"C{k % 10}",
                    s=18, label=cond)
        drawn.append(f"slips:{cond}")
    ax2.set_xlabel("|slip distance| (cm)", fontsize=8)
    ax2.set_ylabel("|peak sliding speed| (m/s)", fontsize=8)
    ax2.set_title("severity: each slip (microslip, slide, slip)", fontsize=9)
    if conds:
        ax2.legend(fontsize=7)
    for ax in (ax1, ax2):
        ax.tick_params(labelsize=7)
    return fig, drawn


def _slip_caption(res, drawn) -> str:
    per = res.slips[res.slips["level"] == "participant"]
    classes = ", ".join(_el(k, k.split(":", 1)[1]) for k in drawn if k.startswith("class:")) or "none"
    conds = [k for k in drawn if k.startswith("slips:")]
    n = int(len(res.slip_rows))
    text = (f"Left: slips per trial, stacked by class ({classes}), for each of the {len(per)} participant and "
            f"condition pairs (n = number of trials). Right: ")
    if conds:
        text += (f"each of the {n} slips, |distance| against |peak sliding speed|, by condition: "
                 + ", ".join(_el(k, k.split(":", 1)[1]) for k in conds) + ".")
    else:
        text += "no slip to draw."
    return text


def _slip_section(res) -> str:
    import pandas as pd

    if res.slips is None or not len(res.slips):
        return "<h2>Slips and outcomes</h2>\n<p class='note'>No trial with /slips (non-calibration).</p>\n"
    parts = ["<h2>Slips and outcomes</h2>\n<p class='note'>Slips are the /slips rows of class microslip (1-3 cm), "
             "slide (3-10 cm) or slip (10 cm or more); distances and peak speeds in absolute value, either "
             "direction (docs/summary.md).</p>\n"]
    fig, drawn = _slip_figure(res.slips, res.slip_rows)
    if fig is not None:
        parts.append(_figure(fig, "slips-figure", "slip incidence per participant and condition, and each slip's "
                                                  "distance against its peak sliding speed",
                             _slip_caption(res, drawn), drawn))
    parts.append(_table(res.slips, "slips"))
    conf = res.outcomes.pivot(index="observed", columns="predicted", values="n_trials")
    conf = conf.reindex(index=list(dict.fromkeys(res.outcomes["observed"])),
                        columns=list(dict.fromkeys(res.outcomes["predicted"])))
    conf = pd.concat([pd.DataFrame({"observed \\ predicted": conf.index}), conf.reset_index(drop=True)], axis=1)
    parts += ["<h3>Observed (/outcome) against predicted (/hzd) outcome, number of trials</h3>\n",
              _table(conf, "outcome-confusion", sortable=False),
              "<h3>Per trial</h3>\n", _table(res.slip_trials, "slip-trials")]
    return "".join(parts)


def write_summary_page(res, path, *, normative=None) -> Path:
    """Write ``summary.html`` for a :class:`slippipe.summary.dataset.SummaryResult`.

    Parameters
    ----------
    res : SummaryResult
        The summary (curves, tables, comparisons).
    path : path-like
        The page to write.
    normative : pandas.DataFrame or None, default None
        Normative bands (``variable, phase, percent, mean, sd``).

    Returns
    -------
    Path
        The page.
    """
    import matplotlib

    matplotlib.use("Agg")
    path = Path(path)
    parts = [f"<h1>Dataset summary</h1>\n{_overview(res)}"]
    curves = res.curves
    for group, title in (("condition", "per condition"), ("participant", "per participant")):
        parts.append(f"<h2>Curves {title} (mean ± SD)</h2>\n")
        for k, (name, (phase, variables)) in enumerate(PANELS.items()):
            if group == "participant" and k > 1:      # participants: the angles and the forces only
                continue
            fig, drawn = _curve_figure(curves, phase, variables, group, normative) if len(curves) else (None, {})
            if fig is not None:
                caption, keys = _curve_caption(drawn, phase, group)
                parts.append(f"<h3>{html.escape(name)}</h3>\n" + _figure(fig, f"curves-{group}-{k}", name, caption,
                                                                          keys))
    parts.append("<h2>Spatiotemporal parameters</h2>\n<p class='note'>One row per trial and side; click a "
                 "header to sort.</p>\n")
    if len(res.spatiotemporal):
        parts.append(_table(res.spatiotemporal, "spatiotemporal"))
    parts.append(_slip_section(res))
    parts.append("<h2>Conditions compared: SPM{t}</h2>\n")
    if res.spm_note:
        parts.append(f"<p class='note' id='spm-note'>{html.escape(res.spm_note)}</p>\n")
    for k, c in enumerate(res.comparisons):
        if "result" in c:
            caption, keys = _spm_caption(c)
            parts.append(_figure(_spm_figure(c), f"spm-{k}", f"SPM {c['variable']}", caption, keys))
        else:
            parts.append(f"<p class='note'>{html.escape(c['condition_a'])} vs {html.escape(c['condition_b'])}, "
                         f"{html.escape(c['variable'])} ({c['phase']}): not tested: "
                         f"{html.escape(c['skipped'])}</p>\n")
    foot = (f"<hr><p class='note'>slippipe {__version__}; SPM: spm1d (Pataky 2012), random field theory "
            "threshold; docs/summary.md.</p>")
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>slippipe dataset summary</title>"
           f"<style>{_CSS}</style></head><body>\n{''.join(parts)}{foot}\n<script>{_SORT_JS}</script></body></html>\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(doc, encoding="utf-8")
    tmp.replace(path)
    return path
