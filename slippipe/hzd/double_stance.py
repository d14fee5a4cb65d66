"""The recorded double stance in the Poincaré map of walking (model.md §4.2, extended).

The paper's restricted map (Sec. 4, Eq. 35-37; :mod:`.poincare`) replaces the
double stance by an instantaneous impact after which the trailing foot leaves
the floor. A human walk spends about a quarter of its cycle in double stance,
and that phase does work (the trailing leg's push-off): on the simulated walk
of issue 14 the instantaneous map's fixed-point step takes 1.2 s where the
recorded single stance takes 0.37 s, and on the simulated slip trial (with the
calibrated hip centre) the instantaneous map has no admissible fixed point.
Here the double stance stays in the map.

In double stance both feet stick (4 contact constraints on 9 coordinates, 5
degrees of freedom) and the six joint torques act on them: the phase is fully
actuated and has no zero dynamics (paper Sec. 3.3 says the same of S4). Its
closed loop is the fitted model's, as validate simulates it: the recorded
time-parametrized path of all seven coordinates
(``/model/constraints/S2_*/alpha_all``) tracked with the output dynamics
``yddot = -kp y - kd ydot`` by the contact-consistent least-squares torque law
(``--ds-law qp``: both feet inside their friction cones with ``F_n >= 0``, the
trailing foot's load capped by ``m g (1 - s)``, validate's torque weights and
regularization from ``/model/params``) of
:class:`slippipe.control.controllers.PhaseController`, integrated as
:func:`slippipe.control.hybrid.simulate_hybrid` integrates it (by this module's
specialised loop, the same numbers up to rounding: ``_closed_loop``, its torque
law compiled by :func:`slippipe.hzd._kernels.ds_qp_law`). One step of the map is

    xi2-  --heel strike, both feet stick (4-row impact, Eq. 6-7)-->  (q+, qdot+)
          --double stance, duration T (closed loop, numerical)-->   (q_e, qdot_e)
          --toe-off (no impulse; xi2 continuous)-->                 xi2_e = D_s[0, :7](q_e) qdot_e
          --single stance from theta_e (closed form, §4.1)-->       xi2- of the next step.

The single stance ends on its constraint surface, so its end state is fixed
by ``xi2-`` and the map stays one-dimensional; its fixed point is bracketed on
a grid and found by Brent's method, its multiplier by central differences.
A heel strike whose 4-row impact would pull the nearly unloaded trailing foot
(a normal impulse below zero; of order 0.01 N*s on the simulated walks) gets
the least-norm impulsive joint torques that make that foot's impulse zero.

At toe-off the state is generally off the single-stance surface
(``eta2 != 0``). No impulse acts there, so the angular momentum about the
stance contact ``xi2`` is continuous; the restricted map starts the single
stance on the surface with that ``xi2``, as validate's ``surface_velocity``
does, and reports the largest ``|eta2|`` at the fixed point (``eta_plus``).

The verdict depends on how the double stance absorbs the heel strike. With
``replan=True`` the path is first re-fitted through the post-impact state
(``alpha_0``, ``alpha_1`` tied to it, validate's ``refit``), so the entry
rates persist through the phase instead of decaying with the output dynamics.
On the simulated slip trial sub-sim02 that turns the stable fixed point
(multiplier 0.51, step 0.56 s) into an unstable one (1.12, 0.65 s); on the
simulated walk sub-sim01 both are stable (0.54 and -0.04). The hzd stage runs
both and flags a verdict that differs (measured 2026-12-15).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid
from scipy.optimize import brentq

from .. import model as _m
from ..model import BipedParams
from ..model import fast as _kf  # the model's compiled kernels, unchecked
from .gait import Gait, HzdError, bezier_eval
from .nonslip import NonslipZeroDynamics
from .poincare import PoincareResult, friction_summary


#: Environment variable that runs the map's double stances through :func:`slippipe.control.hybrid.simulate_hybrid`
#: with its compiled closed loop (``compiled_qp``: the RK4 step and the law in one numba call). Its first use on a
#: machine compiles the kernels, about 75 s of CPU. Off by default: the default specialised loop (``_closed_loop``)
#: is as fast (one double stance 8.6 ms against 13.8-15.0 ms, benchmarks/bench_hzd.py, 2026-12-25) and compiles in
#: about 12 s.
COMPILED_ENV = "SLIPPIPE_COMPILED_HZD"


#: True: the closed-loop double stance runs through the generic :func:`slippipe.control.hybrid.simulate_hybrid`
#: instead of this module's specialised loop (the same numbers; for benchmarks and tests of the latter).
GENERIC_LOOP = False
#: True: the specialised loop evaluates the torque law compiled (:func:`slippipe.hzd._kernels.ds_qp_law`; the same
#: numbers up to rounding, several times faster); False: with numpy (bit for bit the generic loop's numbers).
KERNEL_LAW = True


def compiled_double_stance() -> bool:
    """Whether the map through the double stance uses the compiled closed loop (``SLIPPIPE_COMPILED_HZD=1``)."""
    return os.environ.get(COMPILED_ENV, "").strip() == "1"

__all__ = ["DoubleStance", "DoubleStanceLaw", "DoubleStanceStep", "double_stance_step", "poincare_map_ds",
           "single_stance_from", "measured_forces_of"]

#: Start of the clause of a map without fixed point that says which phase of the step loses ``xi2``.
PHASE_SHARES = "per phase at |xi2-| ="
#: Frame rate at which the recorded double-stance path is sampled for the re-plan, Hz (the fitted curve
#: stands in for the recording's frames; validate fits at the mocap rate, 100 Hz on the sample trials).
SAMPLE_RATE_HZ = 100.0
#: Second-derivative weight of the re-plan (Eq. 9); validate's default ``gamma``.
REPLAN_GAMMA = 3e-5
#: How the double stance's tracked path starts from the post-impact state (:class:`DoubleStanceLaw` ``entry``).
ENTRIES = ("recorded", "blend")


@dataclass(frozen=True)
class DoubleStance:
    """A recorded double stance: Bezier path of the seven coordinates in normalized time.

    Parameters
    ----------
    alpha : ndarray, shape (7, M + 1)
        Bezier coefficients of ``q1..q7`` in ``s = (t - t0) / T`` (rad), labels of the
        single stance that follows (stance = leading foot).
    duration_s : float
        ``T``, s.
    name : str, default ""
        Recorded phase (``"S2_00"``).
    forces : ndarray, shape (N, 5), optional
        Both feet's measured contact forces over the phase (validate's ``/model/constraints/<phase>/
        grf_measured``: columns ``s, F_x_st, F_n_st, F_x_sw, F_n_sw``, N, the phase's labels). With them
        (and ``DoubleStanceLaw.use_forces``) the double stance runs validate's pinned law: its free internal
        force, the squeeze between the feet, comes from the data. None: the law of the torque weights with
        the trailing load capped by ``m g (1 - s)`` (what validate assumes without measured forces).
    trailing_load : ndarray, shape (N, 2), optional
        The trailing foot's normal force over the phase where ``forces`` are not measured: columns ``s`` and
        ``F_n`` (N), e.g. :func:`slippipe.hzd.trial_model.trailing_load_profile` of the trial's measured double
        stances. With it (and ``DoubleStanceLaw.trailing_load``) that one force is the law's target and the
        other three follow from the dynamics; without, the torque weights set the squeeze between the feet.
    """

    alpha: np.ndarray
    duration_s: float
    name: str = ""
    forces: np.ndarray | None = None
    trailing_load: np.ndarray | None = None

    def __post_init__(self):
        a = np.array(self.alpha, dtype=float)
        if a.ndim != 2 or a.shape[0] != 7 or a.shape[1] < 3 or not np.all(np.isfinite(a)):
            raise HzdError(f"double stance {self.name!r}: alpha: expected finite shape (7, M+1) with M >= 2, "
                           f"got {a.shape}.")
        T = float(self.duration_s)
        if not (np.isfinite(T) and T > 0):
            raise HzdError(f"double stance {self.name!r}: duration_s must be > 0, got {self.duration_s!r}.")
        a.flags.writeable = False
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "duration_s", T)
        for field, n_columns in (("forces", 5), ("trailing_load", 2)):
            if getattr(self, field) is not None:
                object.__setattr__(self, field, self._s_table(field, n_columns))

    def _s_table(self, field: str, n_columns: int) -> np.ndarray:
        """Field `field` as a read-only finite (N >= 2, n_columns) table whose first column ``s`` increases."""
        f = np.array(getattr(self, field), dtype=float)
        if f.ndim != 2 or f.shape[1] != n_columns or f.shape[0] < 2 or not np.all(np.isfinite(f)) \
                or np.any(np.diff(f[:, 0]) <= 0):
            raise HzdError(f"double stance {self.name!r}: {field}: expected a finite (N >= 2, {n_columns}) table "
                           f"with increasing s, got {f.shape}.")
        f.flags.writeable = False
        return f

    def load_target(self, law: "DoubleStanceLaw"):
        """The force table the closed loop pins (N, 5: ``s`` and the four forces, NaN where not pinned), or None.

        The measured forces with ``law.use_forces``; else, with ``law.trailing_load``, the trailing foot's
        normal force alone: its own measured one (``forces`` column ``F_n_sw``) or ``trailing_load``; else None
        (the torque weights and the trailing cap).
        """
        if self.forces is not None and law.use_forces:
            return self.forces
        load = self.trailing_load if self.forces is None else self.forces[:, [0, 4]]
        if load is None or not law.trailing_load:
            return None
        tab = np.full((load.shape[0], 5), np.nan)
        tab[:, 0], tab[:, 4] = load[:, 0], np.maximum(load[:, 1], 0.0)
        return tab

    @property
    def order(self) -> int:
        """Bezier order M."""
        return self.alpha.shape[1] - 1

    def state(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_a, qdot_a)`` at normalized time ``s`` (rad, rad/s)."""
        return bezier_eval(self.alpha, float(s)), bezier_eval(self.alpha, float(s), 1) / self.duration_s

    @property
    def exit_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Recorded toe-off state ``(q_a, qdot_a)``."""
        return self.state(1.0)

    def replan(self, q_start: np.ndarray, qdot_start: np.ndarray | None = None, *,
               gamma: float = REPLAN_GAMMA) -> "DoubleStance":
        """The path re-planned to start at ``q_start`` (rad), and with ``qdot_start`` (rad/s) also at those rates
        (``alpha_1 = alpha_0 + T qdot / M``, validate's ``refit``); same order, duration and exit point."""
        from ..control.fit import fit_eq9, trapezoid_weights

        M, T = self.order, self.duration_s
        n = max(M + 2, int(round(T * SAMPLE_RATE_HZ)) + 1)
        s = np.linspace(0.0, 1.0, n)
        q0 = np.asarray(q_start, dtype=float)[:7]
        fixed = None if qdot_start is None else {1: q0 + T / M * np.asarray(qdot_start, dtype=float)[:7]}
        fit = fit_eq9(s, bezier_eval(self.alpha, s), order=M, gamma=gamma, weights=trapezoid_weights(s),
                      fix_start=q0, fix_end=True, fixed=fixed)
        return DoubleStance(fit.alpha, T, name=self.name, forces=self.forces, trailing_load=self.trailing_load)

    def blended(self, q_start: np.ndarray, qdot_start: np.ndarray) -> "DoubleStance":
        """The path started at ``(q_start, qdot_start)`` (rad, rad/s) and blended back onto the recorded one.

        ``q(s) = q_rec(s) + (e0 + T s de0) (1 - S(s))`` with ``e0 = q_start - q_rec(0)``, ``de0 = qdot_start -
        qdot_rec(0)`` and ``S(s) = s^3 (10 - 15 s + 6 s^2)`` (smoothstep): the entry error and its rate decay
        over the phase, and the exit's position, rate and acceleration are the recorded ones. The simulator's
        double-stance reference after a touchdown is built the same way (slippipe.simulate.plant). Exact as a
        Bezier curve of order ``max(M, 6)``.
        """
        M, T = self.order, self.duration_s
        K = max(M, 6)
        s = 0.5 - 0.5 * np.cos(np.pi * (np.arange(K + 1) + 0.5) / (K + 1))   # Chebyshev nodes in (0, 1)
        q_rec0, qd_rec0 = self.state(0.0)
        e0 = np.asarray(q_start, dtype=float)[:7] - q_rec0
        de0 = np.asarray(qdot_start, dtype=float)[:7] - qd_rec0
        w = 1.0 - s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        target = bezier_eval(self.alpha, s).T + (e0[:, None] + T * s[None, :] * de0[:, None]) * w[None, :]
        from math import comb
        B = np.array([[comb(K, j) * x**j * (1.0 - x) ** (K - j) for j in range(K + 1)] for x in s])
        alpha = np.linalg.solve(B, target.T).T
        return DoubleStance(alpha, T, name=self.name, forces=self.forces, trailing_load=self.trailing_load)


def measured_forces_of(group) -> np.ndarray | None:
    """The measured-force table of a validated double stance (``/model/constraints/<phase>`` group), or None.

    Pass it as ``DoubleStance(..., forces=measured_forces_of(group))`` so that the map runs validate's pinned
    law where validate did (``grf_measured`` is written only for a double stance whose both feet's forces were
    measured).
    """
    try:
        if "grf_measured" not in group:
            return None
        tab = np.asarray(group["grf_measured"].data, dtype=float)
    except (KeyError, TypeError, AttributeError):
        return None
    return tab if tab.ndim == 2 and tab.shape[1] == 5 and np.all(np.isfinite(tab)) else None



def _q9(q_a) -> np.ndarray:
    q = np.zeros(9)
    q[:7] = np.asarray(q_a, dtype=float)[:7]
    return q


@dataclass(frozen=True)
class DoubleStanceLaw:
    """The double stance's closed loop (validate's options, ``/model/params``).

    Parameters
    ----------
    torque_weights : ndarray, shape (6,), optional
        Weights of the torque regularization, 1/(N*m)^2 (validate's ``ds_torque_weights``: 1 / RMS
        single-stance torque^2 per joint pair); default 1/(100 N*m)^2 on every joint.
    damping : float, default 1.0
        Scale of the regularization (validate's ``ds_damping``).
    kp, kd : float, default 400, 40
        Output gains, 1/s^2 and 1/s.
    dt : float, default 4e-3
        Integration step, s.
    mu_s : float, default 0.8
        Static friction of both feet.
    replan : bool, default False
        Re-fit the path through the post-impact state first (module docstring).
    force_weight : float, default 100.0
        Weight of the measured forces in the pinned law (validate's ``ds_force_weight``, rad/s^2 per body
        weight).
    use_forces : bool, default True
        Pin the law by ``DoubleStance.forces`` where a double stance has them (validate's ``ds_forces =
        "measured"``).
    entry : {"recorded", "blend"}, default "recorded"
        The path the closed loop tracks from the post-impact state: ``"recorded"``, the recorded path (the
        entry error decays with the output dynamics, ``kp``, ``kd``); ``"blend"``, the recorded path started at
        the post-impact state and rates and blended back onto it over the phase
        (:meth:`DoubleStance.blended`; no output error at the entry). Ignored with ``replan``.
    trailing_load : bool, default False
        Where the forces are not pinned, pin the trailing foot's normal force alone: to the double stance's
        own measured one, else to ``DoubleStance.trailing_load`` (:meth:`DoubleStance.load_target`). Off by
        default: it brings the double stance's ``xi2`` share within about 1 % of the simulator's (median over
        60 steps of 12 walks, against 4 % with the torque weights), but the map then has multipliers near 0.9
        and fewer fixed points (docs/hzd.md, sixth pass).
    """

    torque_weights: np.ndarray | None = None
    damping: float = 1.0
    kp: float = 400.0
    kd: float = 40.0
    dt: float = 4e-3
    mu_s: float = 0.8
    replan: bool = False
    force_weight: float = 100.0
    use_forces: bool = True
    entry: str = "recorded"
    trailing_load: bool = False

    def __post_init__(self):
        if self.entry not in ENTRIES:
            raise HzdError(f"entry: expected one of {', '.join(ENTRIES)}, got {self.entry!r}.")
        w = np.full(6, 1e-4) if self.torque_weights is None else np.asarray(self.torque_weights,
                                                                           dtype=float).reshape(-1)
        if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise HzdError(f"torque_weights: expected 6 positive weights, got {self.torque_weights!r}.")
        w.flags.writeable = False
        object.__setattr__(self, "torque_weights", w)
        for name in ("damping", "kp", "kd", "dt", "mu_s", "force_weight"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise HzdError(f"{name}: expected a positive number, got {getattr(self, name)!r}.")
            object.__setattr__(self, name, v)

    def replace(self, **changes) -> "DoubleStanceLaw":
        """A copy with some fields changed."""
        return DoubleStanceLaw(**{**self.__dict__, **changes})


@dataclass(frozen=True)
class DoubleStanceStep:
    """Heel strike and closed-loop double stance from one pre-impact state.

    Attributes
    ----------
    valid : bool
        The heel strike is a valid impact of the model and the double stance completed (its torque
        law found admissible contact forces throughout).
    message : str
    q_exit, qdot_exit : ndarray, shape (7,)
        Toe-off state (rad, rad/s), labels of the next single stance.
    xi2_exit : float
        ``D_s[0, :7] qdot_exit``, kg*m^2/s.
    exit_error : float
        Largest ``|q_exit - recorded exit|``, rad.
    tau_imp : ndarray, shape (6,)
        Impulsive joint torques at the heel strike, N*m*s (zero unless the trailing foot had to be held
        on the floor).
    impulses : ndarray, shape (4,)
        ``[dF_x, dF_n]`` of the trailing then the leading foot, N*s.
    fn_min : ndarray, shape (2,)
        Least normal force of the trailing and the leading foot in the double stance, N.
    """

    valid: bool
    message: str
    q_exit: np.ndarray
    qdot_exit: np.ndarray
    xi2_exit: float
    exit_error: float
    tau_imp: np.ndarray
    impulses: np.ndarray
    fn_min: np.ndarray


def _strike(q9, qd9, p, *, mu_s):
    """4-row heel strike (both feet stick, relabelled to the leading foot), holding the trailing foot down."""
    imp = _m.impact_map(q9, qd9, p, mu=mu_s, mu_s=mu_s, leading="stick", trailing="stick", relabel=True)
    tau = np.zeros(6)
    if not imp.valid and imp.impulses[1] < 0:
        B = imp.impulse_map[0:2, 9:]  # the trailing foot's (dF_x, dF_n) per unit impulsive joint torque
        tau = -np.linalg.pinv(B) @ np.asarray(imp.impulses[0:2], dtype=float)
        imp = _m.impact_map(q9, qd9, p, mu=mu_s, mu_s=mu_s, tau_imp=tau, leading="stick", trailing="stick",
                            relabel=True)
    return imp, tau


def double_stance_step(q9_minus: np.ndarray, qd9_minus: np.ndarray, ds: DoubleStance, p: BipedParams, *,
                       law: DoubleStanceLaw | None = None) -> DoubleStanceStep:
    """Heel strike with both feet sticking, then the closed-loop double stance ``ds`` (module docstring).

    Parameters
    ----------
    q9_minus, qd9_minus : ndarray, shape (9,)
        Pre-impact state (rad, m; rad/s, m/s) in the labels of the single stance that ends; the
        swing foot touches the floor.
    ds : DoubleStance
        Recorded double stance (labels of the next single stance: the touching-down foot is the stance).
    p : BipedParams
        Model parameters.
    law : DoubleStanceLaw, optional
        The closed loop; default :class:`DoubleStanceLaw` ().

    Returns
    -------
    DoubleStanceStep
    """
    from ..control.constraints import DEFAULT_C, VirtualConstraint
    from ..control.controllers import Gains, force_target_of
    from ..control.hybrid import HybridOptions, PhaseSpec
    from ..errors import ParameterError

    law = DoubleStanceLaw() if law is None else law
    imp, tau = _strike(np.asarray(q9_minus, float), np.asarray(qd9_minus, float), p, mu_s=law.mu_s)
    problems = [] if imp.valid else [f"heel strike: {imp.message}"]
    path = ds.replan(imp.q_plus, imp.qdot_plus) if law.replan else (
        ds.blended(imp.q_plus[:7], imp.qdot_plus[:7]) if law.entry == "blend" else ds)
    name = ds.name or "S2"
    vc = VirtualConstraint(H0=np.eye(7), c=DEFAULT_C, alpha=path.alpha, theta_plus=0.0, theta_minus=ds.duration_s,
                           phase=name, mode="S2", parametrization="time", alpha_all=path.alpha)
    spec = PhaseSpec(name=name, kind="S2", mode="S2", t_start=0.0, t_end=ds.duration_s, stance_side="left",
                     constraint=vc, q0=imp.q_plus, qdot0=imp.qdot_plus, law="qp", torque_weights=law.torque_weights,
                     damping=law.damping, unload_swing=True,
                     force_target=force_target_of(path.load_target(law)),
                     force_weight=law.force_weight)
    # no rate guard (HybridOptions.max_rate_rad_s guards validate's closed loop against the recording): the map
    # runs double stances from states away from the recording, and the lean loop below has none either
    opts = HybridOptions(gains=Gains(law.kp, law.kd), dt=law.dt, mu_s=law.mu_s, restart=False,
                         compiled_qp=compiled_double_stance(), max_rate_rad_s=np.inf)
    nan7 = np.full(7, np.nan)
    try:
        loop = _generic_loop if (opts.compiled_qp or GENERIC_LOOP) else _closed_loop
        q_e, qd_e, fn, failure, fraction = loop(spec, p, opts)
    except (ParameterError, np.linalg.LinAlgError) as e:
        problems.append(f"double stance {name!r}: the closed loop did not run: {e}")
        return DoubleStanceStep(False, "; ".join(problems), nan7, nan7, np.nan, np.nan, tau,
                                np.asarray(imp.impulses), np.full(2, np.nan))
    if failure:
        problems.append(f"double stance {name!r}: {failure} (at {fraction:.0%} of it)")
    return DoubleStanceStep(
        valid=not problems, message="; ".join(problems) if problems else "ok", q_exit=q_e[:7].copy(),
        qdot_exit=qd_e[:7].copy(), xi2_exit=float(_m.mass_matrix(q_e, p)[0, :7] @ qd_e[:7]),
        exit_error=float(np.max(np.abs(q_e[:7] - ds.exit_state[0]))), tau_imp=tau,
        impulses=np.asarray(imp.impulses), fn_min=np.array([np.min(fn[:, 3]), np.min(fn[:, 1])]))


class _LeanQP:
    """The double stance's ``law="qp"`` controller (both feet sticking, time-parametrized path) without the
    generic controller's wrappers: the same floating-point operations as
    :meth:`slippipe.control.controllers.PhaseController.evaluate` (affine dynamics, outputs, the damped
    least-squares QP), returning only what the closed loop reads: ``(u, qddot, forces, condition)``, the
    condition None where the contact constraints admit no torques.

    ``max_condition``: the closed loop's largest accepted condition number (``HybridOptions.max_condition``);
    the condition is only compared with it (:meth:`condition`)."""

    def __init__(self, ctrl, p: BipedParams, max_condition: float):
        self.ctrl, self.p, self.pa, self.vc = ctrl, p, p.array, ctrl.constraint
        self.rows, self.Cf = ctrl._matrices
        self.weight = p.total_mass * p.gravity
        self.reg = ctrl.damping**2 * np.diag(ctrl.torque_weights)
        self.reg_min = ctrl.damping**2 * float(np.min(ctrl.torque_weights))
        # trace(H) below this: the bound sqrt(trace / reg_min) on sqrt(cond(H)) is under max_condition / 10
        self.trace_limit = (0.1 * float(max_condition)) ** 2 * self.reg_min

    def affine(self, q, qd):
        """``a0, A_u, f0, F_u`` of :func:`slippipe.control.controllers.affine_dynamics` (both feet sticking)."""
        from ..control.controllers import affine_dynamics

        aff = affine_dynamics(q, qd, self.p, mode=("stick", "stick"), _matrices=(self.rows, self.Cf))
        return aff.a0, aff.A_u, aff.f0, aff.F_u

    def condition(self, H) -> float:
        """``sqrt(cond(H))`` (2-norm), or an upper bound on it where that bound is below a tenth of
        ``max_condition``. ``H`` is the regularization ``damping^2 W`` plus positive semi-definite terms, so
        ``lambda_min >= damping^2 min(W)``, ``lambda_max <= trace(H)`` and ``cond <= trace(H) / (damping^2
        min(W))``: the check ``condition > max_condition`` then has the SVD's answer (a margin of 10 against
        its rounding), and the SVD, which costs more than the rest of the law, runs only where the bound does
        not decide."""
        tr = float(np.trace(H))
        if np.isfinite(tr) and self.reg_min > 0 and tr < self.trace_limit:
            return float(np.sqrt(tr / self.reg_min))
        return float(np.sqrt(np.linalg.cond(H)))

    def project(self, q, qd, pa, phi0_st: float, phi0_sw: float, target, tol: float, max_iter: int = 20):
        """The state ``(q, qd)`` projected on the contacts (:func:`_project_stick`)."""
        return _project_stick(q, qd, pa, phi0_st, phi0_sw, target, tol, max_iter)

    def __call__(self, t: float, q, qd, condition: bool):
        from ..control.controllers import contact_constraints, solve_qp

        c, vc = self.ctrl, self.vc
        a0, A_u, f0, F_u = self.affine(q, qd)
        theta = float(t + c.time_offset)
        h, dh, ddh = vc.h_all(theta)
        J = vc.H0
        y = vc.H0 @ q[:7] - h
        ydot = J @ qd[:7] - dh
        b = -ddh
        J9 = c._J9
        J9[:, :7] = J
        v = -c.gains.kp * y - c.gains.kd * ydot
        M = J9 @ A_u
        rhs = v - J9 @ a0 - b
        Mw = M * c.output_weights[:, None]
        H = M.T @ Mw + self.reg
        g = -(Mw.T @ rhs)
        G, hh, _ = contact_constraints(f0, F_u, c._states, mu_s=c.mu_s)
        s = min(max((theta - vc.theta_plus) / vc.dtheta, 0.0), 1.0)
        pinned = False
        if c.force_target is not None:
            target = np.asarray(c.force_target(s), dtype=float)
            m = np.isfinite(target)
            if m.any():
                pinned = True
                Fw = F_u[m] * (c.force_weight / self.weight)
                H = H + Fw.T @ Fw
                g = g + Fw.T @ ((f0[m] - target[m]) * (c.force_weight / self.weight))
        if c.unload_swing and not pinned and c._states[1] != "free":
            G = np.vstack([G, F_u[3]])
            hh = np.append(hh, self.weight * (1.0 - s) - f0[3])
        u, _ = solve_qp(H, g, G, hh)
        cond = self.condition(H) if condition else float("nan")  # before the check, as the generic law
        if not np.all(np.isfinite(u)):
            return u, np.full(9, np.nan), np.full(4, np.nan), None
        return u, a0 + A_u @ u, f0 + F_u @ u, cond


class _KernelQP(_LeanQP):
    """:class:`_LeanQP` with the torque law and the projection's linear algebra compiled
    (:func:`slippipe.hzd._kernels.ds_qp_law` from the model's terms, which the model's kernels compute here): the
    same numbers as the numpy law up to rounding (the products and solves sum in another order). A state that is
    not finite, or a solve that meets a singular matrix, takes the numpy law."""

    def __init__(self, ctrl, p: BipedParams, max_condition: float):
        super().__init__(ctrl, p, max_condition)
        vc, tgt = ctrl.constraint, ctrl.force_target
        rows, Cf = ctrl._matrices
        if tuple(ctrl._states) != ("stick", "stick") or vc.parametrization != "time" \
                or not np.array_equal(rows, np.arange(4)):
            raise ValueError("_KernelQP: the compiled law is the double stance's (both feet sticking, a time path)")
        c0, c1, c2 = vc._power
        s_tab, F_tab = (np.zeros(0), np.zeros((0, 4))) if tgt is None else tgt.table
        self.args = (np.ascontiguousarray(Cf, dtype=float), np.ascontiguousarray(vc.H0, dtype=float),
                     np.ascontiguousarray(c0, dtype=float), np.ascontiguousarray(c1, dtype=float),
                     np.ascontiguousarray(c2, dtype=float), float(vc.theta_plus), float(vc.dtheta),
                     float(ctrl.gains.kp), float(ctrl.gains.kd), np.ascontiguousarray(ctrl.output_weights, dtype=float),
                     np.ascontiguousarray(ctrl.torque_weights, dtype=float), float(ctrl.damping), float(ctrl.mu_s),
                     float(self.weight), bool(ctrl.unload_swing), np.ascontiguousarray(s_tab, dtype=float),
                     np.ascontiguousarray(F_tab, dtype=float), float(ctrl.force_weight))

    def __call__(self, t: float, q, qd, condition: bool):
        from ._kernels import ds_qp_law

        D, hq, Gv = _kf.dhg(q, qd, self.pa)
        _, E, edq = _kf.contact_terms_kernel(q, qd, self.pa, 0.0, 0.0)
        status, u, qddot, forces, H, tr = ds_qp_law(D, hq, Gv, E, edq, q, qd, float(t + self.ctrl.time_offset),
                                                    *self.args)
        if status == 1:   # not finite, or a singular solve: the numpy law decides
            return super().__call__(t, q, qd, condition)
        cond = float("nan")
        if condition:
            cond = (math.sqrt(tr / self.reg_min) if math.isfinite(tr) and self.reg_min > 0 and tr < self.trace_limit
                    else self.condition(H))
        if status == 2:
            return u, qddot, forces, None
        return u, qddot, forces, cond

    def project(self, q, qd, pa, phi0_st: float, phi0_sw: float, target, tol: float, max_iter: int = 20):
        """:func:`_project_stick` with its linear algebra compiled (:func:`slippipe.hzd._kernels.ds_position_step`,
        :func:`~slippipe.hzd._kernels.ds_velocity_projection`): the same up to rounding; where a matrix is singular,
        :func:`_project_stick` itself."""
        from ._kernels import ds_position_step, ds_velocity_projection

        q0, qd0 = q.copy(), qd.copy()
        try:
            g, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
            fresh = True
            for _ in range(max_iter):
                if not fresh:
                    g, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
                    fresh = True
                if ds_position_step(q, g, E, target, tol):
                    break
                fresh = False
            D, _, _ = _kf.dhg(q, qd, pa)
            if not fresh:
                _, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
            return q, ds_velocity_projection(D, E, qd)
        except ZeroDivisionError:
            return _project_stick(q0, qd0, pa, phi0_st, phi0_sw, target, tol, max_iter)


def _checker(p: BipedParams, opts):
    """``check(x, u, forces, cond) -> str``: why a double-stance sample fails, or ``""``: the checks of the generic
    closed loop (:meth:`slippipe.control.hybrid._PhaseRun.check`, both feet sticking; same order, thresholds and
    messages), its constants computed once. ``cond`` None: the torque law found no admissible torques."""
    from ..control.hybrid import _hip_height

    weight = p.total_mass * p.gravity
    tol = opts.fn_tol_bw * weight
    cone_fn = opts.cone_min_fn_bw * weight
    mu_s, max_condition = opts.mu_s, opts.max_condition
    half_leg = 0.5 * (p.thigh_length + p.shank_length)

    def check(x, u, forces, cond) -> str:
        if cond is None:
            return "infeasible: no torques keep the contact forces in the friction cone"
        if not (np.isfinite(x).all() and np.isfinite(u).all()):
            return "non-finite state or torques (singular decoupling matrix)"
        if not math.isfinite(cond) or cond > max_condition:
            return f"singular decoupling matrix (condition {cond:.3g} > {max_condition:.3g})"
        for i, label in enumerate(("stance", "swing")):
            fx, fn = forces[2 * i], forces[2 * i + 1]
            if fn < -tol:
                return f"{label} foot F_n = {fn:.4g} N < 0 (lifts off)"
            if fn > cone_fn and abs(fx) > mu_s * fn + tol:
                return (f"{label} foot friction cone violated: |F_x|/F_n = {abs(fx) / max(fn, 1e-300):.3g} "
                        f"> mu_s = {mu_s:.3g}")
        hip_y = _hip_height(x[:9], p)
        if abs(x[0]) > 1.2:
            return f"fall: |q1| = {abs(x[0]):.3g} rad > 1.2 rad"
        if math.isfinite(hip_y) and hip_y < half_leg:
            return f"fall: hip {hip_y:.3f} m above the floor (< half the leg length)"
        return ""

    return check


#: Rows of the contact constraints enforced with both feet sticking (``mode_matrices(("stick", "stick"))``).
_STICK_ROWS = np.arange(4)


def _project_stick(q, qd, pa, phi0_st: float, phi0_sw: float, target, tol: float, max_iter: int = 20):
    """:func:`slippipe.model.project_to_constraints` with both feet sticking and the full target ``target`` (4,:
    the x rows' targets and ``0`` for the y rows) given, without the checks of its arguments: the same operations
    (bit for bit), with the contact terms computed once per configuration (the original evaluates them again at
    an unchanged ``q``). ``q``, ``qd`` (9,) are overwritten."""
    rows = _STICK_ROWS
    g, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
    fresh = True   # g, E are those of the current q
    for _ in range(max_iter):
        if not fresh:
            g, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
            fresh = True
        r = g[rows] - target[rows]
        if np.max(np.abs(r)) <= tol:
            break
        K = E[rows]
        q -= K.T @ np.linalg.solve(K @ K.T, r)
        fresh = False
    D, _, _ = _kf.dhg(q, qd, pa)
    if not fresh:
        _, E, _ = _kf.contact_terms_kernel(q, qd, pa, phi0_st, phi0_sw)
    K = E[rows]
    DinvKt = np.linalg.solve(D, K.T)
    qd = qd - DinvKt @ np.linalg.solve(K @ DinvKt, K @ qd)
    return q, qd


def _generic_loop(spec, p: BipedParams, opts):
    """:func:`_closed_loop` by :func:`slippipe.control.hybrid.simulate_hybrid` (the compiled law with
    ``opts.compiled_qp``; else the generic numpy closed loop that :func:`_closed_loop` reproduces)."""
    from ..control.hybrid import simulate_hybrid

    res = simulate_hybrid([spec], p, options=opts)
    rec = res.phases[0]
    failure = "" if rec.status == "ok" else (rec.failure or rec.status)
    return res.q[-1], res.qdot[-1], res.forces, failure, rec.completed_fraction


def _closed_loop(spec, p: BipedParams, opts):
    """The closed-loop double stance ``spec`` (one :class:`slippipe.control.hybrid.PhaseSpec`, both feet sticking,
    ``law="qp"``, time-parametrized, events switching, no restart): the numbers of
    :func:`slippipe.control.hybrid.simulate_hybrid` of it (bit for bit with ``KERNEL_LAW = False``, up to rounding
    with the compiled law) with fewer Python calls per step.

    Returns ``(q_e, qdot_e, forces, failure, completed_fraction)``: the last valid sample (9 + 9), the recorded
    samples' contact forces (n, 4, N), the failure ("" if none) and the fraction of the phase reached.
    ``opts``: the :class:`slippipe.control.hybrid.HybridOptions` (gains, step, ``mu_s``, the failure thresholds).

    A double stance that fails with the compiled law is run again with the numpy law, whose failure is then the
    generic loop's bit for bit: the failing sample is often the end of a diverging step (through a singularity;
    ``|q1|`` of several rad), whose state, and so which check fails first, the rounding decides.
    """
    out = _run_closed_loop(spec, p, opts, KERNEL_LAW)
    if out[3] and KERNEL_LAW:
        out = _run_closed_loop(spec, p, opts, False)
    return out


def _run_closed_loop(spec, p: BipedParams, opts, kernel: bool):
    """:func:`_closed_loop` with the compiled torque law (``kernel``) or the numpy one."""
    from ..control.controllers import PhaseController
    from ..model import project_to_constraints

    mode = ("stick", "stick")
    pa = p.array
    q, qd = np.asarray(spec.q0, dtype=float).copy(), np.asarray(spec.qdot0, dtype=float).copy()
    beta = _kf.absolute_angles(q)
    phi0_st, phi0_sw = float(beta[6]), float(beta[5])
    q[7:9], qd[7:9] = 0.0, 0.0
    q, qd = project_to_constraints(q, qd, p, mode=mode, phi0_st=phi0_st, phi0_sw=phi0_sw, g_target=np.full(4, np.nan))
    t0 = t = float(spec.t_start)
    ctrl = PhaseController(spec.constraint, p, mode=mode, gains=opts.gains, mu=spec.mu, slip_sign_st=0.0,
                           slip_sign_sw=0.0, r_u=spec.r_u, time_offset=0.0, torque_weights=spec.torque_weights,
                           law="qp", output_weights=spec.output_weights, damping=spec.damping, mu_s=opts.mu_s,
                           unload_swing=spec.unload_swing, force_target=spec.force_target,
                           force_weight=spec.force_weight)
    law_of = (_KernelQP if kernel else _LeanQP)(ctrl, p, opts.max_condition)
    T = spec.duration
    n_steps = max(1, int(math.ceil((t0 + T - t0) / opts.dt - 1e-9)))
    h = (t0 + T - t0) / n_steps
    g_ref, _, _ = _kf.contact_terms(q, qd, pa, phi0_st, phi0_sw)
    target = np.zeros(4)   # the x rows at their entry values, the y rows on the floor
    target[0], target[2] = g_ref[0], g_ref[2]
    x = np.concatenate([q, qd])
    u, qddot, forces, cond = law_of(t, x[:9], x[9:], True)
    samples = [forces.copy()]
    check = _checker(p, opts)
    failure = check(x, u, forces, cond)

    def rhs(tt, xx):
        return np.concatenate([xx[9:], law_of(tt, xx[:9], xx[9:], False)[1]])

    k = 0
    while not failure and k < n_steps:
        t_new = t0 + (k + 1) * h
        k1 = np.concatenate([x[9:], qddot])
        k2 = rhs(t + h / 2, x + h / 2 * k1)
        k3 = rhs(t + h / 2, x + h / 2 * k2)
        k4 = rhs(t + h, x + h * k3)
        xx = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        qq, qv = law_of.project(xx[:9].copy(), xx[9:].copy(), pa, phi0_st, phi0_sw, target, 1e-11)
        x_new = np.concatenate([qq, qv])
        u, qddot, forces, cond = law_of(t_new, x_new[:9], x_new[9:], True)
        failure = check(x_new, u, forces, cond)
        if failure:
            t = t_new
            break
        x, t = x_new, t_new
        k += 1
        samples.append(forces.copy())
    fraction = 1.0 if not failure else (min(1.0, (t - t0) / T) if T > 0 else 1.0)
    return x[:9].copy(), x[9:].copy(), np.array(samples), failure, fraction


def single_stance_from(zd: NonslipZeroDynamics, step: DoubleStanceStep) -> tuple[bool, float, float, float]:
    """The single stance after a double stance: ``(completed, theta_e, theta_end, xi2-)`` (closed form from
    ``theta_e = c q_exit`` with ``zeta = xi2_exit^2 / 2``; ``xi2-`` NaN if it does not complete)."""
    g = zd.gait
    sign = float(np.sign(zd.I_minus) * np.sign(g.delta_theta))
    if not (np.all(np.isfinite(step.q_exit)) and np.sign(step.xi2_exit) == sign):
        return False, float("nan"), float("nan"), float("nan")
    th_e = float(g.c @ step.q_exit)
    done, th_end, z_end = zd.phase_end(0.5 * step.xi2_exit**2, th_e)
    return bool(done), th_e, float(th_end), float(sign * np.sqrt(2.0 * z_end)) if done else float("nan")



class _LazyGrid:
    """The map's grid values, each computed on first use (``get(k)``); iterating computes them all."""

    def __init__(self, get, n: int):
        self._get, self._vals = get, [None] * int(n)

    def __len__(self) -> int:
        return len(self._vals)

    def __getitem__(self, k: int):
        if self._vals[k] is None:
            self._vals[k] = self._get(k)
        return self._vals[k]

    def __iter__(self):
        return (self[k] for k in range(len(self)))


def _invariant_region(admissible, vals, mags, a_star: float, n_bisect: int) -> tuple[float, float]:
    """``(zeta_min, zeta_max)`` of the interval of admissible grid points around ``|xi2*| = a_star``, each end
    refined by ``n_bisect`` bisections between its last admissible and first inadmissible grid point
    (``admissible(|xi2-|)``; ``0`` / ``inf`` where the grid ends inside the interval). ``vals[k][3]`` says whether
    grid point ``k`` is admissible; the walk reads only the points up to the first inadmissible one each way."""
    k = int(np.argmin(np.abs(mags - a_star)))
    lo, hi = k, k
    while lo > 0 and vals[lo - 1][3]:
        lo -= 1
    while hi < len(mags) - 1 and vals[hi + 1][3]:
        hi += 1

    def edge(a_ok, a_bad):
        for _ in range(n_bisect):
            m = 0.5 * (a_ok + a_bad)
            a_ok, a_bad = (m, a_bad) if admissible(m) else (a_ok, m)
        return a_ok

    a_lo = 0.0 if lo == 0 else edge(mags[lo], mags[lo - 1])
    a_hi = np.inf if hi == len(mags) - 1 else edge(mags[hi], mags[hi + 1])
    return 0.5 * a_lo**2, 0.5 * a_hi**2

def poincare_map_ds(gait: Gait, ds: DoubleStance, p: BipedParams, *, mu: float,
                    zd: NonslipZeroDynamics | None = None, law: DoubleStanceLaw | None = None,
                    xi2_range=(0.4, 2.0), n_grid: int = 9, n_bisect: int = 6, region: bool = True) -> PoincareResult:
    """Poincaré map of walking through its recorded double stance: ``S1 -> strike -> S2 -> toe-off -> S1``.

    Parameters
    ----------
    gait : Gait
        Single-stance constraints from the double stance's recorded exit configuration
        (``theta+ = c q_e``, ``alpha_0 = H0 q_e``) to the model's touchdown.
    ds : DoubleStance
        The double stance between two steps of ``gait``.
    p : BipedParams
        Model parameters.
    mu : float
        Floor friction of the single stance's force check.
    zd : NonslipZeroDynamics, optional
        Tables of ``gait``.
    law : DoubleStanceLaw, optional
        The double stance's closed loop; default :class:`DoubleStanceLaw` ().
    xi2_range : (float, float), default (0.4, 2.0)
        Where the fixed point is bracketed and the invariant region searched, in multiples of the
        recorded toe-off ``|xi2|``.
    n_grid : int, default 9
        Points of the geometric grid on ``xi2_range``.
    n_bisect : int, default 6
        Bisection steps at each end of the invariant region (``2^-6`` of a grid cell, about 0.3 %).
    region : bool, default True
        Search the invariant region; False leaves ``invariant_region_zeta_min`` / ``_max`` NaN and saves its
        closed-loop double stances (the cross-check's re-planned map stores no region). Everything else is
        the same, bit for bit: each closed-loop double stance is computed once per ``xi2-`` and only where the
        answer needs it (the grid point past the first bracketing cell is not computed unless the region's walk
        or a map without fixed point reads it).

    Returns
    -------
    PoincareResult
        ``model = "double stance"``; ``delta = xi2_e / xi2-`` at the fixed point (strike and double
        stance together); ``F_minus``, ``V_minus``, ``V_max`` are the single stance's from ``theta+``;
        ``multiplier`` is ``d xi2-' / d xi2-`` (central differences, step ``1e-3 |xi2*|``); ``step_time``
        is single plus double stance; ``tau_gain`` the strike's impulsive torques per rad/s of
        ``thetadot-``; ``eta_plus`` the largest ``|eta2|`` at toe-off per rad/s of ``thetadot``;
        ``invariant_region_zeta_min`` / ``_max`` the ends of the interval of ``zeta-`` around the
        fixed point whose strike, double stance and single stance are admissible and complete
        (``0`` / ``inf`` where the grid ends inside it). ``stable`` is ``|multiplier| < 1`` with an
        admissible fixed point.
    """
    zd = NonslipZeroDynamics(gait, p) if zd is None else zd
    law = DoubleStanceLaw() if law is None else law
    sign = float(np.sign(zd.I_minus) * np.sign(gait.delta_theta))  # sign of forward xi2
    I_m = zd.I_minus
    q9m = _q9(gait.q(gait.theta_minus))
    w = _q9(gait.dq(gait.theta_minus))
    cache: dict = {}

    def step(xi2m: float):
        key = float(xi2m)
        if key not in cache:
            st = double_stance_step(q9m, w * (key / I_m), ds, p, law=law)
            done, th_e, _, nxt = single_stance_from(zd, st)
            cache[key] = (nxt if st.valid else np.nan, st, th_e, bool(done and st.valid))
        return cache[key]

    q_e, qd_e = ds.exit_state
    xi2_rec = abs(float(_m.mass_matrix(_q9(q_e), p)[0, :7] @ qd_e))
    if not xi2_rec > 0:
        raise HzdError(f"double stance {ds.name!r}: the recorded toe-off has no angular momentum about the "
                       "stance contact")
    mags = xi2_rec * np.geomspace(xi2_range[0], xi2_range[1], int(n_grid))
    vals = _LazyGrid(lambda k: step(sign * mags[k]), len(mags))
    msgs = []
    xi2_star = np.nan
    for k in range(len(mags) - 1):
        x0, x1 = sign * mags[k], sign * mags[k + 1]
        n0 = vals[k][0]
        if not np.isfinite(n0):
            continue
        n1 = vals[k + 1][0]
        if np.isfinite(n1) and (n0 - x0) * (n1 - x1) <= 0:
            xi2_star = brentq(lambda x: step(x)[0] - x, x0, x1, xtol=1e-8 * xi2_rec, rtol=1e-10)
            break
    exists = bool(np.isfinite(xi2_star))
    mult = delta = step_time = z_star = thd = eta = np.nan
    grf_ok = False
    tau_gain = np.full(6, np.nan)
    zmin = zmax = np.nan
    th_start = xi2_start = fn_min = ratio = np.nan
    if exists:
        _, st, th_e, _ = step(xi2_star)
        h = 1e-3 * abs(xi2_star)
        mult = (step(xi2_star + h)[0] - step(xi2_star - h)[0]) / (2 * h)
        delta = st.xi2_exit / xi2_star
        z_star = 0.5 * xi2_star**2
        thd = xi2_star / I_m
        tau_gain = st.tau_imp / abs(thd)
        th = np.linspace(th_e, gait.theta_minus, 801)
        z = zd.zeta_from(th, th_e, 0.5 * st.xi2_exit**2)
        thdot = np.sqrt(2 * np.maximum(z, 1e-300)) / np.abs(zd.terms(th)[0])
        step_time = float(abs(trapezoid(1.0 / thdot, th))) + ds.duration_s
        fx, fn = zd.ground_reaction(th, z)
        grf_ok = bool(np.all(fn > 0) and np.all(np.abs(fx) <= law.mu_s * fn))
        fn_min, ratio = friction_summary(fx, fn)
        th_start, xi2_start = float(th_e), float(st.xi2_exit)
        eta = float(np.max(np.abs(gait.eta(st.q_exit, st.qdot_exit)[1])) / max(abs(float(gait.c @ st.qdot_exit)),
                                                                               1e-12))
        if not grf_ok:
            msgs.append(f"the fixed-point single stance violates F_n > 0 or the friction cone (min F_n "
                        f"{fn_min:.4g} N, max |F_x|/F_n {ratio:.3g} where F_n > 0, vs mu_s {law.mu_s:.3g})")
        if not abs(mult) < 1.0:
            msgs.append(f"the fixed point is unstable (|d xi2-'/d xi2-| = {abs(mult):.4g} >= 1)")
    if exists and region:
        zmin, zmax = _invariant_region(lambda a: step(sign * a)[3], vals, mags, abs(xi2_star), int(n_bisect))
    elif not exists:
        done = [v for v in vals if np.isfinite(v[0])]
        trend = ""
        if done:
            r = [abs(v[0]) / abs(sign * a) for v, a in zip(vals, mags) if np.isfinite(v[0])]
            trend = f"; |xi2-'| / |xi2-| = {min(r):.3f}-{max(r):.3f} where the step completes"
            # where the momentum goes, at the completed step nearest to the recorded toe-off xi2
            k = min((i for i, v in enumerate(vals) if np.isfinite(v[0])), key=lambda i: abs(np.log(mags[i] / xi2_rec)))
            st_k = vals[k][1]
            trend += (f"; {PHASE_SHARES} {mags[k]:.4g}: the heel strike and double stance {ds.name} keep "
                      f"{100 * st_k.xi2_exit / (sign * mags[k]):.1f} %, the single stance "
                      f"{100 * vals[k][0] / st_k.xi2_exit:.1f} % of xi2")
        if not done:  # why no step completes, at the grid point nearest to the recorded toe-off xi2
            k = int(np.argmin(np.abs(np.log(mags / xi2_rec))))
            st_k = vals[k][1]
            trend = (f"; no step completes: at |xi2-| = {mags[k]:.4g}, "
                     + (st_k.message if not st_k.valid else "the single stance does not reach the touchdown from "
                        f"the double stance's toe-off (xi2 {st_k.xi2_exit:.4g} kg*m^2/s)"))
        msgs.append("no fixed point of the map through the double stance for |xi2-| within "
                    f"{xi2_range[0]:g}-{xi2_range[1]:g} times the recorded toe-off ({xi2_rec:.4g} kg*m^2/s)" + trend)
    stable = bool(exists and abs(mult) < 1.0)
    return PoincareResult(
        delta=float(delta), F_minus=zd.F_minus, V_minus=zd.V_minus, V_max=zd.V_max, fixed_point_zeta=float(z_star),
        fixed_point_xi2=float(xi2_star), multiplier=float(mult), stable=stable, exists=exists,
        invariant_region_zeta_min=float(zmin), fixed_point_thetadot=float(thd), step_time=float(step_time),
        grf_ok=grf_ok, tau_gain=np.asarray(tau_gain, dtype=float), eta_plus=float(eta),
        success=bool(stable and grf_ok),
        message="; ".join(msgs) if msgs else "stable period-one gait through the recorded double stance",
        model="double stance", invariant_region_zeta_max=float(zmax), double_stance=ds.name,
        theta_start=float(th_start), xi2_start=float(xi2_start), min_fn=float(fn_min), max_friction_ratio=float(ratio),
        friction_mu=float(law.mu_s), double_stance_pinned=bool(ds.forces is not None and law.use_forces))
