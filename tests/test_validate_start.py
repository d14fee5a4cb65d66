"""A single stance started from a measured state keeps the momentum of its unactuated coordinate (S3-D research)."""

import numpy as np

from slippipe.model import dynamics_vectors
from slippipe.validation.run import surface_velocity

from .test_controllers import P, THETA, on_surface, ss_constraint
from .test_validate import MU_S, _subject, generate_walk


def test_surface_velocity_keeps_the_momentum_of_q1():
    vc = ss_constraint()
    q0, qd_on = on_surface(vc, THETA[0], 1.6)
    qd = qd_on.copy()
    qd[1:7] += [0.8, -0.5, 1.2, 0.9, 2.0, 0.3]  # measured joint rates off the constraint's slope (rad/s)
    out = surface_velocity(vc, q0, qd, P)
    D = dynamics_vectors(q0, np.zeros(9), P)[0]
    xi2 = D[0] @ qd
    # the momentum conjugate to q1 (no joint torque can change it) is kept ...
    assert abs(D[0, :7] @ out - xi2) < 1e-10 * abs(xi2)
    # ... on the constraint surface (y = 0 and ydot = 0 at theta+)
    y, ydot, _ = vc.output(q0[:7], out)
    assert np.max(np.abs(y)) < 1e-12 and np.max(np.abs(ydot)) < 1e-12
    # a state already on the surface is returned unchanged
    assert np.allclose(surface_velocity(vc, q0, qd_on, P), qd_on[:7], rtol=0, atol=1e-12)


def test_round_trip_single_stances_from_their_recorded_state():
    """The model's own walk (500 Hz frames): each single stance, started from its recorded state with its
    constraint tied to the recorded rates, reaches the strike on time. Measured: duration ratio 1.007,
    q1 real time 0.06 deg (untied: 0.94 and 0.78 deg at order 9)."""
    from slippipe.validation.run import ValidateOptions, validate_trial

    data, _ = generate_walk()
    v = validate_trial(data, _subject(), ValidateOptions(gamma=1e-6, dt=1e-3, mu_s=MU_S, order=9))
    assert v.status == "ok", v.metrics["failure"]
    assert abs(v.metrics["duration_ratio"] - 1.0) < 0.02
    assert v.metrics["q1_rmse_time_deg"] < 0.2


def test_single_stance_constraint_passes_through_the_recorded_rates():
    """With tie_start, each single stance's constraint has the recorded joint rates at its start (alpha_1 tied), so
    the recorded state is on its zero-dynamics surface and the simulation starts from it unchanged."""
    from slippipe.validation.run import ValidateOptions, build_phases

    data, _ = generate_walk()
    chains, _, _, _, _, _, deriv, _ = build_phases(data, _subject(), ValidateOptions(order=9, gamma=3e-5))
    n = 0
    for spec in (s for c in chains for s in c if s.kind == "S1"):
        qd = deriv[spec.name][0][0]
        vc = spec.constraint
        np.testing.assert_allclose(vc.manifold_velocity(vc.theta_plus, -qd[0]), qd[:7], rtol=0, atol=1e-9)
        np.testing.assert_allclose(spec.qdot0[:7], qd[:7], rtol=0, atol=1e-9)
        n += 1
    assert n >= 3
