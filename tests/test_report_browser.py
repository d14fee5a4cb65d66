"""Open the report in headless Chromium: images load, key numbers show, index links resolve.

Needs Debian's ``chromium`` and ``chromium-driver`` and the ``selenium`` package.
Skipped only when they are absent and not in CI; with ``CI`` set a missing browser
is a failure. Screenshots of the index and of one trial page are kept under the
test's temporary folder (printed with ``-s``).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import pytest

from slippipe.report import build_index, build_trial_report
from slippipe.report.build import format_value
from tests.test_report import _no_marker_trial, assert_doc_ref, expected_row, write_synthetic

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"), "/usr/bin/chromium")
                 if p and Path(p).exists()), None)
DRIVER = next((p for p in (shutil.which("chromedriver"), "/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")
               if p and Path(p).exists()), None)


def _driver(console_log: bool = False):
    """Headless Debian Chromium through its chromium-driver (skip without them, fail in CI); ``console_log`` keeps
    the browser console for the test to read."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        webdriver = None
    if webdriver is None or CHROMIUM is None or DRIVER is None:
        missing = [n for n, ok in (("selenium", webdriver is not None), ("chromium", CHROMIUM),
                                   ("chromium-driver", DRIVER)) if not ok]
        if os.environ.get("CI"):
            pytest.fail(f"browser test needs {', '.join(missing)} in CI (apt-get install chromium chromium-driver; "
                        "pip install selenium)")
        pytest.skip(f"{', '.join(missing)} not installed")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,900",
              "--allow-file-access-from-files"):
        opts.add_argument(a)
    if console_log:
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # an explicit driver path: selenium never tries to download one
    return webdriver.Chrome(service=Service(DRIVER), options=opts)


def _screenshot(d, path: Path) -> None:
    h = int(d.execute_script("return document.body.scrollHeight"))
    d.set_window_size(1200, min(h + 40, 12000))
    d.save_screenshot(str(path))


def test_report_in_headless_chromium(tmp_path):
    out = tmp_path / "reports"
    full = write_synthetic(tmp_path / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5")
    bare = write_synthetic(tmp_path / "sub-syn02_task-walk_run-01_desc-slippipe_trial.h5",
                           forces=False, model=False, hzd=False, sync="refused")
    # a few figures of each kind of drawing (2-D, 3-D, stick figures), to keep the default suite fast
    results = [build_trial_report(full, out, figures=["cop_circle", "stick_figures", "hzd_portrait_3d", "sync"]),
               build_trial_report(bare, out, figures=["events"])]
    slow = write_synthetic(tmp_path / "sub-syn03_task-walk_run-01_desc-slippipe_trial.h5", scale=0.5)
    results.append(build_trial_report(slow, out, figures=[]))
    index = build_index(results, out)
    d = _driver()
    try:
        # the index
        d.get(index.as_uri())
        widths = d.execute_script("return Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
        assert len(widths) == 2 and all(w > 0 for w in widths), widths
        hrefs = d.execute_script("return Array.from(document.querySelectorAll('#trials a')).map(a => a.href)")
        assert len(hrefs) == 3
        exp = expected_row(full)
        body = d.find_element("tag name", "body").text
        assert format_value("peak_rcof", exp["peak_rcof"]) in body
        # sorting: click "peak RCOF" twice (ascending, then descending); a trial without RCOF stays last
        col = d.execute_script("return [...document.querySelectorAll('#trials thead th')]"
                               ".findIndex(h => h.textContent.startsWith('peak RCOF'));")
        assert col > 0
        order = []
        for _ in range(2):
            d.execute_script(f"document.querySelectorAll('#trials thead th')[{col}].click();")
            order.append(d.execute_script("return [...document.querySelectorAll('#trials tbody tr[data-trial]')]"
                                          ".map(r => r.getAttribute('data-trial'));"))
        full_id, bare_id, half_id = (r.trial_id for r in results)
        assert order == [[half_id, full_id, bare_id], [full_id, half_id, bare_id]]
        _screenshot(d, tmp_path / "index.png")
        # every link of the index resolves to a page that loads with its images
        for href in hrefs:
            d.get(href)
            assert d.title.startswith("slippipe report:"), href
            widths = d.execute_script("return Array.from(document.images).map(i => i.complete ? i.naturalWidth : 0)")
            n_fig = len(next(r for r in results if Path(r.page).name == Path(href).name).figures)
            assert len(widths) == n_fig and all(w > 0 for w in widths), (href, widths)
        # the full trial page: key numbers present as a person reads them
        d.get(Path(results[0].page).as_uri())
        body = d.find_element("tag name", "body").text
        for key in ("speed_m_s", "double_stance_pct", "peak_rcof", "rollover_radius_m", "sync_quality",
                    "model_rmse_deg"):
            assert format_value(key, exp[key]) in body, key
        assert "Provenance" in body
        _screenshot(d, tmp_path / "trial.png")
        # the page of the trial with missing stages says why
        d.get(Path(results[1].page).as_uri())
        body = d.find_element("tag name", "body").text
        assert "validate has not been run" in body and "sync refused" in body
        _screenshot(d, tmp_path / "trial_missing.png")
    finally:
        d.quit()
    for name in ("index.png", "trial.png", "trial_missing.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    print(f"\nscreenshots: {tmp_path}")


_FIGURES_JS = """
return [...document.querySelectorAll('figure[data-drawn]')].map(f => ({
  key: f.getAttribute('data-figure'),
  drawn: f.getAttribute('data-drawn').split(' ').filter(x => x),
  named: [...f.querySelectorAll('figcaption [data-element]')].map(s => s.getAttribute('data-element')),
  caption: f.querySelector('figcaption').textContent,
  loaded: f.querySelector('img').complete && f.querySelector('img').naturalWidth > 0}));
"""


def _check_figures(d, url):
    import re

    d.get(url)
    figs = d.execute_script(_FIGURES_JS)
    assert figs, url
    for f in figs:
        assert f["loaded"], (url, f["key"])
        missing = set(f["named"]) - set(f["drawn"])
        assert not missing, f"{url}: caption of {f['key']} names {missing}, not drawn ({f['drawn']})"
        for ref in re.findall(r"docs/[\w.\-]+\.md(?:#[\w\-]+)?", f["caption"]):
            assert_doc_ref(ref)
    return figs


def test_captions_match_the_drawn_artists_in_chromium(tmp_path):
    """On the sample trials and on a trial with no marker set: each caption names only what its figure drew."""
    out = tmp_path / "reports"
    pages = [build_trial_report(write_synthetic(tmp_path / "sub-syn01_task-walk_run-01_desc-slippipe_trial.h5"),
                                out).page,
             build_trial_report(write_synthetic(tmp_path / "sub-syn02_task-walk_run-01_desc-slippipe_trial.h5",
                                                forces=False, model=False, hzd=False, sync="refused"), out).page,
             build_trial_report(_no_marker_trial(tmp_path), out).page]
    # the sample trials once processed (ingest + validate of raw/: minutes), e.g. SLIPPIPE_REPORT_SAMPLES=/tmp/p
    root = Path(os.environ.get("SLIPPIPE_REPORT_SAMPLES", Path(__file__).resolve().parents[1] / "processed"))
    samples = sorted(root.glob("**/*_desc-slippipe_trial.h5"))
    calibration_pages = []
    for p in samples:
        with h5py.File(p, "r") as f:
            role = str(f.attrs.get("calibration_role", ""))
        # a calibration trial's page has no gait figures, by design: it says what it is and which walks used it
        (calibration_pages if role else pages).append(build_trial_report(p, out).page)
    d = _driver()
    try:
        seen = {}
        for page in pages:
            for f in _check_figures(d, Path(page).as_uri()):
                seen.setdefault(f["key"], set()).update(f["named"])
        for page in calibration_pages:
            d.get(Path(page).as_uri())
            assert not d.execute_script("return document.querySelectorAll('figure[data-drawn]').length"), page
            assert "calibration" in d.find_element("tag name", "body").text.lower(), page
        d.get(Path(pages[2]).as_uri())
        notes = d.execute_script("return [...document.querySelectorAll('[data-panels]')].map(n => n.textContent)")
        assert len(notes) == len(set(notes)), notes                      # each reason once
        assert sum("no marker set recognised" in n for n in notes) == 1, notes
    finally:
        d.quit()
    assert {"fixed_point", "recovery_boundary", "predicted_portrait"} <= seen["hzd_portrait_2d"]
