"""The slip section of a trial page (issue 26 item 6) on the sample slip trials and on synthetic files.

The sample trials (raw/sub-sim02 slip-recovery, raw/sub-sim04 slip-fall, raw/sub-sim01 walk) are ingested
once into a temporary folder; the expected values are read back from the file with plain h5py, not through
the report's reader.
"""

from __future__ import annotations

import json
import re
from html import unescape
from pathlib import Path

import h5py
import numpy as np
import pytest

from slippipe.report import build_trial_report
from slippipe.report._access import open_view
from slippipe.report.facts import missing_reasons
from slippipe.report.figures import drawn_elements
from slippipe.report.sections import trial_sections
from tests.test_report import write_synthetic

TRIALS = {"recovery": "sub-sim02_ses-01_task-sliprecovery_run-01", "fall": "sub-sim04_ses-01_task-slipfall_run-01",
          "walk": "sub-sim01_ses-01_task-walk_run-01"}


@pytest.fixture(scope="module")
def samples(samples_ingested) -> dict[str, Path]:
    """The three sample trials, from the session's ingest of raw/ (read-only: the report does not write them)."""
    out = samples_ingested[0]
    return {k: next(out.rglob(f"{stem}_desc-slippipe_trial.h5")) for k, stem in TRIALS.items()}


def _stored_slips(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        g = f["slips"]
        cols = {k: g[k][()] for k in g}
    return {k: (v.astype(str) if v.dtype.kind in "OSU" else v) for k, v in cols.items()}


def _slip_section(path: Path):
    view = open_view(path)
    secs = trial_sections(view, missing_reasons(view), {"slips"})
    assert [s.key for s in secs] == ["slips"]
    return view, secs[0]


def _marker_x(fig, element: str) -> list[float]:
    return [float(x) for a in fig.findobj(lambda a: a.get_gid() == f"el:{element}") for x in a.get_xdata()]


def _section_html(page: Path) -> str:
    text = page.read_text(encoding="utf-8")
    i = text.index('<h2 id="slips">')
    return text[i:text.index("<h2", i + 10) if "<h2" in text[i + 10:] else text.index("<footer>")]


@pytest.mark.parametrize("kind", ["recovery", "fall"])
def test_each_slip_is_drawn_with_ss_and_pss_at_the_stored_times(samples, kind):
    stored = _stored_slips(samples[kind])
    n = len(stored["onset_s"])
    assert n >= 1
    view, sec = _slip_section(samples[kind])
    try:
        fig = sec.draw()
        drawn = drawn_elements(fig)
        assert {"slip_start", "peak_speed", "slip_extent", "heel_track", "heel_velocity"} <= set(drawn)
        # SS and PSS: one marker on the track and one on the velocity panel of each slide, at the stored times
        # (the plotted x is the stored float itself: exact)
        for element, col in (("slip_start", "onset_s"), ("peak_speed", "peak_velocity_s")):
            assert sorted(_marker_x(fig, element)) == sorted(np.repeat(stored[col], 2).tolist()), element
        # the contact point's stored peak speed, at PSS
        ys = [float(y) for a in fig.findobj(lambda a: a.get_gid() == "el:contact_peak") for y in a.get_ydata()]
        assert sorted(ys) == sorted(stored["peak_velocity_m_s"].tolist())
        # the heel velocity drawn is the detector's: at SS it equals the stored heel speed (central differences
        # of the same sagittal heel track; 1e-9 m/s is float rounding)
        order = np.argsort(stored["onset_s"], kind="stable")       # one row of panels per slide, in time order
        assert len(fig.axes) == 2 * n
        for k, ax in zip(order, fig.axes[1::2]):
            (line,) = [a for a in ax.get_lines() if a.get_gid() == "el:heel_velocity"]
            t, v = (np.asarray(z, float) for z in line.get_data())
            i = int(np.argmin(np.abs(t - stored["onset_s"][k])))
            assert abs(t[i] - stored["onset_s"][k]) < 1e-9
            assert v[i] == pytest.approx(stored["heel_speed_at_onset_m_s"][k], abs=1e-9)
        # a toe slide also draws the toe
        if (stored["contact"] == "toe").any():
            assert {"toe_track", "toe_velocity"} <= set(drawn)
        # the caption names only what the figure drew
        named = {el for el, _ in sec.caption_parts(fig) if el}
        assert named <= set(drawn)
    finally:
        view.close()


def test_page_tables_the_slips_and_joins_the_outcome(samples, tmp_path):
    for kind in ("recovery", "fall"):
        page = Path(build_trial_report(samples[kind], tmp_path, figures=["slips"]).page)
        html = _section_html(page)
        stored = _stored_slips(samples[kind])
        shown = [float(v) for v in re.findall(r'data-col="distance_m" data-value="([^"]*)"', html)]
        assert shown == stored["distance_m"].tolist()           # repr of the stored float: exact
        classes = re.findall(r'<td data-col="class">([^<]*)</td>', html)
        assert classes == stored["class"].tolist()
        with h5py.File(samples[kind], "r") as f:
            observed = str(f["outcome"].attrs["outcome"])
            has_hzd = "hzd" in f
        assert re.search(r'<tr data-row="observed"><th>[^<]*</th><td data-outcome="([^"]*)"', html).group(1) == \
            unescape(observed) == {"recovery": "slip, recovered", "fall": "fall"}[kind]
        predicted = unescape(re.search(r'<tr data-row="predicted"><th>[^<]*</th><td data-outcome="([^"]*)"',
                                       html).group(1))
        assert not has_hzd and predicted.startswith("not predicted: ")
        assert "no available COF was given" in html            # ingested without --available-cof
        assert 'data-figure="slips"' in html


def test_walk_without_slips_says_so(samples, tmp_path):
    with h5py.File(samples["walk"], "r") as f:
        assert f["slips"].attrs["n_rows"] == 0
        params = json.loads(f["slips"].attrs["params"])
    page = Path(build_trial_report(samples["walk"], tmp_path, figures=["slips"]).page)
    html = _section_html(page)
    assert 'data-figure="slips"' not in html and "<img" not in html
    note = unescape(re.search(r'<div class="note" data-note="slips">([^<]*)</div>', html).group(1))
    assert note.startswith("no slip of any class was detected; detector parameters")
    assert f"rest below {params['stop_velocity_m_s']:g} m/s" in note
    assert "no slip < 1 cm" in note and 'data-outcome="no slip"' in html


def test_predicted_outcome_is_read_from_hzd(tmp_path):
    """The /hzd recovery verdict beside /outcome; without one, 'not predicted' with the reason."""
    from slippipe.report.slips import predicted_outcome

    path = write_synthetic(tmp_path / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5")
    with h5py.File(path, "r+") as f:
        f["hzd"].attrs["recovery"] = "failure"
        f["hzd"].attrs["failure_phase"] = "recovery"
        f["hzd"].attrs["failure_event"] = "fall_back"
    with open_view(path) as view:
        out, source, _ = predicted_outcome(view, missing_reasons(view))
    assert out == "fall (the chain failed in recovery at fall_back)" and source == "/hzd attr recovery = 'failure'"
    with h5py.File(path, "r+") as f:
        del f["hzd"].attrs["recovery"]
    with open_view(path) as view:
        out = predicted_outcome(view, missing_reasons(view))[0]
    assert out.startswith("not predicted: /hzd holds no recovery verdict")


def test_older_slips_table_and_friction_against_available_cof(tmp_path):
    """A /slips without the two-way columns says so; the steps' RCOF is set against the available COF."""
    path = write_synthetic(tmp_path / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5")
    page = Path(build_trial_report(path, tmp_path / "rep", figures=["slips"]).page)
    html = _section_html(page)
    assert "predates the two-way slide detector" in html and 'data-figure="slips"' not in html
    with h5py.File(path, "r") as f:
        mu = float(f["kinetics/steps"].attrs["available_cof"])
        peaks = f["kinetics/steps/peak_rcof"][()]
    assert f'data-friction="{mu!r}"' in html
    body = html[html.index('class="friction"'):]
    vals = [float(v) for v in re.findall(r'data-value="([^"]+)"', body)]
    np.testing.assert_allclose(vals[1::2], np.abs(peaks) / mu, rtol=1e-12)   # utilisation = |RCOF| / mu
    assert "no /outcome in the file" in html


def test_stick_slip_fragments_are_drawn():
    """A joined stick-slip slide draws its fragments (bars at their stored times); a one-fragment slide none."""
    from slippipe.report.figures import plot_slips

    t = np.arange(0.0, 1.0, 0.01)
    x = np.where(t < 0.3, 0.0, 0.1 * (t - 0.3))
    base = {"side": "left", "contact": "heel", "direction": "forward", "phase": "strike", "class": "slide",
            "distance_m": 0.05, "onset_s": 0.3, "end_s": 0.8, "peak_velocity_s": 0.5, "peak_velocity_m_s": 0.4,
            "time": t, "heel_x": x, "toe_x": x + 0.2, "heel_v": np.gradient(x, t), "toe_v": np.gradient(x, t)}
    frags = [(0.3, 0.5, 0.02), (0.58, 0.8, 0.03)]
    fig = plot_slips([{**base, "fragments": frags}])
    bars = [a for a in fig.findobj(lambda a: a.get_gid() == "el:fragments")]
    starts = sorted({round(float(np.min(np.atleast_2d(b.get_xy())[:, 0])), 9) for b in bars})
    assert "fragments" in drawn_elements(fig) and starts == [0.3, 0.58]
    one = plot_slips([{**base, "fragments": frags[:1]}])
    assert "fragments" not in drawn_elements(one)


def test_two_way_row_on_a_kinematics_without_the_sagittal_frame(tmp_path):
    """/kinematics without its sagittal rotation (an older file): the lab x is drawn, and the caption says so."""
    from slippipe.io.hdf5 import write_trial_file
    from slippipe.trial import Table
    from tests.test_report import MASS, build_groups

    groups = build_groups()
    row = {"side": ["right"], "strike_time": [0.75], "onset_s": [0.95], "end_s": [1.2], "direction": ["forward"],
           "phase": ["strike"], "contact": ["heel"], "distance_m": [0.036], "duration_s": [0.25],
           "peak_velocity_m_s": [0.3], "peak_velocity_s": [1.05], "class": ["slide"], "model_phase": [True],
           "fragments": ["[[0.95, 1.2, 0.036]]"], "t_start": [0.95], "t_end": [1.2]}
    groups["slips"] = Table({k: np.array(v, dtype=object if isinstance(v[0], str) else None) for k, v in row.items()},
                            attrs={"class_thresholds_m": [0.01, 0.03, 0.10]})
    path = write_trial_file(tmp_path / "sub-syn08_task-walk_run-01_desc-slippipe_trial.h5", groups,
                            root_attrs={"trial_id": "syn08", "subject_mass_kg": MASS})
    view, sec = _slip_section(path)
    try:
        fig = sec.draw()
        assert _marker_x(fig, "slip_start") == [0.95, 0.95] and _marker_x(fig, "peak_speed") == [1.05, 1.05]
        caption = "".join(t for _, t in sec.caption_parts(fig))
        assert "marker tracks are lab x (the sagittal frame could not be rebuilt from /kinematics" in caption
        # the drawn heel track is the lab heel x from its value at SS, in cm
        (line,) = [a for a in fig.axes[0].get_lines() if a.get_gid() == "el:heel_track"]
        t, y = (np.asarray(z, float) for z in line.get_data())
        with h5py.File(path, "r") as f:
            tt, hx = f["kinematics/time"][()], f["kinematics/joint_centres/right_heel"][()][:, 0]
        i = np.searchsorted(tt, t[0])
        np.testing.assert_allclose(y, (hx[i:i + len(t)] - np.interp(0.95, tt, hx)) * 100, atol=1e-9)
    finally:
        view.close()
