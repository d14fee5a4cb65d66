"""Tests of ``slippipe report``: figures, trial pages, the dataset index, PDF output.

The synthetic trial files below plant known numbers (speed, double stance, RCOF,
circle radius, sync quality, model RMSE, HZD fixed point); the tests read the
expected values back from the file with plain h5py (not through the report's
reader) and compare them with the page.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
import struct
from html.parser import HTMLParser
from pathlib import Path

import h5py
import numpy as np
import pytest

from slippipe.errors import InputFileError, ParameterError
from slippipe.io.hdf5 import write_trial_file
from slippipe.report import KEY_FIGURES, build_index, build_trial_report
from slippipe.report import figures as F
from slippipe.report.facts import format_value
from slippipe.report.html import PNG_DPI as _PNG_DPI
from slippipe.trial import Channel, Group, Table

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "public"

# ------------------------------------------------------------------------------------------------
# synthetic trial files
# ------------------------------------------------------------------------------------------------

RATE = 100.0
PLATE_RATE = 1000.0
DURATION = 2.0
MASS = 70.0
BW = MASS * 9.81
CIRCLE_R = 0.30
CIRCLE_C = (0.05, 0.25)
ROLL_R = 0.35
STANCES = {"left": (0.20, 0.90), "right": (0.75, 1.45)}   # strike, off (s)
SPEEDS = [1.10, 1.30, 1.35]   # mean 1.25, median 1.30
DS_FRACTIONS = [0.20, 0.26]
PEAK_RCOF = {"left": 0.21, "right": 0.27}
SYNC_QUALITY = 0.987
Q_RMSE_DEG = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
FIXED_XI2 = -12.0
MULTIPLIER = 0.6
ZETA_MIN = 20.0


def _q(t):
    w = 2 * np.pi / 1.1
    return np.column_stack([0.3 * np.cos(w * t), 0.2 + 0.1 * np.sin(w * t), 0.25 * np.cos(w * t),
                            -0.2 * np.cos(w * t), 0.5 + 0.4 * np.sin(w * t), 0.1 * np.sin(2 * w * t),
                            0.1 * np.cos(w * t)])


def _kinematics(t):
    n = len(t)
    centres = {}
    x0 = 1.25 * t
    for k, side in enumerate(("left", "right")):
        ph = np.pi * k
        ax_ = x0 + 0.25 * np.sin(2 * np.pi * t / 1.1 + ph)
        ankle = np.column_stack([ax_, 0.08 + 0.03 * np.clip(np.sin(2 * np.pi * t / 1.1 + ph), 0, None), np.zeros(n)])
        knee = ankle + np.array([0.05, 0.42, 0.0])
        hip = np.column_stack([x0, np.full(n, 0.90), np.full(n, 0.1 * (1 if k else -1))])
        centres[f"{side}_ankle"] = ankle
        centres[f"{side}_knee"] = knee
        centres[f"{side}_hip"] = hip
        centres[f"{side}_heel"] = ankle + np.array([-0.05, -0.06, 0.0])
        centres[f"{side}_toe"] = ankle + np.array([0.15, -0.07, 0.0])
    centres["mid_hip"] = np.column_stack([x0, np.full(n, 0.90), np.zeros(n)])
    centres["trunk_top"] = centres["mid_hip"] + np.array([0.02, 0.55, 0.0])
    jc = Group({k: Channel(v, "m", "lab", ("x", "y", "z")) for k, v in centres.items()})
    return Group({"time": Channel(t, "s"), "joint_centres": jc}, {"rate_hz": RATE})


def _kinetics_side(side, tp):
    t0, t1 = STANCES[side]
    n = len(tp)
    on = (tp >= t0) & (tp <= t1)
    s = np.where(on, (tp - t0) / (t1 - t0), np.nan)
    fn = BW * np.sin(np.pi * s)
    fx = BW * 0.15 * np.sin(2 * np.pi * s)
    grf = np.column_stack([fx, fn, np.zeros(n)])
    rcof = np.where(fn > 0.1 * BW, fx / np.where(fn > 0, fn, 1.0), np.nan)
    ang = -np.pi / 2 + (s - 0.5) * 0.8
    cop = np.column_stack([CIRCLE_C[0] + CIRCLE_R * np.cos(ang), CIRCLE_C[1] + CIRCLE_R * np.sin(ang)])
    cop[~on] = np.nan
    circle = {"radius_m": CIRCLE_R, "center_m": list(CIRCLE_C), "rms_m": 0.002, "success": True,
              "well_conditioned": True, "message": "ok"}
    roll = {"radius_m": ROLL_R, "center_m": [0.0, 0.3], "success": True, "well_conditioned": True}
    return Group({"time": Channel(tp, "s"), "grf": Channel(grf, "N", "lab", ("x", "y", "z")),
                  "cop_ankle": Channel(cop, "m", f"ankle_{side}", ("x", "y")),
                  "cop_shank": Channel(cop + [0.0, -0.05], "m", f"shank_{side}", ("x", "y")),
                  "rcof": Channel(rcof, "1"),
                  "circle": Group({}, circle), "rollover": Group({}, roll)}, {"side": side})


def build_groups(*, forces=True, model=True, hzd=True, sync="ok", scale=1.0, model_failed=False):
    """Groups of a synthetic trial; switch stages off to test the missing-stage pages.

    ``scale`` multiplies the speeds and the step RCOF peaks (a second trial for sorting).
    """
    t = np.arange(0, DURATION, 1 / RATE)
    tp = np.arange(0, DURATION, 1 / PLATE_RATE)
    groups = {}
    raw_fp = Group({}, {"n_plates": 2 if forces else 0})
    groups["raw"] = Group({"points": Group({"time": Channel(t, "s")}, {"rate_hz": RATE}), "forceplates": raw_fp})
    groups["kinematics"] = _kinematics(t)
    stance = np.where(t < 0.75, "left", "right").astype(object)
    xs_left = np.where((t >= 0.2) & (t <= 0.9), 0.3 + 0.002 * (t - 0.2), np.nan)
    xs_right = np.where((t >= 0.75) & (t <= 1.45), 0.95 + 0.12 * np.clip(t - 0.9, 0, 0.3), np.nan)
    groups["coordinates"] = Group({"time": Channel(t, "s"), "q": Channel(_q(t), "rad", "sagittal"),
                                   "stance": Channel(stance, "1"),
                                   "x_s": Group({"left": Channel(xs_left, "m", "sagittal"),
                                                 "right": Channel(xs_right, "m", "sagittal")})})
    ev = [(0.20, "foot_strike", "left", "force"), (0.21, "foot_strike", "left", "kinematic"),
          (0.62, "foot_off", "right", "force"), (0.75, "foot_strike", "right", "force"),
          (0.78, "foot_strike", "right", "c3d"), (0.90, "foot_off", "left", "force"),
          (0.95, "slip_start", "right", "kinematic"), (1.20, "slip_end", "right", "kinematic"),
          (1.0, "General Event", "", "c3d")]
    groups["events"] = Table({"time": np.array([e[0] for e in ev]), "kind": np.array([e[1] for e in ev], dtype=object),
                              "side": np.array([e[2] for e in ev], dtype=object),
                              "source": np.array([e[3] for e in ev], dtype=object)}, {"time": "s"})
    groups["phases"] = Group({"time": Channel(t, "s"),
                              "intervals": Table({"phase": np.array(["S1", "S2", "S3", "S1"], dtype=object),
                                                  "t_start": np.array([0.2, 0.62, 0.95, 1.2]),
                                                  "t_end": np.array([0.62, 0.75, 1.2, 1.45])})})
    groups["steps"] = Table({
        "side": np.array(["left", "right", "left"], dtype=object),
        "strike_time": np.array([0.20, 0.75, 1.30]), "off_time": np.array([0.90, 1.45, np.nan]),
        "speed": scale * np.array(SPEEDS), "double_stance_fraction": np.array([np.nan] + DS_FRACTIONS),
        "slip": np.array([0, 1, 0], dtype=np.uint8), "slip_distance_xs": np.array([np.nan, 0.036, np.nan]),
        "slip_distance_heel": np.array([np.nan, 0.04, np.nan]),
    }, {"strike_time": "s", "off_time": "s", "speed": "m/s", "slip_distance_xs": "m"})
    groups["slips"] = Table({"side": np.array(["right"], dtype=object), "strike_time": np.array([0.75]),
                             "t_start": np.array([0.95]), "t_end": np.array([1.20]),
                             "distance_heel": np.array([0.04]), "distance_xs": np.array([0.036]),
                             "peak_velocity": np.array([0.3])})
    if forces:
        kin = {side: _kinetics_side(side, tp) for side in ("left", "right")}
        kin["circle"] = Group({}, {"radius_m": CIRCLE_R, "center_m": list(CIRCLE_C), "well_conditioned": True,
                                   "success": True})
        kin["rollover"] = Group({}, {"radius_m": ROLL_R, "center_m": [0.0, 0.3], "well_conditioned": True})
        kin["steps"] = Table({"side": np.array(["left", "right"], dtype=object), "plate": np.array(["fp1", "fp2"], dtype=object),
                              "t_strike": np.array([0.20, 0.75]), "t_off": np.array([0.90, 1.45]),
                              "clean": np.array([True, True]),
                              "peak_rcof": scale * np.array([PEAK_RCOF["left"], PEAK_RCOF["right"]]),
                              "peak_rcof_x": -np.array([PEAK_RCOF["left"], PEAK_RCOF["right"]]),
                              "t_peak_rcof": np.array([0.3, 0.85]), "mean_rcof": np.array([0.1, 0.12]),
                              "exceeds_available": np.array([False, False])},
                             attrs={"available_cof": 0.4})
        groups["kinetics"] = Group(kin, {"body_weight_n": BW, "params": {"available_cof": 0.4, "threshold_bw": 0.1}})
    if sync == "ok":
        groups["sync"] = Group({"matches": Table({"foot": np.array(["left", "right"], dtype=object),
                                                  "t_mocap": np.array([0.2, 0.75]),
                                                  "residual": np.array([0.0004, -0.0003]),
                                                  "correlation": np.array([0.97, 0.95])}, {"t_mocap": "s", "residual": "s"})},
                               {"method": "xcorr", "offset_s": 0.5, "drift_ppm": 0.0, "offset_uncertainty_s": 0.0005,
                                "quality": SYNC_QUALITY, "success": True, "message": "ok"})
    elif sync == "refused":
        groups["sync"] = Group({}, {"method": "xcorr", "offset_s": float("nan"), "drift_ppm": 0.0, "quality": 0.1,
                                    "success": False, "message": "correlation peak 0.31 below 0.8: ambiguous"})
    if model:
        mt = t[(t >= 0.2) & (t <= 1.45)]
        qm = _q(mt) + 0.01
        gm = np.column_stack([np.full(len(mt), 50.0), np.full(len(mt), BW * 0.9), np.zeros(len(mt)),
                              np.full(len(mt), 0.1 * BW)])
        groups["model"] = Group({
            "params": Group({}, {"shank_length": 0.43, "thigh_length": 0.45, "hat_length": 0.6}),
            "predicted": Group({"time": Channel(mt, "s"), "q": Channel(qm, "rad"), "grf": Channel(gm, "N"),
                                "x_s": Channel(0.001 * (mt - mt[0]), "m"),
                                # |F_x| / F_n of the stance and the swing foot, as validate stores it
                                "rcof": Channel(np.column_stack([np.full(len(mt), 50.0 / (0.9 * BW)),
                                                                 np.zeros(len(mt))]), "1",
                                                attrs={"rcof_fn_min_bw": 0.05})}),
            "metrics": Group({}, {"q_rmse_deg": Q_RMSE_DEG, "status": "ok", "failure": ""}),
        }, {"stage": "validate", "stage_version": 1, "params": {"order": 5, "gamma": "auto"}})
        if model_failed:   # the layout slippipe validate writes: param_ prefix, (x_s, y_s), stance_side
            pr = groups["model"]["predicted"].items
            pr["x_s"] = Channel(np.column_stack([0.001 * (mt - mt[0]), np.zeros(len(mt))]), "m", "sagittal",
                                ("x_s", "y_s"))
            pr["stance_side"] = Channel(np.where(mt < 0.75, "left", "right").astype(object), "1")
            groups["model"].attrs = {"stage": "validate", "stage_version": 1, "stage_params": {"order": 7}}
            groups["model"].items["params"] = Group({}, {"param_shank_length": 0.43, "param_thigh_length": 0.45,
                                                         "param_hat_length": 0.6})
            groups["model"].items["metrics"] = Group({}, {"q_rmse_deg": Q_RMSE_DEG, "q_mean_rmse_deg": 3.5,
                                                          "status": "failed",
                                                          "failure": "S2_01 at t = 0.700 s: friction cone violated"})
    if hzd:
        th = np.linspace(-0.3, 0.3, 50)
        groups["hzd"] = Group({
            "portrait": Group({"measured": Group({"theta": Channel(th, "rad"), "xi2": Channel(-12 - 2 * th ** 2, "1"),
                                                  "x_s": Channel(np.zeros(50), "m")}),
                               "predicted": Group({"theta": Channel(th, "rad"), "xi2": Channel(-12.1 - 2 * th ** 2, "1"),
                                                   "x_s": Channel(np.zeros(50), "m")})}),
            "sweep": Table({"value": np.linspace(-1, 1, 11),
                            "verdict": np.array(["failure"] * 4 + ["success"] * 7, dtype=object),
                            "zeta_final": np.r_[[np.nan] * 4, np.linspace(60, 80, 7)]},
                           {"value": "kg*m^2/s", "zeta_final": "kg^2*m^4/s^2"},
                           {"kind": "b_n", "boundaries": [-0.3], "value_meaning": "beta_b (kg*m^2/s)"}),
        }, {"fixed_point_xi2": FIXED_XI2, "multiplier": MULTIPLIER, "stable": True,
            "invariant_region_zeta_min": ZETA_MIN,
            # rho(zeta) = (delta^2 zeta - V)/F: slope delta^2/F = 0.6, fixed point V/(delta^2 - F) = 72 = 12^2/2
            "delta": np.sqrt(0.6), "F_minus": 1.0, "V_minus": 72.0 * (0.6 - 1.0)})
    return groups


def write_synthetic(path, *, stale_model=False, **kw):
    """Write a synthetic trial file; ``stale_model`` records a wrong digest of /kinetics in /model."""
    groups = build_groups(**kw)
    if stale_model and "model" in groups:
        groups["model"].attrs["inputs"] = [{"group": "kinetics", "digest": "0" * 32}]
    root = {"trial_id": path.stem.replace("_desc-slippipe_trial", ""), "subject": "syn01", "subject_mass_kg": MASS,
            "subject_height_m": 1.75,
            "source_files": [{"path": "raw/sub-syn01/x.c3d", "sha256": "ab" * 32, "bytes": 1234, "kind": "c3d"}],
            "problems": ["synthetic trial"]}
    return write_trial_file(path, groups, root_attrs=root)


# ------------------------------------------------------------------------------------------------
# page parsing helpers
# ------------------------------------------------------------------------------------------------

class _Page(HTMLParser):
    """Collect the cells with data-key, the images, links, notes and stage rows of a page."""

    def __init__(self):
        super().__init__()
        self.cells, self.images, self.links, self.notes, self.stages, self.rows = [], [], [], [], {}, []
        self.figures = {}          # key -> {"drawn": [...], "caption": str, "elements": [...]}
        self._cell = None
        self._note = None
        self._fig = None
        self._cap = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "td" and "data-key" in a:
            self._cell = {"key": a["data-key"], "value": a.get("data-value", ""), "text": ""}
        if tag == "img":
            self.images.append(a)
        if tag == "a" and "href" in a:
            self.links.append(a["href"])
        if tag in ("div", "p") and "data-note" in a:
            self._note = {"key": a["data-note"], "text": "", "panels": a.get("data-panels", "")}
        if tag == "tr" and "data-group" in a:
            self.stages[a["data-group"]] = a["data-state"]
        if tag == "tr" and "data-trial" in a:
            self.rows.append(a["data-trial"])
        if tag == "figure" and "data-drawn" in a:
            self._fig = a["data-figure"]
            self.figures[self._fig] = {"drawn": a["data-drawn"].split(), "caption": "", "elements": []}
        if tag == "figcaption" and self._fig is not None:
            self._cap = self.figures[self._fig]
        if tag == "span" and "data-element" in a and self._cap is not None:
            self._cap["elements"].append(a["data-element"])

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data
        if self._note is not None:
            self._note["text"] += data
        if self._cap is not None:
            self._cap["caption"] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self.cells.append(self._cell)
            self._cell = None
        if tag in ("div", "p") and self._note is not None:
            self.notes.append(self._note)
            self._note = None
        if tag == "figcaption":
            self._cap = None
        if tag == "figure":
            self._fig = None

    def says(self, key: str) -> str:
        """What the page says about figure ``key``: its note (also a shared one) and its caption."""
        out = [n["text"] for n in self.notes if n["key"] == key]
        out += [n["text"] for n in self.notes if key in n.get("panels", "").split()]
        if key in self.figures:
            out.append(self.figures[key]["caption"])
        return " ".join(out)


def parse(path) -> _Page:
    p = _Page()
    p.feed(Path(path).read_text(encoding="utf-8"))
    return p


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def expected_row(path) -> dict:
    """The key figures computed independently from the file with h5py."""
    with h5py.File(path, "r") as f:
        st = f["steps"]
        speed = st["speed"][()]
        ds = st["double_stance_fraction"][()]
        out = {"speed_m_s": float(np.nanmean(speed)), "double_stance_pct": 100 * float(np.nanmean(ds)),
               "slip": bool(np.any(st["slip"][()] > 0))}
        out["slip_distance_m"] = float(np.nanmax(st["slip_distance_xs"][()])) if out["slip"] else None
        out["peak_rcof"] = float(np.max(f["kinetics/steps/peak_rcof"][()])) if "kinetics" in f else None
        roll = f["kinetics/rollover"].attrs if "kinetics/rollover" in f else {}
        r = float(roll.get("radius_m", np.nan))
        out["rollover_radius_m"] = r if np.isfinite(r) and bool(roll.get("well_conditioned", False)) else None
        if "sync" in f:
            ok = bool(f["sync"].attrs["success"])
            out["sync_quality"] = float(f["sync"].attrs["quality"]) if ok else "refused"
        else:
            out["sync_quality"] = None
        if "model" in f:
            r = f["model/metrics"].attrs["q_rmse_deg"]
            r = json.loads(r) if isinstance(r, (str, bytes)) else r          # lists may be stored as JSON
            out["model_rmse_deg"] = float(np.mean(np.asarray(r, dtype=float)))
        else:
            out["model_rmse_deg"] = None
        if "hzd" in f:
            a = f["hzd"].attrs
            out["hzd_verdict"] = str(a["verdict"]) if "verdict" in a else ("stable" if bool(a["stable"]) else "unstable")
        else:
            out["hzd_verdict"] = None
    return out


@pytest.fixture(scope="module")
def full_trial(tmp_path_factory):
    d = tmp_path_factory.mktemp("full")
    return write_synthetic(d / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5")


@pytest.fixture(scope="module")
def full_report(full_trial):
    """The report of the full trial, built once for the tests of this module."""
    return build_trial_report(full_trial, full_trial.parent / "rep")


@pytest.fixture(scope="module")
def missing_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("missing")
    path = write_synthetic(d / "sub-syn02_task-walk_run-01_desc-slippipe_trial.h5",
                           forces=False, model=False, hzd=False, sync="refused")
    return build_trial_report(path, d / "rep")


# ------------------------------------------------------------------------------------------------
# pages
# ------------------------------------------------------------------------------------------------

ALL_FIGURES = {"cop_circle", "joint_angles", "grf", "rcof", "slip_distance", "stick_figures", "hzd_portrait_2d",
               "hzd_portrait_3d", "poincare", "recovery_sweep", "sync", "events"}


def test_full_trial_page_has_every_figure_and_the_files_numbers(full_trial, full_report):
    res = full_report
    out = full_trial.parent / "rep"
    assert res.status == "ok"
    assert set(res.figures) == ALL_FIGURES
    # each figure is stored once, embedded in the page: no PNG or SVG file beside it by default
    assert all(files == [] for files in res.figures.values())
    assert not (out / res.trial_id).exists()
    page = parse(res.page)
    # every embedded image is a decodable PNG of >= 3.5 x 2.5 in at the report's resolution
    assert len(page.images) == len(ALL_FIGURES)
    for img in page.images:
        assert img["src"].startswith("data:image/png;base64,")
        png = base64.b64decode(img["src"].split(",", 1)[1])
        w, h = png_size(png)
        assert w >= 3.5 * _PNG_DPI and h >= 2.5 * _PNG_DPI and len(png) > 2000
    assert Path(res.page).stat().st_size < 1.2e6                  # issue 28: at most 1.2 MB per trial
    # numbers on the page equal the file's (SI value exactly, text rounded as documented)
    exp = expected_row(full_trial)
    cells = {c["key"]: c for c in page.cells}
    assert set(cells) == {k for k, *_ in KEY_FIGURES}
    for key, value in exp.items():
        c = cells[key]
        if isinstance(value, float):
            assert float(c["value"]) == pytest.approx(value, rel=1e-12), key
        assert c["text"] == format_value(key, value), key
    # the planted values, as a person reads them
    assert cells["speed_m_s"]["text"] == "1.25 m/s"           # mean of 1.10, 1.30, 1.35 (median: 1.30)
    assert cells["double_stance_pct"]["text"] == "23.0 %"     # mean of 20 % and 26 %
    assert cells["peak_rcof"]["text"] == "0.270"
    assert cells["rollover_radius_m"]["text"] == "35.0 cm"      # the shank-frame roll-over radius, not the circle
    assert cells["model_rmse_deg"]["text"] == "4.00 deg"      # mean of 1..7 deg
    assert cells["slip"]["text"] == "yes" and cells["slip_distance_m"]["text"] == "3.6 cm"
    assert all(v == "present" for v in page.stages.values() if v != "missing")
    # provenance footer: version, input hash, stage parameters
    text = Path(res.page).read_text()
    assert "ab" * 32 in text and "Provenance" in text and "&quot;gamma&quot;: &quot;auto&quot;" in text
    # self-contained: no external resource
    assert not re.search(r'(src|href)="(https?:)?//', text)


def test_event_agreement_on_the_page(full_report):
    """Planted: kinematic left strike 10 ms after the plate's, C3D right strike 30 ms after it."""
    from slippipe.report.facts import event_agreement
    import pandas as pd

    text = Path(full_report.page).read_text()
    rows = dict(re.findall(r'<tr data-agreement="([^"]+)">.*?data-value="([^"]*)"', text, flags=re.S))
    assert float(rows["left/foot_strike/kinematic"]) == pytest.approx(10.0, abs=1e-9)
    assert float(rows["right/foot_strike/c3d"]) == pytest.approx(30.0, abs=1e-9)
    ev = pd.DataFrame({"time": [1.0, 2.0, 1.02, 2.5], "kind": ["foot_off"] * 4, "side": ["left"] * 4,
                       "source": ["shoe", "shoe", "c3d", "c3d"]})
    (r,) = event_agreement(ev)
    assert (r["reference"], r["n_matched"], r["n_unmatched"]) == ("shoe", 1, 1)     # 2.5 s is > 150 ms away
    assert r["median_ms"] == pytest.approx(20.0) and r["max_abs_ms"] == pytest.approx(20.0)


def test_failed_validate_is_flagged(tmp_path):
    path = write_synthetic(tmp_path / "sub-syn05_task-walk_run-01_desc-slippipe_trial.h5", model_failed=True)
    res = build_trial_report(path, tmp_path / "rep", figures=["slip_distance", "stick_figures"])
    page = parse(res.page)
    assert page.stages["model"] == "present, failed"
    cells = {c["key"]: c for c in page.cells}
    assert cells["model_rmse_deg"]["text"] == "3.50 deg*"            # the validator's own mean, flagged
    notes = {n["key"]: n["text"] for n in page.notes}
    assert "S2_01 at t = 0.700 s: friction cone violated" in notes["model_status"]
    assert "model poses use" not in page.says("stick_figures")         # param_ lengths were found
    assert set(res.figures) == {"slip_distance", "stick_figures"}
    assert "&quot;order&quot;: 7" in Path(res.page).read_text()     # stage_params in the provenance footer


def test_grf_model_off_scale_samples_are_marked():
    t = np.linspace(0, 1, 101)
    meas = {"plates": {"left": (t, np.column_stack([0.1 * np.sin(6 * t), np.sin(np.pi * t), 0 * t]) * 700)}}
    gm = np.column_stack([0 * t, 0.9 * np.sin(np.pi * t)]) * 700
    gm[50] = [0, 60 * 700]                                             # a failing phase's last sample
    fig = F.plot_grf(meas, body_weight_n=700.0, model={"left": (t, gm)})
    ax = fig.axes[0]
    labels = [tx.get_text() for tx in fig.legends[0].get_texts()]
    assert any(lab.startswith("model off scale") for lab in labels), labels
    assert "model_off_scale" in F.drawn_elements(fig)
    assert ax.get_ylim()[1] < 3.0                                        # the scale is the measurement's


def test_grf_legend_shows_line_styles_neutral_and_one_colour_per_foot():
    """The shared legend: 'measured' in grey (not the first foot's blue), then one entry per foot in its colour."""
    from matplotlib.colors import to_hex

    t = np.linspace(0, 1, 101)
    g = np.column_stack([0.1 * np.sin(6 * t), np.sin(np.pi * t), 0 * t]) * 700
    fig = F.plot_grf({"plates": {"left": (t, g), "right": (t, g)}, "shoe": {"left": (t, g)}}, body_weight_n=700.0)
    leg = fig.legends[0]
    colour = {tx.get_text(): to_hex(h.get_color()) for tx, h in zip(leg.get_texts(), leg.legend_handles)}
    side = {s: to_hex(c) for s, c in F.SIDE_COLOR.items() if s}
    assert colour["measured (plates)"] not in side.values() and colour["measured (shoe)"] not in side.values()
    assert colour["left foot"] == side["left"] and colour["right foot"] == side["right"]


def test_raw_only_trial_shows_plates_and_c3d_events(tmp_path):
    """No kinematics, no kinetics: the recorded plate forces and the C3D's own events are still shown."""
    groups = build_groups(forces=False, model=False, hzd=False, sync=None)
    for name in ("kinematics", "coordinates", "events", "phases", "steps", "slips"):
        groups.pop(name)
    ta = np.arange(0, DURATION, 1 / PLATE_RATE)
    fz = np.where((ta > 0.5) & (ta < 1.1), BW * np.sin(np.pi * (ta - 0.5) / 0.6), 0.0)
    groups["raw"].items["analog"] = Group({"time": Channel(ta, "s")})
    groups["raw"].items["forceplates"] = Group({"fp1": Group({"force": Channel(
        np.column_stack([0.1 * fz, fz, 0 * fz]), "N", "lab", ("x", "y", "z"))})}, {"n_plates": 1})
    groups["raw"].items["events"] = Table({"time": np.array([0.5, 1.1]), "kind": np.array(["RHS", "RTO"], dtype=object),
                                           "side": np.array(["", ""], dtype=object),
                                           "source": np.array(["c3d", "c3d"], dtype=object)}, {"time": "s"})
    path = write_trial_file(tmp_path / "sub-syn06_task-walk_run-01_desc-slippipe_trial.h5", groups,
                            root_attrs={"trial_id": "syn06", "subject_mass_kg": MASS,
                                        "problems": ["kinematics not computed: no built-in marker set fits"]})
    res = build_trial_report(path, tmp_path / "rep")
    assert set(res.figures) == {"plate_forces", "events"}
    page = parse(res.page)
    assert "no built-in marker set fits" in page.says("stick_figures")
    fig = F.plot_plate_forces(ta, {"fp1": np.column_stack([0.1 * fz, fz, 0 * fz])}, body_weight_n=BW)
    peak = max(np.nanmax(ln.get_ydata()) for ln in fig.axes[0].lines)
    assert peak == pytest.approx(1.0, abs=1e-3)                         # in body weights


def test_trial_missing_stages_says_why(missing_report):
    res = missing_report
    assert res.status == "ok"
    assert {"cop_circle", "grf", "hzd_portrait_2d", "poincare"}.isdisjoint(res.figures)
    assert {"joint_angles", "slip_distance", "stick_figures", "events", "sync"} <= set(res.figures)
    page = parse(res.page)
    assert "no force plates and no shoe force log" in page.says("cop_circle")
    assert "no force plates and no shoe force log" in page.says("grf")
    assert "validate has not been run" in page.says("joint_angles")
    assert "sync refused: correlation peak 0.31 below 0.8: ambiguous" in page.says("sync")
    # one reason, said once for every panel it applies to
    text = Path(res.page).read_text()
    assert text.count("no force plates and no shoe force log") <= 2      # the shared note and the stage table
    assert page.stages["kinetics"] == "missing" and page.stages["model"] == "missing"
    assert page.stages["sync"] == "present, not usable"
    cells = {c["key"]: c for c in page.cells}
    assert cells["peak_rcof"]["text"] == "n/a" and cells["peak_rcof"]["value"] == ""
    assert cells["sync_quality"]["text"] == "refused"
    assert cells["model_rmse_deg"]["text"] == "n/a"
    assert res.missing["model"].startswith("validate has not been run")


def test_stale_stage_is_shown_as_stale(tmp_path):
    path = write_synthetic(tmp_path / "sub-syn03_task-walk_run-01_desc-slippipe_trial.h5", stale_model=True)
    res = build_trial_report(path, tmp_path / "rep", figures=["joint_angles"])
    assert "model" in res.stale and "kinetics" in res.stale["model"]
    page = parse(res.page)
    assert page.stages["model"] == "stale"
    assert page.stages["kinetics"] == "present"
    text = Path(res.page).read_text()
    assert 'data-stale="model"' in text and "/model is stale" in text
    assert "stale: /model" in text.split('id="joint_angles"')[1]       # flagged at the figure that uses it
    idx = build_index([res], tmp_path / "rep")
    assert "stale: /model" in idx.read_text()


def test_report_job_hashes_the_inputs_once(tmp_path, monkeypatch):
    """`slippipe report`'s stale check (runner) and the page (report) share one find_stale of the file."""
    import slippipe.io.trialfile as trialfile
    from slippipe.runner import report_job

    path = write_synthetic(tmp_path / "sub-syn03_task-walk_run-01_desc-slippipe_trial.h5", stale_model=True)
    with h5py.File(path, "r") as f:
        expected = trialfile.find_stale(f)
    calls = []
    real = trialfile.find_stale
    monkeypatch.setattr(trialfile, "find_stale", lambda f: calls.append(1) or real(f))
    res = report_job((path, tmp_path / "rep", "html", True))            # --force: a stale trial is reported
    assert res.status == "ok", res.error
    assert len(calls) == 1
    assert res.payload.stale == expected and "model" in expected        # the page's stale groups, as computed
    assert parse(res.output).stages["model"] == "stale"


def test_not_stale_when_digest_matches(tmp_path):
    """Control for the stale test: the true digest of /kinetics does not mark /model stale."""
    from slippipe.io.hdf5 import group_digest

    path = write_synthetic(tmp_path / "sub-syn04_task-walk_run-01_desc-slippipe_trial.h5")
    with h5py.File(path, "r") as f:
        dig = group_digest(f["kinetics"])
    groups = build_groups()
    groups["model"].attrs["inputs"] = [{"group": "kinetics", "digest": dig}]
    write_trial_file(path, groups, root_attrs={"trial_id": "syn04"}, force=True)
    res = build_trial_report(path, tmp_path / "rep", figures=[])
    assert res.stale == {} and res.figures == {}
    assert parse(res.page).stages["model"] == "present"


def test_index_rows_links_and_dataset_figures(full_report, missing_report, tmp_path):
    out = tmp_path / "rep"
    import shutil

    results = []
    for r in (full_report, missing_report):                   # both pages in one folder
        page = Path(r.page)
        shutil.copy(page, out / page.name) if out.exists() else (out.mkdir(), shutil.copy(page, out / page.name))
        if (page.parent / r.trial_id).exists():
            shutil.copytree(page.parent / r.trial_id, out / r.trial_id)
        results.append(dataclasses.replace(r, page=str(out / page.name)))
    failed = {"source": "bad.h5", "trial_id": "bad", "status": "failed", "error": "bad.h5: file: is not HDF5"}
    idx = build_index([r.to_dict() for r in results] + [failed], out, svg=True)
    assert idx == out / "index.html"
    page = parse(idx)
    # grouped by participant (both synthetic trials are syn01's), the trial with no participant last
    assert page.rows == sorted(r.trial_id for r in results) + ["bad"]
    text = idx.read_text()
    assert '<tbody data-participant="syn01"><tr class="group">' in text and "participant syn01: 2 walk(s)" in text
    for link in page.links:
        if link.startswith(("data:", "#")):
            continue
        assert (out / link).exists(), link
    assert {Path(r.page).name for r in results} <= set(page.links)
    # the index row values are the trial's
    by_trial = {}
    text = idx.read_text()
    for m in re.finditer(r'<tr data-trial="([^"]+)"[^>]*>(.*?)</tr>', text, flags=re.S):
        by_trial[m.group(1)] = dict(re.findall(r'data-key="([^"]+)" data-value="([^"]*)"', m.group(2)))
    exp = expected_row(Path(results[0].source))
    assert float(by_trial[results[0].trial_id]["peak_rcof"]) == pytest.approx(exp["peak_rcof"], rel=1e-12)
    assert float(by_trial[results[0].trial_id]["speed_m_s"]) == pytest.approx(exp["speed_m_s"], rel=1e-12)
    assert by_trial[results[1].trial_id]["peak_rcof"] == ""
    assert "failed: bad.h5: file: is not HDF5" in text
    assert len(page.images) == 2 and all(i["src"].startswith("data:image/png;base64,") for i in page.images)
    assert (out / "index_files" / "dataset_rcof.svg").exists()
    assert "addEventListener('click'" in text                 # sortable without any library


def test_pdf_format(full_trial, tmp_path):
    res = build_trial_report(full_trial, tmp_path / "rep", fmt="pdf", figures=["rcof", "poincare", "events"])
    data = Path(res.page).read_bytes()
    assert Path(res.page).suffix == ".pdf" and data[:5] == b"%PDF-"
    n_pages = len(re.findall(rb"/Type\s*/Page[^s]", data))
    assert n_pages == 1 + 3                                    # summary page + one per figure
    assert set(res.figures) == {"rcof", "poincare", "events"}


def test_unknown_format_or_figure_is_refused(full_trial, tmp_path):
    with pytest.raises(ParameterError, match=r"--format: 'pfd' is not one of html, pdf. Did you mean 'pdf'"):
        build_trial_report(full_trial, tmp_path / "rep", fmt="pfd")
    with pytest.raises(ParameterError, match=r"--figures: 'rcfo'.*Did you mean 'rcof'"):
        build_trial_report(full_trial, tmp_path / "rep", figures=["rcfo"])


def test_not_a_trial_file(tmp_path):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(InputFileError, match="x.h5"):
        build_trial_report(bad, tmp_path / "rep")


# ------------------------------------------------------------------------------------------------
# figure geometry
# ------------------------------------------------------------------------------------------------

def test_model_pose_matches_the_model_forward_kinematics():
    """The stick figure's pose equals slippipe.model.forward_kinematics (independent code) for random q."""
    from slippipe.model import forward_kinematics, from_height_mass

    p = from_height_mass(1.75, 70.0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-0.6, 0.6, 7)
        fk = forward_kinematics(np.r_[q, 0.0, 0.0], p)
        pose = F.model_pose(q, ankle_st=fk["ankle_st"], shank_length_m=p.shank_length,
                            thigh_length_m=p.thigh_length, hat_length_m=p.hat_length)
        for name in ("knee_st", "hip", "shoulder", "knee_sw", "ankle_sw"):
            np.testing.assert_allclose(pose[name], fk[name], atol=1e-12, err_msg=name)


def test_model_pose_upright_and_pure_rotation():
    a = np.array([0.3, 0.1])
    up = F.model_pose(np.zeros(7), ankle_st=a, shank_length_m=0.4, thigh_length_m=0.45, hat_length_m=0.6)
    np.testing.assert_allclose(up["hip"], a + [0, 0.85], atol=1e-15)
    np.testing.assert_allclose(up["ankle_sw"], a, atol=1e-15)          # straight legs coincide
    th = 0.2                                                            # q1 only: the body rotates about the ankle
    r = F.model_pose(np.r_[th, np.zeros(6)], ankle_st=a, shank_length_m=0.4, thigh_length_m=0.45, hat_length_m=0.6)
    np.testing.assert_allclose(r["shoulder"], a + 1.45 * np.array([-np.sin(th), np.cos(th)]), atol=1e-14)


def test_poincare_cobweb_converges_to_the_fixed_point():
    fig = F.plot_poincare_map(fixed_point_xi2=-10.0, multiplier=0.5, zeta_min=20.0, xi2_start=-14.0, n_iter=8)
    ax = fig.axes[0]
    line = next(ln for ln in ax.lines if ln.get_label() == "iterates")
    zs, z0 = 50.0, 98.0
    assert line.get_ydata()[-1] == pytest.approx(zs + 0.5 ** 8 * (z0 - zs), rel=1e-12)
    rho = next(ln for ln in ax.lines if ln.get_label().startswith("rho"))
    x, y = rho.get_xdata(), rho.get_ydata()
    assert np.allclose(y, zs + 0.5 * (x - zs))                          # affine, slope = multiplier


def test_poincare_map_from_its_terms_checks_the_stored_fixed_point():
    kw = dict(fixed_point_xi2=-12.0, zeta_min=20.0, xi2_start=-15.0, delta=np.sqrt(0.6), F_minus=1.0,
              V_minus=72.0 * (0.6 - 1.0))
    ok = F.plot_poincare_map(multiplier=0.6, **kw)
    rho = next(ln for ln in ok.axes[0].lines if ln.get_label().startswith("rho"))
    x, y = rho.get_xdata(), rho.get_ydata()
    assert np.allclose(y, 72.0 + 0.6 * (x - 72.0))                    # same line as the affine form
    assert not any("inconsistent" in t.get_text() for t in ok.axes[0].texts)
    bad = F.plot_poincare_map(multiplier=0.5, **kw)                     # stored multiplier disagrees
    assert any("inconsistent" in t.get_text() for t in bad.axes[0].texts)


def _fits(*rows):
    return [dict(side=s, radius_m=r, well_conditioned=w, conditioning=c, reason=why) for s, r, w, c, why in rows]


def test_dataset_rollover_shows_only_well_conditioned_fits_and_says_what_was_left_out():
    from slippipe.report.build import ReportResult
    from slippipe.report.index import _rollover_caption, dataset_rollover

    poor = "poorly conditioned (arc span below 30 deg); radius flagged as unreliable"
    flat = "flat (arc span below 5 deg); radius and centre undetermined, stored as NaN"
    rs = [ReportResult("a", "t1", status="ok", participant="p1",
                       rollover_fits=_fits(("left", 0.30, True, "well_conditioned", ""),
                                           ("right", 640.0, False, "poorly_conditioned", poor))),
          ReportResult("b", "t2", status="ok", participant="p2",
                       rollover_fits=_fits(("left", float("nan"), False, "flat", flat),
                                           ("right", 0.35, True, "well_conditioned", ""))),
          ReportResult("c", "cal", status="ok", participant="p1", calibration_role="hip range of motion",
                       rollover_fits=_fits(("left", 0.5, True, "well_conditioned", "")))]
    groups, radii, sides, left = dataset_rollover(rs)
    assert (groups, radii, sides) == (["p1", "p2"], [0.30, 0.35], ["left", "right"])   # no calibration trial
    assert left == {"poorly_conditioned": (1, "poorly conditioned (arc span below 30 deg)"),
                    "flat": (1, "flat (arc span below 5 deg)")}
    cap = _rollover_caption(len(radii), left)
    assert "2 fit(s);" in cap and "Left out: 2 fit(s)" in cap and "1 poorly conditioned (" in cap and "1 flat (" in cap
    fig = F.plot_dataset_rollover(groups, radii, sides)
    pts = [ln for ln in fig.axes[0].lines if ln.get_marker() == "o" and len(ln.get_xdata())]
    assert sorted(float(p.get_ydata()[0]) for p in pts) == [30.0, 35.0]               # cm; no 640 m fit
    assert all(ln.get_markerfacecolor() != "none" for ln in pts)                      # no hollow dots


def test_broken_lines_at_relabelling():
    t = np.arange(10.0)
    from slippipe.report.figures._base import _broken

    tt, yy = _broken(t, t ** 2, [3.5, 7.0])
    assert np.isnan(yy).sum() == 2 and np.isnan(tt[4]) and np.isnan(tt[8])
    np.testing.assert_array_equal(yy[np.isfinite(yy)], t ** 2)


def test_cop_figure_draws_the_fitted_circle():
    ang = np.linspace(-2.0, -1.2, 50)
    cop = np.column_stack([0.05 + 0.3 * np.cos(ang), 0.25 + 0.3 * np.sin(ang)])
    fig = F.plot_cop_circle({"left": cop}, {"left": {"radius_m": 0.3, "center_m": [0.05, 0.25]}})
    fit = next(ln for ln in fig.axes[0].lines if ln.get_label().startswith("fit left"))
    r = np.hypot(fit.get_xdata() - 5.0, fit.get_ydata() - 25.0)       # cm
    np.testing.assert_allclose(r, 30.0, rtol=1e-12)
    assert fig.axes[0].get_xlabel() == "x, ankle frame (cm)"


# ------------------------------------------------------------------------------------------------
# a real trial
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_report_of_an_ingested_public_trial(tmp_path):
    c3d = SHARED / "btkdata" / "PiG_Motion-FlatFoot-Full.c3d"
    if not c3d.exists():
        pytest.skip("shared public data not present")
    from slippipe.runner import IngestOptions, ingest_batch

    res = ingest_batch([c3d], tmp_path / "processed", options=IngestOptions(force=True))
    assert res[0].status == "ok", res[0].error
    rep = build_trial_report(res[0].output, tmp_path / "rep")
    assert {"joint_angles", "events", "stick_figures"} <= set(rep.figures)
    with h5py.File(res[0].output, "r") as f:
        speed = float(np.nanmean(f["steps/speed"][()])) if "steps" in f else None
    cells = {c["key"]: c for c in parse(rep.page).cells}
    if speed is not None:
        assert float(cells["speed_m_s"]["value"]) == pytest.approx(speed, rel=1e-12)
    build_index([rep], tmp_path / "rep")


# ------------------------------------------------------------------------------------------------
# issue 22: captions against what is drawn, labels, cited docs, mass, HZD verdict, slip, roll-over
# ------------------------------------------------------------------------------------------------

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    h = heading.strip().lower()
    h = re.sub(r"[^\w\- ]", "", h)
    return h.replace(" ", "-")


def assert_captions_match_drawn(page: _Page) -> None:
    """Every element a caption names is among the figure's drawn artists; every cited doc exists."""
    assert page.figures, "no <figure> with data-drawn on the page"
    for key, f in page.figures.items():
        named = set(f["elements"])
        assert named <= set(f["drawn"]), (key, named - set(f["drawn"]))
        for ref in re.findall(r"docs/[\w.\-]+\.md(?:#[\w\-]+)?", f["caption"]):
            assert_doc_ref(ref)
        assert not re.search(r"(?<![\w/-])model\.md", f["caption"].replace("docs/", "")), (key, f["caption"])


def assert_doc_ref(ref: str) -> None:
    path, _, anchor = ref.partition("#")
    doc = DOCS.parent / path
    assert doc.is_file(), f"caption cites {ref}: no such file in the project"
    if anchor:
        slugs = {_slug(m) for m in re.findall(r"^#+\s+(.*)$", doc.read_text(encoding="utf-8"), flags=re.M)}
        assert anchor in slugs, f"caption cites {ref}: no such heading"


def _no_marker_trial(tmp_path):
    """No marker set recognised: raw plates (with the Vicon-origin problem) but no kinematics, no kinetics."""
    groups = build_groups(forces=False, model=False, hzd=False, sync=None)
    for name in ("kinematics", "coordinates", "phases", "steps", "slips"):
        groups.pop(name)
    ta = np.arange(0, DURATION, 1 / PLATE_RATE)
    fz = np.where((ta > 0.5) & (ta < 1.1), BW * np.sin(np.pi * (ta - 0.5) / 0.6), 0.0)
    groups["raw"].items["analog"] = Group({"time": Channel(ta, "s")})
    groups["raw"].items["forceplates"] = Group({"fp1": Group({"force": Channel(
        np.column_stack([0.1 * fz, fz, 0 * fz]), "N", "lab", ("x", "y", "z"))})}, {"n_plates": 1})
    return write_trial_file(tmp_path / "sub-syn07_task-walk_run-01_desc-slippipe_trial.h5", groups,
                            root_attrs={"trial_id": "syn07", "subject_mass_kg": MASS,
                                        "problems": ["FORCE_PLATFORM:ORIGIN of plate 1 has z > 0 (Vicon convention); "
                                                     "negated as Visual3D does"]})


def test_captions_name_only_what_is_drawn(full_report, missing_report, tmp_path):
    for res in (full_report, missing_report):
        assert_captions_match_drawn(parse(res.page))
    # the full trial: the 2-D portrait draws (and its caption names) the predicted line, fixed point, boundary
    f = parse(full_report.page).figures["hzd_portrait_2d"]
    assert {"measured_portrait", "predicted_portrait", "fixed_point", "recovery_boundary"} <= set(f["elements"])
    # a trial with no marker set: the reason is the marker set, said once, not the plate-origin problem
    res = build_trial_report(_no_marker_trial(tmp_path), tmp_path / "rep")
    page = parse(res.page)
    assert_captions_match_drawn(page)
    text = Path(res.page).read_text()
    shared = [n for n in page.notes if "cop_circle" in n["panels"].split()]
    assert len(shared) == 1 and {"grf", "rcof"} <= set(shared[0]["panels"].split()), page.notes
    assert "no marker set recognised" in shared[0]["text"]
    assert "FORCE_PLATFORM" not in " ".join(n["text"] for n in page.notes)
    assert text.count("so no joint centres, model coordinates or per-foot forces") <= 4   # note + stage table rows


def test_caption_check_catches_an_element_not_drawn(full_report):
    """The check itself: a caption that names an element the figure did not draw fails it."""
    page = parse(full_report.page)
    page.figures["hzd_portrait_2d"]["drawn"].remove("fixed_point")
    with pytest.raises(AssertionError):
        assert_captions_match_drawn(page)


def test_drawn_elements_come_from_the_artists():
    fig = F.plot_phase_portrait_2d({"measured": {"theta": np.linspace(0, 1, 5), "xi2": -np.ones(5)},
                                    "predicted": {"theta": np.zeros(0), "xi2": np.zeros(0)}})
    assert F.drawn_elements(fig) == ["measured_portrait"]              # an empty line is not drawn
    fig = F.plot_phase_portrait_2d({}, fixed_point_xi2=-3.0, zeta_min=2.0)
    assert F.drawn_elements(fig) == ["fixed_point", "recovery_boundary"]


def test_cited_docs_resolve():
    """Every docs/... reference a caption can use names an existing file and heading of this project."""
    from slippipe.report import sections as S

    refs = [v for k, v in vars(S).items() if k.startswith("DOC_")]
    assert refs
    for ref in refs:
        assert_doc_ref(ref)
    with pytest.raises(AssertionError):
        assert_doc_ref("docs/model.md#12")


def _boxes(fig, texts):
    fig.draw_without_rendering()
    r = fig._get_renderer()
    return [t.get_window_extent(r) for t in texts]


def test_place_labels_leaves_no_overlap():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4, 3))
    ax = fig.subplots()
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    texts = [ax.text(0.5 + 0.01 * k, 0.3, f"right off {k}\nt = 0.{k}0 s", ha="center", va="bottom", fontsize=8)
             for k in range(6)]
    before = _boxes(fig, texts)
    assert any(a.overlaps(b) for i, a in enumerate(before) for b in before[i + 1:])   # they did collide
    F.place_labels(ax, texts)
    after = _boxes(fig, texts)
    for i, a in enumerate(after):
        for b in after[i + 1:]:
            assert not a.overlaps(b), (a, b)
    assert after[0].y0 == pytest.approx(before[0].y0)                   # the first keeps its place


def test_stick_figure_labels_apart_trunk_inside_model_foot_on_floor(tmp_path):
    from slippipe.model import BipedParams, forward_kinematics, from_height_mass

    p = from_height_mass(1.75, 70.0)
    q = np.array([0.2, 0.1, 0.05, 0.3, -0.4, 0.1, -0.1])
    m = {k: np.asarray(v, float) for k, v in forward_kinematics(np.r_[q, 0.0, 0.0], p).items()}
    snaps = []
    for k, lab in enumerate(("left strike", "right off", "right strike", "left off")):
        meas = {"left_ankle": np.array([0.02 * k, 0.08]), "left_knee": np.array([0.02 * k, 0.5]),
                "left_hip": np.array([0.02 * k, 0.9]), "trunk_top": np.array([0.02 * k, 1.5])}
        snaps.append({"time": 0.1 * k, "label": lab, "measured": meas, "stance": "left", "model": m})
    fig = F.plot_stick_figures(snaps)
    assert [a.get_title(loc="left")[:3] for a in fig.axes] == ["(a)", "(b)"]
    for ax in fig.axes:
        labels = [t for t in ax.texts if t.get_text().isdigit()]
        boxes = _boxes(fig, labels)
        assert len(boxes) == 4
        assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
        axbox = ax.get_window_extent()
        assert all(b.y1 <= axbox.y1 + 0.5 for b in boxes)                # labels inside the axes
    assert fig.axes[0].get_ylim()[1] > 1.5                               # the trunk is not clipped
    # the model's rolling circle touches the floor: its lowest point is at y = 0
    assert m["contact_st"][1] == pytest.approx(0.0, abs=1e-12)
    assert fig._slippipe_instants[1] == (2, "right off", 0.1)
    _ = BipedParams


def _with_attrs(path, group, attrs, *, delete=()):
    with h5py.File(path, "r+") as f:
        g = f.require_group(group)
        for k, v in attrs.items():
            g.attrs[k] = v
        for k in delete:
            if k in g.attrs:
                del g.attrs[k]
    return path


def test_subject_mass_and_body_weight(tmp_path):
    from slippipe.report._access import open_view

    path = write_synthetic(tmp_path / "sub-syn08_task-walk_run-01_desc-slippipe_trial.h5")
    with open_view(path) as v:                                         # older file: the fallback, said so
        sj = v.subject()
    assert sj["body_weight_n"] == pytest.approx(BW) and "kinetics" in sj["fallback"]
    res = build_trial_report(path, tmp_path / "rep", figures=["grf"])
    text = Path(res.page).read_text()
    assert 'data-fallback="1"' in text and "no /subject group" in text
    assert f"1 BW = {BW:.0f} N" in parse(res.page).says("grf")
    # with /subject: its mass, its source, and every BW unit from it
    write_trial_file(path, {"subject": Group({}, {"participant_id": "syn08", "mass_kg": 58.8,
                                                  "mass_source": "lab sheet", "mass_is_estimate": False,
                                                  "mass_uncertainty_kg": 0.5, "height_m": 1.70,
                                                  "height_source": "lab sheet", "leg_length_m": 0.9})},
                     mode="update") if False else None
    with h5py.File(path, "r+") as f:
        g = f.create_group("subject")
        for k, v in {"participant_id": "syn08", "mass_kg": 58.8, "mass_source": "lab sheet",
                     "mass_is_estimate": False, "mass_uncertainty_kg": 0.5, "height_m": 1.70,
                     "height_source": "lab sheet", "leg_length_m": 0.9}.items():
            g.attrs[k] = v
    res = build_trial_report(path, tmp_path / "rep2", figures=["grf"])
    page = parse(res.page)
    text = Path(res.page).read_text()
    assert "58.8 kg" in text and "lab sheet" in text and 'data-fallback="1"' not in text
    assert f"1 BW = {58.8 * 9.81:.0f} N" in page.says("grf")
    # the unknown mass of /subject (NaN): forces in N, the header says unknown
    with h5py.File(path, "r+") as f:
        f["subject"].attrs["mass_kg"] = float("nan")
    res = build_trial_report(path, tmp_path / "rep3", figures=["grf"])
    assert "body weight is unknown" in parse(res.page).says("grf")


@pytest.mark.parametrize("verdict", ["stable", "unstable", "no fixed point", "inadmissible", "not analysable"])
def test_hzd_figures_follow_the_verdict(tmp_path, verdict):
    path = write_synthetic(tmp_path / "sub-syn09_task-walk_run-01_desc-slippipe_trial.h5")
    attrs = {"verdict": verdict, "verdict_reason": f"planted reason for {verdict}"}
    if verdict in ("no fixed point", "inadmissible", "not analysable"):
        attrs.update({"stable": False})
    _with_attrs(path, "hzd", attrs)
    res = build_trial_report(path, tmp_path / "rep", figures=["hzd_portrait_2d", "poincare"])
    page = parse(res.page)
    assert_captions_match_drawn(page)
    orbit = verdict in ("stable", "unstable")
    assert ("poincare" in res.figures) == orbit
    if orbit:
        from PIL import Image  # noqa: F401  (the title is checked on the figure, below)
    drawn = set(page.figures["hzd_portrait_2d"]["drawn"])
    assert ("fixed_point" in drawn) == orbit
    assert f"planted reason for {verdict}" in page.says("hzd_portrait_2d")
    assert f"planted reason for {verdict}" in page.says("poincare")
    fig = F.plot_poincare_map(fixed_point_xi2=-12.0, multiplier=0.6, verdict="unstable")
    assert "(unstable" in fig.axes[0].get_title(loc="left")
    assert "(stable" in F.plot_poincare_map(fixed_point_xi2=-12.0, multiplier=0.6).axes[0].get_title(loc="left")


def test_slip_panel_plots_the_model_slip_distance_not_x_s(tmp_path, full_trial):
    res = build_trial_report(full_trial, tmp_path / "rep0", figures=["slip_distance"])
    f = parse(res.page).figures["slip_distance"]
    assert "model_slip_distance" not in f["drawn"]                      # x_s is not drawn as a slip
    assert "contact coordinate of the rolling foot, not a slip" in f["caption"]
    path = write_synthetic(tmp_path / "sub-syn10_task-walk_run-01_desc-slippipe_trial.h5")
    with h5py.File(path, "r+") as h:
        n = len(h["model/predicted/time"])
        h["model/predicted"].create_dataset("slip_distance", data=np.linspace(0, 0.02, n))
    res = build_trial_report(path, tmp_path / "rep", figures=["slip_distance"])
    f = parse(res.page).figures["slip_distance"]
    assert "model_slip_distance" in f["drawn"] and "model_slip_distance" in f["elements"]
    fig = F.plot_slip_distance([{"side": "left", "time": np.arange(3.0), "distance": np.zeros(3)}],
                               events_detected=False)
    assert "no slip detected by the events stage" in fig.axes[0].get_title(loc="left")


def test_rollover_headline_only_when_well_conditioned(tmp_path):
    path = write_synthetic(tmp_path / "sub-syn11_task-walk_run-01_desc-slippipe_trial.h5")
    res = build_trial_report(path, tmp_path / "rep", figures=[])
    assert {c["key"]: c for c in parse(res.page).cells}["rollover_radius_m"]["text"] == "35.0 cm"
    _with_attrs(path, "kinetics/rollover", {"well_conditioned": False, "arc_span_rad": 0.2,
                                            "reason": "arc span 11.5 deg < 30 deg"})
    res = build_trial_report(path, tmp_path / "rep2", figures=[])
    text = Path(res.page).read_text()
    cell = {c["key"]: c for c in parse(res.page).cells}["rollover_radius_m"]
    assert cell["value"] == "" and "35.0" not in cell["text"]
    assert 'title="not shown: plates: arc span 11.5 deg &lt; 30 deg"' in text
    _with_attrs(path, "kinetics/rollover", {"radius_m": float("nan"), "reason": "flat COP path"})
    res2 = build_trial_report(path, tmp_path / "rep3", figures=[])
    assert "flat COP path" in Path(res2.page).read_text()
    idx = build_index([res, res2], tmp_path / "rep3")
    assert "circle radius" not in idx.read_text() and "roll-over radius" in idx.read_text()


# ------------------------------------------------------------------------------------------------
# issues 23, 24, 28: model series as stored, PDF captions, SVG on request, calibration, participants
# ------------------------------------------------------------------------------------------------

def _section(path, key):
    from slippipe.report._access import open_view
    from slippipe.report.facts import missing_reasons
    from slippipe.report.sections import trial_sections

    with open_view(path) as v:
        (s,) = trial_sections(v, missing_reasons(v), only={key})
        return s, (s.draw() if s.draw is not None else None)


def test_model_rcof_is_the_stored_one_signed_by_the_model_force(tmp_path):
    path = write_synthetic(tmp_path / "sub-syn14_task-walk_run-01_desc-slippipe_trial.h5")
    with h5py.File(path, "r+") as f:                 # a stored RCOF that F_x / F_n of the GRF would not give
        rc = f["model/predicted/rcof"]
        rc[:, 0] = 0.21
        fx = f["model/predicted/grf"][()][:, 0]
    s, fig = _section(path, "rcof")
    assert "model_rcof" in F.drawn_elements(fig)
    y = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in fig.axes[0].lines
                        if ln.get_gid() == "el:model_rcof"])
    assert np.nanmax(np.abs(y)) == pytest.approx(0.21, rel=1e-12)               # the stance column, as stored
    assert np.all(np.sign(y[np.abs(y) > 0.1]) == np.sign(fx[0]))                  # signed by the model's F_x
    assert "0.05 BW" in "".join(x for _, x in s.caption_parts(fig))


def test_model_slip_distance_columns_are_left_and_right(tmp_path):
    path = write_synthetic(tmp_path / "sub-syn12_task-walk_run-01_desc-slippipe_trial.h5")
    with h5py.File(path, "r+") as h:
        n = len(h["model/predicted/time"])
        left, right = np.linspace(0, 0.03, n), np.where(np.arange(n) < n // 2, 0.0, np.nan)
        h["model/predicted"].create_dataset("slip_distance", data=np.column_stack([left, right]))
    _, fig = _section(path, "slip_distance")
    lines = {ln.get_label(): ln for ln in fig.axes[0].lines if ln.get_gid() == "el:model_slip_distance"}
    np.testing.assert_allclose(lines["left model slip distance"].get_ydata(), left * 100, rtol=1e-12)
    np.testing.assert_array_equal(lines["right model slip distance"].get_ydata(), right * 100)   # 0 sticking, NaN air


def test_pdf_says_missing_parts_in_the_captions_not_on_the_figures(tmp_path, monkeypatch):
    from matplotlib.backends.backend_pdf import PdfPages

    pages = []
    real = PdfPages.savefig
    monkeypatch.setattr(PdfPages, "savefig", lambda self, fig=None, **kw: (pages.append(fig), real(self, fig, **kw))[1])
    path = write_synthetic(tmp_path / "sub-syn13_task-walk_run-01_desc-slippipe_trial.h5",
                           forces=False, model=False, hzd=False, sync="refused")
    build_trial_report(path, tmp_path / "rep", fmt="pdf")
    text_pages = [p for p in pages if not p.axes]
    figure_pages = [p for p in pages if p.axes]
    assert text_pages and figure_pages
    said = " ".join(t.get_text() for p in text_pages for t in p.texts)
    assert "not drawn:" in said and "validate has not been run" in said
    for p in figure_pages:                               # nothing written on a figure but its title
        extra = [t.get_text() for t in p.texts if t is not getattr(p, "_suptitle", None)]
        assert not extra, extra


def test_svg_only_on_request(full_trial, tmp_path):
    res = build_trial_report(full_trial, tmp_path / "rep", figures=["rcof", "events"], svg=True)
    for key in ("rcof", "events"):
        (svg,) = res.figures[key]
        assert Path(svg) == tmp_path / "rep" / res.trial_id / f"{key}.svg"
        assert "<svg" in Path(svg).read_text()[:2000]
    text = Path(res.page).read_text()
    assert f'href="{res.trial_id}/rcof.svg"' in text and ".png\"" not in text


def _calibration_pair(tmp_path):
    walk = write_synthetic(tmp_path / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5")
    cal = write_synthetic(tmp_path / "sub-syn01_task-hiprom_run-01_desc-slippipe_trial.h5")
    with h5py.File(cal, "r+") as f:
        f.attrs["calibration_role"] = "hip range of motion (BIDS task 'hiprom')"
        f.attrs["calibration_used_by"] = json.dumps([{"trial_id": "sub-syn01_task-walk_run-01",
                                                      "file": walk.name, "source": "raw/x.c3d"}])
    return walk, cal


def test_calibration_trial_has_no_gait_figures_and_names_its_walks(tmp_path):
    walk, cal = _calibration_pair(tmp_path)
    res = build_trial_report(cal, tmp_path / "rep")
    assert res.figures == {} and res.calibration_used_by == ["sub-syn01_task-walk_run-01"]
    text = Path(res.page).read_text()
    assert "Calibration trial: hip range of motion" in text
    assert 'data-used-by="sub-syn01_task-walk_run-01"' in text and "Used by 1 walk(s)" in text
    assert "<figure" not in text and 'data-key="speed_m_s"' not in text
    idx = build_index([res, build_trial_report(walk, tmp_path / "rep", figures=[])], tmp_path / "rep")
    row = re.search(r'<tr data-trial="sub-syn01_task-hiprom_run-01"[^>]*data-kind="calibration">(.*?)</tr>',
                    idx.read_text(), flags=re.S)
    assert row and "used by sub-syn01_task-walk_run-01" in row.group(1)
    assert all(v == "" for v in re.findall(r'data-value="([^"]*)"', row.group(1))[1:])   # no key figures
    assert "1 walk(s), 1 calibration trial(s)" in idx.read_text()


def test_index_groups_the_trials_of_a_participant(tmp_path):
    rows = []
    for k, pid in enumerate(("p02", "p01", "p02")):
        path = write_synthetic(tmp_path / f"sub-syn2{k}_task-walk_run-01_desc-slippipe_trial.h5")
        with h5py.File(path, "r+") as f:
            f.create_group("subject").attrs["participant_id"] = pid
        rows.append(build_trial_report(path, tmp_path / "rep", figures=[]))
    assert [r.participant for r in rows] == ["p02", "p01", "p02"]
    text = build_index([r.to_dict() for r in rows], tmp_path / "rep").read_text()
    bodies = re.findall(r'<tbody data-participant="([^"]+)">(.*?)</tbody>', text, flags=re.S)
    assert [b for b, _ in bodies] == ["p01", "p02"]
    assert re.findall(r'data-trial="([^"]+)"', bodies[1][1]) == ["sub-syn20_task-walk_run-01",
                                                                  "sub-syn22_task-walk_run-01"]
    assert "participant p02: 2 walk(s)" in text


def test_one_trial_rerun_keeps_the_other_rows(tmp_path):
    """`slippipe report one.h5 -o reports/ --force` updates that trial's page and row, keeps the others."""
    from click.testing import CliRunner

    from slippipe.cli import cli

    a = write_synthetic(tmp_path / "in" / "sub-syn30_task-walk_run-01_desc-slippipe_trial.h5", model=False, hzd=False)
    b = write_synthetic(tmp_path / "in" / "sub-syn31_task-walk_run-01_desc-slippipe_trial.h5", model=False, hzd=False)
    out = tmp_path / "reports"
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "in"), "-o", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    with h5py.File(a, "r+") as f:
        f.attrs["trial_id"] = "sub-syn30_task-walk_run-01"
        f["steps/speed"][...] = 2.0
    r = CliRunner().invoke(cli, ["report", str(a), "-o", str(out), "--force", "--no-progress"])
    assert r.exit_code == 0, r.output
    text = (out / "index.html").read_text()
    assert re.findall(r'<tr data-trial="([^"]+)"', text) == ["sub-syn30_task-walk_run-01", "sub-syn31_task-walk_run-01"]
    speed = re.search(r'data-trial="sub-syn30_task-walk_run-01".*?data-key="speed_m_s" data-value="([^"]*)"', text,
                      flags=re.S).group(1)
    assert float(speed) == pytest.approx(2.0)
    _ = b


def test_hzd_titles_follow_the_verdict():
    th = {"measured": {"theta": np.linspace(0, 1, 5), "xi2": -np.ones(5)}}
    for verdict in ("stable", "unstable", "no fixed point", "inadmissible", "not analysable"):
        assert F.plot_phase_portrait_2d(th, verdict=verdict).axes[0].get_title(loc="left").endswith(f": {verdict}")
        assert F.plot_phase_portrait_3d(th, verdict=verdict).axes[0].get_title(loc="left").endswith(f": {verdict}")
    # a multiplier below 1 with an 'unstable' verdict (another map disagreeing): the title says the verdict
    assert "(unstable" in F.plot_poincare_map(fixed_point_xi2=-12.0, multiplier=0.6,
                                              verdict="unstable").axes[0].get_title(loc="left")


def test_index_links_the_study_summary_when_there_is_one(tmp_path):
    from slippipe.report.index import build_index

    reports = tmp_path / "reports"
    index = build_index([], reports)
    assert "summary.html" not in index.read_text()
    (tmp_path / "summary").mkdir()
    (tmp_path / "summary" / "summary.html").write_text("<html></html>")
    index = build_index([], reports)
    assert 'href="../summary/summary.html"' in index.read_text()
