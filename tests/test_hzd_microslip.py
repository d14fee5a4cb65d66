"""The recovery verdict of a slide under the model-slip threshold, decided by the normal gait (slippipe.hzd.microslip).

The normal gait is the demonstration gait (docs/hzd.md "Demonstration gaits": fixed point xi2* = -104.49 kg*m^2/s,
delta = 0.9216, R = {zeta- > 1732}); the trial's groups are the few columns the verdict reads.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from slippipe.hzd.demo import demo_gaits
from slippipe.hzd.microslip import DS_SLIP_CHAIN, MICROSLIP_CHAIN, microslip_recovery
from slippipe.hzd.poincare import poincare_map
from slippipe.hzd.verdict import PeriodicVerdict
from slippipe.model import from_height_mass
from slippipe.trial import Group, Table

P = from_height_mass(1.75, 70.0)


@pytest.fixture(scope="module")
def normal():
    g = demo_gaits(P).normal
    return g, poincare_map(g, P, mu=0.8)


def _result(normal, verdict="stable"):
    g, per = normal
    periodic = SimpleNamespace(model="double stance", fixed_point_xi2=per.fixed_point_xi2, theta_start=g.theta_plus,
                               invariant_region_zeta_min=per.invariant_region_zeta_min,
                               invariant_region_zeta_max=float("inf"))
    return SimpleNamespace(recovery=None, periodic=periodic, gait_record={"analysed": g},
                           verdict=lambda: PeriodicVerdict(verdict, "test"))


def _model(xi2_exit, kinds=("S2", "S1", "S2", "S1")):
    names = [f"{k}_{i:02d}" for i, k in enumerate(kinds)]
    t = np.arange(len(names) + 1) * 0.25
    phases = Table({"name": np.array(names), "kind": np.array(kinds), "t_start_recorded": t[:-1],
                    "t_end_recorded": t[1:], "xi2_start_rec": np.full(len(names), -100.0),
                    "xi2_end_rec": np.full(len(names), float(xi2_exit))})
    constraints = Group({n: Group(attrs={"kind": k}) for n, k in zip(names, kinds)})
    return Group({"phases": phases, "constraints": constraints})


def _slips(distance_m=0.025, onset_s=0.51, model_phase=False):
    return Table({"side": np.array(["left"]), "onset_s": np.array([onset_s]), "end_s": np.array([onset_s + 0.15]),
                  "distance_m": np.array([distance_m]), "class": np.array(["microslip"]),
                  "model_phase": np.array([model_phase])},
                 attrs={"class_thresholds_m": [0.01, 0.03, 0.10], "params": {"min_distance_m": 0.03}})


def test_a_microslip_on_the_orbit_is_recovered_by_the_normal_gait(normal):
    """Toe-off at the orbit's xi2+ = delta xi2*: the step ends at the fixed point, zeta- = zeta* (inside R)."""
    g, per = normal
    xi2_plus = per.delta * per.fixed_point_xi2
    problems = []
    rec, chain = microslip_recovery(_result(normal), _model(xi2_plus), _slips(), P, problems)
    assert rec.verdict == "success" and rec.success and rec.failure_event == ""
    # the single stance from the orbit's toe-off closes the orbit: zeta- = zeta* (closed form, tabulated: 1e-6)
    assert rec.zeta_final == pytest.approx(per.fixed_point_zeta, rel=1e-6)
    assert chain.startswith(MICROSLIP_CHAIN) and "S2_02" in chain
    assert "+2.5 cm" in rec.message and "under the 3 cm model-slip threshold" in rec.message and "inside" in rec.message


def test_a_slow_toe_off_falls_back_or_leaves_the_region(normal):
    """A toe-off with 30 % of the orbit's momentum cannot pass the potential barrier: failure."""
    _, per = normal
    rec, _ = microslip_recovery(_result(normal), _model(0.3 * per.delta * per.fixed_point_xi2), _slips(), P, [])
    assert rec.verdict == "failure" and rec.failure_event in ("fall_back", "outside_region")
    assert not rec.success and rec.failure_phase == "normal"


@pytest.mark.parametrize("case", ["model slip", "no slide", "unstable", "not in double stance"])
def test_no_verdict_where_the_normal_gait_does_not_decide(normal, case):
    _, per = normal
    xi2 = per.delta * per.fixed_point_xi2
    problems = []
    if case == "model slip":  # an S3/S4 phase: the recovery chain decides, not this rule
        got = microslip_recovery(_result(normal), _model(xi2, kinds=("S2", "S1", "S4", "S3")), _slips(), P, problems)
    elif case == "no slide":  # under the first class threshold (1 cm): no slip to recover from
        got = microslip_recovery(_result(normal), _model(xi2), _slips(distance_m=0.005), P, problems)
    elif case == "unstable":
        got = microslip_recovery(_result(normal, "unstable"), _model(xi2), _slips(), P, problems)
    else:  # the slide starts in single stance (S1_01 spans 0.25-0.5 s)
        got = microslip_recovery(_result(normal), _model(xi2), _slips(onset_s=0.35), P, problems)
    assert got is None
    if case in ("unstable", "not in double stance"):
        assert len(problems) == 1 and "no recovery verdict" in problems[0]
    else:
        assert problems == []


@pytest.mark.parametrize("fn_bw, event", [(-20.0, "lift_off"), (-4.5, "undecided_pull"), (-1.5, "undecided_pull"),
                                           (-0.5, "step")])
def test_unchecked_forces_still_fail_a_gross_pull_on_the_floor(fn_bw, event):
    """With the force checks off (grf_checks=False) a single stance needing F_n below -10 BW (chain.DECISIVE_FN_BW)
    fails; one between -1 BW (chain.GROSS_FN_BW) and -10 BW ends the chain without a verdict (pulls of 1.26 and 4.42
    BW at their deepest came in two recoveries of the fresh batteries, 1.48 BW in a fall; the falls' gross pulls were
    109 BW and more); a smaller violation is only noted (the model's F_n error on the recording decides that it
    cannot be trusted)."""
    from slippipe.hzd.chain import GROSS_FN_BW, RecoveryChain

    gaits = demo_gaits(P)
    chain = RecoveryChain(gaits.normal, gaits.slip, gaits.recovery, P, mu_slip=0.1, mu_floor=0.8, grf_checks=False)
    zd = chain.zd_recovery
    bw = P.total_mass * P.gravity
    zd.ground_reaction = lambda th, z: (np.zeros_like(th), np.where(th > 0.1, fn_bw * bw, bw))  # planted forces
    rec, z_end = chain._nonslip_phase(zd, "recovery", gaits.recovery.theta_plus, 0.5 * 100.0**2, 0.8)
    assert rec.event == event, rec.message
    assert (z_end is None) == (fn_bw < -GROSS_FN_BW)
    if event == "step":
        assert "unchecked" in rec.message


def _slides_table(rows):
    """/slips with phase columns: rows of (side, phase, distance_m, class, onset_s)."""
    side, phase, d, cls, on = (np.array(c) for c in zip(*rows))
    return Table({"side": side, "phase": phase, "distance_m": d.astype(float), "class": cls,
                  "onset_s": on.astype(float), "end_s": on.astype(float) + 0.15,
                  "model_phase": np.zeros(len(rows), bool)},
                 attrs={"class_thresholds_m": [0.01, 0.03, 0.10], "params": {"min_distance_m": 0.03}})


def test_a_fall_that_slides_on_after_the_microslip_gets_no_verdict_and_says_why(normal):
    """The battery's falls (sub-b9101): a 2.6 cm microslip at the strike, the collapsing stance foot sliding back
    20.6 cm, then 21.1 cm in the harness. The slide the model-slip rule is about is the one at the strike; the
    later slides are what the normal gait does not have: no verdict, and each slide named as what it is (before,
    the largest slide was reported as "under the 3 cm threshold")."""
    _, per = normal
    slips = _slides_table([("left", "strike", 0.026, "microslip", 0.51), ("left", "stance", -0.206, "slip", 0.68),
                           ("left", "harness", 0.211, "slip", 1.01)])
    problems = []
    assert microslip_recovery(_result(normal), _model(per.delta * per.fixed_point_xi2), slips, P, problems) is None
    assert len(problems) == 1
    msg = problems[0]
    assert "slid +2.6 cm at the strike (microslip, under the 3 cm" in msg
    assert "-20.6 cm in stance at 0.68 s" in msg and "+21.1 cm in harness at 1.01 s" in msg
    # the microslip alone (same trial without the collapse) is decided by the normal gait
    alone = _slides_table([("left", "strike", 0.026, "microslip", 0.51), ("left", "push-off", -0.04, "slide", 0.7)])
    rec, _ = microslip_recovery(_result(normal), _model(per.delta * per.fixed_point_xi2), alone, P, [])
    assert rec.verdict == "success" and "+2.6 cm at the strike" in rec.message


def test_a_slide_only_away_from_the_strike_gets_no_verdict(normal):
    """A backward push-off slide of 4 cm and no slide at the strike: not a slip the model has (forward from the
    strike), nor one the normal gait can carry."""
    _, per = normal
    slips = _slides_table([("right", "push-off", -0.04, "slide", 0.55)])
    problems = []
    assert microslip_recovery(_result(normal), _model(per.delta * per.fixed_point_xi2), slips, P, problems) is None
    assert problems == ["hzd: no recovery verdict: the right foot -4.0 cm in push-off at 0.55 s: the model's slips "
                        "are forward heel slides from the strike, and its normal gait has no sliding foot"]


def test_a_model_slip_that_stops_in_its_double_stance_is_decided_by_the_normal_gait(normal):
    """An S4 with no S3 after it (sub-b9126 of the battery: a 5.6 cm slide that stopped before the toe-off): the
    recovery chain, entered at an S3, does not cover it, and the stage gave no verdict and no reason. The step
    after it is the normal gait's, from validate's xi2 at the S4's end, as for a microslip; with the stance foot
    sliding back 23 cm later (sub-b9115, a fall), no verdict, and the reason."""
    _, per = normal
    model = _model(per.delta * per.fixed_point_xi2, kinds=("S2", "S1", "S4", "S1"))
    slip = ("left", "strike", 0.056, "slide", 0.51)
    table = _slides_table([slip])
    table.columns["model_phase"][:] = True
    rec, chain = microslip_recovery(_result(normal), model, table, P, [])
    assert rec.verdict == "success" and chain.startswith(DS_SLIP_CHAIN) and "S4_02" in chain
    assert "a model slip that stopped within its double stance (S4, no S3 after it)" in rec.message
    collapse = _slides_table([slip, ("left", "push-off", -0.231, "slip", 0.62)])
    collapse.columns["model_phase"][0] = True
    problems = []
    assert microslip_recovery(_result(normal), model, collapse, P, problems) is None
    assert len(problems) == 1 and "-23.1 cm in push-off at 0.62 s" in problems[0]
    # with an S3 after the S4 the recovery chain decides: not this rule
    assert microslip_recovery(_result(normal), _model(-100.0, kinds=("S2", "S1", "S4", "S3")), table, P, []) is None
