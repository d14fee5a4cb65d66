"""The map's closed-loop double stance (slippipe.hzd.double_stance._closed_loop) against the generic closed loop.

``_closed_loop`` re-implements :func:`slippipe.control.hybrid.simulate_hybrid` for the one case the map runs (both
feet sticking, ``law="qp"``, time-parametrized path, events switching, no restart). With the numpy torque law
(``KERNEL_LAW = False``) it must give the generic loop's numbers bit for bit; with the compiled law
(:func:`slippipe.hzd._kernels.ds_qp_law`, the default) the same up to rounding, and the same verdicts.

The double stances are the recorded ones of the committed simulated walk (raw/sub-sim01's truth, as in
tests/test_hzd_double_stance.py), entered from pre-strike states of several ``xi2-``, with the map's laws:
torque weights, measured forces pinned, the trailing load pinned, the re-plan, the blended entry, a weak floor,
and two entries far too fast, whose closed loops fail (friction cones: the failure message and the completed
fraction are compared too).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slippipe import model as _m
from slippipe.hzd import double_stance as DSM
from slippipe.hzd.double_stance import DoubleStance, DoubleStanceLaw, double_stance_step
from slippipe.hzd.nonslip import NonslipZeroDynamics

from conftest import truth_steps

TRUTH = (Path(__file__).resolve().parents[1] / "raw" / "sub-sim01" / "ses-01" / "motion"
         / "sub-sim01_ses-01_task-walk_run-01_truth.json")

pytestmark = pytest.mark.skipif(not TRUTH.exists(), reason="the simulated walk is not in raw/")

#: Compiled law vs numpy law: largest difference of the exit state (rad, rad/s, m, m/s) and of the recorded
#: contact forces (body weights). The kernel does the numpy law's operations in another summation order (BLAS
#: products and LAPACK solves of the same matrices), about 1e-16 relative per operation; through the contact solve
#: and some 30 RK4 steps of the stable output dynamics the measured differences are at most 5.3e-12 rad and 8.3e-11
#: BW over the 580 double stances the hzd stage runs on the validated sample trials and 7 public walks (with the
#: default map and with map_double_stance 'measured', ds_squeeze 'trailing load'), 3e-13 rad and 4e-11 BW here.
#: The tolerances sit 100x above those and far below a physical effect (1e-9 rad is a thousandth of a
#: micro-radian); a kernel that drops a term of the law (the feed-forward h'', the torque regularization) misses
#: them by 1e5 or more.
#: A failed double stance is compared bit for bit (the loop runs it again with the numpy law).
TOL_STATE = 1e-9
TOL_FORCE_BW = 1e-8


def _double_stances():
    """``(p, [(DoubleStance, Gait, forces table)])``: the walk's recorded double stances, the single stance after
    each (ended at the model's touchdown, started at the double stance's exit) and the truth's forces over it."""
    p, t, f, steps = truth_steps(TRUTH)
    out = []
    for ds, g, a0, a, b in steps:
        tt = t[a0:a + 1]
        lead = str(f["stance_side"][a])
        trail = "left" if lead == "right" else "right"
        sq = np.linspace(0.0, 1.0, 21)
        tq = tt[0] + sq * ds.duration_s
        cols = [sq]
        for foot in (lead, trail):
            F = np.array(f[f"force_{foot}_N"], dtype=float)
            cols += [np.interp(tq, t, F[:, 0]), np.interp(tq, t, F[:, 1])]
        out.append((ds, g, np.column_stack(cols)))
    return p, out


def _cases():
    """``(p, [(label, q9-, qd9-, DoubleStance, DoubleStanceLaw)])``."""
    p, steps = _double_stances()
    cases = []
    for i, (ds, g, tab) in enumerate(steps[:3]):
        zd = NonslipZeroDynamics(g, p)
        q9, w = np.zeros(9), np.zeros(9)
        q9[:7], w[:7] = g.q(g.theta_minus), g.dq(g.theta_minus)
        q_e, qd_e = ds.exit_state
        xi2_rec = abs(float(_m.mass_matrix(np.r_[q_e, 0.0, 0.0], p)[0, :7] @ qd_e))
        sign = float(np.sign(zd.I_minus) * np.sign(g.delta_theta))
        pre = [(f"{ds.name} x{k:g}", q9, w * (sign * k * xi2_rec / zd.I_minus)) for k in (0.6, 1.0, 1.7)]
        for label, qm, qdm in pre:
            cases.append((label, qm, qdm, ds, DoubleStanceLaw()))
        label, qm, qdm = pre[1]
        pinned = DoubleStance(ds.alpha, ds.duration_s, name=ds.name, forces=tab)
        cases.append((label + " pinned", qm, qdm, pinned, DoubleStanceLaw()))
        load = DoubleStance(ds.alpha, ds.duration_s, name=ds.name, trailing_load=tab[:, [0, 4]])
        cases.append((label + " trailing load", qm, qdm, load, DoubleStanceLaw(trailing_load=True)))
        if i == 0:
            cases.append((label + " replan", qm, qdm, ds, DoubleStanceLaw(replan=True)))
            cases.append((label + " blend", qm, qdm, ds, DoubleStanceLaw(entry="blend")))
            cases.append((label + " mu_s 0.2", qm, qdm, ds, DoubleStanceLaw(mu_s=0.2)))
            # entered ten and twenty times too fast: the closed loop fails (the stance foot's friction cone at 91 %,
            # the trailing foot's at 26 % of the phase; both at the end of a diverging step)
            cases.append((label + " x10", qm, 10.0 * qdm, ds, DoubleStanceLaw()))
            cases.append((label + " x20", qm, 20.0 * qdm, ds, DoubleStanceLaw()))
    return p, cases


def _run_all():
    """Every case's closed loop three ways on the inputs ``double_stance_step`` builds: ``(label, generic, numpy
    lean loop, compiled-law lean loop, body weight)``, each ``(q_e, qdot_e, forces, failure, fraction)``."""
    p, cases = _cases()
    out = []
    real = DSM._closed_loop

    def capture(spec, pp, opts):
        gen = DSM._generic_loop(spec, pp, opts)
        saved = DSM.KERNEL_LAW
        try:
            DSM.KERNEL_LAW = False
            lean = real(spec, pp, opts)
            DSM.KERNEL_LAW = True
            kern = real(spec, pp, opts)
        finally:
            DSM.KERNEL_LAW = saved
        out.append((label, gen, lean, kern, pp.total_mass * pp.gravity))
        return gen

    assert not DSM.GENERIC_LOOP and not DSM.compiled_double_stance()
    DSM._closed_loop = capture
    try:
        for label, qm, qdm, ds, law in cases:
            double_stance_step(qm, qdm, ds, p, law=law)
    finally:
        DSM._closed_loop = real
    return out


@pytest.fixture(scope="module")
def runs():
    return _run_all()


def test_cases_cover_completed_and_failed_double_stances(runs):
    assert len(runs) >= 15
    failures = {r[1][3].split(":")[0] for r in runs if r[1][3]}
    assert sum(1 for r in runs if not r[1][3]) >= 10 and failures == {"stance foot friction cone violated",
                                                                 "swing foot friction cone violated"}, \
        failures
    assert any(0.0 < r[1][4] < 1.0 for r in runs)


def test_numpy_lean_loop_is_the_generic_loop_bit_for_bit(runs):
    for label, gen, lean, _, _ in runs:
        for a, b, what in zip(gen[:3], lean[:3], ("q_exit", "qdot_exit", "forces")):
            assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), (label, what)
        assert (lean[3], lean[4]) == (gen[3], gen[4]), label


def test_compiled_law_matches_up_to_rounding_with_the_same_verdicts(runs):
    worst_x = worst_f = 0.0
    for label, gen, _, kern, weight in runs:
        assert (kern[3], kern[4]) == (gen[3], gen[4]), label
        if gen[3]:  # a failed double stance is run again with the numpy law: the generic loop's failure exactly
            assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(gen[:3], kern[:3])), label
            continue
        assert kern[2].shape == gen[2].shape, label
        worst_x = max(worst_x, float(np.max(np.abs(np.r_[kern[0] - gen[0], kern[1] - gen[1]]))))
        worst_f = max(worst_f, float(np.nanmax(np.abs(kern[2] - gen[2]))) / weight)
    assert worst_x <= TOL_STATE and worst_f <= TOL_FORCE_BW, (worst_x, worst_f)


def test_the_map_step_is_the_same_with_either_loop(runs):
    """``double_stance_step`` itself (exit state, xi2, message) with the lean numpy loop and the generic one."""
    p, cases = _cases()
    label, qm, qdm, ds, law = cases[1]
    saved = DSM.GENERIC_LOOP, DSM.KERNEL_LAW
    try:
        DSM.GENERIC_LOOP = True
        ref = double_stance_step(qm, qdm, ds, p, law=law)
        DSM.GENERIC_LOOP, DSM.KERNEL_LAW = False, False
        lean = double_stance_step(qm, qdm, ds, p, law=law)
    finally:
        DSM.GENERIC_LOOP, DSM.KERNEL_LAW = saved
    assert ref.valid and lean.message == ref.message
    for f in ("q_exit", "qdot_exit", "fn_min", "impulses", "tau_imp"):
        assert np.array_equal(getattr(ref, f), getattr(lean, f)), f
    assert lean.xi2_exit == ref.xi2_exit and lean.exit_error == ref.exit_error
