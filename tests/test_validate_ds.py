"""Double stance that completes on measured data: the contact-consistent law in the hybrid loop, the touchdown end point.

docs/validate.md ("Double stance") has the measurement on the public walks behind these choices.
"""

import numpy as np
import pytest

from slippipe.control.constraints import DEFAULT_C, VirtualConstraint
from slippipe.control.hybrid import HybridOptions, PhaseSpec, simulate_hybrid
from slippipe.model import contact_vectors, project_to_constraints
from slippipe.validation.run import touchdown_end_point

from .test_controllers import P

WEIGHT = P.total_mass * P.gravity


def _ds_spec(alpha, q0, qd0, T=0.12, law="qp"):
    vc = VirtualConstraint(H0=np.eye(7), c=DEFAULT_C, alpha=alpha, theta_plus=0.0, theta_minus=T,
                           parametrization="time", phase="S2_00", mode="S2")
    return PhaseSpec(name="S2_00", kind="S2", mode="S2", t_start=0.0, t_end=T, stance_side="left", constraint=vc,
                     q0=q0, qdot0=qd0, torque_weights=np.full(6, 1e-4), law=law)


def _symmetric_ds():
    q = np.r_[0.25, 0.1, 0.35, -0.35, 0.1, 0.45, -0.25, 0.0, 0.0]
    qd = np.r_[-0.8, 0.2, -0.4, 0.4, -0.3, 0.3, 0.2, 0.0, 0.0]
    return project_to_constraints(q, qd, P, mode="S2")


def test_inconsistent_double_stance_completes_with_physical_forces():
    """A 7-joint reference that does not close the chain (like a measured double stance with heel rise):
    the qp law completes the phase with both feet on the floor, F_n >= 0 and |F_x| <= mu_s F_n throughout,
    and reports its residual."""
    q0, qd0 = _symmetric_ds()
    T = 0.12
    alpha = np.tile(q0[:7, None], (1, 6)) + np.outer(qd0[:7], np.linspace(0, T, 6))
    alpha[4, 2:] += np.array([0.1, 0.25, 0.4, 0.5])  # trailing knee flexes like a push-off with heel rise
    alpha[5, 2:] -= np.array([0.1, 0.2, 0.3, 0.35])
    res = simulate_hybrid([_ds_spec(alpha, q0, qd0, T)], P, options=HybridOptions(dt=2e-3, mu_s=0.8))
    rec = res.phases[0]
    assert rec.status == "ok", rec.failure
    for i in (0, 1):
        fx, fn = res.forces[:, 2 * i], res.forces[:, 2 * i + 1]
        assert np.all(fn >= -1e-6 * WEIGHT)
        assert np.all(np.abs(fx) <= 0.8 * fn + 1e-6 * WEIGHT)
    # both feet stay on the floor (the model's chain is closed all along)
    for q in res.q:
        g_st, g_sw = contact_vectors(q, P, phi0_st=0.0, phi0_sw=0.0)
        assert abs(g_st[1]) < 1e-9 and abs(g_sw[1]) < 1e-9
    assert rec.tracking_rms > 0 and np.isfinite(rec.output_rms)
    assert np.degrees(rec.output_rms) < 10.0  # the compromise stays near the reference


def test_touchdown_end_point_puts_the_swing_circle_on_the_floor():
    q = np.r_[-0.3, 0.05, -0.25, 0.35, 0.2, 0.05, 0.1]
    for lift in (-0.03, 0.0, 0.04):  # the swing circle below, on and above the floor
        qq = q.copy()
        qq[4] += 4 * lift  # swing knee changes the clearance
        adj, clearance = touchdown_end_point(qq, P)
        qe = np.zeros(9)
        qe[:7] = qq
        assert clearance == pytest.approx(contact_vectors(qe, P)[1][1], abs=1e-12)
        qe[:7] = adj
        assert abs(contact_vectors(qe, P)[1][1]) < 1e-10
        np.testing.assert_array_equal(adj[[0, 1, 2, 6]], qq[[0, 1, 2, 6]])  # stance leg and trunk untouched
        if abs(clearance) > 1e-9:
            assert np.linalg.norm(adj - qq) > 0
