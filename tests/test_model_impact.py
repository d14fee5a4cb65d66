"""Impact maps at touchdown (paper Eq. 6, 7, 13, 14; model.md §2.5, §6 item 9)."""

import numpy as np
import pytest
from scipy.optimize import brentq

from slippipe.model import (
    A_MATRIX,
    ModelParameterError,
    angular_momentum,
    center_of_mass,
    contact_jacobians,
    contact_vectors,
    energy,
    forward_kinematics,
    from_height_mass,
    impact_map,
    relabel,
)
from slippipe.model.reference import heel_strike_reference

P = from_height_mass(1.75, 70.0)
M = P.total_mass


def touchdown_pose(lean=-0.25, knee=0.05, swing_knee=0.1, swing_ankle=-0.1, stance_ankle=0.15):
    """Pose with the swing foot on the floor ahead of the stance foot (g_sw,y = 0)."""
    q = np.zeros(9)
    q[[0, 1, 4, 5, 6]] = [lean, knee, swing_knee, swing_ankle, stance_ankle]
    q[2] = q[0] + q[1] - 0.05

    def clearance(q4):
        qq = q.copy()
        qq[3] = q4
        return contact_vectors(qq, P)[1][1]

    q[3] = brentq(clearance, 0.0, 0.8)
    return q


def heel_strike_velocity(q, v_com=(1.2, -0.05), v_heel=(0.1, -0.3)):
    """Minimum-norm qdot with the given COM and swing-contact velocities (m/s), stance foot
    at rest and HAT not rotating: a physical pre-impact state of walking at 1.2 m/s."""
    J_com = np.array([center_of_mass(q, np.eye(9)[k], P)[1] for k in range(9)]).T
    E, _ = contact_jacobians(q, np.zeros(9), P)
    rows = np.vstack([J_com, E[2:], E[:2], np.concatenate([A_MATRIX[2], [0, 0]])])
    return np.linalg.pinv(rows) @ np.concatenate([v_com, v_heel, [0, 0], [0]])


def physical_states():
    rng = np.random.default_rng(5)
    for _ in range(8):
        q = touchdown_pose(lean=rng.uniform(-0.35, -0.15), knee=rng.uniform(0.0, 0.2),
                           swing_knee=rng.uniform(0.0, 0.2), swing_ankle=rng.uniform(-0.2, 0.1))
        qd = heel_strike_velocity(q, v_com=(rng.uniform(0.8, 1.5), rng.uniform(-0.2, 0.0)),
                                  v_heel=(rng.uniform(-0.1, 0.2), rng.uniform(-0.5, -0.1)))
        yield q, qd


def momentum_checks(q, qdm, res):
    """Delta P = impulse sum; angular momentum about the new contact point changes
    only by the trailing impulse's moment."""
    qdp = res.qdot_plus_prelabel
    dP = M * (center_of_mass(q, qdp, P)[1] - center_of_mass(q, qdm, P)[1])
    imp = res.impulses
    scale = np.max(np.abs(imp))
    assert np.allclose(dP, imp[:2] + imp[2:], atol=1e-12 * scale)  # [prototype 4e-14]
    pts = forward_kinematics(q, P)
    C_sw, C_st = pts["contact_sw"], pts["contact_st"]
    dH = angular_momentum(q, qdp, P, C_sw) - angular_momentum(q, qdm, P, C_sw)
    moment = (C_st - C_sw)[0] * imp[1] - (C_st - C_sw)[1] * imp[0]
    assert dH == pytest.approx(moment, abs=1e-12 * scale)  # [prototype 1e-13]


def test_heel_strike_physical_state():
    # model.md §6 item 9 on a walking heel strike (1.2 m/s, heel down 0.3 m/s):
    # E_sw qdot+ = 0, H_Csw conserved, Delta P = impulse, KE decreases, impulse
    # in the friction cone (mu = 0.6, dry shoe), trailing foot lifts off -> S1.
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    res = impact_map(q, qdm, P, mu=0.6)
    assert res.valid, res.message
    assert (res.leading, res.trailing, res.mode_after, res.relabeled) == ("stick", "free", "S1", True)
    E, _ = contact_jacobians(q, qdm, P)
    qdp = res.qdot_plus_prelabel
    assert np.max(np.abs(E[2:] @ qdp)) < 1e-12 * np.max(np.abs(qdm))
    assert qdp[8] > 0.0  # trailing foot lifts off
    momentum_checks(q, qdm, res)
    dFx, dFn = res.impulses[2:]
    assert dFn > 0 and abs(dFx) <= 0.6 * dFn and abs(dFx) / dFn < 0.2  # RCOF-like ratio well inside
    assert np.array_equal(res.impulses[:2], [0.0, 0.0])
    assert res.kinetic_energy_change < 0
    # same as the plain-numpy reference of Eq. 6
    qdp_ref, imp_ref = heel_strike_reference(q, qdm, P)
    assert np.allclose(qdp, qdp_ref, atol=1e-10) and np.allclose(res.impulses[2:], imp_ref, atol=1e-9)
    # relabeled state: q+ = relabel(q-), new stance foot at rest, phi0 convention
    q_rel, qd_rel = relabel(q, qdp, P, phi0_sw=res.phi0_st_after)
    assert np.allclose(res.q_plus, q_rel, atol=1e-15) and np.allclose(res.qdot_plus, qd_rel, atol=1e-15)
    assert np.allclose(res.qdot_plus[7:], 0.0, atol=1e-12)
    assert res.phi0_st_after == pytest.approx((A_MATRIX @ q[:7])[5])
    assert res.q_plus[7] == pytest.approx(forward_kinematics(q, P)["contact_sw"][0], abs=1e-12)
    # KE before/after from the model energy function
    T0, _ = energy(q, qdm, P)
    T1, _ = energy(q, qdp, P)
    assert T1 - T0 == pytest.approx(res.kinetic_energy_change, rel=1e-10)


def test_physical_states_cone_and_energy():
    # Several walking touchdowns: each is a consistent non-slip heel strike for
    # mu = 0.6, with KE loss and the momentum balance.
    for q, qdm in physical_states():
        res = impact_map(q, qdm, P, mu=0.6)
        assert res.valid and res.leading == "stick", res.message
        dFx, dFn = res.impulses[2:]
        assert dFn > 0 and abs(dFx) <= 0.6 * dFn
        assert res.kinetic_energy_change <= 0.0
        momentum_checks(q, qdm, res)


def test_impulsive_torques_keep_momentum_balance_and_linear_map():
    """Impulsive joint torques are internal: the momentum balances still hold (a physics check).

    The last three asserts are *consistency checks*, not checks of physics: ``delta``, ``delta_tau`` and
    ``impulse_map`` are the matrices the impact map itself computes its result with, so they confirm
    that the returned fields agree with each other (and that tau = 0 gives the same ``delta``), not that
    the map is right. The physics is checked by ``momentum_checks`` here and in the tests above.
    """
    # M_imp = B tau is internal: Delta P and H_Csw balances still hold; the
    # result's delta / delta_tau reproduce the map (it is linear in qdot-, tau).
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    tau = np.array([0.2, -0.1, 0.15, 0.05, 0.3, 0.1])
    res = impact_map(q, qdm, P, mu=0.6, tau_imp=tau)
    assert res.valid, res.message
    momentum_checks(q, qdm, res)
    assert np.allclose(res.delta @ qdm + res.delta_tau @ tau, res.qdot_plus_prelabel, atol=1e-13)
    assert np.allclose(res.impulse_map @ np.concatenate([qdm, tau]), res.impulses, atol=1e-12)
    base = impact_map(q, qdm, P, mu=0.6)
    assert np.allclose(base.delta, res.delta, atol=1e-14)


def test_slip_impact_on_low_friction_floor():
    # mu = 0.02 (soap film): the sticking impulse leaves the cone, the foot slides
    # with dF_x = -mu s dF_n; s is that of the pre-impact heel velocity (+0.1 m/s)
    # and the post-impact slip velocity keeps it; KE decreases; -> S3.
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    res = impact_map(q, qdm, P, mu=0.02)
    assert res.valid, res.message
    assert (res.leading, res.trailing, res.mode_after) == ("slide", "free", "S3")
    s = res.slip_sign[1]
    assert s == 1.0
    dFx, dFn = res.impulses[2:]
    assert dFn > 0 and dFx == pytest.approx(-0.02 * s * dFn, rel=1e-14)
    E, _ = contact_jacobians(q, qdm, P)
    v = E[2:] @ res.qdot_plus_prelabel
    assert abs(v[1]) < 1e-12 and s * v[0] > 0
    assert res.qdot_plus[7] == pytest.approx(v[0], rel=1e-12) and abs(res.qdot_plus[8]) < 1e-12
    assert res.kinetic_energy_change < 0
    momentum_checks(q, qdm, res)
    # the 2-vs-4-row rule: the sticking map would need |dF_x| > mu dF_n here
    stick = impact_map(q, qdm, P, mu=0.02, leading="stick")
    assert not stick.valid and "friction cone" in stick.message


def test_four_row_rule_and_trailing_slip():
    # A plantar-flexing impulsive torque at the stance ankle (tau on q7) drives
    # the trailing foot into the floor in the 2-row map (ydot+ < 0), so the rule
    # constrains it: 4 rows (S2) when its impulse is in the cone, else the
    # trailing foot slides (S4 case (i) with the new stance sticking).
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    tau = np.zeros(6)
    tau[5] = -0.3
    free = impact_map(q, qdm, P, mu=0.8, tau_imp=tau, trailing="free")
    assert not free.valid and free.qdot_plus_prelabel[8] < 0
    res = impact_map(q, qdm, P, mu=0.8, tau_imp=tau)
    assert res.valid, res.message
    assert (res.trailing, res.leading, res.mode_after) == ("stick", "stick", "S2")
    assert res.impulses[1] > 0 and res.impulses[3] > 0
    E, _ = contact_jacobians(q, qdm, P)
    assert np.max(np.abs(E @ res.qdot_plus_prelabel)) < 1e-12
    momentum_checks(q, qdm, res)
    tau[5] = -0.1
    res = impact_map(q, qdm, P, mu=0.8, tau_imp=tau)
    assert res.valid, res.message
    assert (res.trailing, res.leading, res.mode_after, res.relabeled) == ("slide", "stick", "S4i", True)
    s = res.slip_sign[0]
    assert res.impulses[0] == pytest.approx(-0.8 * s * res.impulses[1], rel=1e-14)
    assert s * res.qdot_plus_prelabel[7] > 0
    momentum_checks(q, qdm, res)


def test_leading_slip_with_trailing_down_keeps_labels():
    # S4 case (i) of the paper: the non-slipping (trailing) leg stays the stance leg.
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    res = impact_map(q, qdm, P, mu=0.02, leading="slide", trailing="stick")
    assert (res.relabeled, res.mode_after) == (False, "S4i")
    assert np.array_equal(res.q_plus, q) and res.phi0_st_after == 0.0
    assert res.impulses[2] == pytest.approx(-0.02 * res.slip_sign[1] * res.impulses[3], rel=1e-14)
    momentum_checks(q, qdm, res)
    assert res.kinetic_energy_change < 0


def test_invalid_pre_impact_states_and_options():
    q = touchdown_pose()
    qdm = heel_strike_velocity(q)
    lifted = q.copy()
    lifted[3] += 0.05
    res = impact_map(lifted, qdm, P, mu=0.6)
    assert not res.valid and "from the floor" in res.message
    res = impact_map(q, heel_strike_velocity(q, v_heel=(0.1, 0.3)), P, mu=0.6)
    assert not res.valid and "moves up" in res.message
    with pytest.raises(ModelParameterError, match="relabel"):
        impact_map(q, qdm, P, mu=0.6, relabel=False)
    with pytest.raises(ModelParameterError, match="trailing"):
        impact_map(q, qdm, P, mu=0.6, trailing="lift")
    with pytest.raises(ModelParameterError, match=">= 0"):
        impact_map(q, qdm, P, mu=-1.0)
