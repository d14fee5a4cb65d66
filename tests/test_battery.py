"""The issue-25 battery (tools/battery.py): fresh simulated slips, generated -> ingested -> validated (+ hzd).

Slow (about 80 s per trial on the shared 2-core machine): 20 trials, seeds 300-319, slip-recovery and slip-fall
alternating, the simulator's default subject (1.75 m, 70 kg). The done-when targets of issue 25 are asserted where
they are met; a target not met is an ``xfail`` that prints the measured rate (so it shows, and is never hidden by a
softer bound), and a rate under its floor (:data:`FLOORS`) or a wrong verdict fails. Measured on seeds 200-211 (2026-12-24, docs/hzd.md "Battery"): see the report there.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_tool

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow

#: issue 25 "Done when" (fractions of the slip trials)
TARGETS = {"validate_ok": 0.8, "recovery_verdict": 0.9, "truth_verdict": 0.9}
#: Floors below which a rate is a regression, not a known miss: a little under what was measured on seeds 200-211
#: (2026-12-25, docs/hzd.md "Which double stance the map goes through": validate 12/12, verdict 8/12, all right).
FLOORS = {"validate_ok": 0.8, "recovery_verdict": 0.5, "truth_verdict": 0.5}


def _battery():
    return load_tool("battery")


@pytest.fixture(scope="module")
def battery(tmp_path_factory):
    b = _battery()
    out = tmp_path_factory.mktemp("battery")
    plan = b.trial_plan(20, seed0=300, scenarios=["slip-recovery", "slip-fall"], heights=[], masses=[], mus=[])
    rows = b.run_battery(out, plan)
    print(b.table(rows))
    return b.rates(rows), rows


def test_every_trial_is_validated_and_tabled(battery):
    rates, rows = battery
    assert rates["n"] == 20 and len(rows) == 20
    assert all(r["status"] in ("ok", "failed") for r in rows), [r["failure"] for r in rows]


@pytest.mark.parametrize("key", sorted(TARGETS))
def test_done_when_rate(battery, key):
    rates, _ = battery
    assert rates[key] >= FLOORS[key], f"{key} = {rates[key]:.2f} fell below its floor {FLOORS[key]:.2f}"
    if rates[key] < TARGETS[key]:
        pytest.xfail(f"issue 25 target not met: {key} = {rates[key]:.2f} < {TARGETS[key]:.2f} (measured on this run)")
    assert rates[key] >= TARGETS[key]


def test_every_verdict_given_is_the_truths(battery):
    """A wrong verdict is worse than none: every recovery verdict the hzd stage gives is the truth's."""
    rates, _ = battery
    assert rates["truth_verdict"] == pytest.approx(rates["recovery_verdict"]), rates
