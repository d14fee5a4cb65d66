"""The skating scenario of ``slippipe simulate``: its periodic orbit, its trial's closed loop and stance slides."""

from __future__ import annotations

import math

import numpy as np

from ..model import BipedParams, from_height_mass
from .common import SimulationError, _r, _slip_coordinate
from .hybrid import HybridLog, SectionStart, simulate_hybrid
from .periodic import ClosedLoop, StepMap, fixed_point, linearize
from .template import GaitDesign

__all__ = ["SKATING_DESIGN", "SKATING_CONTROL", "SKATING_ORBIT", "SKATING_REFUSAL", "skating_orbit", "stance_slides"]


#: The skating gait (1.75 m; speeds scale with sqrt(height / 1.75 m), lengths with height). The template is one
#: of the slow, short, long-double-stance designs of the previous session's search (raw/README.md, Skating); its
#: closed loop on a uniform mu 0.05 has a periodic orbit, computed in :mod:`.periodic` (fixed point of the
#: step-to-step map by least squares, multipliers by finite differences).
SKATING_DESIGN = dict(speed_m_s=0.5893833162056707, step_length_m=0.3176515609401761,
                      double_stance_fraction=0.37526296573246176, hip_offset=-0.7030218321627313,
                      pitch_strike_rad=0.18650167635584866, pitch_off_rad=-0.15395621581716157,
                      hip_bob_m=0.008001288872431067, clearance_m=0.06296291859774515,
                      heel_velocity_m_s=(0.13660624435360516, -0.05), trunk_lean_rad=-0.07977602622000879)
#: Slippery-floor controller of the skating gait: slip term of the phase (rad/m) and lift-off blend (s).
SKATING_CONTROL = dict(phase_slip_gain_rad_per_m=1.264615176884683, liftoff_blend_s=0.13565170020897543)
#: The orbit as computed on 2026-12-24 for 1.75 m, 70 kg, mu 0.05 after the velocity reversals of every sliding
#: foot became events (issue 22; 1.4e-5 weighted from the orbit of 2026-12-15, whose multipliers were 0.3706,
#: 0.0057): ``periodic.fixed_point`` from the section state before the 8th touchdown of the closed loop started
#: from the template, residual 8.7e-12 in 53 map evaluations (trust region); ``periodic.linearize``: multipliers
#: 0.3701, 0.0057, the rest below 1e-7: stable without a step-to-step controller). ``z`` is the initial guess
#: of the fixed-point solve and is checked at run time (one map evaluation: a residual above
#: ``SKATING_FIXED_POINT_TOL`` re-solves); the multipliers are used as stored for this subject and floor and
#: recomputed (linearization, about a minute) for any other.
#: tests/test_simulate_skating.py recomputes both (slow). A step-to-step controller on the swing hip
#: (``periodic.place_multiplier`` to 0.1 on the linearized map) is not used: the offset reaches the pre-impact
#: swing rates with about 150 rad/s per rad (also when it is complete by mid-swing: it moves the touchdown of a
#: grazing landing in time, where the swing leg's rates change fast), its linear range is below 0.004 rad, and
#: with it the walker falls within three steps of a 1 % perturbation of the section rates (measured
#: 2026-12-15); the open loop contracts a 1 % and a 5 % perturbation at 0.35-0.4 per step.
SKATING_ORBIT = {
    "height_m": 1.75, "mass_kg": 70.0, "mu": 0.05, "mode": ("slide", -1.0),
    "z": [-0.39354947947755525, 0.6384428254162176, 0.3262656232598771, 0.5265434120510678, 0.3475489606458799,
          0.09390098197336576, 0.34887649751119243, -0.0012622399060070145, -0.8559644439833822, 0.41661911826136766,
          -0.30566605238891015, 0.05222554134915567, 0.6309116357621016, -0.46457290388550176, 0.07639496987502219,
          -0.10570751542955847],
    "multipliers": [0.37010346591536514, 0.005650051922379441],
}
#: Fixed-point tolerance (weighted section units, :func:`.periodic.section_weights`).
SKATING_FIXED_POINT_TOL = 1e-7
#: A skating trial (started, as the others, from the template's touchdown state) is written only if the closed
#: loop has converged to the orbit: the weighted section state of each of the last three steps within this of it (:func:`.periodic.section_weights`; the RK4 grid of the trial
#: does not restart at each touchdown as the map's does, which leaves about 1e-3).
SKATING_CONVERGED_TOL = 1e-2
#: A skating trial whose start-up from the template fails starts on the orbit with its section rates times
#: (1 + this).
SKATING_START_PERTURBATION = 0.05
#: Every stance of a skating trial after the first two slides at least this forward and this backward, m.
SKATING_MIN_SLIDE_M = 0.01
#: Why a skating trial is refused when its orbit is not found (the reason of the failed step is appended).
SKATING_REFUSAL = (
    "skating: not generated: the slippery-floor closed loop has no periodic orbit for these options"
)


_ORBITS: dict = {}


def skating_orbit(*, height_m: float = 1.75, mass_kg: float = 70.0, mu: float = 0.05) -> dict:
    """The periodic orbit of the skating closed loop and its step-to-step controller (memoized per process).

    Parameters
    ----------
    height_m, mass_kg : float, default 1.75, 70.0
        Subject (m, kg).
    mu : float, default 0.05
        Friction coefficient of the uniform floor.

    Returns
    -------
    dict
        ``map`` (:class:`.periodic.StepMap`), ``fixed_point`` (:class:`.periodic.FixedPoint`),
        ``multipliers`` (the two largest moduli of ``eig(dP/dz)``), ``source`` (how the fixed point was found).

    Raises
    ------
    SimulationError
        :data:`SKATING_REFUSAL` with the measured reason: the closed loop from the template does not reach
        its 8th touchdown, the fixed-point residual does not vanish, or the orbit is unstable.
    """
    key = (round(float(height_m), 9), round(float(mass_kg), 9), round(float(mu), 12))
    if key in _ORBITS:
        return _ORBITS[key]
    template_start = None  # why the start-up from the template fails, if it does
    p = from_height_mass(height_m, mass_kg)
    kw = dict(SKATING_DESIGN)
    kw["speed_m_s"] *= math.sqrt(height_m / 1.75)
    kw["step_length_m"] *= height_m / 1.75
    loop = ClosedLoop(GaitDesign(**kw), mu=float(mu), height_m=height_m, **SKATING_CONTROL)
    P = StepMap(loop, p)
    stored = key == (SKATING_ORBIT["height_m"], SKATING_ORBIT["mass_kg"], SKATING_ORBIT["mu"])
    if stored:
        z0, mode = np.array(SKATING_ORBIT["z"]), tuple(SKATING_ORBIT["mode"])
        source = "the stored orbit of this subject and floor (SKATING_ORBIT), verified by one map evaluation"
    else:
        # the initial guess: the closed loop started from the template, just before its 8th touchdown
        guess = simulate_hybrid(p, P.vc, P.tp, duration_s=12 * P.tp.step_time_s, stop_at_touchdown=8,
                                **loop.options())
        if guess.section is not None:
            z0, mode = guess.section, tuple(guess.section_mode)
            source = "least squares from the section state before the 8th touchdown of the closed loop"
        else:
            # the start-up from the template fails for this subject or floor: continue from the stored orbit,
            # scaled to the subject (lengths with height, rates with sqrt(g / height): the same Froude number)
            template_start = guess.message
            z0, mode = _scaled_stored_orbit(height_m), tuple(SKATING_ORBIT["mode"])
            source = ("least squares from the stored orbit scaled to this subject (the closed loop from the template "
                      f"does not reach its 8th touchdown: {guess.message})")
    fp = fixed_point(P, z0, mode, tol=SKATING_FIXED_POINT_TOL)
    if not fp.success and stored:  # the stored guess does not hold (code changed): solve from it
        fp = fixed_point(P, fp.z, mode, tol=SKATING_FIXED_POINT_TOL)
        source = "least squares from the stored orbit (SKATING_ORBIT did not verify)"
        stored = False
    if not fp.success:
        why = f"; the closed loop from the template does not reach its 8th touchdown ({template_start})" \
            if template_start else ""
        raise SimulationError(f"{SKATING_REFUSAL} (height {height_m} m, mass {mass_kg} kg, mu {mu}): the fixed-point "
                              f"residual does not vanish ({fp.message}){why}")
    if stored:
        multipliers = list(SKATING_ORBIT["multipliers"])
    else:
        A, _ = linearize(P, fp)
        multipliers = sorted(np.abs(np.linalg.eigvals(A)).tolist(), reverse=True)[:2]
    if multipliers[0] >= 1.0:
        raise SimulationError(f"{SKATING_REFUSAL} (height {height_m} m, mass {mass_kg} kg, mu {mu}): the orbit is "
                              f"unstable (multiplier {multipliers[0]:.3f})")
    out = {"map": P, "fixed_point": fp, "multipliers": multipliers, "source": source, "key": key,
           "template_start_fails": template_start}
    if len(_ORBITS) > 4:
        _ORBITS.clear()
    _ORBITS[key] = out
    return out


def _scaled_stored_orbit(height_m: float) -> np.ndarray:
    """SKATING_ORBIT's section state for another height: angles kept, the slide scaled with height, the angular
    rates with sqrt(1.75 m / height) and the slip velocity with sqrt(height / 1.75 m) (same Froude number)."""
    z = np.array(SKATING_ORBIT["z"], dtype=float)
    r = float(height_m) / SKATING_ORBIT["height_m"]
    z[7] *= r
    z[8:15] /= math.sqrt(r)
    z[15] *= math.sqrt(r)
    return z


def stance_slides(log: HybridLog, p: BipedParams) -> list[dict]:
    """Slide of every stance foot from its strike to its lift-off (m; +forward, model-consistent slip coordinate).

    ``forward_m`` and ``backward_m``: the distances slid forward and backward over the stance (sums of the
    positive and of the negative increments of the slip coordinate); ``first_forward_m``: the forward excursion
    right after the strike, before the foot first moves back; ``net_m``: lift-off minus strike position;
    ``complete``: the stance ends in the log.
    """
    xs = _slip_coordinate(log, p)
    out = []
    strikes = [e for e in log.events if e["kind"] == "foot_strike"]
    for e in strikes:
        off = next((f for f in log.events if f["kind"] == "foot_off" and f["side"] == e["side"]
                    and f["time"] > e["time"]), None)
        i0 = int(np.searchsorted(log.time, e["time"]))
        i1 = int(np.searchsorted(log.time, off["time"])) if off is not None else len(log.time)
        seg = xs[e["side"]][i0:i1]
        seg = seg[np.isfinite(seg)]
        if seg.size < 3:
            continue
        inc = np.diff(seg)
        back = np.flatnonzero(inc < 0)
        first = float(seg[back[0]] - seg[0]) if back.size else float(seg[-1] - seg[0])
        out.append({"side": e["side"], "strike_s": round(e["time"], 6),
                    "off_s": None if off is None else round(off["time"], 6),
                    "forward_m": round(float(inc[inc > 0].sum()), 6), "backward_m": round(float(-inc[inc < 0].sum()), 6),
                    "first_forward_m": round(first, 6), "net_m": round(float(seg[-1] - seg[0]), 6),
                    "complete": off is not None})
    return out


def _skate(orbit: dict, *, n_steps: int) -> tuple[HybridLog, dict]:
    """The skating trial's closed loop: from the perturbed fixed point (no step-to-step controller; memoized)."""
    key = (orbit["key"], int(n_steps))
    if key not in _SKATES:
        if len(_SKATES) > 4:
            _SKATES.clear()
        _SKATES[key] = _skate_uncached(orbit, n_steps=n_steps)
    return _SKATES[key]


_SKATES: dict = {}


def _skate_uncached(orbit: dict, *, n_steps: int) -> tuple[HybridLog, dict]:
    P, fp = orbit["map"], orbit["fixed_point"]
    W = P.weights
    zs = []

    def control(z):  # records the section states; no offset
        zs.append(np.array(z, dtype=float))
        return 0.0

    n_sim = max(int(n_steps), 8) + 2
    if orbit["template_start_fails"] is None:
        # from the template's touchdown state, as the other scenarios: a start-up that converges to the orbit
        log = simulate_hybrid(P.p, P.vc, P.tp, duration_s=(n_sim + 1.0) * fp.step_time_s, step_control=control,
                              **P.loop.options())
        start = ("the template's touchdown state (double stance, both feet at rest); section states from the 1st "
                 "touchdown on")
    else:
        # the start-up from the template fails for this subject: start on the orbit, perturbed
        z0 = fp.z.copy()
        z0[8:] *= 1.0 + SKATING_START_PERTURBATION
        log = simulate_hybrid(P.p, P.vc, P.tp, duration_s=(n_sim + 0.6) * fp.step_time_s,
                              start=SectionStart(P.project(z0), fp.mode[0], fp.mode[1], "right"),
                              step_control=control, **P.loop.options())
        start = (f"the fixed point with its section rates {100 * SKATING_START_PERTURBATION:g} % faster (the "
                 f"start-up from the template fails: {orbit['template_start_fails']})")
    if log.outcome != "completed":
        raise SimulationError(f"{SKATING_REFUSAL}: the trial's closed loop fails ({log.message})")
    dist = [float(np.max(np.abs(W * (z - fp.z)))) for z in zs]
    change = [float(np.max(np.abs(W * (b - a)))) for a, b in zip(zs[:-1], zs[1:])]
    if len(dist) < 4 or max(dist[-3:]) > SKATING_CONVERGED_TOL:
        raise SimulationError(f"{SKATING_REFUSAL}: the closed loop does not converge to the orbit (weighted section "
                              f"distance per step {', '.join(f'{d:.2g}' for d in dist)}; limit "
                              f"{SKATING_CONVERGED_TOL:g})")
    slides = stance_slides(log, P.p)
    steady = [sl for sl in slides[2:] if sl["complete"]]
    least = min((min(sl["forward_m"], sl["backward_m"]) for sl in steady), default=0.0)
    if not steady or least < SKATING_MIN_SLIDE_M:
        raise SimulationError(f"{SKATING_REFUSAL}: the orbit's stance feet do not slide both ways (least slide of a "
                              f"steady stance {100 * least:.2f} cm < {100 * SKATING_MIN_SLIDE_M:g} cm)")
    strikes = [e for e in log.events if e["kind"] == "foot_strike"]
    steps = np.diff([e["time"] for e in strikes])
    lengths = np.diff([e["x_contact_m"] for e in strikes])
    summary = {
        "method": "fixed point of the step-to-step map of the closed loop (slippipe.simulate.periodic): section "
                  "just before a touchdown, 16 section coordinates (hybrid.section_state), least squares on the "
                  "weighted residual W (P(z) - z); multipliers eig(dP/dz) by central differences",
        "source": orbit["source"],
        "section_state": {"z": _r(fp.z, 10), "stance_contact": list(fp.mode),
                          "coordinates": "q1..q7 rad, x_s - x_s,lift-off m, q1dot..q7dot rad/s, x_s dot m/s",
                          "weights": _r(W, 6)},
        "fixed_point_residual_weighted": fp.residual,
        "fixed_point_map_evaluations": fp.n_eval,
        "step_time_s": round(fp.step_time_s, 6),
        "multipliers": orbit["multipliers"],
        "step_controller": None,
        "start": start,
        "section_distance_per_step": _r(dist, 8),
        "section_change_per_step": _r(change, 8),
        "converged_tolerance": SKATING_CONVERGED_TOL,
        "step_times_s": _r(steps, 6),
        "step_lengths_m": _r(lengths, 6),
        "stance_slides": slides,
        "controller": {"template": "skating", "slippery_floor": dict(SKATING_CONTROL, trailing_slide_impacts=True,
                                                                     glide_double_stance=True,
                                                                     consistent_slip_sign=True)},
    }
    return log, summary
