"""The slip section of a trial page: each slide of ``/slips`` drawn and tabled, friction use, the outcomes.

Reads ``/slips`` through its documented columns (docs/slips.md, docs/hdf5.md), ``/kinetics/slips`` (joined by
the reader), ``/kinetics/steps``, ``/outcome`` and ``/hzd``; it writes nothing into the file (the observed outcome
of ``/outcome`` and the model's prediction of ``/hzd`` are joined here, on the page).
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..errors import SlippipeError
from ._access import TrialView, json_list, num, truthy
from .facts import available_cof, data_value
from .html import esc

__all__ = ["MAX_DRAWN", "class_sentence", "foot_tracks", "predicted_outcome", "slip_rows", "slip_section_parts",
           "slip_text", "slips_html"]

#: Largest number of slides drawn in the figure (the largest |distance| first; every slide is in the table).
MAX_DRAWN = 6

#: Seconds shown before a slide's onset and after its end.
PAD_S = 0.2

#: The two-way detector's columns the section needs (older files hold only the model's slips).
NEEDED = ("onset_s", "end_s", "direction", "phase", "distance_m", "peak_velocity_s", "peak_velocity_m_s", "class")

#: How the hzd stage's recovery verdict reads as an outcome.
_RECOVERY_OUTCOME = {"success": "slip, recovered", "failure": "fall"}


def slip_rows(view: TrialView) -> tuple[list[dict] | None, str]:
    """The rows of ``/slips`` joined with ``/kinetics/slips``, as dicts; None and why when there are none to read."""
    if not view.has("slips"):
        return None, "no /slips in the file: the events stage has not run"
    tab = view.slips
    if tab is None:
        return None, "no /slips table in the file"
    lacking = [c for c in NEEDED if c not in tab.columns]
    if lacking:
        return None, (f"this file's /slips predates the two-way slide detector (no {', '.join(lacking[:3])}"
                      f"{' ...' if len(lacking) > 3 else ''}): rerun `slippipe ingest --force`")
    rows = []
    for _, r in tab.iterrows():
        d = {k: r[k] for k in tab.columns}
        d["side"], d["class"] = str(d["side"]), str(d["class"])
        d["direction"], d["phase"] = str(d["direction"]), str(d["phase"])
        d["contact"] = str(d.get("contact", "") or ("toe" if d["phase"] == "push-off" else "heel"))
        frags = [tuple(float(x) for x in f) for f in json_list(d.get("fragments")) if len(f) >= 3]
        d["fragments"] = frags or [(num(d["onset_s"]), num(d["end_s"]), num(d["distance_m"]))]
        rows.append(d)
    return rows, ""


def foot_tracks(view: TrialView) -> tuple[dict, str]:
    """Heel and toe positions along the walking direction, per side, as the slide detector sees them.

    The sagittal ("path") frame of :meth:`slippipe.gait.sagittal.Sagittal.in_plane`, rebuilt from the stored
    ``/kinematics``, signed by its ``direction`` and relative to the belt on a treadmill; velocities are central
    differences (as ``heel_speed_at_onset_m_s``). Falls back to the lab x (said in the note).

    Returns
    -------
    (tracks, note)
        ``tracks[side]`` = dict of ``time`` (n,) s, ``heel_x``, ``toe_x`` (n,) m, ``heel_v``, ``toe_v`` (n,) m/s;
        {} when the file has no joint centres.
    """
    t = view.data("kinematics/time")
    if t is None or not view.has("kinematics/joint_centres"):
        return {}, "no /kinematics joint centres"
    t = np.asarray(t, dtype=float)
    note = ""
    try:
        from ..gait.sagittal import Sagittal

        sag = Sagittal.from_group(view.node("kinematics"))
        tm = sag.treadmill
        pos = {}
        for side in ("left", "right"):
            belt = float(tm.belt_velocity_m_s[side]) if tm is not None and tm.treadmill else 0.0
            for m in ("heel", "toe"):
                x = np.asarray(sag.in_plane(f"{side}_{m}"), dtype=float)[:, 0] - belt * (t - t[0])
                pos[f"{side}_{m}"] = sag.direction * x
    except (SlippipeError, KeyError, ValueError, TypeError) as exc:    # an older or partial /kinematics layout
        direction = num(view.attrs("kinematics").get("direction", 1.0))
        direction = direction if math.isfinite(direction) else 1.0
        pos = {f"{s}_{m}": direction * np.asarray(view.data(f"kinematics/joint_centres/{s}_{m}"), float)[:, 0]
               for s in ("left", "right") for m in ("heel", "toe")
               if view.data(f"kinematics/joint_centres/{s}_{m}") is not None}
        note = f"marker tracks are lab x (the sagittal frame could not be rebuilt from /kinematics: {exc})"
    out = {}
    for side in ("left", "right"):
        if f"{side}_heel" in pos and f"{side}_toe" in pos and t.size >= 2:
            out[side] = {"time": t, "heel_x": pos[f"{side}_heel"], "toe_x": pos[f"{side}_toe"],
                         "heel_v": np.gradient(pos[f"{side}_heel"], t), "toe_v": np.gradient(pos[f"{side}_toe"], t)}
    return out, note


def _drawn(rows: list[dict], tracks: dict) -> list[dict]:
    """The slides drawn: the :data:`MAX_DRAWN` largest |distance| with a track, in time order, each with its window."""
    can = [r for r in rows if r["side"] in tracks and math.isfinite(num(r["onset_s"]))]
    can = sorted(can, key=lambda r: -abs(num(r["distance_m"])))[:MAX_DRAWN]
    out = []
    for r in sorted(can, key=lambda r: num(r["onset_s"])):
        tr = tracks[r["side"]]
        t0 = num(r["onset_s"]) - PAD_S
        strike = num(r.get("strike_time"))
        if math.isfinite(strike) and strike <= num(r["onset_s"]):
            t0 = max(t0, strike - 0.05)          # from the foot's strike: not the swing before it
        sel = (tr["time"] >= t0) & (tr["time"] <= num(r["end_s"]) + PAD_S)
        if sel.sum() < 2:
            continue
        out.append({**{k: r[k] for k in ("side", "contact", "direction", "phase", "class", "fragments")},
                    **{k: num(r[k]) for k in ("distance_m", "onset_s", "end_s", "peak_velocity_s",
                                              "peak_velocity_m_s")},
                    **{k: v[sel] for k, v in tr.items()}})
    return out


def predicted_outcome(view: TrialView, missing: dict) -> tuple[str, str]:
    """The model's predicted outcome (``/hzd`` recovery verdict) and its source or reason.

    Returns
    -------
    (outcome, source, message)
        ``outcome`` is ``"slip, recovered"``, ``"fall"`` or ``"not predicted: <reason>"``; ``source`` the attribute
        read (with its value), ``message`` the stored message ("" when none).
    """
    if not view.has("hzd"):
        return "not predicted: " + missing.get("hzd", "no /hzd in the file"), "", ""
    a = view.attrs("hzd")
    for key in ("recovery_verdict", "recovery"):
        v = str(a.get(key, "") or "").strip()
        if v:
            out = _RECOVERY_OUTCOME.get(v, v)
            if v == "failure" and a.get("failure_phase"):
                out += f" (the chain failed in {a['failure_phase']} at {a.get('failure_event', '?')})"
            return out, f"/hzd attr {key} = {v!r}", str(a.get("recovery_message", "") or "")
    verdict = str(a.get("verdict", "") or "").strip()
    why = str(a.get("verdict_reason", "") or a.get("message", "") or "").strip()
    return ("not predicted: /hzd holds no recovery verdict (no slip-recovery chain was run"
            + (f"; periodic verdict '{verdict}'" if verdict else "") + ")"), "", why


def slip_section_parts(view: TrialView, missing: dict):
    """What the section shows: (drawn slides, all rows or None, a note for the caption or the page)."""
    rows, why = slip_rows(view)
    if rows is None:
        return [], None, why
    if not rows:
        return [], [], _no_slip_sentence(view)
    tracks, tnote = foot_tracks(view)
    drawn = _drawn(rows, tracks)
    notes = [tnote] if tnote else []
    left = len(rows) - len(drawn)
    if not tracks:
        notes.append("not drawn: " + missing.get("kinematics", "no marker tracks in /kinematics"))
    elif left:
        notes.append(f"{left} of the {len(rows)} slides are in the table only (the {len(drawn)} largest are drawn)")
    return drawn, rows, "; ".join(notes)


def _params(view: TrialView) -> dict:
    p = view.attrs("slips").get("params", {})
    if isinstance(p, str):
        try:
            p = json.loads(p)
        except json.JSONDecodeError:
            p = {}
    return p if isinstance(p, dict) else {}


def _no_slip_sentence(view: TrialView) -> str:
    p = _params(view)
    parts = [f"{label} {num(p[k]) * scale:g} {unit}" for k, label, scale, unit in (
        ("stop_velocity_m_s", "rest below", 1.0, "m/s"), ("slide_velocity_m_s", "a fragment's peak speed from", 1.0,
                                                          "m/s"),
        ("join_gap_s", "fragments joined across stops up to", 1.0, "s"),
        ("slide_report_min_m", "slides reported from", 100.0, "cm")) if k in p]
    return ("no slip of any class was detected; detector parameters (/slips attr params): "
            + ("; ".join(parts) if parts else "not stored") + f"; {class_sentence(view)}")


def class_sentence(view: TrialView) -> str:
    """The class boundaries of ``/slips`` attr ``class_thresholds_m``, in words."""
    th = [num(x) for x in json_list(view.attrs("slips").get("class_thresholds_m"))]
    if len(th) != 3 or not all(math.isfinite(x) for x in th):
        return "class thresholds not stored"
    a, b, c = (f"{100 * x:g} cm" for x in th)
    return (f"classes by |distance| (/slips attr class_thresholds_m): no slip < {a} \u2264 microslip < {b} "
            f"\u2264 slide < {c} \u2264 slip")


# ------------------------------------------------------------------------------------------------
# HTML tables
# ------------------------------------------------------------------------------------------------

#: Columns of the slip table: (column, header, scale from SI to shown, decimals).
TABLE_COLUMNS = (
    ("side", "side", None, 0), ("direction", "direction", None, 0), ("phase", "phase", None, 0),
    ("class", "class", None, 0), ("onset_s", "SS (s)", 1.0, 2), ("peak_velocity_s", "PSS (s)", 1.0, 2),
    ("distance_m", "distance (cm)", 100.0, 1), ("duration_s", "duration (s)", 1.0, 2),
    ("peak_velocity_m_s", "peak speed (m/s)", 1.0, 2), ("fn_bw_at_onset", "Fn at SS (BW)", 1.0, 2),
    ("foot_angle_deg_at_onset", "foot angle at SS (deg)", 1.0, 1), ("cop_at_onset_m", "COP at SS (cm)", 100.0, 1),
    ("rcof_at_onset", "RCOF at SS", 1.0, 3), ("friction_utilisation_at_onset", "utilisation at SS", 1.0, 2),
    ("predicted_slip", "predicted slip", None, 0),
)


def _cell(r: dict, key: str, scale, dec: int, mu: float) -> str:
    v = r.get(key)
    if scale is None:
        if key == "predicted_slip":      # only against an available COF (else the flag is False by default)
            shown = ("yes" if truthy(v) else "no") if v is not None and math.isfinite(mu) else "n/a"
            return f"<td data-col=\"{key}\">{shown}</td>"
        return f"<td data-col=\"{key}\">{esc('' if v is None else v)}</td>"
    x = num(v)
    shown = f"{x * scale:.{dec}f}" if math.isfinite(x) else "n/a"
    return f"<td class=\"num\" data-col=\"{key}\" data-value=\"{data_value(x)}\">{shown}</td>"


def _slip_table(rows: list[dict], mu: float) -> str:
    head = "".join(f"<th>{esc(h)}</th>" for _, h, *_ in TABLE_COLUMNS)
    body = "".join(f"<tr data-slip=\"{k}\">" + "".join(_cell(r, c, s, d, mu) for c, _, s, d in TABLE_COLUMNS) + "</tr>"
                   for k, r in enumerate(rows))
    return f"<table class=\"slips\"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _friction_html(view: TrialView, rows) -> str:
    """The RCOF per step against the available COF, or why there is none."""
    mu = available_cof(view)
    steps = view.table("kinetics/steps")
    if steps is None:
        steps = view.table("kinetics/shoe/steps")
    if not math.isfinite(mu):
        return ("<p data-friction=\"none\">Friction use: no available COF was given (a tribometer value: "
                "<code>slippipe ingest --available-cof</code>, or <code>[kinetics] available_cof</code> in "
                "slippipe.toml), so neither the friction utilisation nor the predicted-slip flags were computed.</p>")
    if steps is None or "peak_rcof" not in steps:
        return (f"<p data-friction=\"{mu!r}\">Friction use: available COF {mu:.3f}; no step has an RCOF "
                "(/kinetics/steps).</p>")
    body = []
    for _, r in steps.iterrows():
        rc = num(r["peak_rcof"])
        util = abs(rc) / mu if math.isfinite(rc) and mu > 0 else float("nan")
        flag = "yes" if truthy(r.get("exceeds_available")) else "no"
        body.append(f"<tr><td>{esc(r['side'])}</td><td class=\"num\">{num(r.get('t_strike')):.2f}</td>"
                    f"<td class=\"num\" data-value=\"{data_value(rc)}\">{rc:.3f}</td>"
                    f"<td class=\"num\" data-value=\"{data_value(util)}\">{util:.2f}</td><td>{flag}</td></tr>")
    return (f"<p data-friction=\"{mu!r}\">Friction use: the weight-acceptance peak RCOF of each step (/kinetics/steps) "
            f"against the available COF {mu:.3f}; utilisation = |RCOF| / available COF; predicted slip: "
            "<code>exceeds_available</code>. Per slide, the table above gives them at SS.</p>"
            "<table class=\"friction\"><thead><tr><th>side</th><th>strike (s)</th><th>peak RCOF</th>"
            "<th>utilisation</th><th>predicted slip</th></tr></thead><tbody>" + "".join(body) + "</tbody></table>")


def _outcome_html(view: TrialView, missing: dict) -> str:
    """The observed outcome (/outcome) beside the model's predicted one (/hzd)."""
    pred, source, detail = predicted_outcome(view, missing)
    if view.has("outcome"):
        a = view.attrs("outcome")
        obs, src, why = (str(a.get(k, "") or "") for k in ("outcome", "outcome_source", "outcome_reason"))
        hp = num(a.get("harness_peak_bw"))
        harness = f"{hp:.2f} BW" if math.isfinite(hp) else "no harness"
    else:
        obs, src, why, harness = "", "", "no /outcome in the file: the outcome stage has not run", ""
    if pred.startswith("not predicted") or not obs:
        agree = "not compared"
    else:
        agree = "agree" if pred.split(" (")[0] == obs else "disagree"
    return ("<table class=\"outcome\"><thead><tr><th></th><th>outcome</th><th>source</th><th>why</th>"
            "<th>harness peak</th></tr></thead><tbody>"
            f"<tr data-row=\"observed\"><th>observed (/outcome)</th><td data-outcome=\"{esc(obs)}\">{esc(obs or 'n/a')}"
            f"</td><td>{esc(src)}</td><td>{esc(why)}</td><td class=\"num\">{esc(harness)}</td></tr>"
            f"<tr data-row=\"predicted\"><th>predicted (/hzd)</th><td data-outcome=\"{esc(pred)}\">{esc(pred)}</td>"
            f"<td>{esc(source)}</td><td>{esc(detail)}</td><td></td></tr>"
            f"</tbody></table><p data-agreement=\"{agree}\">Observed against predicted: {agree}.</p>")


def slips_html(view: TrialView, rows, missing: dict) -> str:
    """The section's tables: the slides (when the file has two-way rows), friction use, the outcome."""
    parts = []
    if rows:
        parts.append(f"<p>Every slide of /slips (docs/slips.md), one row each; {esc(class_sentence(view))}. "
                     "Fn, COP (along the foot, ankle frame) and RCOF at SS are /kinetics/slips'.</p>")
        parts.append(_slip_table(rows, available_cof(view)))
    parts.append(_friction_html(view, rows))
    parts.append(_outcome_html(view, missing))
    return "".join(parts)


def slip_text(view: TrialView, rows, missing: dict) -> list[str]:
    """The section's tables as plain lines (the PDF's caption pages)."""
    lines = []
    for r in rows or []:
        lines.append(f"  {r['side']} {r['direction']} {r['phase']} {r['class']}: SS {num(r['onset_s']):.2f} s, "
                     f"PSS {num(r['peak_velocity_s']):.2f} s, {100 * num(r['distance_m']):.1f} cm, "
                     f"peak {num(r['peak_velocity_m_s']):.2f} m/s")
    mu = available_cof(view)
    lines.append(f"  available COF: {mu:.3f}" if math.isfinite(mu) else "  no available COF was given")
    pred = predicted_outcome(view, missing)[0]
    obs = str(view.attrs("outcome").get("outcome", "") or "n/a") if view.has("outcome") else "no /outcome"
    lines.append(f"  observed outcome (/outcome): {obs}; predicted (/hzd): {pred}")
    return lines
