"""The sections of a trial page: one named builder per figure, each saying what it draws and why a part is missing."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..trial import Group
from . import figures as F
from ._access import TrialView, num, truthy
from .facts import available_cof, hzd_verdict, kinetics_base, no_contact_reason, sides
from .slips import slip_section_parts, slip_text, slips_html
from .series import (detected_slips, model_breaks, model_per_side, model_rcof, model_slip_distance, slip_points,
                     snapshots, stance_slip_distances)

__all__ = ["Section", "FIGURE_KEYS", "trial_sections"]

#: Figures of a trial page, in page order.
FIGURE_KEYS = ("cop_circle", "joint_angles", "grf", "plate_forces", "rcof", "slip_distance", "slips", "stick_figures",
               "hzd_portrait_2d", "hzd_portrait_3d", "poincare", "recovery_sweep", "sync", "events")

#: How a caption names each phase shading.
_PHASE_PHRASES = {"phase_S2": "grey shading: double stance (S2)", "phase_S3": "red shading: single-stance slip (S3)",
                  "phase_S4": "orange shading: double-stance slip (S4)"}

#: Project docs cited by the captions (each is checked by a test: the file and its heading exist).
DOC_Q = "docs/model-implementation.md#indices"
DOC_COORDS = "docs/hdf5.md#stage-groups-added-by-later-stages"
DOC_HZD_FORM = "docs/hzd.md#formulation-notes"
DOC_HZD_DS = "docs/hzd.md#the-map-through-the-recorded-double-stance-periodic_map--double-stance-default"
DOC_HZD_STAGE = "docs/hzd.md#stage-hzd-and-cli-contract"


@dataclass
class Section:
    """One figure of a page: what it is, how its caption names each drawn element, and how to draw it.

    ``draw`` makes the figure when called (None: nothing to draw, ``note`` says why), so that a page
    holds one figure at a time: drawn, captioned from its own artists, rendered, released.
    """

    key: str
    title: str
    intro: str                     # what the figure is, before the list of what is drawn on it
    draw: Callable | None = None   # () -> matplotlib Figure
    note: str = ""                 # why the figure (or a part of it) is missing
    phrases: dict = field(default_factory=dict)   # element drawn -> how the caption names it
    extra: list = field(default_factory=list)     # sentences after the list (citations, not-drawn reasons)
    html: Callable | None = None   # () -> HTML shown after the figure (or the note), e.g. the slip tables
    note_prefix: str = "not drawn: "   # how the page introduces ``note`` when nothing is drawn
    text: Callable | None = None   # () -> list of str: ``html``'s content as plain lines (the PDF)

    def caption_parts(self, fig, drawn: list | None = None) -> list[tuple[str, str]]:
        """The caption of ``fig`` as (element or "", text) pieces: an element names something drawn on it.

        ``drawn``: ``drawn_elements(fig)`` when the caller has it already.
        """
        drawn = F.drawn_elements(fig) if drawn is None else drawn
        named = [(el, ph) for el, ph in self.phrases.items() if el in drawn]
        parts: list[tuple[str, str]] = [("", self.intro)]
        if named:
            parts.append(("", ": "))
            for i, (el, ph) in enumerate(named):
                if i:
                    parts.append(("", "; "))
                parts.append((el, ph))
        parts.append(("", "."))
        for sentence in list(self.extra) + F.figure_notes(fig) + ([self.note] if self.note else []):
            sentence = sentence.strip()
            if sentence:
                parts.append(("", " " + sentence + ("" if sentence.endswith(".") else ".")))
        return parts


@dataclass
class _Trial:
    """What every builder reads once: the view, missing stages, phases, steps, body weight, model forces."""

    view: TrialView
    missing: dict
    intervals: list
    steps: object
    kin: tuple | None
    bw: float
    bw_sentence: str
    model: dict | None

    @classmethod
    def read(cls, view: TrialView, missing: dict) -> "_Trial":
        subj = view.subject()
        bw = num(subj["body_weight_n"])
        sentence = (f"Forces in body weights: 1 BW = {bw:.0f} N, {subj['body_weight_source']}" if math.isfinite(bw)
                    else "Forces in N: the body weight is unknown")
        return cls(view, missing, view.phase_intervals, view.steps, kinetics_base(view), bw, sentence,
                   model_per_side(view))

    @property
    def bw_or_none(self):
        return self.bw if math.isfinite(self.bw) else None

    def no_force_reason(self) -> str:
        return self.missing.get("kinetics") or no_contact_reason(self.view)

    def model_breaks(self):
        mt = self.view.data("model/predicted/time")
        return model_breaks(self.view, mt) if mt is not None else None


# ------------------------------------------------------------------------------------------------
# kinetics
# ------------------------------------------------------------------------------------------------

def _cop_circle(tr: _Trial) -> Section:
    s = Section("cop_circle", "COP path and rolling circle (Fig. 4a)", "Centre of pressure and fitted circles",
                phrases={"cop": "left: COP during stance in the ankle frame of each foot (origin: ankle joint "
                                "centre, x toward the toes, y up)",
                         "circle_fit": "its fitted circle (solid)",
                         "circle_fit_poor": "poorly conditioned circle fits (dotted, * in the legend: the COP arc "
                                            "is too short to fix the radius)",
                         "paper_circle": "the paper's circle (R = 22 cm, centre (1.5, 9.6) cm, dashed grey)",
                         "rollover_cop": "right: the rollover shape, COP in the shank-based frame (Hansen 2004)",
                         "rollover_fit": "its roll-over circle (solid)",
                         "rollover_fit_poor": "poorly conditioned roll-over fits (dotted, *)"})
    if tr.kin is None:
        s.note = tr.no_force_reason()
        return s
    view, (base, label) = tr.view, tr.kin
    cops, circles, shank, roll = {}, {}, {}, {}
    for side in sides(view, base):
        c = view.data(f"{base}/{side}/cop_ankle")
        if c is not None:
            cops[side] = c[:, :2]
        circles[side] = view.attrs(f"{base}/{side}/circle")
        cs = view.data(f"{base}/{side}/cop_shank")
        if cs is not None:
            shank[side] = cs[:, :2]
        roll[side] = view.attrs(f"{base}/{side}/rollover")
    if view.has(f"{base}/circle"):
        circles["pooled"] = view.attrs(f"{base}/circle")
    if view.has(f"{base}/rollover"):
        roll["pooled"] = view.attrs(f"{base}/rollover")
    s.draw = lambda: F.plot_cop_circle(cops, circles, cop_shank=shank or None, rollover=roll, source=label)
    bad = [k for k, v in circles.items() if v and not truthy(v.get("success", True))]
    if bad:
        s.extra.append("; ".join(f"{k}: {circles[k].get('message', 'fit failed')}" for k in bad))
    return s


def _measured_grf(view: TrialView) -> dict:
    measured: dict = {}
    for base, src in (("kinetics", "plates"), ("kinetics/shoe", "shoe")):
        for side in sides(view, base):
            tt, g = view.data(f"{base}/{side}/time"), view.data(f"{base}/{side}/grf")
            if tt is not None and g is not None and np.isfinite(g).any():
                measured.setdefault(src, {})[side] = (tt, g)
    return measured


def _plate_forces(tr: _Trial) -> Section | None:
    """The plates as recorded, for a trial whose forces could not be assigned to a foot."""
    view = tr.view
    names = view.node("raw/forceplates").items if view.has("raw/forceplates") else {}
    # the plates' groups as the reader gives them (format 3 rebuilds force from /raw/analog on read)
    plates = {k: g["force"].data for k, g in names.items() if isinstance(g, Group) and "force" in g.items}
    plates = {k: v for k, v in plates.items() if v is not None and np.isfinite(v).any()}
    at = view.data("raw/analog/time")
    if not plates or at is None:
        return None
    s = Section("plate_forces", "Force plates as recorded",
                "Ground reaction force on the subject per plate (lab frame), before any foot contact is assigned",
                phrases={"plate_force": "(a) vertical and (b) forward component, one colour per plate"},
                extra=["shown because no per-foot force could be computed (the reason is in the note on the COP, "
                       "GRF and RCOF panels)", tr.bw_sentence])
    s.draw = lambda: F.plot_plate_forces(at, plates, body_weight_n=tr.bw_or_none)
    return s


def _grf(tr: _Trial) -> list[Section]:
    s = Section("grf", "Ground reaction forces (Figs. 5, 8a-b)",
                "Normal (F_n, vertical) and tangential (F_x, walking direction) ground reaction force on each "
                "foot (colour: blue left, red right), lab frame",
                phrases={"measured_grf_plates": "measured by the force plates (dashed)",
                         "measured_grf_shoe": "measured by the shoe sensors (dotted)",
                         "model_grf": "model (solid black)",
                         "model_off_scale": "crosses: model samples off the scale, drawn at the axis edge",
                         **_PHASE_PHRASES})
    measured = _measured_grf(tr.view)
    if not measured and tr.model is None:
        s.note = tr.no_force_reason()
        plates = _plate_forces(tr)
        return [s] + ([plates] if plates is not None else [])
    breaks = tr.model_breaks() or ()
    s.draw = lambda: F.plot_grf(measured, body_weight_n=tr.bw_or_none, intervals=tr.intervals, model=tr.model,
                                model_breaks=breaks)
    s.extra.append(tr.bw_sentence)
    if tr.model is None:
        s.extra.append("model forces not drawn: " + tr.missing.get("model", "no /model/predicted/grf"))
    for side in ("left", "right"):
        if not any(side in m for m in measured.values()):
            s.extra.append(f"no measured force for the {side} foot: " + tr.no_force_reason())
    return [s]


def _rcof(tr: _Trial) -> Section:
    s = Section("rcof", "Required coefficient of friction (Fig. 8c)",
                "RCOF = F_x / F_n of each foot (signed; masked where F_n is below the threshold)",
                phrases={"measured_rcof_plates": "measured by the force plates (dashed)",
                         "measured_rcof_shoe": "measured by the shoe sensors (dotted)",
                         "model_rcof": "model (solid): /model/predicted/rcof, |F_x| / F_n signed by the model's F_x",
                         "step_peaks": "triangles: the peak of each step in the weight-acceptance window",
                         "available_cof": "dash-dot: the available friction",
                         **_PHASE_PHRASES})
    if tr.kin is None:
        s.note = tr.no_force_reason()
        return s
    view, (base, src) = tr.view, tr.kin
    series = {side: (view.data(f"{base}/{side}/time"), view.data(f"{base}/{side}/rcof"))
              for side in sides(view, base) if view.data(f"{base}/{side}/rcof") is not None}
    ks = view.table(f"{base}/steps")
    peaks = []
    if ks is not None and {"side", "t_peak_rcof", "peak_rcof_x"} <= set(ks.columns):
        peaks = [(str(a), float(b), float(c)) for a, b, c in zip(ks["side"], ks["t_peak_rcof"], ks["peak_rcof_x"])]
    mu = available_cof(view)
    mrc = model_rcof(view)
    if mrc is not None:
        thr = num(view.attrs("model/predicted/rcof").get("rcof_fn_min_bw"))
        if math.isfinite(thr):
            s.extra.append(f"model RCOF where its F_n >= {thr:g} BW")
    elif view.has("model/predicted"):
        s.extra.append("model RCOF not drawn: this file has no /model/predicted/rcof (rerun `slippipe validate`)")
    extra = None
    if base == "kinetics" and view.has("kinetics/shoe"):
        extra = {side: (view.data(f"kinetics/shoe/{side}/time"), view.data(f"kinetics/shoe/{side}/rcof"))
                 for side in sides(view, "kinetics/shoe")}
    s.draw = lambda: F.plot_rcof(series, available_cof=mu, step_peaks=peaks, intervals=tr.intervals, model=mrc,
                                 source=src, extra=extra, extra_source="shoe")
    return s


# ------------------------------------------------------------------------------------------------
# kinematics
# ------------------------------------------------------------------------------------------------

def _joint_angles(tr: _Trial) -> Section:
    s = Section("joint_angles", "Joint angles q1..q7 (Figs. 4, 7, 9)",
                "Coordinates q1..q7 in the model's conventions, in degrees",
                phrases={"measured_q": "measured (dashed)", "model_q": "model-predicted (solid)",
                         "strikes": "thin vertical lines: foot strikes, where stance and swing are relabelled",
                         **_PHASE_PHRASES},
                extra=[f"Coordinates and their indices: {DOC_Q}"])
    view = tr.view
    t, q = view.data("coordinates/time"), view.data("coordinates/q")
    if t is None or q is None:
        s.note = tr.missing.get("coordinates", "no q1..q7 in the file")
        return s
    steps = tr.steps
    strikes = list(steps["strike_time"].astype(float)) if steps is not None and "strike_time" in steps else []
    mt, mq = view.data("model/predicted/time"), view.data("model/predicted/q")
    breaks = tr.model_breaks()
    s.draw = lambda: F.plot_joint_angles(t, q, intervals=tr.intervals, model_time=mt, model_q=mq, strikes=strikes,
                                         model_breaks=breaks)
    if mq is None:
        s.extra.append("model prediction not drawn: " + tr.missing.get("model", "no /model/predicted"))
    return s


def _slip_distance(tr: _Trial, slips: list) -> Section:
    s = Section("slip_distance", "Slip distance (Fig. 7h)", "Slip distance of each foot during its stance",
                phrases={"measured_slip": "measured (dashed): x_s(t) - x_s(strike), the slip coordinate of "
                                          "/coordinates, insensitive to rolling",
                         "model_slip_distance": "model (solid): how far each foot's contact point slid since it "
                                                "touched down (/model/predicted/slip_distance; 0 while it sticks)",
                         "slip_bars": "black bars: slips detected by the events stage",
                         **_PHASE_PHRASES},
                extra=[f"Slip coordinate: {DOC_COORDS}"])
    view = tr.view
    stances = stance_slip_distances(view)
    msd = model_slip_distance(view)
    if msd is None and view.data("model/predicted/x_s") is not None:
        s.extra.append("model not drawn: this file has no /model/predicted/slip_distance, and the model's x_s is "
                       "the contact coordinate of the rolling foot, not a slip")
    elif msd is None and view.has("model"):
        s.extra.append("model not drawn: no /model/predicted/slip_distance")
    if not stances:
        s.note = tr.missing.get("coordinates", "no stance with a slip coordinate x_s")
        return s
    detected = bool(slips) if (view.has("slips") or view.has("events")) else None
    s.draw = lambda: F.plot_slip_distance(stances, intervals=tr.intervals, slips=slips, model=msd,
                                          events_detected=detected)
    return s


def _slips(tr: _Trial) -> Section:
    """Every slide of /slips: marker tracks with SS and PSS, the slide table, friction use, the outcome."""
    view = tr.view
    s = Section("slips", "Slips: every slide, its class, friction use and the outcome",
                "Each slide of /slips around its extent, the slipping marker along the walking direction "
                "(left: from its position at slip start, cm; right: its velocity, m/s)",
                phrases={"slip_extent": "red shading: the slide, from slip start (onset_s) to its end (end_s)",
                         "heel_track": "heel marker", "toe_track": "toe marker (solid for a toe slide; the heel "
                                                                    "dashed)",
                         "heel_velocity": "heel velocity", "toe_velocity": "toe velocity",
                         "slip_start": "black triangles: slip start SS (onset_s)",
                         "peak_speed": "red stars: peak sliding speed PSS (peak_velocity_s), on the slipping marker",
                         "contact_peak": "black cross: the contact point's peak sliding speed peak_velocity_m_s, "
                                         "which the distance and the class are measured on",
                         "fragments": "black bars: the stick-slip fragments joined into the slide"},
                extra=["Marker tracks in the sagittal path frame the detector uses (relative to the belt on a "
                       "treadmill); SS and PSS after Iraqi et al. (2018)",
                       "The distance, the peak speed and the class are the contact point's (v_C = dx_M/dt + "
                       "dphi/dt (y_M - y_floor)), which moves unlike the marker when the foot turns",
                       "Slides: docs/slips.md#the-contact-points-slide"],
                note_prefix="")
    drawn, rows, note = slip_section_parts(view, tr.missing)
    s.html = lambda: slips_html(view, rows, tr.missing)
    s.text = lambda: slip_text(view, rows, tr.missing)
    if drawn:
        s.draw = lambda: F.plot_slips(drawn)
        if note:
            s.extra.append(note)
    else:
        s.note = note or "no slide could be drawn"
    return s


def _stick_figures(tr: _Trial, slips: list) -> Section:
    s = Section("stick_figures", "Stick figures at key instants (Fig. 6)",
                "Poses at the foot strikes, foot offs and slip onsets, numbered as in the table below",
                phrases={"measured_pose": "(a) measured joint centres: stance leg and trunk solid blue, swing leg "
                                          "dashed black",
                         "model_pose": "(b) the model pose from the predicted q1..q7 with its stance foot on the "
                                       "floor (its rolling circle touching y = 0) below the measured stance ankle",
                         "slip_onset": "red triangles: where a foot started slipping"})
    snaps, note = snapshots(tr.view, slips)
    if not snaps:
        s.note = note
        return s
    points = slip_points(tr.view, slips)
    s.draw = lambda: F.plot_stick_figures(snaps, slip_points=points)
    if note:
        s.extra.append(note)
    return s


# ------------------------------------------------------------------------------------------------
# hybrid zero dynamics
# ------------------------------------------------------------------------------------------------

@dataclass
class _Hzd:
    """The /hzd facts every HZD section reads: verdict, portraits, fixed point, multiplier, region."""

    attrs: dict
    verdict: str
    why: str
    portraits: dict
    fp: float
    mult: float
    zmin: float

    @classmethod
    def read(cls, view: TrialView) -> "_Hzd":
        a = view.attrs("hzd")
        verdict, why = hzd_verdict(view)
        ports = {}
        for name in ("measured", "predicted"):
            th, xi = view.data(f"hzd/portrait/{name}/theta"), view.data(f"hzd/portrait/{name}/xi2")
            if th is not None and xi is not None and len(th) and len(th) == len(xi):
                p = {"theta": th, "xi2": xi}
                xs = view.data(f"hzd/portrait/{name}/x_s")
                if xs is not None:
                    p["x_s"] = xs
                ports[name] = p
        return cls(a, verdict, why, ports, num(a.get("fixed_point_xi2")), num(a.get("multiplier")),
                   num(a.get("invariant_region_zeta_min")))

    @property
    def has_orbit(self) -> bool:
        return self.verdict in ("stable", "unstable") and math.isfinite(self.fp) and math.isfinite(self.mult)

    @property
    def sentence(self) -> str:
        return f"HZD verdict: {self.verdict}" + (f" ({self.why})" if self.why else "")

    @property
    def recovery(self) -> str:
        a = self.attrs
        if "recovery" not in a:
            return ""
        failed = (f" (failed in {a.get('failure_phase', '?')} at {a.get('failure_event', '?')})"
                  if a.get("recovery") == "failure" else "")
        return f"recovery: {a['recovery']}{failed}"


def _portrait_2d(h: _Hzd) -> Section:
    s = Section("hzd_portrait_2d", "Zero dynamics, 2-D (Figs. 10b, 11b)", "Trajectory in the (theta, xi2) plane",
                phrases={"measured_portrait": "measured (circles)", "predicted_portrait": "predicted (line)",
                         "fixed_point": "dash-dot: the pre-impact xi2 of the Poincaré map's fixed point",
                         "recovery_boundary": "dotted: the recovery boundary of the invariant region R (Eq. 37)"},
                extra=[h.sentence])
    if not h.has_orbit:
        s.extra.append(f"fixed point and recovery boundary not drawn: no periodic orbit (verdict '{h.verdict}')")
    if h.recovery:
        s.extra.append(h.recovery)
    s.extra.append(f"Zero dynamics: {DOC_HZD_FORM}")
    if "predicted" not in h.portraits and h.portraits:
        s.extra.append("predicted trajectory not drawn: no /hzd/portrait/predicted in the file")
    fp = h.fp if h.has_orbit else None
    zmin = h.zmin if h.has_orbit and math.isfinite(h.zmin) else None
    s.draw = lambda: F.plot_phase_portrait_2d(h.portraits, fixed_point_xi2=fp, zeta_min=zmin, verdict=h.verdict)
    return s


def _portrait_3d(h: _Hzd) -> Section:
    s = Section("hzd_portrait_3d", "Zero dynamics, 3-D (Figs. 10a, 11a)",
                "Trajectory in (theta, xi2, x_s); walking without slip stays in the x_s = 0 plane",
                phrases={"measured_portrait": "measured (circles)", "predicted_portrait": "predicted (line)"},
                extra=[h.sentence])
    if h.portraits:
        s.draw = lambda: F.plot_phase_portrait_3d(h.portraits, verdict=h.verdict)
    else:
        s.note = "no portrait stored under /hzd/portrait"
    return s


def _poincare(h: _Hzd, view: TrialView) -> Section:
    a = h.attrs
    ds_map = str(a.get("periodic_model", "impact")) == "double stance"
    robust = "" if "verdict_robust" not in a or bool(a["verdict_robust"]) else (
        "the verdict is flagged as not robust: another legitimate map disagrees (see the trial's problems)")
    intro = ("Poincaré map through the recorded double stance "
             f"{a.get('periodic_double_stance', '')} (heel strike, validate's closed-loop double stance, "
             "toe-off), drawn linearized at its fixed point (slope = multiplier)" if ds_map else
             "Restricted Poincaré map in zeta = xi2^2 / 2 (affine without impact input)")
    s = Section("poincare", "Poincaré map and fixed point (Eqs. 35-37)", intro,
                phrases={"map": "the map rho (blue)", "identity": "the identity (grey)",
                         "fixed_point": "green dot: its fixed point",
                         "iterates": "red: iterates from the measured pre-impact state",
                         "invariant_region": "shaded: the invariant region R"},
                extra=[h.sentence] + ([robust] if robust else []) + [f"Map: {DOC_HZD_DS if ds_map else DOC_HZD_FORM}"])
    if not h.has_orbit:
        s.note = f"HZD verdict '{h.verdict}'" + (f": {h.why}" if h.why else "")
        return s
    start = None
    if "measured" in h.portraits and len(h.portraits["measured"]["xi2"]):
        xi = np.asarray(h.portraits["measured"]["xi2"], float)
        start = float(xi[np.isfinite(xi)][-1]) if np.isfinite(xi).any() else None
    # the closed form (delta^2 zeta - V-) / F- is the impact map's; the double-stance map is drawn from its
    # fixed point and multiplier
    terms = {} if ds_map else dict(delta=num(a.get("delta")), F_minus=num(a.get("F_minus")),
                                   V_minus=num(a.get("V_minus")))
    zmin = h.zmin if math.isfinite(h.zmin) else None
    s.draw = lambda: F.plot_poincare_map(fixed_point_xi2=h.fp, multiplier=h.mult, zeta_min=zmin, xi2_start=start,
                                         verdict=h.verdict, **terms)
    return s


def _recovery_sweep(h: _Hzd, view: TrialView) -> Section | None:
    sweep = view.table("hzd/sweep")
    if sweep is None and view.has("hzd/sweep/value"):          # a group of datasets (older layout)
        import pandas as pd

        sweep = pd.DataFrame({k: view.data(f"hzd/sweep/{k}") for k in ("value", "verdict", "zeta_final")})
    if sweep is None or not len(sweep):
        return None
    s = Section("recovery_sweep", "Slip-recovery boundary (Fig. 11b)",
                "Final zeta of the recovery chain against the swept impact parameter",
                phrases={"recovered": "circles: recovered chains", "failed": "crosses: failed chains",
                         "boundary": "dashed: the boundary between recovered and failed chains",
                         "zeta_min": "dotted: zeta_min of the invariant region R"},
                extra=[f"Sweep: {DOC_HZD_STAGE}"])
    sa = view.attrs("hzd/sweep")
    label = sa.get("value_meaning") or sa.get("parameter") or sa.get("kind") or "swept parameter"
    bnd = sa.get("boundaries")
    value = sweep["value"].to_numpy(dtype=float)
    verdicts = [str(v) for v in sweep["verdict"]]
    zf = sweep["zeta_final"].to_numpy(dtype=float)
    zmin = h.zmin if math.isfinite(h.zmin) else None
    boundaries = None if bnd is None else np.atleast_1d(np.asarray(bnd, dtype=float))
    s.draw = lambda: F.plot_recovery_sweep(value, verdicts, zf, parameter=str(label), zeta_min=zmin,
                                           boundaries=boundaries)
    return s


def _hzd(tr: _Trial) -> list[Section]:
    if not tr.view.has("hzd"):
        why = tr.missing.get("hzd", "no /hzd in the file")
        return [Section(k, title, "", note=why) for k, title in (
            ("hzd_portrait_2d", "Zero dynamics, 2-D (Figs. 10b, 11b)"),
            ("hzd_portrait_3d", "Zero dynamics, 3-D (Figs. 10a, 11a)"),
            ("poincare", "Poincaré map and fixed point (Eqs. 35-37)"))]
    h = _Hzd.read(tr.view)
    secs = [_portrait_2d(h), _portrait_3d(h), _poincare(h, tr.view)]
    sweep = _recovery_sweep(h, tr.view)
    return secs + ([sweep] if sweep is not None else [])


# ------------------------------------------------------------------------------------------------
# sync and events
# ------------------------------------------------------------------------------------------------

def _sync(tr: _Trial) -> list[Section]:
    view = tr.view
    if not view.has("sync"):
        return []
    s = Section("sync", "Clock synchronization of the shoe force log", "Clock synchronization of the shoe force log",
                phrases={"xcorr": "(a) the stored correlation curve, with the fitted offset",
                         "correlation_peaks": "(a) the correlation peak per matched contact",
                         "residuals": "(b) residuals of the matched events after the fitted offset and drift",
                         "offset_uncertainty": "shaded: the offset uncertainty"})
    a = view.attrs("sync")
    m = view.table("sync/matches")
    matches = {c: m[c].to_numpy() for c in m.columns} if m is not None else None
    lag, corr = view.data("sync/xcorr/lag"), view.data("sync/xcorr/correlation")
    s.draw = lambda: F.plot_sync(a, matches=matches, lag_s=lag, correlation=corr)
    if not truthy(a.get("success", False)):
        s.extra.append("sync refused: " + str(a.get("message", "")))
    return [s]


def _events(tr: _Trial) -> Section:
    view = tr.view
    ev = view.events
    if (ev is None or not len(ev)) and view.table("raw/events") is not None:
        ev = view.table("raw/events")                  # before the events stage: the C3D's own events
    s = Section("events", "Gait events per foot and source",
                "Gait events, one row per foot and source (force plates, shoe sensors, kinematics, C3D file)",
                phrases={"foot_strike": "filled down triangles: foot strikes", "foot_off": "open up triangles: foot offs",
                         "slip_start": "stars: slip onsets", "slip_end": "crosses: slip ends",
                         "c3d_event": "diamonds: the C3D's own events", **_PHASE_PHRASES})
    if ev is None or not len(ev):
        s.note = "no events in the file"
        return s
    ct = view.data("coordinates/time")
    if ct is None:
        ct = view.data("raw/points/time")
    rng = (float(ct[0]), float(ct[-1])) if ct is not None and len(ct) else None
    s.draw = lambda: F.plot_event_timeline(ev, t_range=rng, intervals=tr.intervals)
    return s


def trial_sections(view: TrialView, missing: dict, only=None) -> list[Section]:
    """The sections of a trial page, in page order (only those named in ``only`` when given).

    A calibration trial (root attr ``calibration_role``) has no gait figures: none is returned.
    """
    if str(view.root.get("calibration_role", "") or ""):
        return []
    tr = _Trial.read(view, missing)
    slips = detected_slips(view)
    secs = [_cop_circle(tr), _joint_angles(tr), *_grf(tr), _rcof(tr), _slip_distance(tr, slips), _slips(tr),
            _stick_figures(tr, slips), *_hzd(tr), *_sync(tr), _events(tr)]
    return [s for s in secs if only is None or s.key in only]
