"""Double stance that completes on measured data: the contact-consistent law in the hybrid loop; touchdown helpers.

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


def test_trailing_foot_unloads_by_the_recorded_toe_off():
    """unload_swing: the trailing foot's F_n stays below m g (1 - s) and vanishes at the recorded lift-off."""
    import dataclasses

    q0, qd0 = _symmetric_ds()
    T = 0.12
    alpha = np.tile(q0[:7, None], (1, 6)) + np.outer(qd0[:7], np.linspace(0, T, 6))
    spec = dataclasses.replace(_ds_spec(alpha, q0, qd0, T), unload_swing=True)
    res = simulate_hybrid([spec], P, options=HybridOptions(dt=2e-3, mu_s=0.8))
    assert res.phases[0].status == "ok", res.phases[0].failure
    s = (res.time - res.time[0]) / T
    assert np.all(res.forces[:, 3] <= WEIGHT * (1 - s) + 1e-6 * WEIGHT)
    assert abs(res.forces[-1, 3]) < 1e-6 * WEIGHT
    free = simulate_hybrid([_ds_spec(alpha, q0, qd0, T)], P, options=HybridOptions(dt=2e-3, mu_s=0.8))
    assert free.forces[-1, 3] > 0.05 * WEIGHT  # without the cap the trailing foot is still loaded at s = 1


def test_touchdown_impulses_stay_in_the_friction_cone():
    """A single stance ending in a strike, then a double stance: the ankle impulses keep both feet's impulses
    physical (normal >= 0, inside the cone), so the impact map reports a consistent outcome."""
    import dataclasses

    from .test_hybrid import ss_spec

    a = ss_spec(thetadot=1.4)
    q0, qd0 = _symmetric_ds()
    T = 0.1
    alpha = np.tile(q0[:7, None], (1, 6))
    b = dataclasses.replace(_ds_spec(alpha, q0, qd0 * 3.0, T), name="S2_01", t_start=0.4, t_end=0.4 + T,
                            stance_side="right")

    def refit(vc, q_a, qdot_a):  # start the double stance at the post-impact state
        al = np.tile(np.asarray(q_a)[:, None], (1, 6)) + np.outer(qdot_a, np.linspace(0, T, 6)) / 1.0
        al[:, 1] = al[:, 0] + T / 5 * np.asarray(qdot_a)
        return dataclasses.replace(vc, alpha=al)

    b = dataclasses.replace(b, refit=refit)
    res = simulate_hybrid([a, b], P, options=HybridOptions(dt=2e-3, mu_s=0.8))
    assert res.phases[0].status == "ok"
    assert res.phases[1].transition.startswith("impact (stick/stick): ok"), res.phases[1].transition
    assert "ankle impulses" in res.phases[1].transition


def test_a_failed_transition_fails_the_phase(monkeypatch):
    """A phase restarted after a transition that has no solution is reported failed (the chain broke there)."""
    import dataclasses

    from slippipe.control import hybrid
    from slippipe.errors import ParameterError

    from .test_hybrid import ss_spec

    def broken(self, *args, **kwargs):
        raise ParameterError("no consistent impact")

    monkeypatch.setattr(hybrid._Integrator, "transition", broken)
    a = ss_spec()
    b = dataclasses.replace(ss_spec(name="S1_01", side="right", t0=0.4), refit=None)
    res = simulate_hybrid([a, b], P, options=HybridOptions(dt=2e-3))
    assert res.phases[0].status == "ok"
    assert res.phases[1].status == "failed" and res.phases[1].restarted
    assert "transition failed" in res.phases[1].failure and not res.ok
