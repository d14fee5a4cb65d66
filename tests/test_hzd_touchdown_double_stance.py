"""A recovery touchdown whose trailing foot stays down (slippipe.hzd.chain, .analysis): no verdict, not a failure.

The chain's touchdowns (Eq. 32-33) lift the trailing foot. Where that impact would push the trailing foot into the
floor the touchdown begins a double stance (both feet sticking: the impact map's own choice), which the chain has no
phase for unless one is recorded there. A fresh slip recovery (seed 9526, 1.93 m, 105 kg, mu 0.055; 2026-12-25) was
called a ``failure`` that way: its recovery touchdown gave "trailing foot would move into the floor (ydot+ = -0.3155
m/s)" after a slip it recovered from.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from test_model_impact import P, heel_strike_velocity, touchdown_pose

from slippipe.hzd import analysis
from slippipe.hzd.chain import RecoveryResult, _trailing_stays
from slippipe.model.impact import impact_map


def test_trailing_foot_into_the_floor_is_a_double_stance_touchdown():
    """The impact map's own case (tests/test_model_impact.py): with the trailing foot made to leave the floor the map
    is invalid because that foot would move down, and the map's choice is S2, both feet sticking; a swing foot that
    moves up at the touchdown is no impact (a step that does not land), which stays a failure."""
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    tau = np.zeros(6)
    tau[5] = -0.3
    free = impact_map(q, qdm, P, mu=0.8, tau_imp=tau, trailing="free")
    assert not free.valid and _trailing_stays(free.message)
    assert impact_map(q, qdm, P, mu=0.8, tau_imp=tau).mode_after == "S2"
    up = impact_map(q, heel_strike_velocity(q, v_heel=(0.1, 0.3)), P, mu=0.6)
    assert not up.valid and not _trailing_stays(up.message)
    assert not _trailing_stays("leading impulse outside the friction cone (|dF_x|/dF_n = 0.8931 > mu_s = 0.8)")


def _evaluate(monkeypatch, event: str, phase: str = "recovery_impact",
              message: str = "trailing foot would move into the floor"):
    """evaluate_recovery on a chain whose evaluation ends with ``event`` (the chain itself stubbed)."""
    result = RecoveryResult(False, "failure", phase, event, f"{phase}: {message}", -100.0, 0.0, np.nan, np.nan, ())
    chain = SimpleNamespace(entry=None, grf_checks=True, evaluate=lambda xi2: result, normal=SimpleNamespace(name="S1"))
    monkeypatch.setattr(analysis, "recovery_chain", lambda *a, **k: (chain, {}))
    per = SimpleNamespace(exists=True, fixed_point_xi2=-100.0, message="stable")
    problems = []
    out = analysis.evaluate_recovery([], 0, [], None, P, SimpleNamespace(sweep="none"), per=per, predicted=None,
                                     constraints=None, mu_slip_measured=None, grf_error_bw=None, problems=problems,
                                     double_stances={}, ds_law=None, orbit_ok=True)
    return out[1], problems


def test_a_double_stance_touchdown_gives_no_verdict_and_says_why(monkeypatch):
    recovery, problems = _evaluate(monkeypatch, "double_stance_touchdown")
    assert recovery is None
    assert problems == ["hzd: recovery chain not applicable: recovery_impact: trailing foot would move into the "
                        "floor (the trailing foot stays down: the touchdown begins a double stance, which the chain "
                        "models only where one is recorded)"]
    # any other invalid touchdown stays the chain's failure
    recovery, problems = _evaluate(monkeypatch, "invalid_impact")
    assert recovery.verdict == "failure" and problems == []


def test_an_undecided_pull_gives_no_verdict(monkeypatch):
    """A chain that ends with a pull on the floor between 1 and 2 BW (force checks off): no verdict, the reason kept."""
    recovery, problems = _evaluate(monkeypatch, "undecided_pull", phase="slip")
    assert recovery is None and len(problems) == 1 and problems[0].startswith("hzd: no recovery verdict: slip: ")


def test_an_unstable_normal_gait_does_not_decide_the_recovery(monkeypatch):
    """A chain that reaches the region of an unstable fixed point (seed 9822 of a fresh battery, recovered: |m| =
    1.048) was a failure. An unstable orbit says that the model's walk before the slip is not a stable walk of the
    model, which the recorded steady steps were: no verdict, as the microslip rule already asks for a stable orbit."""
    recovery, problems = _evaluate(monkeypatch, "unstable_gait", phase="region",
                                   message="the fixed point is unstable (|d xi2-'/d xi2-| = 1.048 >= 1)")
    assert recovery is None and len(problems) == 1
    assert problems[0].startswith("hzd: no recovery verdict: the normal gait's orbit is unstable (the fixed point is "
                                  "unstable (|d xi2-'/d xi2-| = 1.048 >= 1)), so the model's walk before the slip")


def test_impulse_checks_are_force_checks(monkeypatch):
    """With the force checks off (validate's model F_n error above the tolerance) an impact that fails only on its
    impulses (outside the friction cone, a negative normal impulse) stands, reported, as a stance's F_n does; with them
    on it fails; a swing foot that moves up fails either way. On the fresh batteries the cone alone had decided four
    falls at ratios 0.81-0.89 and one recovery at 1.225 (seed 9812, a wrong `failure`), with the checks off."""
    from slippipe.hzd import chain as ch

    cone = "heel strike: leading impulse outside the friction cone (|dF_x|/dF_n = 1.225 > mu_s = 0.8)"
    up = ("heel strike: swing contact point moves up (0.4543 m/s): no impact; leading impulse outside the friction "
          "cone (|dF_x|/dF_n = 1.295 > mu_s = 0.8)")
    assert ch._impulse_checks_only(cone) and ch._impulse_checks_only("heel strike: leading normal impulse -3.7 N*s < 0")
    assert not ch._impulse_checks_only(up) and not ch._impulse_checks_only("trailing foot would move into the floor")
    for message, checks, success, event in [(cone, False, True, "ok"), (cone, True, False, "invalid_impact"),
                                            (up, False, False, "invalid_impact")]:
        monkeypatch.setattr(ch, "impact_on_surface", lambda *a, m=message, **k: SimpleNamespace(valid=False, message=m))
        owner = SimpleNamespace(params=P, trailing="free", grf_checks=checks)
        rec, _ = ch.RecoveryChain._impact(owner, "recovery_impact", None, None, SimpleNamespace(name="S1"), mu=0.8,
                                          leading="stick")
        assert (rec.success, rec.event) == (success, event), message
        assert not success or rec.message.startswith("unchecked (grf_checks=False): ")
