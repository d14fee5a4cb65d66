"""The skating scenario of ``slippipe simulate`` (issue 14) and the controller pieces built for it.

No periodic closed-loop gait on ice was found (``scenarios.SKATING_REFUSAL``, raw/README.md "Skating"), so
the scenario is refused, for every mu, without writing anything. What was built and is checked here:

* the phase with a slip term, ``theta = -(q1 + q2/2) + k (x_s - x_s,lift-off)``: the single-stance
  decoupling matrix ``L_g L_f h`` of a sliding stance foot (S3) changes sign in mid-stance on the walking
  template with ``k = 0`` (the zero dynamics are singular there) and keeps one sign with ``k = 1.16`` rad/m
  (about one over the leg length: the phase follows the hip over the floor);
* while the stance foot sticks the slip term is the constant 0: the closed loop with ``k = 1.16`` is the
  walking one to rounding (the lift-off reference ``x_s,lift-off`` is bookkept per stance);
* the speed feedback's swing-hip offset and its phase derivatives (finite differences);
* closed-loop consistent slip outcomes: on ice, without them a sliding foot keeps its slip sign after its
  velocity has reversed (friction then pushes along the slide); with them it does not (slow);
* the lift-off blend with the slip phase still walks on the dry floor (slow).
"""

from __future__ import annotations

import numpy as np
import pytest

from slippipe.model import from_height_mass
from slippipe.simulate import simulate_trial
from slippipe.simulate import hybrid as H
from slippipe.simulate.scenarios import SimulationError
from slippipe.simulate.template import GaitDesign, design_template

#: The walk scenario's template design at 1.75 m (scenarios._DESIGNS["walk"]).
WALK = dict(speed_m_s=1.32, double_stance_fraction=0.31, hip_offset=-0.5)
#: The slip-term gain used in the measurements of SKATING_REFUSAL, rad/m.
K_SLIP = 1.16


@pytest.fixture(scope="module")
def walk():
    p = from_height_mass(1.75, 70.0)
    tp = design_template(p, GaitDesign(**WALK))
    return p, tp


@pytest.mark.parametrize("mu", [None, 0.03, 0.05, 0.1])
def test_skating_is_refused_with_the_measured_reason_and_writes_nothing(tmp_path, mu):
    with pytest.raises(SimulationError, match=r"^skating: not generated: no periodic closed-loop gait on ice.*"
                                              r"S4ii.*not regulated.*gait profile"):
        simulate_trial("skating", tmp_path, mu=mu)
    assert not any(tmp_path.iterdir())


def _decoupling_dets(p, tp, k):
    """det(L_g L_f h) of a sliding stance (S3, mu 0.05, slip sign -1 and +1) and of S1 on the template's
    single stance (every 20th sample), with the phase gain k."""
    vc = H.build_constraints(tp, phase_slip_gain_rad_per_m=k)
    ss = np.where(tp.time >= tp.double_stance_s)[0][::20]
    qd_all = np.gradient(tp.q, tp.time, axis=0)
    span = vc.theta_minus - vc.theta_plus
    plant = H._Plant(p, vc, 400.0, 40.0)
    out = {}
    for key, mode, sign in (("S1", ("stick", "free"), 0.0), ("S3+", ("slide", "free"), 1.0),
                            ("S3-", ("slide", "free"), -1.0)):
        m = H._Mode(mode[0], mode[1], s_st=sign, mu_st=0.05, mu_sw=0.05)
        d = []
        for i in ss:
            q, qd = tp.q[i], qd_all[i].copy()
            qd[7:] = 0.0
            _, A, _, _ = plant.affine(q, qd, m)
            s = (float(vc.c @ q) - vc.theta_plus) / span
            _, hs, _ = H._bezier_extrap(vc.single, s)
            J = H._H0 - np.outer(hs / span, vc.c)
            d.append(np.linalg.det(J @ A))
        out[key] = np.array(d)
    return out


def test_slip_term_in_the_phase_keeps_the_sliding_stance_decoupling_regular(walk):
    """Measured on the walk template: with k = 0 det(S3) / mean|det(S1)| runs from +24 to -17 (a zero in
    mid-stance, for either slip direction); with k = 1.16 rad/m it stays in 21-31. The bounds below ask for
    one sign and a spread of less than a factor 2 (min/max > 0.5; measured 0.69-0.72)."""
    p, tp = walk
    d0 = _decoupling_dets(p, tp, 0.0)
    for key in ("S3+", "S3-"):
        assert d0[key].min() < 0.0 < d0[key].max(), (key, d0[key])
    dk = _decoupling_dets(p, tp, K_SLIP)
    # in S1 the slip coordinate is fixed: the decoupling matrix does not depend on k
    np.testing.assert_allclose(dk["S1"], d0["S1"], rtol=1e-9)
    for key in ("S3+", "S3-"):
        a = np.abs(dk[key])
        assert np.all(np.sign(dk[key]) == np.sign(dk[key][0])), (key, dk[key])
        assert a.min() / a.max() > 0.5, (key, dk[key])
        # and it is far from singular on the scale of the sticking stance's matrix
        assert a.min() > 5.0 * np.abs(d0["S1"]).mean(), (key, a.min(), np.abs(d0["S1"]).mean())


def test_slip_term_changes_nothing_while_the_stance_foot_sticks(walk):
    """Dry floor, 0.8 s: the first double stance, the first single stance (stance contact at x = 0), the
    touchdown at 0.50 s and the second single stance, whose stance contact is 0.6 m ahead: there the phase
    needs the lift-off reference x_s,lift-off (without it theta would be off by k x_s = 0.7 rad). The two
    closed loops agree to rounding (1e-9 rad), and the events to the same times."""
    p, tp = walk
    runs = []
    for k in (0.0, K_SLIP):
        vc = H.build_constraints(tp, phase_slip_gain_rad_per_m=k)
        runs.append(H.simulate_hybrid(p, vc, tp, floor=H.Floor(), duration_s=0.8, dt_s=0.002))
    a, b = runs
    assert a.outcome == b.outcome == "completed", (a.message, b.message)
    strikes = [e for e in a.events if e["kind"] == "foot_strike"]
    assert len(strikes) == 1 and strikes[0]["x_contact_m"] > 0.5
    assert any(m == "S1" for m, t in zip(a.mode, a.time) if t > strikes[0]["time"] + 0.1)
    np.testing.assert_allclose(b.q, a.q, atol=1e-9)
    np.testing.assert_allclose(b.u, a.u, atol=1e-6 * p.total_mass)
    assert [(e["kind"], round(e["time"], 9)) for e in b.events] == [(e["kind"], round(e["time"], 9))
                                                                  for e in a.events]


@pytest.mark.slow  # about 7 s
def test_liftoff_blend_with_the_slip_phase_walks_on_the_dry_floor(walk):
    """The controller tried on ice (slip phase k = 1.16 rad/m, lift-off blend 0.1 s, trailing-foot sliding
    impacts) still walks on the dry floor: three steps of 0.499 s (measured; the walking controller's are
    0.505 s), within the subject's strength (measured 4.25 N*m/kg of 5)."""
    p, tp = walk
    vc = H.build_constraints(tp, phase_slip_gain_rad_per_m=K_SLIP)
    log = H.simulate_hybrid(p, vc, tp, floor=H.Floor(), duration_s=1.85, dt_s=0.002, liftoff_blend_s=0.1,
                            trailing_slide_impacts=True)
    assert log.outcome == "completed", log.message
    t = [e["time"] for e in log.events if e["kind"] == "foot_strike"]
    assert len(t) == 3
    steps = np.diff([0.0] + t)[1:]
    assert np.ptp(steps) < 0.003, steps
    assert np.max(np.abs(log.u)) < H.TORQUE_LIMIT_NM_PER_KG * p.total_mass
    assert not any(e["kind"] == "slip_start" for e in log.events)


def test_speed_feedback_offset_and_its_phase_derivatives():
    """h + dq4 S(s) on the swing hip only; S rises smoothly from s = 0.2 to 1; the derivatives agree with
    central differences (1e-6 and 1e-4)."""
    h0, z = np.arange(6.0), np.zeros(6)
    dq4 = 0.17
    eps = 1e-5
    for s in (0.1, 0.35, 0.6, 0.93, 1.2):
        h, hs, hss = H._add_swing_offset(h0, z, z, s, dq4)
        assert np.all(np.delete(h - h0, 2) == 0) and np.all(np.delete(hs, 2) == 0) and np.all(np.delete(hss, 2) == 0)
        hp = H._add_swing_offset(h0, z, z, s + eps, dq4)
        hm = H._add_swing_offset(h0, z, z, s - eps, dq4)
        np.testing.assert_allclose(hs[2], (hp[0][2] - hm[0][2]) / (2 * eps), atol=1e-6)
        np.testing.assert_allclose(hss[2], (hp[1][2] - hm[1][2]) / (2 * eps), atol=1e-4)
    assert H._add_swing_offset(h0, z, z, 0.2, dq4)[0][2] == h0[2]
    assert H._add_swing_offset(h0, z, z, 1.0, dq4)[0][2] == pytest.approx(h0[2] + dq4)


#: A slow, short-stepped design of the skating search (raw/README.md, Skating) and its controller.
ICE = dict(speed_m_s=0.5694, step_length_m=0.3838, double_stance_fraction=0.4073, hip_offset=-0.6383,
           pitch_strike_rad=0.1771, pitch_off_rad=-0.2359, hip_bob_m=0.0049, clearance_m=0.0684,
           heel_velocity_m_s=(-0.0577, -0.05), trunk_lean_rad=-0.0169)
ICE_CONTROL = dict(liftoff_blend_s=0.1325, trailing_slide_impacts=True, glide_double_stance=True,
                   speed_feedback=(0.62, -0.3))

_STATES = {"S1": ("stick", "free"), "S3": ("slide", "free"), "S2": ("stick", "stick"), "S4i": ("stick", "slide"),
           "S4ii": ("slide", "slide"), "('slide', 'stick')": ("slide", "stick")}


def _friction_along_slide(log, p):
    """(sliding samples, samples whose friction force points along the slip velocity, largest such |v|)."""
    from slippipe.model import contact_jacobians

    n = along = 0
    worst = 0.0
    for q, qd, F, m in zip(log.q, log.qdot, log.forces, log.mode):
        E, _ = contact_jacobians(q, qd, p)
        v = E @ qd
        for j, state in enumerate(_STATES[m]):
            if state == "slide" and abs(v[2 * j]) > 1e-3 and F[2 * j + 1] > 1.0:
                n += 1
                if F[2 * j] * v[2 * j] > 0:
                    along += 1
                    worst = max(worst, abs(v[2 * j]))
    return n, along, worst


@pytest.mark.slow  # about 30 s: two 2 s closed loops on ice
def test_consistent_slip_outcomes_keep_friction_against_the_slide():
    """Coulomb: on a sliding foot F_x opposes the slip velocity. Measured on uniform mu 0.05, 2 s: with the
    open-loop slip outcomes 350 of 998 sliding samples (|v| > 1 mm/s) have F_x along the slide, up to
    0.67 m/s (a foot whose velocity reversed keeps its slip sign, and the friction then drives it); with
    consistent_slip_sign 5 of 438, all below 1.6 mm/s (one RK step at a mode switch). Asserted: more than
    10 % without; at most 2 % and below 1 cm/s with."""
    p = from_height_mass(1.75, 70.0)
    tp = design_template(p, GaitDesign(**ICE))
    vc = H.build_constraints(tp, phase_slip_gain_rad_per_m=0.8987)
    out = {}
    for css in (False, True):
        log = H.simulate_hybrid(p, vc, tp, floor=H.Floor(mu=0.05), duration_s=2.0, dt_s=0.002,
                                consistent_slip_sign=css, **ICE_CONTROL)
        out[css] = _friction_along_slide(log, p)
    n, along, _ = out[False]
    assert n > 300 and along > 0.1 * n, out[False]
    n, along, worst = out[True]
    assert n > 300 and along <= 0.02 * n and worst < 0.01, out[True]
