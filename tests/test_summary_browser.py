"""Open summary.html in headless Chromium: no console error, figures load, the table sorts, captions say what is drawn.

Needs Debian's ``chromium`` and ``chromium-driver`` and the ``selenium`` package, like
tests/test_report_browser.py: skipped only when they are absent and not in CI; with ``CI``
set a missing browser is a failure. The page is made by ``slippipe summary`` on the
sample walk sub-sim01 and slip-recovery sub-sim02 (two conditions by their BIDS task,
so the page has SPM figures), with a normative band for the knee.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import copy_samples, run_slippipe

from tests.test_report_browser import _driver as report_driver

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ("sub-sim01", "sub-sim02")


def _driver():
    """Headless Chromium with the browser console log kept (the report test's driver)."""
    return report_driver(console_log=True)


@pytest.fixture(scope="module")
def page(samples_ingested, tmp_path_factory):
    """`slippipe summary` of two sample trials in two conditions, with a normative knee band."""
    if not all((ROOT / "raw" / s).exists() for s in SAMPLES):
        pytest.skip("raw/sub-sim01 or raw/sub-sim02 is absent")
    pytest.importorskip("spm1d")
    out = tmp_path_factory.mktemp("summary")
    copy_samples(samples_ingested, out / "p", SAMPLES)
    pct = np.arange(101.0)
    pd.DataFrame({"variable": "knee_flexion", "phase": "cycle", "percent": pct,
                  "mean": 30 + 25 * np.sin(pct / 100 * 2 * np.pi), "sd": 5.0}).to_csv(out / "norms.csv", index=False)
    run_slippipe("summary", out / "p", "-o", out / "s", "--spm-variables", "knee_flexion,grf_normal:stance",
                 "--normative", out / "norms.csv")
    return out / "s"


_FIGURES_JS = """
return [...document.querySelectorAll('figure[data-figure]')].map(f => ({
  key: f.getAttribute('data-figure'),
  drawn: f.getAttribute('data-drawn').split(' ').filter(x => x),
  named: [...f.querySelectorAll('figcaption [data-element]')].map(s => s.getAttribute('data-element')),
  caption: f.querySelector('figcaption').textContent,
  loaded: f.querySelector('img').complete && f.querySelector('img').naturalWidth > 0}));
"""


def _column(d, table: str, col: int) -> list[str]:
    return d.execute_script(f"return [...document.querySelectorAll('#{table} tbody tr')]"
                            f".map(r => r.cells[{col}].dataset.v);")


def test_summary_page_in_headless_chromium(page):
    curves = pd.read_parquet(page / "dataset_curves.parquet")
    st = pd.read_parquet(page / "dataset_spatiotemporal.parquet")
    clusters = pd.read_parquet(page / "dataset_spm_clusters.parquet")
    conditions = sorted(curves["condition"].unique())
    assert conditions == ["sliprecovery", "walk"], conditions
    d = _driver()
    try:
        d.get((page / "summary.html").as_uri())
        errors = [e for e in d.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        assert not errors, errors
        widths = d.execute_script("return Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
        figs = d.execute_script(_FIGURES_JS)
        assert len(widths) == len(figs) >= 8 and all(w > 0 for w in widths), widths   # every image is a figure
        by_key = {f["key"]: f for f in figs}
        # the sortable table: click cadence twice (ascending, then descending)
        heads = d.execute_script("return [...document.querySelectorAll('#spatiotemporal thead th')]"
                                 ".map(h => h.textContent);")
        col = heads.index("cadence_steps_min")
        before = _column(d, "spatiotemporal", heads.index("trial"))
        assert len(before) == len(st)
        got = []
        for _ in range(2):
            d.execute_script(f"document.querySelectorAll('#spatiotemporal thead th')[{col}].click();")
            got.append([float(v) for v in _column(d, "spatiotemporal", col)])
        expect = np.sort(st["cadence_steps_min"].to_numpy())
        np.testing.assert_allclose(got[0], expect, rtol=1e-12)
        np.testing.assert_allclose(got[1], expect[::-1], rtol=1e-12)
        # captions name exactly what is drawn, and what is drawn is what the tables hold
        for f in figs:
            assert f["loaded"], f["key"]
            assert set(f["named"]) == set(f["drawn"]), (f["key"], f["named"], f["drawn"])
        _check_curve_captions(by_key, curves)
        # one SPM figure per pair of conditions and compared variable, its clusters those of the table
        spm = {k: f for k, f in by_key.items() if k.startswith("spm-")}
        assert len(spm) == 2, sorted(by_key)
        for f in spm.values():
            var = "knee flexion" if f["caption"].startswith("knee flexion") else "GRF normal"
            table = clusters[clusters["variable"] == ("knee_flexion" if var == "knee flexion" else "grf_normal")]
            assert {"mean:a", "mean:b", "t", "threshold"} <= set(f["drawn"])
            assert ("cluster" in f["drawn"]) == (len(table) > 0), (f["caption"], table)
            if len(table):
                assert f"{len(table)} supra-threshold cluster(s)" in f["caption"]
                assert f"t* = {table['t_critical'].iloc[0]:.3f}" in f["caption"]
            assert "sliprecovery (n = " in f["caption"] and "walk (n = " in f["caption"]
        slips = by_key["slips-figure"]
        assert slips["drawn"] == ["class:slide", "slips:sliprecovery"], slips["drawn"]   # sim02's one slide
        body = d.find_element("tag name", "body").text
        assert "Observed (/outcome) against predicted (/hzd) outcome" in body
    finally:
        d.quit()


def _check_curve_captions(by_key: dict, curves) -> None:
    """Each curve figure's caption: the variables and conditions of dataset_curves, with their cycle counts."""
    from slippipe.summary.page import PANELS

    for k, (name, (phase, variables)) in enumerate(PANELS.items()):
        f = by_key.get(f"curves-condition-{k}")
        sel = curves[(curves["phase"] == phase) & curves["variable"].isin(variables)]
        if f is None:
            assert sel.empty, name
            continue
        assert {x.removeprefix("var:") for x in f["drawn"] if x.startswith("var:")} == set(sel["variable"]), name
        assert {x.removeprefix("level:") for x in f["drawn"] if x.startswith("level:")} == set(sel["condition"])
        for cond, part in sel.groupby("condition"):
            n = part.groupby("variable").apply(lambda g: g.groupby(["trial", "side", "cycle"]).ngroups,
                                               include_groups=False)
            if n.nunique() == 1:
                assert f"{cond} (n = {n.iloc[0]} cycles)" in f["caption"], (name, f["caption"])
        assert ("normative" in f["drawn"]) == (phase == "cycle" and "knee_flexion" in variables), name
        assert ("Plug-in Gait" in f["caption"]) == ("pig" in f["drawn"]), name
        assert re.search(r"gait cycle \(strike to strike\)" if phase == "cycle" else r"stance \(strike to off\)",
                         f["caption"]), name
