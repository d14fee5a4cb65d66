"""Periodic orbits of the simulator's closed loop: step-to-step map, fixed point, multipliers, event control.

The skating gait of ``slippipe simulate skating`` (issue 14; paper Sec. 4.3/5, Fig. 11a) is computed here
as the periodic-orbit problem it is (Westervelt/Grizzle style, applied to the full closed loop of
:mod:`.hybrid`, not to its zero dynamics):

* **Poincare section**: just before a touchdown (the swing foot reaches the floor moving down in the
  second half of the step). The state there is :func:`.hybrid.section_state`, ``z`` (16): ``q1..q7``, the
  stance foot's slide since its lift-off reference ``x_s - x_s,lift-off``, their rates and the stance
  foot's slip velocity, in the stance labels of the ending step. The floor is uniform (``mu``
  everywhere), so the absolute abscissa does not enter, and the legs are symmetric, so one step is a
  period (the labels swap at every touchdown).
* **Step-to-step map** ``z_{k+1} = P(z_k, u_k)`` (:class:`StepMap`): the closed loop run from ``z_k``
  (touchdown impact at t = 0, double stance, lift-off, single stance) to the next section, with its own
  RK4 grid starting at the touchdown (so that ``P`` is a deterministic function of ``z``). ``u_k`` is a
  constant offset of the swing-hip reference over the single stance of that step (rad,
  :func:`.hybrid._add_swing_offset`): foot placement, the input of the event-based controller.
* **Fixed point** (:func:`fixed_point`): ``scipy.optimize.least_squares`` (trust-region reflective) on
  ``W (P(z) - z)`` with finite-difference Jacobians; ``W`` makes the components comparable
  (:func:`section_weights`).
* **Linearization** (:func:`linearize`): central differences ``A = dP/dz``, ``B = dP/du`` at the fixed
  point; the multipliers are ``eig(A)``. One eigenvalue is 0 by construction (``P`` lands on the
  section), and the output coordinates contract with the controller's PD loop.
* **Event-based controller** (:class:`StepController`): ``u_k = K (z_k - z*)`` with ``K`` from pole
  placement of the dominant multiplier (:func:`place_multiplier`) or the discrete LQR of ``(A, B)``
  (:func:`lqr_gain`), so that all ``|eig(A + B K)| < 1``. The skating scenario does not use one: its open
  loop is stable (multiplier 0.371), and the swing-hip input moves a grazing touchdown in time, so its
  linear range is below 0.004 rad (``scenarios.SKATING_ORBIT``, measured).

Units: SI (rad, m, s); the weights of the residual are documented in :func:`section_weights`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model import BipedParams, contact_vectors
from .hybrid import Floor, HybridLog, SectionStart, SimulationFailed, build_constraints, simulate_hybrid
from .template import GaitDesign, design_template

__all__ = ["ClosedLoop", "StepMap", "StepResult", "FixedPoint", "StepController", "section_weights",
           "fixed_point", "linearize", "lqr_gain", "place_multiplier", "iterate"]


@dataclass(frozen=True)
class ClosedLoop:
    """A closed loop of :func:`.hybrid.simulate_hybrid` on a uniform floor.

    Attributes
    ----------
    design : GaitDesign
        Template of the virtual constraints.
    mu : float
        Friction coefficient of the floor (kinetic = static).
    phase_slip_gain_rad_per_m : float
        Slip term of the phase (:func:`.hybrid.build_constraints`), rad/m.
    liftoff_blend_s : float or None
        Lift-off blend of the single-stance reference, s.
    slippery : bool, default True
        The slippery-floor options of the simulator (sliding trailing impacts, gliding double stance,
        closed-loop consistent slip outcomes); False is the walking controller.
    dt_s : float, default 0.002
        RK4 step, s.
    kp, kd : float, default 400.0, 40.0
        Output PD gains, 1/s^2 and 1/s.
    height_m : float, default 1.75
        Body height of the template, m.
    """

    design: GaitDesign
    mu: float
    phase_slip_gain_rad_per_m: float = 0.0
    liftoff_blend_s: float | None = None
    slippery: bool = True
    dt_s: float = 0.002
    kp: float = 400.0
    kd: float = 40.0
    height_m: float = 1.75

    def options(self) -> dict:
        """Keyword options of :func:`.hybrid.simulate_hybrid` for this loop."""
        return dict(floor=Floor(mu=self.mu), dt_s=self.dt_s, kp=self.kp, kd=self.kd,
                    liftoff_blend_s=self.liftoff_blend_s, trailing_slide_impacts=self.slippery,
                    glide_double_stance=self.slippery, consistent_slip_sign=self.slippery)


def section_weights(p: BipedParams) -> np.ndarray:
    """Weights of the section state in residuals and LQR costs, shape (16,).

    Angles 1/rad; the slide ``x_s - x_s,lift-off`` 1/leg length (1/m; a slide of one leg length counts as
    one radian of the leg); rates 0.1 s/rad and the slip velocity 0.1 s/leg length (a rate error of
    1 rad/s counts as 0.1 rad, about its effect over a tenth of a second).
    """
    leg = p.thigh_length + p.shank_length
    return np.concatenate([np.ones(7), [1.0 / leg], np.full(7, 0.1), [0.1 / leg]])


@dataclass
class StepResult:
    """One step of the map.

    Attributes
    ----------
    z : ndarray, shape (16,) or None
        Section state just before the next touchdown (None when the step did not reach it).
    mode : tuple (str, float) or None
        Stance foot's contact state and slip sign there.
    duration_s : float
        Step time, s (touchdown to touchdown).
    offset_rad : float
        Swing-hip offset used in this step, rad.
    log : HybridLog or None
        The closed loop of the step (time from the touchdown); None when its first touchdown has no consistent
        impact outcome.
    message : str
        The simulation's message (why the step failed).
    """

    z: np.ndarray | None
    mode: tuple | None
    duration_s: float
    offset_rad: float
    log: HybridLog | None = field(repr=False)
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the step reached the next section."""
        return self.z is not None


class StepMap:
    """The step-to-step map ``P(z, u)`` of a closed loop (module docstring).

    Parameters
    ----------
    loop : ClosedLoop
        Controller and floor.
    p : BipedParams
        Model parameters.
    max_step_s : float, optional
        A step that has not reached the next section after this time fails (default 3 template steps).
    """

    def __init__(self, loop: ClosedLoop, p: BipedParams, *, max_step_s: float | None = None):
        self.loop = loop
        self.p = p
        self.tp = design_template(p, loop.design, height_m=loop.height_m)
        self.vc = build_constraints(self.tp, phase_slip_gain_rad_per_m=loop.phase_slip_gain_rad_per_m)
        self.max_step_s = 3.0 * self.tp.step_time_s if max_step_s is None else float(max_step_s)
        self.weights = section_weights(p)
        self.n_eval = 0

    def project(self, z: np.ndarray) -> np.ndarray:
        """``z`` moved onto the section: ``q1`` (the stance shank angle, index 0) changed so that the swing
        foot touches the floor (Newton on its clearance, to 1e-12 m). The image of the map is on the
        section already; the inputs of finite differences and of a solver need not be."""
        z = np.array(z, dtype=float)
        q = np.concatenate([z[:7], [z[7], 0.0]])

        def clearance(qq):
            return float(contact_vectors(qq, self.p)[1][1])

        for _ in range(30):
            g = clearance(q)
            if abs(g) < 1e-12:
                break
            h = 1e-7
            qp = q.copy()
            qp[0] += h
            q[0] -= g * h / (clearance(qp) - g)
        else:
            raise RuntimeError(f"project: the swing foot cannot be put on the floor by the stance shank angle "
                               f"(clearance {g:.3g} m)")
        z[0] = q[0]
        return z

    def step(self, z: np.ndarray, mode: tuple, *, offset_rad: float = 0.0, stance_side: str = "right",
             control=None) -> StepResult:
        """Run one step from ``z`` (projected on the section, :meth:`project`; stance contact
        ``mode = (state, slip_sign)``).

        ``control`` (callable of ``z``, rad) replaces the constant ``offset_rad`` when given.
        """
        self.n_eval += 1
        z = self.project(z)
        ctl = control if control is not None else (lambda _z: offset_rad)
        start = SectionStart(np.asarray(z, dtype=float), mode[0], float(mode[1]), stance_side)
        u = float(ctl(np.asarray(z, dtype=float)))
        try:
            log = simulate_hybrid(self.p, self.vc, self.tp, duration_s=self.max_step_s, start=start,
                                  stop_at_touchdown=1, step_control=ctl, **self.loop.options())
        except SimulationFailed as exc:  # the touchdown from z has no consistent impact outcome
            return StepResult(None, None, 0.0, u, None, f"touchdown at the start: {exc}")
        if log.section is None:
            return StepResult(None, None, float(log.time[-1]), u, log, log.message)
        return StepResult(log.section.copy(), log.section_mode, float(log.time[-1]), u, log, log.message)

    def __call__(self, z: np.ndarray, mode: tuple, offset_rad: float = 0.0) -> np.ndarray | None:
        """``P(z, u)``, or None when the step fails or ends in another stance contact state."""
        r = self.step(z, mode, offset_rad=offset_rad)
        if not r.ok or r.mode[0] != mode[0] or (mode[0] == "slide" and r.mode[1] != mode[1]):
            return None
        return r.z


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point ``z* = P(z*, u*)`` of the step-to-step map.

    Attributes
    ----------
    z : ndarray, shape (16,)
        Section state (:func:`.hybrid.section_state`).
    mode : tuple (str, float)
        Stance foot's contact state and slip sign on the section.
    offset_rad : float
        ``u*``, rad.
    residual : float
        ``max |W (P(z*) - z*)|`` (weighted, :func:`section_weights`).
    residual_raw : ndarray, shape (16,)
        ``P(z*) - z*`` in SI units.
    success : bool
        ``residual <= tol``.
    n_eval : int
        Map evaluations of the solve.
    message : str
    step_time_s : float
        Duration of the step from ``z``, s.
    """

    z: np.ndarray
    mode: tuple
    offset_rad: float
    residual: float
    residual_raw: np.ndarray
    success: bool
    n_eval: int
    message: str
    step_time_s: float = float("nan")


def fixed_point(P: StepMap, z0: np.ndarray, mode: tuple, *, offset_rad: float = 0.0, tol: float = 1e-7,
                max_nfev: int = 12, diff_step: float = 1e-6) -> FixedPoint:
    """Solve ``z = P(z, u)`` for z by ``scipy.optimize.least_squares`` (finite-difference Jacobians).

    Parameters
    ----------
    P : StepMap
        The map.
    z0 : ndarray, shape (16,)
        Initial guess (e.g. the section state after a few steps of the closed loop).
    mode : tuple (str, float)
        Stance contact state and slip sign on the section (kept along the solve).
    offset_rad : float, default 0.0
        Constant swing-hip offset ``u``, rad.
    tol : float, default 1e-7
        Success when ``max |W (P(z) - z)|`` is at most this (weighted units, :func:`section_weights`).
    max_nfev : int, default 12
        Residual evaluations of least_squares (trust-region reflective; each also costs 16 map evaluations for
        its finite-difference Jacobian); it stops as soon as ``sqrt(2 cost) <= tol``.
    diff_step : float, default 1e-6
        Finite-difference step in the weighted variables.

    Returns
    -------
    FixedPoint
        ``success = False`` (with the best residual) when the residual does not vanish.
    """
    from scipy.optimize import least_squares

    W = P.weights
    n0 = P.n_eval
    fail = np.full(16, 1.0)

    def fun(y):
        z = y / W
        zn = P(z, mode, offset_rad)
        return fail if zn is None else W * (zn - z)

    y0 = W * np.asarray(z0, dtype=float)
    r0 = fun(y0)
    if np.max(np.abs(r0)) <= tol:
        y = y0
        msg = "the initial guess is a fixed point to the tolerance"
    else:
        def done(intermediate_result):
            # max |r| <= sqrt(2 cost): stop as soon as that bound is within the tolerance
            if np.sqrt(2.0 * intermediate_result.cost) <= tol:
                raise StopIteration

        sol = least_squares(fun, y0, method="trf", diff_step=diff_step, xtol=1e-14, ftol=1e-15, gtol=1e-15,
                            max_nfev=max_nfev, callback=done)
        y = sol.x
        msg = "the residual is within the tolerance" if sol.status == -2 else sol.message
    z = P.project(y / W)
    r = P.step(z, mode, offset_rad=offset_rad)
    if not r.ok or r.mode[0] != mode[0] or (mode[0] == "slide" and r.mode[1] != mode[1]):
        why = r.message if not r.ok else f"the stance contact changes to {r.mode}"
        return FixedPoint(z, mode, offset_rad, float("inf"), np.full(16, np.nan), False, P.n_eval - n0,
                          f"the step from the solution fails: {why} ({msg})", r.duration_s)
    raw = r.z - z
    res = float(np.max(np.abs(W * raw)))
    ok = res <= tol
    return FixedPoint(z, mode, offset_rad, res, raw, ok, P.n_eval - n0,
                      msg if ok else f"residual {res:.3g} > {tol:.1g} ({msg})", r.duration_s)


def linearize(P: StepMap, fp: FixedPoint, *, eps: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """``A = dP/dz`` (16, 16) and ``B = dP/du`` (16,) at a fixed point by central differences.

    The steps are ``eps`` in the weighted variables (:func:`section_weights`) and ``eps`` rad for ``u``.
    Raises ``RuntimeError`` when a perturbed step fails or changes the stance contact.
    """
    W = P.weights
    A = np.zeros((16, 16))
    for j in range(16):
        dz = np.zeros(16)
        dz[j] = eps / W[j]
        zp, zm = P(fp.z + dz, fp.mode, fp.offset_rad), P(fp.z - dz, fp.mode, fp.offset_rad)
        if zp is None or zm is None:
            raise RuntimeError(f"linearize: the step from z* +- dz[{j}] fails or changes the stance contact")
        A[:, j] = (zp - zm) / (2 * dz[j])
    zp, zm = P(fp.z, fp.mode, fp.offset_rad + eps), P(fp.z, fp.mode, fp.offset_rad - eps)
    if zp is None or zm is None:
        raise RuntimeError("linearize: the step with u* +- eps fails or changes the stance contact")
    B = (zp - zm) / (2 * eps)
    return A, B


def lqr_gain(A: np.ndarray, B: np.ndarray, *, state_weights: np.ndarray, input_weight: float) -> np.ndarray:
    """Discrete LQR gain ``K`` (shape (16,)) for ``u_k = K (z_k - z*)`` on ``z_{k+1} - z* = A dz + B u``.

    Minimizes ``sum |state_weights * dz_k|^2 + input_weight u_k^2`` (discrete algebraic Riccati equation).
    """
    from scipy.linalg import solve_discrete_are

    Bm = np.asarray(B, dtype=float).reshape(-1, 1)
    Q = np.diag(np.asarray(state_weights, dtype=float) ** 2)
    R = np.array([[float(input_weight)]])
    X = solve_discrete_are(A, Bm, Q, R)
    K = -np.linalg.solve(R + Bm.T @ X @ Bm, Bm.T @ X @ A)
    return K[0]


def place_multiplier(A: np.ndarray, B: np.ndarray, *, target: float) -> np.ndarray:
    """Gain ``K`` (shape (16,)) that moves the dominant multiplier of ``A`` to ``target`` and keeps the others.

    Pole placement on one mode (Brauer's theorem): with ``w`` the left eigenvector of the dominant real
    eigenvalue ``lambda_1`` (``w^T A = lambda_1 w^T``), ``K = (target - lambda_1) / (w^T B) w^T`` gives
    ``A + B K`` the eigenvalues of ``A`` with ``lambda_1`` replaced by ``target`` (``(A + B K)^T`` is
    ``A^T`` plus the rank-one ``w (K_c B)^T``). Raises ``ValueError`` for a complex dominant pair or a mode
    the input does not reach (``|w^T B|`` below 1e-9 of ``|w| |B|``).
    """
    ev, V = np.linalg.eig(A.T)
    i = int(np.argmax(np.abs(ev)))
    lam, w = ev[i], V[:, i]
    if abs(lam.imag) > 1e-9 * max(1.0, abs(lam)):
        raise ValueError(f"place_multiplier: the dominant multiplier is complex ({lam:.4g})")
    w = np.real(w)
    wb = float(w @ B)
    if abs(wb) < 1e-9 * np.linalg.norm(w) * np.linalg.norm(B):
        raise ValueError("place_multiplier: the input does not reach the dominant mode (w^T B = 0)")
    return (float(target) - float(lam.real)) / wb * w


@dataclass(frozen=True)
class StepController:
    """Event-based step-to-step controller ``u_k = u* + clip(K (z_k - z*), +-limit)``.

    Attributes
    ----------
    z_star : ndarray, shape (16,)
        Fixed point on the section.
    gain : ndarray, shape (16,)
        ``K``, rad per unit of each section coordinate.
    offset_star_rad : float
        ``u*``, rad.
    limit_rad : float, default 0.15
        Largest correction, rad.
    """

    z_star: np.ndarray
    gain: np.ndarray
    offset_star_rad: float = 0.0
    limit_rad: float = 0.15

    def __call__(self, z: np.ndarray) -> float:
        du = float(self.gain @ (np.asarray(z, dtype=float) - self.z_star))
        return self.offset_star_rad + float(np.clip(du, -self.limit_rad, self.limit_rad))


def iterate(P: StepMap, z0: np.ndarray, mode: tuple, n_steps: int, *, controller=None,
            offset_rad: float = 0.0) -> list[StepResult]:
    """``n_steps`` steps of the map from ``z0`` (each from the previous one's section state).

    With ``controller`` (a callable of z, e.g. :class:`StepController`) the offset of every step is
    ``controller(z_k)``; otherwise the constant ``offset_rad``. Stops at the first failed step.
    """
    out = []
    z, m = np.asarray(z0, dtype=float), mode
    for k in range(n_steps):
        side = "right" if k % 2 == 0 else "left"
        r = P.step(z, m, offset_rad=offset_rad, stance_side=side, control=controller)
        out.append(r)
        if not r.ok:
            break
        z, m = r.z, r.mode
    return out
