"""Freshly simulated trials (subjects and friction other than the committed ones): the outcome and the truth's collapse."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import load_tool

ROOT = Path(__file__).resolve().parents[1]

#: (scenario, seed, subject, mu, height m, mass kg): draws of the battery's set A that the simulator accepts
#: (tools/slip_battery.py), with seeds of their own (the seed sets the noise and the clock, not the gait)
TRIALS = [("slip-fall", 4102, "tso01", 0.038, 1.95, 95.9), ("slip-recovery", 4101, "tso02", 0.047, 1.93, 73.1),
          ("walk", 4103, "tso03", None, 1.79, 109.3)]


def _battery():
    return load_tool("slip_battery")


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The trials simulated and ingested in a tmp dir: [(truth dict, trial h5 path)]."""
    from click.testing import CliRunner

    from slippipe.cli import cli

    work = tmp_path_factory.mktemp("fresh")
    for sc, seed, subj, mu, h, m in TRIALS:
        args = ["simulate", sc, "-o", str(work / "raw"), "--seed", str(seed), "--subject", subj,
                "--height", str(h), "--mass", str(m)] + ([] if mu is None else ["--mu", str(mu)])
        res = CliRunner().invoke(cli, args)
        assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli, ["ingest", str(work / "raw"), "-o", str(work / "p"), "--no-progress"])
    assert res.exit_code == 0, res.output
    out = []
    for t in sorted((work / "raw").rglob("*_truth.json")):
        stem = t.name.replace("_truth.json", "")
        out.append((json.loads(t.read_text()), next((work / "p").rglob(f"{stem}_desc-slippipe_trial.h5"))))
    return out


@pytest.mark.slow
def test_fresh_slip_fall_is_a_fall_from_its_harness_and_no_walk_or_recovery_is(fresh):
    bat = _battery()
    rows = [bat.score_outcome(h5, truth) for truth, h5 in fresh]
    assert sorted(r["scenario"] for r in rows) == ["slip-fall", "slip-recovery", "walk"]
    for r in rows:
        if r["scenario"] == "slip-fall":
            assert r["outcome"] == "fall" and r["outcome_source"] == "harness", r
            # the channel is the rope's tension plus offset and noise: its held peak is the truth's within 2 %
            assert r["harness_peak_bw"] == pytest.approx(r["truth_harness_peak_bw"], rel=0.02), r
        else:
            assert r["outcome"] != "fall", r
            assert r["harness_peak_bw"] < 0.05, r      # a slack rope: offset and 1 N noise only
        assert r["ok"], r


@pytest.mark.slow
def test_fresh_slip_fall_truth_collapse_slides_are_flagged_and_physical(fresh):
    truth = next(t for t, _ in fresh if t["scenario"] == "slip-fall")
    t_fail, t_taut = truth["failure"]["time_s"], truth["harness"]["taut_time_s"]
    collapse = [s for s in truth["slips"] if s["after_fall"] or s["through_fall"]]
    assert collapse, "the collapse's feet slide"
    for s in truth["slips"]:
        assert s["after_fall"] == (s["onset_s"] > t_fail) and s["after_catch"] == (s["onset_s"] >= t_taut), s
        assert s["through_fall"] == (s["onset_s"] <= t_fail < s["end_s"]), s
        assert s["end_kind"] != "fall" and s["end_kind"] != "harness_catch", "the feet do not know of either"
        # a body's feet: under 10 m/s (the slip coordinate jumped by the foot radius times the rolling
        # reference's reset at a flicker's landing: 47-53 m/s in the truth of 2026-12-25)
        assert abs(s["peak_velocity_m_s"]) < 10.0, s
        if s["through_fall"]:
            assert abs(s["distance_at_fall_m"]) <= abs(s["peak_distance_m"]) + 1e-6, s
    assert any(s["contact_flickers"] > 0 for s in collapse), "the collapse's contacts flicker; the slides go on"
    assert all(s["contact_flickers"] == 0 for s in truth["slips"] if not (s["after_fall"] or s["through_fall"]))
    # a slide through flickers is one slide: no slide of a foot starts within a sample of its previous slide's end
    for side in ("left", "right"):
        ss = sorted((s for s in truth["slips"] if s["side"] == side), key=lambda s: s["onset_s"])
        gaps = np.array([b["onset_s"] - a["end_s"] for a, b in itertools.pairwise(ss) if a["end_kind"] == "foot_off"])
        assert not (gaps < 0.002).any(), (side, gaps)
