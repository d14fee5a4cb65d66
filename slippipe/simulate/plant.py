"""The controller glue of the hybrid simulation: contact modes, the plant's KKT solve and the control law."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import (
    INPUT_MATRIX,
    RELABEL_MATRIX,
    BipedParams,
    contact_jacobians,
    dynamics_vectors,
    mode_matrices,
)
from .body import _Mode, harness_generalized_force
from .constraints import (
    DS_OUTPUTS,
    VirtualConstraints,
    _add_swing_offset,
    _bezier_extrap,
    _blend,
)

__all__ = ["SimulationFailed", "torque_limit_nm", "TORQUE_LIMIT_NM_PER_KG", "LOAD_SIGMA_END"]


class SimulationFailed(RuntimeError):
    """The closed loop left the region where the model and controller are valid."""


#: Weight transfer in double stance: scale of the trailing normal-force error (fraction of body weight) and
#: of the trailing-knee acceleration error (rad/s^2) in the least-squares trade-off of ``_Plant._weight_transfer``.
LOAD_SIGMA_FRACTION = 0.05
#: ... shrinking to this fraction of it at the end of the template double stance.
LOAD_SIGMA_END = 0.1
KNEE_SIGMA_RAD_S2 = 20.0
#: Joint strength: every joint torque saturates at this limit times body mass, N*m/kg (peak isometric
#: hip and knee extension torques of adults are about 2.5-4 N*m/kg; the closed-loop walk needs at most
#: about 3.1 N*m/kg, in its mode-switch transients).
TORQUE_LIMIT_NM_PER_KG = 5.0
#: Leg length (thigh + shank, m) at which the limit is ``TORQUE_LIMIT_NM_PER_KG``: Winter's 0.245 + 0.246 of
#: 1.75 m. The limit scales with the subject's leg length, a constant dimensionless moment ``tau / (m g l)``
#: (Hof 1996, "Scaling gait data to body size"): the dynamically similar gaits of the template (speeds with
#: sqrt(height)) need torques per kg in proportion to the leg (measured 2026-12-24: 1.95 m on mu 0.05 recovers
#: with 5.57 N*m/kg, peak 5.03, and fails on 5.0).
TORQUE_LIMIT_LEG_M = (0.245 + 0.246) * 1.75


def torque_limit_nm(p: BipedParams) -> float:
    """The subject's joint strength, N*m: ``TORQUE_LIMIT_NM_PER_KG`` times body mass times leg / 1.75 m leg."""
    # the ratio rounded to 1e-9, so that the paper's subject gets exactly TORQUE_LIMIT_NM_PER_KG (the sum of Winter's
    # fractions and the product with the height round differently in the last bit)
    ratio = round((p.thigh_length + p.shank_length) / TORQUE_LIMIT_LEG_M, 9)
    return TORQUE_LIMIT_NM_PER_KG * p.total_mass * ratio
#: Viscous joint damping of the collapsing body after a failed recovery, N*m*s/rad per kg of body mass.
COLLAPSE_DAMPING_NMS_PER_KG = 0.05
#: Least load of a slipping leading heel in double-stance slip, fraction of body weight.
HEEL_LOAD_FRACTION = 0.05
#: Double-stance slip (S4i): the weight-transfer trade of S2 (trailing knee against the ramp of the trailing
#: foot's normal force) goes on while the leading heel slides (module docstring, "Weight transfer").
SLIP_WEIGHT_TRANSFER = True


@dataclass(frozen=True)
class _Affine:
    """``qdd = a0 + A u`` and ``F = f0 + Fu u`` in one contact mode (:meth:`_Plant.affine`)."""

    a0: np.ndarray
    A: np.ndarray
    f0: np.ndarray
    Fu: np.ndarray


@dataclass(frozen=True)
class _DoubleReference:
    """The double-stance reference at one instant: relabel matrix, curve parameter, value, rate, acceleration."""

    T: np.ndarray
    s: float
    yd: np.ndarray
    ys: np.ndarray
    yss: np.ndarray


_T9 = np.zeros((9, 9))
_T9[:7, :7] = RELABEL_MATRIX
_I9 = np.eye(9)
_H0 = np.zeros((6, 9))
_H0[:, 1:7] = np.eye(6)


class _Plant:
    def __init__(self, p: BipedParams, vc: VirtualConstraints, kp: float, kd: float, load_transfer: bool = True,
                 load_sigma_end: float = None, liftoff_blend_s: float | None = None,
                 trailing_slide_impacts: bool = False, glide_double_stance: bool = False,
                 speed_feedback: tuple | None = None, consistent_slip_sign: bool = False, step_control=None):
        self.p = p
        self.step_control = step_control
        self.next_dq4 = 0.0  # the step-to-step controller's swing-hip offset for the next single stance, rad
        self.consistent_slip_sign = consistent_slip_sign
        self.speed_feedback = speed_feedback
        self.glide_double_stance = glide_double_stance
        self.liftoff_blend_s = liftoff_blend_s
        self.trailing_slide_impacts = trailing_slide_impacts
        self.vc = vc
        self.kp = kp
        self.kd = kd
        self.load_transfer = load_transfer
        self.load_sigma_end = LOAD_SIGMA_END if load_sigma_end is None else float(load_sigma_end)
        self.u_max = torque_limit_nm(p)
        self.collapsed = False
        self.harness_y = None  # hip height at which the harness rope becomes taut (set at a failure), m
        self._memo = None

    def affine(self, q, qd, m: _Mode):
        """qdd = a0 + A u and F = f0 + Fu u in mode m."""
        D, cqd, G = dynamics_vectors(q, qd, self.p)
        E, edq = contact_jacobians(q, qd, self.p)
        rows, Cf = _mode_mats(m)
        k = rows.shape[0]
        K = np.zeros((9 + k, 9 + k))
        K[:9, :9] = D
        K[:9, 9:] = -E.T @ Cf
        K[9:, :9] = E[rows]
        rhs = np.zeros((9 + k, 7))
        rhs[:9, 0] = -cqd - G
        if self.harness_y is not None:
            rhs[:9, 0] += harness_generalized_force(q, qd, self.p, self.harness_y)
        rhs[9:, 0] = -edq[rows]
        rhs[:9, 1:] = INPUT_MATRIX
        X = np.linalg.solve(K, rhs)
        F = Cf @ X[9:]
        return X[:9, 0], X[:9, 1:], F[:, 0], F[:, 1:]

    def control(self, t, q, qd, m: _Mode):
        # memo of the last call, keyed by the mode's contents: keyed by id(m) it answered for a temporary mode
        # of the consistency checks (freed, its id reused by the next temporary) with the forces and
        # accelerations of another contact mode (a sliding foot's acceleration read as the sticking mode's 0)
        key = (t, _mode_key(m), q.tobytes(), qd.tobytes())
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1]
        out = self._control(t, q, qd, m)
        self._memo = (key, out)
        return out

    def _control(self, t, q, qd, m: _Mode):
        af = _Affine(*self.affine(q, qd, m))
        if self.collapsed:
            # after a failed recovery the subject no longer holds a posture: the joints are only viscous
            # (COLLAPSE_DAMPING_NMS_PER_KG times body mass) and the body falls until the harness catches it
            u = -COLLAPSE_DAMPING_NMS_PER_KG * self.p.total_mass * qd[1:7]
            u = np.clip(u, -self.u_max, self.u_max)
            return u, af.a0 + af.A @ u, af.f0 + af.Fu @ u
        if m.sw == "free":
            u = self._single_stance(t, q, qd, m, af)
        else:
            u = self._double_stance(t, q, qd, m, af)
        qdd = af.a0 + af.A @ u
        F = af.f0 + af.Fu @ u
        return u, qdd, F

    def _single_stance(self, t, q, qd, m: _Mode, af: _Affine) -> np.ndarray:
        """Torques of single stance (S1, S3): feedback linearization of ``q2..q7 = h(theta)``."""
        vc = self.vc
        th = float(vc.c @ q) - vc.c[7] * m.xs_ref
        dth = float(vc.c @ qd)
        span = vc.theta_minus - vc.theta_plus
        s = (th - vc.theta_plus) / span
        h, hs, hss = _bezier_extrap(vc.single, s)
        if m.dq4 != 0.0:
            h, hs, hss = _add_swing_offset(h, hs, hss, s, m.dq4)
        hp, hpp = hs / span, hss / span**2
        J = _H0 - np.outer(hp, vc.c)
        y = q[1:7] - h
        dy = J @ qd
        extra = 0.0
        if self.liftoff_blend_s is not None and m.e_ss0 is not None:
            # skating controller: the single-stance reference starts at the post-lift-off outputs and
            # rates and blends into h(theta) over liftoff_blend_s (as the double-stance reference does
            # after a touchdown), instead of a PD step on the lift-off error
            tau = t - m.t_lo
            w, dw, ddw = _blend(tau, self.liftoff_blend_s)
            g, dg = m.e_ss0 + m.de_ss0 * tau, m.de_ss0
            y = y - g * w
            dy = dy - (dg * w + g * dw)
            extra = 2 * dg * dw + g * ddw
        v = -self.kp * y - self.kd * dy + extra
        M = J @ af.A
        b = v + hpp * dth**2 - J @ af.a0
        return np.linalg.solve(M, b)

    def _double_stance(self, t, q, qd, m: _Mode, af: _Affine) -> np.ndarray:
        """Torques of double stance (S2, S4): the leading leg's outputs tracked, the internal floor force chosen."""
        ref = self._double_reference(t, m)
        S = ref.T[list(DS_OUTPUTS)]
        y = S @ q - ref.yd
        dy = S @ qd - ref.ys
        v = ref.yss - self.kp * y - self.kd * dy
        M5 = S @ af.A
        b5 = v - S @ af.a0
        Qm, Rm = np.linalg.qr(M5.T, mode="complete")
        u_p = Qm[:, :5] @ np.linalg.solve(Rm[:5].T, b5)
        n = Qm[:, 5]  # the torque direction that moves nothing: internal floor force
        trail_sticks = (m.sw if m.lead_is_stance else m.st) == "stick"
        both_stick = m.st == "stick" and m.sw == "stick"
        lead_slides = (m.st if m.lead_is_stance else m.sw) == "slide"
        it = 3 if m.lead_is_stance else 1  # the trailing foot's normal-force row of F
        if self.load_transfer and trail_sticks and ((m.lead_is_stance and both_stick)
                                                     or (SLIP_WEIGHT_TRANSFER and lead_slides)):
            u_p = self._weight_transfer(t, m, af, M5, u_p, n, it)
        return self._internal_force(t, q, qd, m, af, ref, u_p, n)

    def _double_reference(self, t, m: _Mode) -> _DoubleReference:
        """The double-stance reference at t: the Bezier curve in the time since touchdown, blended from the
        post-impact outputs and rates."""
        vc = self.vc
        T = _I9 if m.lead_is_stance else _T9
        s = (t - m.t_td) / vc.double_stance_s
        yd, ys, yss = vc.double(s)
        ys, yss = ys / vc.double_stance_s, yss / vc.double_stance_s**2
        if m.e0 is not None:
            # transition polynomial: the reference starts at the post-impact outputs and rates
            # and blends into the Bezier curve by the end of the template double stance
            tau, Tb = t - m.t_td, vc.double_stance_s
            w, dw, ddw = _blend(tau, Tb)
            g, dg = m.e0 + m.de0 * tau, m.de0
            yd, ys, yss = yd + g * w, ys + dg * w + g * dw, yss + 2 * dg * dw + g * ddw
        return _DoubleReference(T, s, yd, ys, yss)

    def _weight_transfer(self, t, m: _Mode, af: _Affine, M5, u_p, n, it: int) -> np.ndarray:
        """The torques ``u_p`` with the trailing knee traded against the ramp of the trailing foot's load.

        Weight transfer (S2, and S4i with SLIP_WEIGHT_TRANSFER, where the leading heel slides and the trailing
        foot is the stance label): along the torque direction that moves only the trailing knee (q5 in
        leading-leg labels; orthogonal to the internal-force direction n) trade the knee's tracking against a
        smooth ramp of the trailing foot's normal force (row ``it`` of F) from its post-impact value to zero at
        the end of the template double stance (least squares, scales LOAD_SIGMA_FRACTION, LOAD_SIGMA_END and
        KNEE_SIGMA_RAD_S2), so that the foot unloads gradually and lifts by the force guard. Sets ``m.fn0`` at
        the first call of a double stance.
        """
        F5 = af.f0 + af.Fu @ u_p
        if m.fn0 is None:
            m.fn0 = float(F5[it])
        Q4, _ = np.linalg.qr(M5[[0, 1, 2, 4]].T, mode="complete")
        k = _perp(Q4[:, 4:], n)
        x_ds = (t - m.t_td) / self.vc.double_stance_s
        target = max(m.fn0, 0.0) * (1.0 - x_ds * x_ds)  # crosses zero with a finite slope at T_ds
        # the force scale tightens towards toe-off (x^4), so that the foot is nearly unloaded when it lifts
        # while the knee tracks its reference through most of double stance
        end = self.load_sigma_end
        sigma = LOAD_SIGMA_FRACTION * max(end, 1.0 - (1.0 - end) * x_ds**4)
        sigma *= self.p.total_mass * self.p.gravity
        dF = float((af.Fu @ k)[it]) / sigma
        da = float((M5 @ k)[3]) / KNEE_SIGMA_RAD_S2
        r_f = (target - float(F5[it])) / sigma
        if dF * dF + da * da > 1e-18:
            u_p = u_p + (dF * r_f / (dF * dF + da * da)) * k
        return u_p

    def _internal_force(self, t, q, qd, m: _Mode, af: _Affine, ref: _DoubleReference, u_p, n) -> np.ndarray:
        """The torques ``u_p`` moved along ``n`` (the direction that moves nothing) to set the internal floor force."""
        # share the tangential load between the feet in proportion to their normal loads (equal RCOF)
        F_p = af.f0 + af.Fu @ u_p
        dF = af.Fu @ n
        fn_tot = F_p[1] + F_p[3]
        r = F_p[3] / fn_tot if abs(fn_tot) > 1e-9 else 0.5
        num = F_p[2] - r * (F_p[0] + F_p[2])  # noqa: F841 (used below when both feet stick)
        den = dF[2] - r * (dF[0] + dF[2])
        if m.st == "stick" and m.sw == "stick" and abs(den) > 1e-12:
            return u_p - (num / den) * n
        # a sliding foot: its friction is fixed by Coulomb's law, and the torque direction n moves the
        # sliding foot; take the least torque, but press the leading (slipping) heel onto the floor with
        # at least HEEL_LOAD_FRACTION of body weight (the weight is being accepted on it)
        u = u_p
        ld = 1 if m.lead_is_stance else 3
        f_min = HEEL_LOAD_FRACTION * self.p.total_mass * self.p.gravity
        if F_p[ld] < f_min and abs(dF[ld]) > 1e-9:
            u = u_p + ((f_min - F_p[ld]) / dF[ld]) * n
        if self.glide_double_stance and m.st == "slide" and m.sw == "slide" and self.vc.double_q4 is not None:
            u = self._glide(t, q, qd, m, af, ref)
        return u

    def _glide(self, t, q, qd, m: _Mode, af: _Affine, ref: _DoubleReference) -> np.ndarray:
        """Torques of S4ii with ``glide_double_stance``: the trailing hip q4 (leading labels) tracked too.

        Both feet slide (one degree of freedom more than torques): the torque direction left over tracks the
        trailing hip, so that the stride keeps the template's and the body glides on both feet instead of doing
        the splits.
        """
        vc = self.vc
        y4, y4s, y4ss = vc.double_q4(ref.s)
        y4, y4s, y4ss = y4[0], y4s[0] / vc.double_stance_s, y4ss[0] / vc.double_stance_s**2
        tau, Tb = t - m.t_td, vc.double_stance_s
        w, dw, ddw = _blend(tau, Tb)
        g, dg = m.e0_4 + m.de0_4 * tau, m.de0_4
        y4, y4s, y4ss = y4 + g * w, y4s + dg * w + g * dw, y4ss + 2 * dg * dw + g * ddw
        S6 = ref.T[[0, 1, 2, 3, 4, 6]]
        yd6 = np.insert(ref.yd, 3, y4)
        ys6 = np.insert(ref.ys, 3, y4s)
        yss6 = np.insert(ref.yss, 3, y4ss)
        v6 = yss6 - self.kp * (S6 @ q - yd6) - self.kd * (S6 @ qd - ys6)
        return np.linalg.solve(S6 @ af.A, v6 - S6 @ af.a0)



_MODE_CACHE: dict = {}


def _perp(N: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The unit vector of span(N) orthogonal to ``n`` (``n`` lies in span(N); N has orthonormal columns)."""
    c = N.T @ n
    # in the 2-D span, the orthogonal complement of c
    d = np.array([-c[1], c[0]])
    v = N @ d
    return v / np.linalg.norm(v)


def _mode_mats(m: _Mode):
    key = (m.st, m.sw, m.s_st, m.s_sw, m.mu_st, m.mu_sw)
    hit = _MODE_CACHE.get(key)
    if hit is None:
        hit = _MODE_CACHE[key] = _mode_mats_uncached(m)
    return hit


def _mode_mats_uncached(m: _Mode):
    # mode_matrices takes one mu; build each foot's column with its own coefficient
    rows, Cf = mode_matrices((m.st, m.sw), mu=1.0, slip_sign_st=m.s_st, slip_sign_sw=m.s_sw)
    Cf = Cf.copy()
    if m.st == "slide":
        Cf[0] *= m.mu_st
    if m.sw == "slide":
        Cf[2] *= m.mu_sw
    return rows, Cf


def _liftoff_offset(plant, q, qd) -> float:
    """Swing-hip offset (rad) of the single stance that starts at this lift-off: the step-to-step
    controller's value (decided at the touchdown before it) if there is one, else the speed feedback's."""
    if plant.step_control is not None:
        return float(plant.next_dq4)
    return _speed_offset(plant, q, qd)


def _speed_offset(plant, q, qd) -> float:
    """Swing-hip offset of the speed feedback (rad) from the phase rate at a lift-off."""
    if plant.speed_feedback is None:
        return 0.0
    v_ref, gain = plant.speed_feedback
    leg = plant.p.thigh_length + plant.p.shank_length
    v = float(plant.vc.c @ qd) * leg  # the phase follows the hip over the floor (slip term k ~ 1 / leg)
    return float(np.clip(gain * (v - v_ref), -0.3, 0.3))


def _set_liftoff(m: "_Mode", t, q, qd, vc: VirtualConstraints):
    """Single-stance output error and rate just after a lift-off (the lift-off blend of ``liftoff_blend_s``).

    The blended reference matches position and rate at the lift-off, not acceleration (matching the
    double-stance acceleration too was tried: the first lift-off of the walking template then needed
    39 N*m/kg; measured 2026-12-15).
    """
    th = float(vc.c @ q) - vc.c[7] * m.xs_ref
    span = vc.theta_minus - vc.theta_plus
    s = (th - vc.theta_plus) / span
    h, hs, hss = _bezier_extrap(vc.single, s)
    if m.dq4 != 0.0:
        h, hs, hss = _add_swing_offset(h, hs, hss, s, m.dq4)
    J = _H0 - np.outer(hs / span, vc.c)
    m.t_lo = t
    m.e_ss0 = q[1:7] - h
    m.de_ss0 = J @ qd


def _set_transition(m: "_Mode", q, qd, vc: VirtualConstraints):
    T = _I9 if m.lead_is_stance else _T9
    S = T[list(DS_OUTPUTS)]
    yd, ys, _ = vc.double(0.0)
    ys = ys / vc.double_stance_s
    m.e0 = S @ q - yd
    m.de0 = S @ qd - ys
    if vc.double_q4 is not None:
        y4, y4s, _ = vc.double_q4(0.0)
        m.e0_4 = float(T[3] @ q - y4[0])
        m.de0_4 = float(T[3] @ qd - y4s[0] / vc.double_stance_s)


def _slip_accel(plant, t, x, m: _Mode, j: int) -> float:
    """Tangential acceleration of contact ``j`` (0 stance, 1 swing label) under the controller in mode m, m/s^2."""
    q, qd = x[:9], x[9:]
    _, qdd, _ = plant.control(t, q, qd, m)
    E, edq = contact_jacobians(q, qd, plant.p)
    return float((E @ qdd + edq)[2 * j])


def _copy(m: _Mode) -> _Mode:
    return _Mode(**m.__dict__)


def _mode_key(m: _Mode) -> tuple:
    """Hashable contents of a mode (the controller's output depends on all of them)."""
    return tuple(v.tobytes() if isinstance(v, np.ndarray) else v for v in m.__dict__.values())
