"""Contact and impact transitions of the hybrid simulation: touchdowns, lift-offs, patch edges, slips and stops."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model import (
    BipedParams,
    contact_jacobians,
    dynamics_vectors,
    impact_map,
    project_to_constraints,
    relabel,
    stick_test,
)
from .body import Floor, _contact_x
from .plant import (
    SimulationFailed,
    _copy,
    _liftoff_offset,
    _Mode,
    _Plant,
    _set_liftoff,
    _set_transition,
    _slip_accel,
)

#: A sliding foot is at rest when its tangential speed is at most this, m/s (the bisection of a stop leaves
#: about 1e-11 m/s; a slip onset starts from the sticking foot's drift, the sticking constraint being kept at
#: the acceleration level: up to about 2e-9 m/s measured).
REST_SPEED_M_S = 1e-6
#: Closed-loop consistency of a slip direction: a foot at rest that would accelerate against it by more than
#: this (m/s^2) is inconsistent; at a slip onset on the friction cone the acceleration starts from 0 (the
#: sticking and the sliding friction are equal there) and its rounding (about 1e-13 m/s^2) decides nothing.
SLIP_ACCEL_TOL_M_S2 = 1e-6


_OTHER = {"right": "left", "left": "right"}


@dataclass
class _Switch:
    """A mode switch being applied: its time, the state and mode before it, the model and plant, and its events.

    ``q`` and ``qd`` are copies of the state ``x`` (rad, m, rad/s, m/s); ``evs`` collects the events the switch
    makes.
    """

    t: float
    x: np.ndarray
    m: _Mode
    p: BipedParams
    plant: _Plant
    floor: Floor
    q: np.ndarray = field(init=False)
    qd: np.ndarray = field(init=False)
    evs: list = field(default_factory=list)

    def __post_init__(self):
        self.q, self.qd = self.x[:9].copy(), self.x[9:].copy()

    def side(self, i: int) -> str:
        """Physical side of contact ``i`` (0 stance, 1 swing label)."""
        return self.m.stance_side if i == 0 else _OTHER[self.m.stance_side]


def _transition(name, t, x, m: _Mode, p, plant, floor: Floor, n_td: int, tp):
    """Apply the event ``name`` at time t; return the new state, mode and the events it makes."""
    sw = _Switch(t, x, m, p, plant, floor)
    if name == "touchdown":
        return _touchdown(sw)
    if name == "liftoff":  # the trailing foot
        name = "liftoff_sw" if m.lead_is_stance else "liftoff_st"
    if name.startswith("liftoff"):
        return _liftoff(sw, name)
    if name.startswith("edge"):
        return _patch_edge(sw, int(name[-1]))
    if name.startswith("slip"):
        return _slip_onset(sw, int(name[-1]), n_td, tp)
    if name.startswith("stop"):
        return _slip_stop(sw, int(name[-1]))
    raise ValueError(name)


def _touchdown(sw: _Switch):
    """The swing foot lands: the impact map, its events and the double-stance (or single-stance) mode after it."""
    q, qd, m, p, plant, t = sw.q, sw.qd, sw.m, sw.p, sw.plant, sw.t
    x_land = _contact_x(q, p, m)[1]
    mu_new = sw.floor.at(x_land)
    edge_new = sw.floor.next_edge(x_land)
    res = _impact(sw, mu_new)
    landing = _OTHER[m.stance_side]
    E, _ = contact_jacobians(q, qd, p)
    sw.evs.append({"time": t, "kind": "foot_strike", "side": landing, "x_contact_m": float(x_land), "mu": mu_new,
                   "contact_velocity_m_s": float((E @ qd)[2]), "impulses_N_s": res.impulses.tolist(),
                   "outcome": res.leading})
    lead_state = res.leading
    if lead_state == "slide":
        sw.evs.append({"time": t, "kind": "slip_start", "side": landing})
    if res.trailing == "free":  # (collapse only) the impact lifts the old stance foot
        sw.evs.append({"time": t, "kind": "foot_off", "side": m.stance_side})
    elif res.trailing == "slide" and m.st != "slide":
        sw.evs.append({"time": t, "kind": "slip_start", "side": m.stance_side})
    if res.relabeled:
        nm = _Mode(st=lead_state, sw=res.trailing, s_st=float(res.slip_sign[1]), s_sw=float(res.slip_sign[0]),
                   lead_is_stance=True, t_td=t, stance_side=landing, phi0_st=res.phi0_st_after,
                   phi0_sw=res.phi0_sw_after, mu_st=mu_new, mu_sw=m.mu_st, edge_st=edge_new,
                   edge_sw=m.edge_st, mus_st=mu_new, mus_sw=m.mus_st)
    else:
        nm = _Mode(st=res.trailing, sw=lead_state, s_st=float(res.slip_sign[0]), s_sw=float(res.slip_sign[1]),
                   lead_is_stance=False, t_td=t, stance_side=m.stance_side, phi0_st=res.phi0_st_after,
                   phi0_sw=res.phi0_sw_after, mu_st=m.mu_st, mu_sw=mu_new, edge_st=m.edge_st,
                   edge_sw=edge_new, mus_st=m.mus_st, mus_sw=mu_new)
    _set_transition(nm, res.q_plus, res.qdot_plus, plant.vc)
    if nm.sw == "free" and not plant.collapsed:
        # the impact lifted the trailing foot (trailing_slide_impacts): single stance starts at once
        nm.xs_ref = float(res.q_plus[7])
        nm.dq4 = _liftoff_offset(plant, res.q_plus, res.qdot_plus)
        if plant.liftoff_blend_s is not None:
            _set_liftoff(nm, t, res.q_plus, res.qdot_plus, plant.vc)
    return np.concatenate([res.q_plus, res.qdot_plus]), nm, sw.evs


def _impact(sw: _Switch, mu_new: float):
    """The touchdown impact's outcome (:func:`~slippipe.model.impact_map`), the landing foot on ``mu_new``.

    Raises
    ------
    SimulationFailed
        No consistent outcome with the trailing foot down (or, for the collapsing body, none at all).
    """
    q, qd, m, p, plant = sw.q, sw.qd, sw.m, sw.p, sw.plant

    # the trailing foot keeps its contact; the landing foot's outcome comes from its friction
    # impact_map has one static coefficient for its cone checks: give it the trailing foot's (that
    # foot keeps its contact) and decide the landing foot's outcome with its own coefficient here
    def solve(leading, tau=None):
        return impact_map(q, qd, p, mu=mu_new, mu_s=m.mus_st, leading=leading, trailing="stick",
                          phi0_st=m.phi0_st, tau_imp=tau)

    if plant.collapsed:
        # the collapsing body: whatever outcome the impact allows (the trailing foot may lift or slide)
        # (both feet down if the impact allows it, so that the collapse does not bounce between the feet)
        for trail in ("stick", "slide", "auto"):
            res = impact_map(q, qd, p, mu=mu_new, mu_s=mu_new, leading="auto", trailing=trail,
                             phi0_st=m.phi0_st)
            if res.valid:
                break
        if not res.valid:
            raise SimulationFailed(f"touchdown of the collapsing body: {res.message}")
        return res
    res = solve("stick")
    if abs(res.impulses[2]) > mu_new * res.impulses[3]:
        sliding = solve("slide")
        # a sliding outcome that reverses the foot means the friction impulse stops it within the
        # impact: keep the sticking map (the cone check right after touchdown then starts the slip)
        if sliding.valid or "slides against" not in sliding.message:
            res = sliding
    # the trailing foot stays down through the impact (double stance follows): a small impulsive
    # push-off torque at its ankle (the paper's M, model.md §3) keeps its normal impulse at 10 % of
    # the landing one when the plastic impact alone would leave it slightly negative
    target = 0.1 * max(res.impulses[3], 0.0)
    if res.impulses[1] < target:
        coef = res.impulse_map[1, 9 + 5]
        if abs(coef) > 1e-9:
            tau = np.zeros(6)
            tau[5] = (target - res.impulses[1]) / coef
            res = solve(res.leading, tau)
    if not res.valid and plant.trailing_slide_impacts:
        res = _trailing_slide_impact(sw, mu_new, res)
    if not res.valid:
        raise SimulationFailed(f"touchdown: no consistent impact outcome with the trailing foot down "
                               f"({res.message})")
    return res


def _trailing_slide_impact(sw: _Switch, mu_new: float, res):
    """A touchdown on a uniformly slippery floor (``trailing_slide_impacts``): the trailing foot may slide under
    the impact (with the same push-off impulse as a sticking one when its normal impulse would be negative), or,
    when no outcome with it down is consistent, the impact lifts it; else ``res`` (invalid) is kept."""
    q, qd, m, p = sw.q, sw.qd, sw.m, sw.p
    for lead in ("stick", "slide"):
        alt = impact_map(q, qd, p, mu=mu_new, mu_s=m.mus_st, leading=lead, trailing="slide",
                         phi0_st=m.phi0_st)
        target = 0.1 * max(alt.impulses[3], 0.0)
        if alt.impulses[1] < target and abs(alt.impulse_map[1, 9 + 5]) > 1e-9:
            tau = np.zeros(6)
            tau[5] = (target - alt.impulses[1]) / alt.impulse_map[1, 9 + 5]
            alt = impact_map(q, qd, p, mu=mu_new, mu_s=m.mus_st, leading=lead, trailing="slide",
                             phi0_st=m.phi0_st, tau_imp=tau)
        if alt.valid:
            return alt
    alt = impact_map(q, qd, p, mu=mu_new, mu_s=mu_new, leading="auto", trailing="free",
                     phi0_st=m.phi0_st)
    if alt.valid:
        return alt
    return res


def _liftoff(sw: _Switch, name: str):
    """A foot lifts (``liftoff_sw``: the swing label; ``liftoff_st``: the stance label, which relabels)."""
    q, qd, m, p, plant, t = sw.q, sw.qd, sw.m, sw.p, sw.plant, sw.t
    if name == "liftoff_sw":
        # the swing label lifts; stance unchanged
        sw.evs.append({"time": t, "kind": "foot_off", "side": _OTHER[m.stance_side]})
        nm = _copy(m)
        nm.sw, nm.s_sw, nm.edge_sw = "free", 0.0, math.inf
        nm.xs_ref = float(q[7])
        nm.dq4 = _liftoff_offset(plant, q, qd)
        if plant.liftoff_blend_s is not None:
            _set_liftoff(nm, t, q, qd, plant.vc)
        return sw.x.copy(), nm, sw.evs
    # the stance label lifts: the other foot becomes the stance foot
    sw.evs.append({"time": t, "kind": "foot_off", "side": m.stance_side})
    q2, qd2 = relabel(q, qd, p, phi0_st=m.phi0_st, phi0_sw=m.phi0_sw)
    nm = _Mode(st=m.sw, sw="free", s_st=m.s_sw, lead_is_stance=True, t_td=m.t_td, stance_side=_OTHER[m.stance_side],
               phi0_st=m.phi0_sw, phi0_sw=m.phi0_st, mu_st=m.mu_sw, mu_sw=m.mu_st, edge_st=m.edge_sw,
               mus_st=m.mus_sw, mus_sw=m.mus_st, xs_ref=float(q2[7]), dq4=_liftoff_offset(plant, q2, qd2))
    if plant.liftoff_blend_s is not None:
        _set_liftoff(nm, t, q2, qd2, plant.vc)
    return np.concatenate([q2, qd2]), nm, sw.evs


def _patch_edge(sw: _Switch, i: int):
    """Contact ``i`` crosses a patch edge: its friction changes; a sliding shoe reaching a rougher floor is caught."""
    q, qd, m, p, t = sw.q, sw.qd, sw.m, sw.p, sw.t
    nm = _copy(m)
    xc = _contact_x(q, p, m)[i] + 1e-9
    mu_new, edge, mus_new = sw.floor.at(xc), sw.floor.next_edge(xc), sw.floor.static_at(xc)
    side = sw.side(i)
    sliding = (m.st if i == 0 else m.sw) == "slide"
    if i == 0:
        nm.mu_st, nm.edge_st, nm.mus_st = mu_new, edge, mus_new
    else:
        nm.mu_sw, nm.edge_sw, nm.mus_sw = mu_new, edge, mus_new
    sw.evs.append({"time": t, "kind": "patch_edge", "side": side, "mu": mu_new})
    if sliding and mu_new > (m.mu_st if i == 0 else m.mu_sw):
        # a sliding shoe reaching the dry floor is caught: a plastic tangential impact stops it
        # (D-metric projection on the sticking constraint, model.md §2.3 notes); its impulse is recorded
        if i == 0:
            nm.st, nm.s_st = "stick", 0.0
        else:
            nm.sw, nm.s_sw = "stick", 0.0
        q2, qd2 = project_to_constraints(q, qd, p, mode=(nm.st, nm.sw), phi0_st=m.phi0_st, phi0_sw=m.phi0_sw)
        D, _, _ = dynamics_vectors(q, qd, p)
        E, _ = contact_jacobians(q, qd, p)
        # generalized impulse D (qd+ - qd-) = E^T Lambda: recover the contact impulses by least squares
        lam, *_ = np.linalg.lstsq(E.T, D @ (qd2 - qd), rcond=None)
        sw.evs.append({"time": t, "kind": "slip_end", "side": side, "cause": "patch edge (catch impulse)",
                       "impulses_N_s": lam.tolist()})
        return np.concatenate([q2, qd2]), nm, sw.evs
    return sw.x.copy(), nm, sw.evs


def _slip_onset(sw: _Switch, i: int, n_td: int, tp):
    """Sticking contact ``i`` leaves its friction cone: it starts to slide (or, an unloading trailing foot, lifts)."""
    q, qd, m, p, plant, t = sw.q, sw.qd, sw.m, sw.p, sw.plant, sw.t
    u, _, F = plant.control(t, q, qd, m)
    trailing = (i == 1) if m.lead_is_stance else (i == 0)
    if m.sw != "free" and trailing and F[2 * i + 1] < 0.05 * p.total_mass * p.gravity:
        # an unloading trailing foot that would start to slide is lifted instead (toe-off)
        return _transition("liftoff", t, sw.x, m, p, plant, sw.floor, n_td, tp)
    s = -math.copysign(1.0, F[2 * i])
    sw.evs.append({"time": t, "kind": "slip_start", "side": sw.side(i)})
    x2, nm, j = _start_slide(sw, i, s)
    if plant.consistent_slip_sign and _slip_accel(plant, t, x2, nm, j) * s < -SLIP_ACCEL_TOL_M_S2:
        # closed-loop consistency (the controller's torques depend on the mode): a foot that starts to slide
        # accelerates in its slip direction; if it clearly does not with s = -sign(F_x) of the sticking
        # solution, take the other direction when that one is consistent (a foot that then moves against
        # its direction within the step is re-decided by simulate_hybrid)
        x3, nm3, j3 = _start_slide(sw, i, -s)
        if _slip_accel(plant, t, x3, nm3, j3) * (-s) > 0.0:
            x2, nm = x3, nm3
    return x2, nm, sw.evs


def _start_slide(sw: _Switch, i: int, sign: float):
    """State, mode and contact label (0 stance, 1 swing) of contact ``i`` sliding with ``sign``."""
    q, qd, m, p = sw.q, sw.qd, sw.m, sw.p
    if i == 0 and m.sw == "stick":
        # the stance label slides while the other foot sticks: relabel so that the non-slipping foot is
        # the stance leg (paper Sec. 3.3, S4(i)); the double-stance references are in leading-leg labels
        q2, qd2 = relabel(q, qd, p, phi0_st=m.phi0_st, phi0_sw=m.phi0_sw)
        nm = _Mode(st="stick", sw="slide", s_st=0.0, s_sw=sign, lead_is_stance=not m.lead_is_stance,
                   t_td=m.t_td, stance_side=_OTHER[m.stance_side], phi0_st=m.phi0_sw, phi0_sw=m.phi0_st,
                   mu_st=m.mu_sw, mu_sw=m.mu_st, edge_st=m.edge_sw, edge_sw=m.edge_st, mus_st=m.mus_sw,
                   mus_sw=m.mus_st, e0=m.e0, de0=m.de0, fn0=m.fn0)
        return np.concatenate([q2, qd2]), nm, 1
    nm = _copy(m)
    if i == 0:
        nm.st, nm.s_st = "slide", sign
    else:
        nm.sw, nm.s_sw = "slide", sign
    return sw.x.copy(), nm, i


def _slip_stop(sw: _Switch, i: int):
    """Sliding contact ``i`` comes to rest: it sticks, or slides on the other way (``slip_reversal``)."""
    q, qd, m, p, plant, t = sw.q, sw.qd, sw.m, sw.p, sw.plant, sw.t
    u, _, _ = plant.control(t, q, qd, m)
    # the slip velocity is zero here: zero it exactly on the contact row, then test sticking
    mu_i = m.mu_st if i == 0 else m.mu_sw
    mus_i = sw.floor.static_at(_contact_x(q, p, m)[i])
    state, s = stick_test(q, qd, u, p, mode=(m.st, m.sw), mu=mu_i, mu_s=mus_i, foot="st" if i == 0 else "sw",
                          slip_sign_st=m.s_st if m.st == "slide" else None,
                          slip_sign_sw=m.s_sw if m.sw == "slide" else None)
    side = sw.side(i)
    nm = _copy(m)
    if plant.consistent_slip_sign:
        state, s = _consistent_stop(plant, t, sw.x, m, i, mus_i, state, s)
    if state == "stick":
        sw.evs.append({"time": t, "kind": "slip_end", "side": side})
        E, _ = contact_jacobians(q, qd, p)
        # remove the residual tangential velocity of the stopping foot (below 1e-9 m/s after bisection)
        if i == 0:
            nm.st, nm.s_st, nm.mus_st = "stick", 0.0, mus_i
        else:
            nm.sw, nm.s_sw, nm.mus_sw = "stick", 0.0, mus_i
    else:
        if i == 0:
            nm.s_st = s
        else:
            nm.s_sw = s
        sw.evs.append({"time": t, "kind": "slip_reversal", "side": side})
    return sw.x.copy(), nm, sw.evs


def _align_slip_signs(t, x, m: _Mode, p) -> tuple:
    """A sliding foot that moves (faster than ``REST_SPEED_M_S``) against its slip sign takes the sign of its
    velocity (Coulomb: kinetic friction opposes the velocity); returns the mode (a copy if changed) and the
    ``slip_reversal`` events."""
    v = contact_jacobians(x[:9], x[9:], p)[0] @ x[9:]
    evs = []
    for i, (state, sgn) in enumerate(((m.st, m.s_st), (m.sw, m.s_sw))):
        if state == "slide" and sgn * v[2 * i] < -REST_SPEED_M_S:
            m = _copy(m)
            if i == 0:
                m.s_st = math.copysign(1.0, v[0])
            else:
                m.s_sw = math.copysign(1.0, v[2])
            side = m.stance_side if i == 0 else ("left" if m.stance_side == "right" else "right")
            evs.append({"time": t, "kind": "slip_reversal", "side": side,
                        "cause": "moves against its slip sign after a mode switch"})
    return m, evs


def _consistent_stop(plant, t, x, m: _Mode, i: int, mus_i: float, state: str, s: float):
    """The closed-loop consistent outcome of a foot whose slip velocity reaches zero.

    Sticking is consistent when the controller's force in the sticking mode is inside the friction cone
    (``mus_i``); sliding with sign ``s`` when the foot then accelerates in direction ``s``. The open-loop
    :func:`~slippipe.model.stick_test` answer is kept when it is consistent, else the first consistent of
    stick, slide -sign(F_x), slide +sign(F_x); if none is, the open-loop answer.
    """
    def with_state(st, sign):
        nm = _copy(m)
        if i == 0:
            nm.st, nm.s_st = st, (sign if st == "slide" else 0.0)
        else:
            nm.sw, nm.s_sw = st, (sign if st == "slide" else 0.0)
        return nm

    def ok(st, sign):
        nm = with_state(st, sign)
        if st == "stick":
            _, _, F = plant.control(t, x[:9], x[9:], nm)
            return abs(F[2 * i]) <= mus_i * F[2 * i + 1] + 1e-9
        return _slip_accel(plant, t, x, nm, i) * sign > 0.0

    if ok(state, s):
        return state, s
    _, _, F = plant.control(t, x[:9], x[9:], with_state("stick", 0.0))
    s0 = -math.copysign(1.0, F[2 * i])
    for st, sign in (("stick", 0.0), ("slide", s0), ("slide", -s0)):
        if ok(st, sign):
            return st, sign
    return state, s
