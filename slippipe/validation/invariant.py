"""Hybrid-invariant fit of consecutive single stances (``--hybrid-invariant``; model.md §3 (b), paper Eq. 20, 29).

The data mode fits each phase on its own (Eq. 9, fixed end points), so the state the impact map
gives at each strike is off the next phase's constraint surface. Here the single stances of one
chain are fitted together, with the model walking the HZD way (instantaneous double support):

- phase 0: every control point free;
- phase k >= 1: ``alpha_0 = H0 T q^-`` and ``theta+ = c T q^-`` from the previous phase's end
  (positions invariant), the ankle rows of ``alpha_1`` free with the impulsive ankle torques
  ``tau = tau_gain thetadot^-`` that make the ankle rows of ``eta2+`` vanish, the other rows of
  ``alpha_1`` from the post-impact velocity direction (model.md §3 "Fix");
  :func:`slippipe.hzd.hybrid_invariant_gait` builds them;
- the swing foot on the floor at each ``theta^-`` followed by an impact (a residual of weight
  ``touchdown_weight`` per m of clearance).

The cost is the sum over phases of Eq. 9 (trapezoid-weighted mean squared fit error plus gamma
times the mean squared ``d2h/ds2``), minimized over the free control points by
:func:`scipy.optimize.least_squares` (finite differences with the block-bidiagonal sparsity of
the chain). After every impact of the fitted gait the outputs and their rates are zero to
rounding (``eta``; tested to 1e-8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slippipe.control.bezier import bernstein, bernstein_derivative
from slippipe.errors import ParameterError
from slippipe.model import BipedParams, contact_vectors

__all__ = ["InvariantFit", "fit_hybrid_invariant"]

#: Output rows (of q2..q7) whose alpha_1 stays free: the ankles q6, q7 (hzd.impacts.ANKLE_JOINTS).
_ANKLES = (4, 5)


@dataclass
class InvariantFit:
    """Result of :func:`fit_hybrid_invariant`.

    Attributes
    ----------
    gaits : list of slippipe.hzd.Gait
        The fitted phases (alpha 6 x (M+1) of q2..q7, theta range).
    tau_gain : list of numpy.ndarray or None
        Impulsive joint torques entering each phase per rad/s of pre-impact thetadot
        (N*m*s per rad/s; None for the first phase).
    eta : numpy.ndarray, shape (K - 1,)
        Largest ``|y|`` or ``|ydot|`` per rad/s (rad, rad/s) just after each impact.
    rmse : numpy.ndarray, shape (K, 7)
        Weighted RMS fit error per phase of q1..q7 (rad; q1 is the phase variable: 0).
    clearance_m : numpy.ndarray, shape (K - 1,)
        Swing-foot height at each ``theta^-`` followed by an impact, m.
    success : bool
    message : str
    n_iter : int
        Function evaluations.
    cost : float
        Final objective (sum over phases of Eq. 9, plus the touchdown term).
    """

    gaits: list
    tau_gain: list
    eta: np.ndarray
    rmse: np.ndarray
    clearance_m: np.ndarray
    success: bool
    message: str
    n_iter: int
    cost: float
    infos: list = field(default_factory=list)


def _gl01(n):
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1) / 2, w / 2


def fit_hybrid_invariant(phases, p: BipedParams, *, order: int, gamma: float, mu: float = 0.8,
                         touchdown_weight: float = 1e3, max_nfev: int = 15) -> InvariantFit:
    """Fit hybrid-invariant Bezier constraints to consecutive single stances (see the module docstring).

    Parameters
    ----------
    phases : sequence of (theta, q, weights)
        Per single stance, in walking order (the legs swap at each strike): ``theta`` (n,) the
        phase variable ``-q1`` (rad), ``q`` (n, 7) the measured q1..q7 (rad), ``weights`` (n,)
        trapezoid weights summing to 1.
    p : BipedParams
        Model parameters.
    order : int
        Bezier order M (>= 3).
    gamma : float
        Eq. 9 acceleration weight (>= 0).
    mu : float, default 0.8
        Friction coefficient of the impact checks (the landing foot sticks).
    touchdown_weight : float, default 1e3
        Weight of the swing-foot clearance at the strikes, per m (1 mm costs as much as 1 rad of
        fit error).
    max_nfev : int, default 15
        Iterations (function evaluations outside the finite-difference Jacobians) of the solver.

    Returns
    -------
    InvariantFit
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    from slippipe.control.fit import fit_eq9
    from slippipe.hzd import Gait, HzdError, hybrid_invariant_gait

    K = len(phases)
    M = int(order)
    if K < 1:
        raise ParameterError("fit_hybrid_invariant: no single stance to fit")
    if M < 3:
        raise ParameterError(f"fit_hybrid_invariant: order {M} < 3 cannot be made invariant (model.md §3)")
    data = []
    for k, (theta, q, w) in enumerate(phases):
        theta = np.asarray(theta, dtype=float)
        q = np.asarray(q, dtype=float)
        w = np.asarray(w, dtype=float)
        if q.ndim != 2 or q.shape[1] != 7 or theta.shape != (q.shape[0],) or w.shape != theta.shape:
            raise ParameterError(f"fit_hybrid_invariant: phase {k}: theta (n,), q (n, 7), weights (n,) expected")
        data.append((theta, q, w / w.sum()))
    xg, wg = _gl01(M + 1)
    B2g = bernstein_derivative(xg, M, 2) * np.sqrt(wg)[:, None]
    sg = math.sqrt(max(gamma, 0.0))

    # initial guess: the data-mode fits (fixed end points)
    x0_blocks = []
    for k, (theta, q, w) in enumerate(data):
        tp, tm = theta[0], theta[-1]
        a = fit_eq9((theta - tp) / (tm - tp), q[:, 1:], order=M, gamma=gamma, weights=w).alpha
        x0_blocks.append(a.reshape(-1) if k == 0 else np.concatenate([a[:, 2:].reshape(-1), a[list(_ANKLES), 1]]))
    sizes = [b.size for b in x0_blocks]
    offs = np.concatenate([[0], np.cumsum(sizes)])
    x0 = np.concatenate(x0_blocks)

    def build(x):
        gaits, infos = [], []
        for k, (theta, q, w) in enumerate(data):
            blk = x[offs[k]:offs[k + 1]]
            if k == 0:
                gaits.append(Gait(blk.reshape(6, M + 1), theta_plus=theta[0], theta_minus=theta[-1], name="SS0"))
                infos.append(None)
                continue
            a = np.zeros((6, M + 1))
            a[:, 2:] = blk[:6 * (M - 1)].reshape(6, M - 1)
            a[list(_ANKLES), 1] = blk[6 * (M - 1):]
            g, info = hybrid_invariant_gait(a, theta_minus=theta[-1], p=p, mu=mu, previous=gaits[-1],
                                            trailing="free", name=f"SS{k}")
            gaits.append(g)
            infos.append(info)
        return gaits, infos

    n_res = [q.shape[0] * 6 + (M + 1) * 6 + (1 if k < K - 1 else 0) for k, (_, q, _) in enumerate(data)]
    roffs = np.concatenate([[0], np.cumsum(n_res)])

    def residuals(x):
        try:
            gaits, _ = build(x)
        except (HzdError, ParameterError, np.linalg.LinAlgError, ValueError):
            return np.full(roffs[-1], 10.0)
        out = []
        for k, ((theta, q, w), g) in enumerate(zip(data, gaits)):
            s = (theta - g.theta_plus) / (g.theta_minus - g.theta_plus)
            r = (bernstein(s, M) @ g.alpha.T - q[:, 1:]) * np.sqrt(w)[:, None]
            out.append(r.reshape(-1))
            out.append(sg * (B2g @ g.alpha.T).reshape(-1))
            if k < K - 1:
                qe = np.zeros(9)
                qe[:7] = g.q(g.theta_minus)
                out.append([touchdown_weight * contact_vectors(qe, p)[1][1]])
        res = np.concatenate([np.ravel(o) for o in out])
        return np.where(np.isfinite(res), res, 10.0)

    sparsity = lil_matrix((roffs[-1], offs[-1]), dtype=int)
    for k in range(K):
        sparsity[roffs[k]:roffs[k + 1], offs[k]:offs[k + 1]] = 1
        if k >= 1:
            sparsity[roffs[k]:roffs[k + 1], offs[k - 1]:offs[k]] = 1
    sol = least_squares(residuals, x0, jac_sparsity=sparsity, method="trf", x_scale=1.0, max_nfev=max_nfev,
                        xtol=1e-8, ftol=1e-8)
    gaits, infos = build(sol.x)
    # invariance after each impact (per rad/s of thetadot^-) and the fit errors
    from slippipe.hzd.impacts import check_invariance

    eta, clear = [], []
    for k in range(1, K):
        chk = check_invariance(gaits[k - 1], gaits[k], p, thetadot_minus=1.0, mu=mu, tau_imp=infos[k].tau_gain,
                               trailing="free")
        eta.append(float(max(np.max(np.abs(chk.eta1)), np.max(np.abs(chk.eta2)))))
        qe = np.zeros(9)
        qe[:7] = gaits[k - 1].q(gaits[k - 1].theta_minus)
        clear.append(float(contact_vectors(qe, p)[1][1]))
    rmse = np.zeros((K, 7))
    for k, ((theta, q, w), g) in enumerate(zip(data, gaits)):
        s = (theta - g.theta_plus) / (g.theta_minus - g.theta_plus)
        rmse[k, 1:] = np.sqrt(w @ (bernstein(s, M) @ g.alpha.T - q[:, 1:]) ** 2)
    return InvariantFit(gaits=gaits, tau_gain=[None if i is None else i.tau_gain for i in infos],
                        eta=np.array(eta), rmse=rmse, clearance_m=np.array(clear), success=bool(sol.success),
                        message=str(sol.message), n_iter=int(sol.nfev), cost=float(sol.cost), infos=infos)
