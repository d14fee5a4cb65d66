"""Stage ``hzd``: hybrid zero dynamics of the fitted gait (issue 13), written to ``/hzd``.

Reads the validate stage's ``/model`` (``constraints/<phase>`` with ``alpha``
(6 x (M+1)) and attributes ``theta_range``, ``mode``, ``parametrization``;
``params`` with the ``param_<name>`` model parameters) and ``/coordinates``
(measured ``q``, ``x_s``) and writes

- ``/hzd`` attributes ``fixed_point_xi2``, ``multiplier``, ``stable``,
  ``invariant_region_zeta_min`` of the normal gait (the single-stance phase
  before the slip, or the first one), and for slip trials ``recovery``
  (``success``/``failure``) with ``failure_phase`` and ``failure_event``;
- ``/hzd/portrait/{measured,predicted}/{theta,xi2,x_s}``;
- ``/hzd/sweep/{value,verdict,zeta_final}`` when a sweep is asked for.

Fitted constraints are not hybrid invariant; with ``invariant = "make"``
(default) each gait keeps its fitted control points 2..M and gets the
invariant ``alpha_0``, ``alpha_1`` and ankle impulses of model.md §3
(:func:`slippipe.hzd.hybrid_invariant_gait`); the largest change is recorded.
The science is in :mod:`slippipe.hzd`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..hzd import Gait, HzdError, PoincareResult, RecoveryChain, hybrid_invariant_gait, poincare_map
from ..hzd.impacts import touchdown_by_knee, touchdown_end
from ..hzd.nonslip import NonslipZeroDynamics
from ..hzd.portrait import measured_zero_dynamics
from ..hzd.results import HzdResult, sweep_table
from ..hzd.sweep import SWEEP_KINDS, SweepResult, sweep_chain
from ..model import PARAM_NAMES, BipedParams, ModelParameterError
from ..trial import Group
from .base import Stage, StageContext, StageParams, StageSkipped, check_option, param

__all__ = ["HzdStage", "HzdParams", "sweep_recovery", "gaits_from_model", "params_from_model", "analyze"]


@dataclass(frozen=True)
class HzdParams(StageParams):
    """Parameters of the hzd stage (``slippipe validate --help``, ``slippipe hzd --help``)."""

    sweep: str = param("none", help="Recovery sweep: the pre-slip xi2 or b_n of Eq. 7 (none: no sweep).",
                       choices=("none", "xi2", "b_n"))
    range: str = param("auto", help="Sweep range 'A B', relative to the normal gait's fixed point xi2* "
                       "(xi2: A*xi2* .. B*xi2*, default 0.3 1.6; b_n: A*|xi2*| .. B*|xi2*|, default -0.6 0.6).")
    n: int = param(100, help="Number of sweep values.", min=2, max=10000)
    mu_slip: float = param(0.1, help="Kinetic friction of the slippery floor (slip impact and phase).", min=0.0)
    mu_slip_static: float = param(0.25, help="Static friction of the slippery floor (stick test).", min=0.0)
    mu_floor: float = param(0.8, help="Friction of the dry floor (touchdowns and non-slip phases).", min=0.0)
    invariant: str = param("make", help="Make the fitted gaits hybrid invariant (model.md §3) or use them as "
                           "fitted and report eta+.", choices=("make", "check"))
    trailing: str = param("auto", help="Trailing foot at heel strike: 'free' lifts off (paper Sec. 4), 'auto' "
                          "uses the 4-row impact when lifting off is impossible, then toes off at once.",
                          choices=("auto", "free"))


class _NotApplicable(Exception):
    """The recovery chain does not describe this trial's slip (reason already in the problems)."""


def params_from_model(attrs: dict, *, where: str = "/model/params") -> BipedParams:
    """``BipedParams`` from the ``param_<name>`` attributes of ``/model/params``."""
    values = {}
    missing = []
    for name in PARAM_NAMES:
        key = f"param_{name}"
        if key in attrs:
            values[name] = float(attrs[key])
        elif name in attrs:
            values[name] = float(attrs[name])
        else:
            missing.append(name)
    if missing:
        raise StageSkipped(f"{where}: missing model parameters {', '.join(missing[:4])}"
                           f"{' ...' if len(missing) > 4 else ''}; rerun the validate stage")
    try:
        return BipedParams.from_dict(values)
    except ModelParameterError as e:
        raise StageSkipped(f"{where}: {e}") from None


def _phase_key(name: str):
    m = re.search(r"(\d+)$", name)
    return (int(m.group(1)) if m else 10**9, name)


def gaits_from_model(constraints: Group) -> list[tuple[str, str, Gait]]:
    """Single-stance theta-parametrized phases of ``/model/constraints``: ``(name, mode, Gait)`` in order."""
    out = []
    for name in sorted(constraints.items, key=_phase_key):
        node = constraints.items[name]
        if not isinstance(node, Group) or "alpha" not in node:
            continue
        a = node.attrs
        if str(a.get("parametrization", "theta")) != "theta":
            continue
        mode = str(a.get("mode", name.split("_")[0]))
        if mode not in ("S1", "S3"):
            continue
        tr = np.asarray(a.get("theta_range", (np.nan, np.nan)), dtype=float).reshape(-1)
        alpha = np.asarray(node["alpha"].data, dtype=float)
        if alpha.shape[0] != 6 or tr.size != 2 or not np.all(np.isfinite(tr)):
            continue
        try:
            out.append((name, mode, Gait(alpha, theta_plus=tr[0], theta_minus=tr[1], name=name)))
        except HzdError:
            continue
    return out


def _invariant(gait: Gait, p, *, previous, leading, mu, xdot_s=0.0, problems=None, trailing="free"):
    if gait.order < 3:
        raise HzdError(f"gait {gait.name!r}: order {gait.order} < 3 cannot be made invariant")
    td = touchdown_end(gait, p)
    if td is None:
        moved = touchdown_by_knee(gait, p)
        if moved is None:
            raise HzdError(f"gait {gait.name!r}: the model's swing foot does not reach the floor near the end of the "
                           "phase; no heel strike to map")
        gait, shift = moved
        td = gait.theta_minus
        if problems is not None:
            problems.append(f"hzd: gait {gait.name!r}: the model's swing foot misses the floor; swing-knee end "
                            f"shifted by {shift:+.4f} rad to touch down at theta- = {td:.4f} rad")
    if abs(td - gait.theta_minus) > 1e-12:
        if problems is not None:
            problems.append(f"hzd: gait {gait.name!r} ends at the model's touchdown theta- = {td:.4f} rad "
                            f"(fitted {gait.theta_minus:.4f} rad)")
        gait = gait.restrict(td)
    new, info = hybrid_invariant_gait(gait.alpha, theta_minus=gait.theta_minus, p=p, mu=mu, previous=previous,
                                      previous_xdot_s=xdot_s, leading=leading, name=gait.name, trailing=trailing)
    change = float(np.max(np.abs(new.alpha[:, :2] - gait.alpha[:, :2])))
    return new, info, change


def _parse_range(text: str):
    if text in ("auto", "", None):
        return None
    parts = str(text).replace(",", " ").split()
    try:
        a, b = (float(v) for v in parts)
    except ValueError:
        raise HzdError(f"range: expected two numbers 'A B', got {text!r}.") from None
    return a, b


def analyze(phases, p: BipedParams, params: HzdParams, *, measured=None, problems=None) -> HzdResult:
    """The hzd analysis on gaits already read: periodic map, recovery chain, portraits, optional sweep.

    Parameters
    ----------
    phases : list of (name, mode, Gait)
        Single-stance phases in order (:func:`gaits_from_model`).
    p : BipedParams
        Model parameters.
    params : HzdParams
        Stage parameters.
    measured : dict, optional
        Measured portrait (:func:`slippipe.hzd.portrait.measured_zero_dynamics`).
    problems : list, optional
        Appended with notes.

    Returns
    -------
    HzdResult
    """
    problems = [] if problems is None else problems
    s3 = [i for i, (_, mode, _) in enumerate(phases) if mode == "S3"]
    s1 = [i for i, (_, mode, _) in enumerate(phases) if mode == "S1"]
    if not s1:
        raise StageSkipped("/model/constraints: no theta-parametrized single-stance (S1) phase")
    before = [i for i in s1 if s3 and i < s3[0]]
    candidates = before[::-1] if before else s1  # nearest normal step before the slip, else every S1 in order
    per = None
    reasons = []
    for i_n in candidates:
        normal = phases[i_n][2]
        trial_problems: list[str] = []
        try:
            if params.invariant == "make":
                normal, info, change = _invariant(normal, p, previous=None, leading="stick", mu=params.mu_floor,
                                                  problems=trial_problems, trailing=params.trailing)
                trial_problems.append(f"hzd: gait {normal.name!r} made hybrid invariant (alpha_0, alpha_1 changed "
                                      f"by up to {change:.3g} rad)")
            per = poincare_map(normal, p, mu=params.mu_floor, trailing=params.trailing)
        except HzdError as e:
            reasons.append(str(e))
            per = None
            continue
        problems.extend(trial_problems)
        break
    if per is None:
        return _failed("; ".join(reasons), measured, problems)
    if len(reasons):
        problems.append("hzd: single-stance phases skipped for the normal gait: " + "; ".join(reasons))
    if per.eta_plus > 1e-8:
        problems.append(f"hzd: the heel strike of {normal.name!r} leaves |eta+| = {per.eta_plus:.3g} "
                        "(not hybrid invariant); the restricted map is approximate")
    zd = NonslipZeroDynamics(normal, p)
    predicted = None
    if per.exists:
        th = zd.table.theta
        xi2 = zd.xi2(th, per.delta * per.fixed_point_xi2)
        predicted = {"theta": th, "xi2": xi2, "x_s": np.zeros_like(th)}
    recovery = None
    sweep = None
    if s3:
        i_s = s3[0]
        after = [i for i in s1 if i > i_s]
        if not after:
            problems.append("hzd: slip phase without a single-stance phase after it; no recovery chain")
        else:
            slip, rec_g = phases[i_s][2], phases[after[0]][2]
            if abs(rec_g.theta_plus - slip.theta_minus) < 1e-6 and len(after) > 1:
                # the slip stopped and the same stance leg went on without slip (S3 -> S1, no touchdown):
                # one slip-step gait through both pieces (least-squares Bezier, endpoints kept)
                th = np.concatenate([np.linspace(slip.theta_plus, slip.theta_minus, 40),
                                     np.linspace(rec_g.theta_plus, rec_g.theta_minus, 60)[1:]])
                y = np.vstack([slip.q(th[:40])[:, 1:], rec_g.q(th[40:])[:, 1:]])
                merged = Gait.fit(th, y, order=max(slip.order, rec_g.order), name=f"{slip.name}+{rec_g.name}")
                err = float(np.max(np.abs(merged.q(th)[:, 1:] - y)))
                problems.append(f"hzd: {slip.name} stops slipping and continues as {rec_g.name} on the same leg; "
                                f"one slip-step gait fitted through both (max error {err:.3g} rad)")
                slip, rec_g = merged, phases[after[1]][2]
            try:
                if params.invariant == "make":
                    slip, _, _ = _invariant(slip, p, previous=normal, leading="slide", mu=params.mu_slip,
                                            problems=problems, trailing=params.trailing)
                    rec_g, _, _ = _invariant(rec_g, p, previous=slip, leading="stick", mu=params.mu_floor,
                                             problems=problems, trailing=params.trailing)
                chain = RecoveryChain(normal, slip, rec_g, p, mu_slip=params.mu_slip, mu_floor=params.mu_floor,
                                      mu_slip_static=params.mu_slip_static, trailing=params.trailing)
                if per.exists:
                    recovery = chain.evaluate(per.fixed_point_xi2)
                    if (recovery.failure_phase, recovery.failure_event) == ("slip_impact", "invalid_impact"):
                        # the model's slip touchdown is not the chain's (e.g. the trailing foot stays down: S4)
                        problems.append(f"hzd: recovery chain not applicable: {recovery.message}")
                        recovery = None
                        raise _NotApplicable
                    predicted = recovery.portrait()
                    if params.sweep != "none":
                        sweep = sweep_chain(chain, kind=params.sweep, value_range=_parse_range(params.range),
                                            n=params.n)
                else:
                    problems.append(f"hzd: no recovery chain: {per.message}")
            except HzdError as e:
                problems.append(f"hzd: recovery chain not evaluated: {e}")
            except _NotApplicable:
                pass
    msg = per.message if recovery is None else f"{per.message}; recovery: {recovery.message}"
    return HzdResult(per, recovery, measured, predicted, sweep, success=True, message=msg,
                     problems=tuple(problems))


def _failed(message: str, measured, problems) -> HzdResult:
    """A result without a periodic map (NaN numbers, ``stable`` False) and the reason."""
    nan = float("nan")
    per = PoincareResult(delta=nan, F_minus=nan, V_minus=nan, V_max=nan, fixed_point_zeta=nan, fixed_point_xi2=nan,
                         multiplier=nan, stable=False, exists=False, invariant_region_zeta_min=nan,
                         fixed_point_thetadot=nan, step_time=nan, grf_ok=False, tau_gain=np.full(6, np.nan),
                         eta_plus=nan, success=False, message=message)
    problems.append(f"hzd: no restricted Poincare map: {message}")
    return HzdResult(per, None, measured, None, None, success=False, message=message, problems=tuple(problems))


def _measured(ctx: StageContext, p: BipedParams):
    """Measured portrait per stance (q is relabelled and x_s restarts at each touchdown)."""
    if not ctx.has("coordinates"):
        return None
    coords = ctx.group("coordinates")
    try:
        t = np.asarray(coords["time"].data, dtype=float)
        q = np.asarray(coords["q"].data, dtype=float)
    except KeyError:
        return None
    n = t.size
    stance = np.asarray(coords["stance"].data).astype(str) if "stance" in coords else np.full(n, "")
    x_abs = np.full(n, np.nan)
    for side in ("left", "right"):
        if f"x_s/{side}" in coords:
            xs_side = np.asarray(coords[f"x_s/{side}"].data, dtype=float).reshape(-1)
            if xs_side.size == n:
                sel = stance == side
                x_abs[sel] = xs_side[sel]
    out = {k: np.full(n, np.nan) for k in ("theta", "xi2", "x_s")}
    change = np.nonzero(stance[1:] != stance[:-1])[0] + 1
    for a, b in zip(np.r_[0, change], np.r_[change, n]):
        if b - a < 3 or stance[a] not in ("left", "right"):
            continue
        xs = x_abs[a:b]
        finite = np.isfinite(xs)
        xs_rel = xs - xs[finite][0] if finite.any() else np.zeros(b - a)  # slip from the touchdown
        try:
            block = measured_zero_dynamics(t[a:b], q[a:b], p, x_s=np.where(np.isfinite(xs_rel), xs_rel, 0.0))
        except HzdError as e:
            ctx.problem(f"hzd: measured portrait of the stance at t = {t[a]:.3f} s not computed: {e}")
            continue
        for k in out:
            out[k][a:b] = block[k]
        out["x_s"][a:b] = xs_rel
    return out


class HzdStage(Stage):
    """Hybrid zero dynamics of the fitted gait (issue 13)."""

    name = "hzd"
    version = 1
    reads = ("model",)
    optional = ("coordinates",)
    owns = ("hzd",)
    Params = HzdParams

    def run(self, ctx: StageContext, params: HzdParams) -> dict[str, Group]:
        """Compute ``/hzd`` from ``/model`` (and ``/coordinates`` for the measured portrait)."""
        check_option("sweep", params.sweep, ("none",) + SWEEP_KINDS)
        model = ctx.group("model")
        if "params" not in model or "constraints" not in model:
            raise StageSkipped("/model: no 'params' or 'constraints' group; rerun the validate stage")
        p = params_from_model(dict(model["params"].attrs))
        phases = gaits_from_model(model["constraints"])
        problems: list[str] = []
        try:
            result = analyze(phases, p, params, measured=_measured(ctx, p), problems=problems)
        except HzdError as e:
            raise StageSkipped(f"hzd: {e}") from None
        for text in result.problems:
            ctx.problem(text)
        return {"hzd": result.to_group()}


def sweep_recovery(model: Group, *, sweep: str = "xi2", value_range=None, n: int = 100,
                   params: HzdParams | None = None) -> tuple[SweepResult, Group]:
    """The recovery boundary of a trial's fitted gaits (``slippipe hzd PATH --sweep ... --range A B --n N``).

    Parameters
    ----------
    model : Group
        The trial's ``/model`` group (validate stage).
    sweep : {"xi2", "b_n"}, default "xi2"
        Parameter to sweep.
    value_range : (float, float), optional
        Range relative to the normal gait's fixed point (see :class:`HzdParams`); default per kind.
    n : int, default 100
        Number of values.
    params : HzdParams, optional
        Friction and invariance options; default :class:`HzdParams` ().

    Returns
    -------
    sweep : SweepResult
        Values, verdicts, ``zeta_final`` and the refined ``boundaries`` (kg*m^2/s).
    group : Group
        The ``/hzd/sweep`` table to write (columns ``value``, ``verdict``, ``zeta_final``).

    Raises
    ------
    StageSkipped
        The trial has no slip phase with single-stance phases around it, or no fixed point.
    """
    check_option("sweep", sweep, SWEEP_KINDS)
    params = HzdParams() if params is None else params
    if value_range is not None:
        a, b = (float(v) for v in value_range)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise HzdError(f"range: expected finite values, got {value_range!r}.")
    p = params_from_model(dict(model["params"].attrs))
    phases = gaits_from_model(model["constraints"])
    rng = "auto" if value_range is None else f"{value_range[0]} {value_range[1]}"
    result = analyze(phases, p, HzdParams(**{**params.__dict__, "sweep": sweep, "range": rng, "n": int(n)}))
    if result.sweep is None:
        raise StageSkipped("hzd sweep: " + "; ".join(result.problems or ("no slip phase in /model",)))
    return result.sweep, sweep_table(result.sweep)
