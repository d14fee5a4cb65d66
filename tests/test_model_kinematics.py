"""Forward kinematics, contact Jacobians and relabeling (model.md §1, §6 item 8)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from slippipe.model import (
    POINT_NAMES,
    RELABEL_MATRIX,
    absolute_angles,
    contact_jacobians,
    contact_vectors,
    foot_circle_points,
    forward_kinematics,
    from_height_mass,
    relabel,
)
from slippipe.model.reference import swing_contact_jacobian_reference

P = from_height_mass(1.75, 70.0)


def states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield np.concatenate([rng.uniform(-1.2, 1.2, 7), rng.normal(0, 0.5, 2)]), rng.normal(0, 2, 9)


def test_upright_pose_at_zero():
    # model.md §1.1: at q = 0 every frame is aligned with the world (upright standing).
    pts = forward_kinematics(np.zeros(9), P)
    assert set(pts) == set(POINT_NAMES)
    R, cx, cy = P.foot_radius, P.foot_centre_x, P.foot_centre_y
    assert np.allclose(pts["circle_centre_st"], [0.0, R], atol=1e-15)
    assert np.allclose(pts["contact_st"], [0.0, 0.0], atol=1e-15)
    assert np.allclose(pts["ankle_st"], [-cx, R - cy], atol=1e-15)
    assert np.allclose(pts["knee_st"], pts["ankle_sw"] + [0.0, P.shank_length], atol=1e-15)
    assert np.allclose(pts["ankle_st"], pts["ankle_sw"], atol=1e-15)  # legs coincide
    assert np.allclose(pts["contact_sw"], [0.0, 0.0], atol=1e-15)
    assert np.allclose(pts["shoulder"], pts["hip"] + [0.0, P.hat_length], atol=1e-15)
    assert np.allclose(pts["heel_st"], pts["ankle_st"] + [P.heel_x, P.heel_y], atol=1e-15)
    assert pts["toe_st"][0] > pts["ankle_st"][0] > pts["heel_st"][0]


def test_segment_lengths_and_batching():
    qs = np.array([q for q, _ in states(50, 1)])
    pts = forward_kinematics(qs, P)
    d = lambda a, b: np.linalg.norm(pts[a] - pts[b], axis=-1)  # noqa: E731
    for a, b, length in (("knee_st", "ankle_st", P.shank_length), ("hip", "knee_st", P.thigh_length),
                         ("hip", "knee_sw", P.thigh_length), ("knee_sw", "ankle_sw", P.shank_length),
                         ("circle_centre_st", "contact_st", P.foot_radius),
                         ("circle_centre_sw", "contact_sw", P.foot_radius),
                         ("hip", "com_hat", P.hat_com), ("knee_st", "com_shank_st", P.shank_com)):
        assert np.allclose(d(a, b), length, rtol=1e-13), (a, b)
    assert np.allclose(d("ankle_st", "circle_centre_st"), np.hypot(P.foot_centre_x, P.foot_centre_y), rtol=1e-13)
    single = forward_kinematics(qs[7], P)
    for k in POINT_NAMES:
        assert np.array_equal(single[k], pts[k][7])
    # contact point lies at height y_s; g_sw,y is the swing clearance
    assert np.allclose(pts["contact_st"][:, 1], qs[:, 8], atol=1e-15)
    for q in qs[:5]:
        _, g_sw = contact_vectors(q, P)
        assert g_sw[1] == pytest.approx(forward_kinematics(q, P)["contact_sw"][1], abs=1e-14)


def test_foot_circle_points():
    q = next(states(1, 2))[0]
    pts = forward_kinematics(q, P)
    arc = foot_circle_points(q, P, foot="sw", angles=np.linspace(-1, 1, 9))
    assert np.allclose(np.linalg.norm(arc - pts["circle_centre_sw"], axis=1), P.foot_radius, rtol=1e-13)
    # angle 0 in the foot frame is the sole point below the centre; at q = 0 it is the contact
    assert np.allclose(foot_circle_points(np.zeros(9), P, angles=[0.0])[0], [0.0, 0.0], atol=1e-15)


def test_rolling_phi0_convention():
    # x_o = x_s - R (beta_SF - phi0): with phi0 = beta_SF at touchdown, the contact
    # abscissa equals x_s (model.md §1.3); phi0 only shifts x.
    q = next(states(1, 3))[0]
    b_sf = absolute_angles(q)[6]
    pts = forward_kinematics(q, P, phi0_st=b_sf)
    assert pts["contact_st"][0] == pytest.approx(q[7], abs=1e-15)
    shifted = forward_kinematics(q, P, phi0_st=b_sf + 0.1)
    assert np.allclose(shifted["hip"] - pts["hip"], [0.1 * P.foot_radius, 0.0], atol=1e-15)


def test_contact_jacobians_are_derivatives_of_g():
    # E_all = dg/dq (central difference, h = 1e-6: error ~1e-10) and the
    # reference formulas; Edot qdot by differencing E along qdot.
    h = 1e-6
    for q, qd in states(20, 4):
        E, edq = contact_jacobians(q, qd, P)
        fd = np.empty((4, 9))
        for k in range(9):
            e = np.zeros(9)
            e[k] = h
            gp = np.concatenate(contact_vectors(q + e, P))
            gm = np.concatenate(contact_vectors(q - e, P))
            fd[:, k] = (gp - gm) / (2 * h)
        assert np.allclose(E, fd, atol=1e-8)
        assert np.array_equal(E[:2], np.hstack([np.zeros((2, 7)), np.eye(2)]))
        Er, edr = swing_contact_jacobian_reference(q, qd, P)
        assert np.allclose(E[2:], Er, atol=1e-14) and np.allclose(edq[2:], edr, atol=1e-13)
        Ep, _ = contact_jacobians(q + h * qd, qd, P)
        Em, _ = contact_jacobians(q - h * qd, qd, P)
        assert np.allclose((Ep - Em) / (2 * h) @ qd, edq, atol=1e-7)
        assert np.array_equal(edq[:2], [0.0, 0.0])


def test_e_sw_is_material_contact_point_velocity():
    # Rolling without slip: the swing foot's material contact point moves with
    # v = Odot_w + betadot_WF x (C - O_w) = Odot_w + betadot_WF (R, 0) = E_sw qdot.
    h = 1e-6
    for q, qd in states(10, 5):
        Op = forward_kinematics(q + h * qd, P)["circle_centre_sw"]
        Om = forward_kinematics(q - h * qd, P)["circle_centre_sw"]
        bd_wf = absolute_angles(qd)[5]
        v = (Op - Om) / (2 * h) + bd_wf * np.array([P.foot_radius, 0.0])
        E, _ = contact_jacobians(q, qd, P)
        assert np.allclose(E[2:] @ qd, v, atol=1e-8)


# old point -> new point name after the leg swap
SWAP = {
    "circle_centre_st": "circle_centre_sw", "contact_st": "contact_sw", "ankle_st": "ankle_sw",
    "heel_st": "heel_sw", "toe_st": "toe_sw", "knee_st": "knee_sw", "hip": "hip", "shoulder": "shoulder",
    "com_shank_st": "com_shank_sw", "com_thigh_st": "com_thigh_sw", "com_hat": "com_hat",
    "com_foot_st": "com_foot_sw", "com": "com",
}
SWAP.update({v: k for k, v in SWAP.items()})


def test_relabel_is_involution_and_maps_poses():
    # model.md §6 item 8: T^2 = I (exact integers), body poses after relabel equal
    # the permuted poses before [prototype 1e-16]: 1e-12 m; twice returns q_e.
    assert np.array_equal(RELABEL_MATRIX @ RELABEL_MATRIX, np.eye(7))
    for q, qd in states(20, 6):
        phi_st, phi_sw = 0.13, -0.27
        q1, qd1 = relabel(q, qd, P, phi0_st=phi_st, phi0_sw=phi_sw)
        before = forward_kinematics(q, P, phi0_st=phi_st)
        after = forward_kinematics(q1, P, phi0_st=phi_sw)
        for name, new_name in SWAP.items():
            assert np.allclose(after[new_name], before[name], atol=1e-12), name
        # absolute angles are permuted: SS<->WS, ST<->WT, HAT, WF<->SF
        b0, b1 = absolute_angles(q), absolute_angles(q1)
        assert np.allclose(b1, b0[[4, 3, 2, 1, 0, 6, 5]], atol=1e-14)
        # velocities: every point keeps its velocity (difference FK along qdot)
        h = 1e-6
        v_before = (forward_kinematics(q + h * qd, P, phi0_st=phi_st)["toe_sw"]
                    - forward_kinematics(q - h * qd, P, phi0_st=phi_st)["toe_sw"]) / (2 * h)
        v_after = (forward_kinematics(q1 + h * qd1, P, phi0_st=phi_sw)["toe_st"]
                   - forward_kinematics(q1 - h * qd1, P, phi0_st=phi_sw)["toe_st"]) / (2 * h)
        assert np.allclose(v_after, v_before, atol=1e-8)
        # q_s new = g_sw old, and twice returns the original state
        assert np.allclose(q1[7:], contact_vectors(q, P, phi0_st=phi_st, phi0_sw=phi_sw)[1], atol=1e-15)
        q2, qd2 = relabel(q1, qd1, P, phi0_st=phi_sw, phi0_sw=phi_st)
        assert np.allclose(q2, q, atol=1e-13) and np.allclose(qd2, qd, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    q=arrays(np.float64, 9, elements=st.floats(-3.0, 3.0)),
    qd=arrays(np.float64, 9, elements=st.floats(-10.0, 10.0)),
    phi=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_relabel_twice_is_identity_property(q, qd, phi):
    # Any state: relabeling twice (with the phi0 swap) returns it, to rounding
    # of the x_s round trip (|x| <~ 5 m: 1e-12 m) and of E_sw qdot (1e-11).
    q1, qd1 = relabel(q, qd, P, phi0_st=phi[0], phi0_sw=phi[1])
    q2, qd2 = relabel(q1, qd1, P, phi0_st=phi[1], phi0_sw=phi[0])
    assert np.allclose(q2, q, rtol=0, atol=1e-12) and np.allclose(qd2, qd, rtol=0, atol=1e-11)
