"""Cross-implementation check of D, C qdot, G (model.md §6 item 1).

Three implementations: the numba kernels (slippipe.model.dynamics), the plain
numpy Jacobian form (slippipe.model.reference), and the sympy derivation in
absolute coordinates (slippipe.model.derive, generated to
slippipe/model/_generated/absolute_oracle.py), which shares no code with the
other two. The pull-back matrix P is rebuilt here from model.md §1.2-1.3.
"""

from pathlib import Path

import numpy as np
import pytest

from slippipe.model import dynamics_terms, from_height_mass
from slippipe.model._generated import absolute_oracle
from slippipe.model.reference import dynamics_terms_reference

# beta = A q_a, model.md §1.2 (rows SS, ST, HAT, WT, WS, WF, SF), written out again here.
A = np.array([
    [1, 0, 0, 0, 0, 0, 0],
    [1, 1, 0, 0, 0, 0, 0],
    [1, 1, -1, 0, 0, 0, 0],
    [1, 1, -1, 1, 0, 0, 0],
    [1, 1, -1, 1, -1, 0, 0],
    [1, 1, -1, 1, -1, 1, 0],
    [1, 0, 0, 0, 0, 0, 1],
], dtype=float)


def pullback(R):
    """z = [x_o, y_o, beta] = P q_e + z0, with x_o = x_s - R (beta_SF - phi0), y_o = y_s + R."""
    P = np.zeros((9, 9))
    P[0, 7] = 1.0
    P[0, :7] = -R * A[6]
    P[1, 8] = 1.0
    P[2:, :7] = A
    return P


def oracle_params(p):
    return [p.hat_mass, p.thigh_mass, p.shank_mass, p.foot_mass, p.thigh_length, p.shank_length,
            p.thigh_com, p.shank_com, p.hat_com, p.foot_com_x, p.foot_com_y, p.foot_centre_x,
            p.foot_centre_y, p.hat_inertia, p.thigh_inertia, p.shank_inertia, p.foot_inertia, p.gravity]


def oracle(q, qd, p, evaluate=absolute_oracle.evaluate):
    P = pullback(p.foot_radius)
    Dz, hz, Gz = (np.array(v, dtype=float) for v in evaluate(A @ q[:7], P @ qd, oracle_params(p)))
    return P.T @ Dz @ P, P.T @ hz, P.T @ Gz


def random_params(rng):
    """A subject from the default table with every parameter perturbed (runtime parameters)."""
    p = from_height_mass(rng.uniform(1.5, 1.95), rng.uniform(50, 100), table=str(rng.choice(
        ["winter", "deleva_m", "deleva_f"])))
    d = p.to_dict()
    for k in d:
        if k in ("foot_com_x", "foot_com_y", "foot_centre_x", "foot_centre_y", "heel_x", "heel_y", "toe_x", "toe_y"):
            d[k] += rng.uniform(-0.02, 0.02)
        else:
            d[k] *= rng.uniform(0.7, 1.3)
    return type(p).from_dict(d)


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def test_oracle_stamp_is_current():
    # Fails when derive.py changed without regenerating: run `python -m slippipe.model.derive`.
    from slippipe.model import derive

    assert absolute_oracle.DERIVE_SHA256 == derive.source_sha256(), "stale: run python -m slippipe.model.derive"
    assert absolute_oracle.PARAMS_SHA256 == derive.params_sha256()
    assert absolute_oracle.PARAMS == derive.ORACLE_PARAMS
    text = Path(absolute_oracle.__file__).read_text()
    assert "import sympy" not in text and "from sympy" not in text


def test_regenerated_oracle_matches_file():
    # Re-derive with sympy (about 2-3 s): identical text for the stamped sympy
    # version (the generation is deterministic), else identical numbers.
    import sympy  # a test dependency: a missing one must fail, not skip
    from slippipe.model import derive

    source = derive.generate_source()
    text = Path(absolute_oracle.__file__).read_text()
    if sympy.__version__ == absolute_oracle.SYMPY_VERSION:
        assert source == text, "stale generated oracle: run python -m slippipe.model.derive"
    namespace: dict = {}
    exec(compile(source, "<regenerated>", "exec"), namespace)
    rng = np.random.default_rng(11)
    p = from_height_mass(1.75, 70.0)
    for _ in range(5):
        q, qd = rng.uniform(-np.pi, np.pi, 9), rng.normal(0, 3, 9)
        for fresh, stored in zip(oracle(q, qd, p, namespace["evaluate"]), oracle(q, qd, p)):
            assert rel(fresh, stored) < 1e-14  # same expressions, same order of operations


def test_kernels_match_sympy_oracle_and_numpy_reference():
    # model.md §6 item 1: < 1e-12 relative (brief: 1e-10) over random states and
    # random parameter sets. All three are exact formulas in float64; observed
    # differences are a few 1e-16, so 1e-12 leaves room for cancellation.
    rng = np.random.default_rng(2024)
    worst = np.zeros(3)
    for i in range(50):
        p = from_height_mass(1.75, 70.0) if i == 0 else random_params(rng)
        q = np.concatenate([rng.uniform(-np.pi, np.pi, 7), rng.normal(0, 1, 2)])
        qd = rng.normal(0, 3, 9)
        D, C, G = dynamics_terms(q, qd, p)
        Do, ho, Go = oracle(q, qd, p)
        errs = np.array([rel(D, Do), rel(C @ qd, ho), rel(G, Go)])
        worst = np.maximum(worst, errs)
        Dr, Cr, Gr = dynamics_terms_reference(q, qd, p)
        assert rel(D, Dr) < 1e-12 and rel(C, Cr) < 1e-12 and rel(G, Gr) < 1e-12
    assert np.all(worst < 1e-12), worst
