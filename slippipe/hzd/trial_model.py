"""The science's inputs read from a trial's groups: ``/model`` (validate), ``/slips``, ``/kinetics``, ``/coordinates``.

Everything here turns stored groups (:class:`~slippipe.trial.Group`, :class:`~slippipe.trial.Table`) into
the objects of the analysis: the model parameters, the fitted single-stance gaits, the recorded double
stances and their closed loop, the recorded step times, validate's model ``F_n`` error, the measured slip
friction and the measured portrait. Used by :func:`slippipe.hzd.analysis.analyze_trial` and
:func:`slippipe.hzd.analysis.sweep_recovery` (the stage and the ``slippipe hzd`` command); reads no file.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import SlippipeError
from ..model import PARAM_NAMES, BipedParams, ModelParameterError
from ..trial import Group
from .double_stance import DoubleStance, DoubleStanceLaw, measured_forces_of
from .gait import Gait, HzdError, bezier_eval
from .portrait import measured_zero_dynamics

__all__ = ["HzdSkipped", "trial_params", "params_from_model", "gaits_from_model", "recorded_phases",
           "double_stance_exit", "double_stance_before", "trailing_load_profile", "double_stance_for_map", "double_stance_law", "recorded_step_time", "grf_error",
           "measured_slip_friction", "measured_portrait"]


class HzdSkipped(SlippipeError):
    """The trial has nothing the analysis can run on (no model parameters, no single stance, no chain to sweep).

    The hzd stage turns it into :class:`~slippipe.stages.base.StageSkipped` (the trial is written without
    ``/hzd`` and the summary gives the reason); ``slippipe hzd`` prints the reason in one line.
    """


def trial_params(model: Group) -> BipedParams:
    """The model parameters of ``/model`` (:func:`params_from_model` of ``/model/params``).

    Raises
    ------
    HzdSkipped
        ``/model`` has no ``params`` or ``constraints`` group, or its parameters are missing or invalid.
    """
    if "params" not in model or "constraints" not in model:
        raise HzdSkipped("/model: no 'params' or 'constraints' group; rerun the validate stage")
    return params_from_model(dict(model["params"].attrs))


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
        raise HzdSkipped(f"{where}: missing model parameters {', '.join(missing[:4])}"
                           f"{' ...' if len(missing) > 4 else ''}; rerun the validate stage")
    try:
        return BipedParams.from_dict(values)
    except ModelParameterError as e:
        raise HzdSkipped(f"{where}: {e}") from None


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


def recorded_phases(constraints: Group) -> list[tuple[str, str]]:
    """Every phase of ``/model/constraints`` in order: ``(name, kind)`` with kind S1..S4."""
    out = []
    for name in sorted(constraints.items, key=_phase_key):
        node = constraints.items[name]
        if isinstance(node, Group):
            out.append((name, str(node.attrs.get("kind", name.split("_")[0]))))
    return out


def double_stance_exit(node: Group) -> tuple[np.ndarray, np.ndarray] | None:
    """``(q_a, qdot_a)`` (rad, rad/s; the phase's own labels) at the end of a time-parametrized phase.

    Uses ``alpha_all`` (all seven coordinates, Bezier in ``s = (t - t0)/(t1 - t0)``,
    ``theta_range = [t0, t1]`` in s). None if the phase is not time-parametrized or incomplete.
    """
    a = node.attrs
    if str(a.get("parametrization", "")) != "time" or "alpha_all" not in node:
        return None
    alpha = np.asarray(node["alpha_all"].data, dtype=float)
    tr = np.asarray(a.get("theta_range", (np.nan, np.nan)), dtype=float).reshape(-1)
    if alpha.ndim != 2 or alpha.shape[0] != 7 or tr.size != 2 or not np.all(np.isfinite(tr)) or tr[1] <= tr[0]:
        return None
    duration = float(tr[1] - tr[0])
    return bezier_eval(alpha, 1.0), bezier_eval(alpha, 1.0, 1) / duration


def double_stance_before(constraints: Group | None, name: str, problems: list | None = None):
    """The fitted double stance without slip (S2, time-parametrized) recorded just before phase ``name``."""
    problems = [] if problems is None else problems
    if constraints is None:
        return None
    order = [n for n, _ in recorded_phases(constraints)]
    k = order.index(name) if name in order else -1
    if k < 1:
        problems.append(f"hzd: no double stance recorded before {name}; no map through the double stance")
        return None
    prev = constraints.items[order[k - 1]]
    kind = str(prev.attrs.get("kind", order[k - 1].split("_")[0]))
    tr = np.asarray(prev.attrs.get("theta_range", (np.nan, np.nan)), dtype=float).reshape(-1)
    if kind != "S2" or "alpha_all" not in prev or str(prev.attrs.get("parametrization", "")) != "time" \
            or tr.size != 2 or not np.all(np.isfinite(tr)):
        problems.append(f"hzd: the phase before {name} ({order[k - 1]}) is not a fitted double stance without "
                        "slip; no map through the double stance")
        return None
    return _double_stance_of(prev, order[k - 1], problems, trailing_load_profile(constraints))


#: Points in ``s`` of the trailing-load profile (:func:`trailing_load_profile`).
PROFILE_POINTS = 26


def trailing_load_profile(constraints: Group | None) -> np.ndarray | None:
    """The trailing foot's normal force over a double stance, as the trial's measured double stances carry it.

    Median over the fitted S2 phases with both feet measured (``grf_measured``, validate's pinned ones) of
    the trailing foot's ``F_n`` (column ``F_n_sw``: the phase's swing label is the trailing foot), resampled
    at :data:`PROFILE_POINTS` values of the normalized time ``s``. With both feet down the recorded motion
    leaves one internal force free (the squeeze between the feet); the trailing foot's load sets the moment
    it exerts about the leading contact, so where a double stance's own forces are not measured the map takes
    the subject's measured weight transfer instead of the least-torque one (docs/hzd.md, sixth pass).

    Returns
    -------
    ndarray, shape (PROFILE_POINTS, 2), or None
        Columns ``s`` and ``F_n`` (N); None without a measured double stance.
    """
    if constraints is None:
        return None
    order = [n for n, _ in recorded_phases(constraints)]
    s = np.linspace(0.0, 1.0, PROFILE_POINTS)
    rows = []
    for k in _fitted_s2(constraints, order):
        tab = measured_forces_of(constraints.items[order[k]])
        if tab is not None and tab.shape[0] >= 2 and np.all(np.diff(tab[:, 0]) > 0):
            rows.append(np.interp(s, tab[:, 0], np.maximum(tab[:, 4], 0.0)))
    if not rows:
        return None
    return np.column_stack([s, np.median(np.array(rows), axis=0)])


def _double_stance_of(node: Group, name: str, problems: list, trailing_load=None):
    """``DoubleStance`` of a fitted S2 group, with its measured forces (``grf_measured``) where validate had them
    and the trailing-load profile ``trailing_load`` (:func:`trailing_load_profile`) otherwise."""
    tr = np.asarray(node.attrs.get("theta_range", (np.nan, np.nan)), dtype=float).reshape(-1)
    forces = measured_forces_of(node)
    try:
        return DoubleStance(np.asarray(node["alpha_all"].data, dtype=float), float(tr[1] - tr[0]), name=name,
                            forces=forces, trailing_load=trailing_load if forces is None else None)
    except HzdError as e:
        problems.append(f"hzd: double stance {name}: {e}")
        return None


def _fitted_s2(constraints: Group, order: list) -> list[int]:
    """Indices (in ``order``) of the fitted double stances without slip (S2, time-parametrized, ``alpha_all``)."""
    out = []
    for k, n in enumerate(order):
        node = constraints.items[n]
        tr = np.asarray(node.attrs.get("theta_range", (np.nan, np.nan)), dtype=float).reshape(-1)
        if str(node.attrs.get("kind", n.split("_")[0])) == "S2" and "alpha_all" in node \
                and str(node.attrs.get("parametrization", "")) == "time" and tr.size == 2 and np.all(np.isfinite(tr)):
            out.append(k)
    return out


#: The ``/hzd`` reason's clause when the map's double stance is not pinned by measured forces.
NOT_PINNED = "assumed: torque-weight law, no double stance with both feet measured"


def double_stance_for_map(constraints: Group | None, name: str, q_start=None, problems: list | None = None):
    """The recorded double stance the normal gait's periodic map goes through, and why it was chosen.

    A double stance with both feet's forces measured (``grf_measured``: validate pinned it) when the trial has
    one: the one nearest before the first slip phase (S3/S4); without one before the slip, the measured one
    whose recorded exit configuration is nearest to ``q_start`` (the normal gait's start, rad; the phase's
    labels), i.e. the same walking. Without a measured one, the double stance recorded just before ``name``
    (:func:`double_stance_before`), whose squeeze between the feet the torque weights set.

    Returns
    -------
    (DoubleStance or None, str)
        The double stance and a one-line note (which one, pinned or assumed, and why).
    """
    problems = [] if problems is None else problems
    if constraints is None:
        return None, ""
    phases = recorded_phases(constraints)
    order = [n for n, _ in phases]
    slip = next((k for k, (_, kind) in enumerate(phases) if kind in ("S3", "S4")), len(order))
    measured = [k for k in _fitted_s2(constraints, order) if measured_forces_of(constraints.items[order[k]])
                is not None]
    before = [k for k in measured if k < slip < len(order)]

    def distance(k):
        ds = _double_stance_of(constraints.items[order[k]], order[k], [])
        return float(np.max(np.abs(ds.exit_state[0] - np.asarray(q_start, dtype=float)[:7]))) \
            if ds is not None and q_start is not None else float(k)
    pick = why = None
    if before:
        pick, why = before[-1], "the measured double stance nearest before the slip"
    elif measured:
        pick = min(measured, key=lambda k: (distance(k), k))
        why = ("the measured double stance whose exit is nearest to the gait's start, "
               f"{distance(pick):.3g} rad{'; none before the slip' if slip < len(order) else ''}"
               if q_start is not None else "the first measured double stance")
    if pick is None:
        ds = double_stance_before(constraints, name, problems)
        return ds, ("" if ds is None else f"{ds.name}: {NOT_PINNED}")
    ds = _double_stance_of(constraints.items[order[pick]], order[pick], problems)
    return ds, ("" if ds is None else f"{ds.name}: pinned by both feet's measured forces, {why}")


def double_stance_law(params_attrs: dict, *, squeeze: str = "torque weights"):
    """Validate's double-stance closed loop from ``/model/params`` (``ds_torque_weights``, ``option_*``, with
    ``option_ds_forces`` and ``option_ds_force_weight`` of the pinned double stance); ``squeeze`` "trailing load"
    pins the trailing foot's normal force where a double stance's own forces are not pinned
    (``DoubleStanceLaw(trailing_load=True)``, the hzd option ``ds_squeeze``)."""
    if squeeze not in ("torque weights", "trailing load"):
        raise HzdError(f"ds_squeeze: expected 'torque weights' or 'trailing load', got {squeeze!r}.")
    def opt(name, default):
        try:
            v = float(params_attrs.get(f"option_{name}", default))
        except (TypeError, ValueError):
            return default
        return v if math.isfinite(v) and v > 0 else default

    w = params_attrs.get("ds_torque_weights")
    w = None if w is None else np.asarray(w, dtype=float)
    # validate's pinned double stance (option_ds_forces "measured" | "off", option_ds_force_weight rad/s^2 per BW)
    use = str(params_attrs.get("option_ds_forces", "measured")).strip('"') != "off"
    return DoubleStanceLaw(torque_weights=w, damping=opt("ds_damping", 1.0), kp=opt("kp", 400.0),
                           kd=opt("kd", 40.0), dt=opt("dt", 4e-3), mu_s=opt("mu_s", 0.8),
                           force_weight=opt("ds_force_weight", 100.0), use_forces=use,
                           trailing_load=squeeze == "trailing load")


def recorded_step_time(model: Group, phase: str) -> float:
    """Recorded heel-strike-to-heel-strike time of the single stance ``phase``, s (NaN if unknown).

    From ``/model/phases`` (``name``, ``t_start_recorded``, ``t_end_recorded``): the double stance
    recorded just before the phase (S2 or S4) plus the phase itself; the phase alone without one.
    """
    if model is None or "phases" not in model:
        return float("nan")
    node = model["phases"]
    cols = getattr(node, "columns", None)
    try:
        if cols is None:
            cols = {k: np.asarray(v.data) for k, v in node.items.items()}
        names = [x.decode() if isinstance(x, bytes) else str(x) for x in np.asarray(cols["name"]).ravel()]
        t0 = np.asarray(cols["t_start_recorded"], dtype=float).ravel()
        t1 = np.asarray(cols["t_end_recorded"], dtype=float).ravel()
    except (KeyError, TypeError, ValueError, AttributeError):
        return float("nan")
    if phase not in names:
        return float("nan")
    k = names.index(phase)
    start = t0[k]
    if k > 0 and names[k - 1].split("_")[0] in ("S2", "S4") and abs(t1[k - 1] - t0[k]) < 1e-6:
        start = t0[k - 1]
    t = float(t1[k] - start)
    return t if np.isfinite(t) and t > 0 else float("nan")


def grf_error(model: Group) -> float | None:
    """Validate's model ``F_n`` error on the recorded motion (body weights), if stored."""
    if "metrics" not in model:
        return None
    attrs = model["metrics"].attrs
    for key in ("fn_rmse_bw_id_ss", "fn_rmse_bw_id"):
        if key in attrs:
            try:
                v = float(attrs[key])
            except (TypeError, ValueError):
                continue
            if np.isfinite(v):
                return v
    return None


def measured_slip_friction(slips, kinetics, *, fn_min_bw: float = 0.1, body_weight_n: float) -> float | None:
    """Median ``|RCOF|`` of the sliding foot over the recorded slip (Coulomb: ``|F_x| = mu F_n`` while sliding).

    Parameters
    ----------
    slips : Table or Group or None
        ``/slips`` (columns ``side``, ``t_start``, ``t_end`` in s).
    kinetics : Group or None
        ``/kinetics`` with ``<side>/time`` (s), ``<side>/rcof`` (1) and ``<side>/grf`` (N, vertical second).
    fn_min_bw : float, default 0.1
        Samples with a normal force below this fraction of body weight are ignored.
    body_weight_n : float
        Body weight, N.

    Returns
    -------
    float or None
        The estimate, or None without a slip with at least 5 loaded samples.
    """
    if slips is None or kinetics is None:
        return None
    cols = getattr(slips, "columns", None)
    if cols is None:
        return None
    try:
        sides = np.asarray(cols["side"]).astype(str)
        t0s = np.asarray(cols["t_start"], dtype=float)
        t1s = np.asarray(cols["t_end"], dtype=float)
    except KeyError:
        return None
    # /slips lists every slide (microslips, push-off and backward slides too); the model's slips are the
    # rows with model_phase (files written before the column existed hold only those)
    model = np.asarray(cols["model_phase"], dtype=bool) if "model_phase" in cols else np.ones(sides.size, bool)
    values = []
    for side, a, b in zip(sides[model], t0s[model], t1s[model]):
        key = f"{side}/rcof"
        if key not in kinetics or f"{side}/time" not in kinetics:
            continue
        t = np.asarray(kinetics[f"{side}/time"].data, dtype=float)
        r = np.asarray(kinetics[key].data, dtype=float).reshape(-1)
        sel = (t >= a) & (t <= b) & np.isfinite(r)
        if f"{side}/grf" in kinetics:
            grf = np.asarray(kinetics[f"{side}/grf"].data, dtype=float)
            if grf.ndim == 2 and grf.shape[0] == t.size and grf.shape[1] >= 2:
                sel &= np.abs(grf[:, 1]) >= fn_min_bw * body_weight_n
        values.append(np.abs(r[sel]))
    v = np.concatenate(values) if values else np.zeros(0)
    if v.size < 5:
        return None
    return float(np.median(v))


def measured_portrait(coords: Group | None, p: BipedParams, problems: list) -> dict | None:
    """Measured portrait per stance (q is relabelled and x_s restarts at each touchdown).

    Parameters
    ----------
    coords : Group or None
        ``/coordinates``: ``time`` (s), ``q`` (n, 9) rad/m, ``stance`` (left | right | ...), ``x_s/<side>`` (m).
    p : BipedParams
        Model parameters.
    problems : list
        Appended with a note for each stance whose portrait is not computed.

    Returns
    -------
    dict or None
        ``theta`` (rad), ``xi2`` (kg*m^2/s), ``x_s`` (m, from each touchdown), shape (n,) each, NaN
        outside a stance; None without ``/coordinates`` or its ``time`` and ``q``.
    """
    if coords is None:
        return None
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
            problems.append(f"hzd: measured portrait of the stance at t = {t[a]:.3f} s not computed: {e}")
            continue
        for k in out:
            out[k][a:b] = block[k]
        out["x_s"][a:b] = xs_rel
    return out
