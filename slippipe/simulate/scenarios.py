"""The scenarios of ``slippipe simulate``: options, the controller search and the checks of each outcome.

:func:`simulate_trial` is the entry point. The rooms it uses: :mod:`.skating` (the skating orbit and its
closed loop), :mod:`.writers` (the C3D and the shoe log), :mod:`.truth` (the truth file) and :mod:`.common`
(names, rates, the option error); the names other code imports from here are re-exported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model import BipedParams, from_height_mass
from .common import (  # noqa: F401 - re-exported: importers use slippipe.simulate.scenarios
    HARNESS_LABEL,
    HARNESS_NOISE_N,
    HARNESS_OFFSET_N,
    HARNESS_SEED_SALT,
    LOG_RATE_HZ,
    LONG_WALKWAY_S,
    MOCAP_RATE_HZ,
    SCENARIOS,
    SIM_RATE_HZ,
    SimulatedTrial,
    SimulationError,
    _bids_stem,
    _r,
    _slip_coordinate,
)
from .hybrid import LOAD_SIGMA_END, Floor, HybridLog, build_constraints, simulate_hybrid
from .skating import (  # noqa: F401 - re-exported
    _ORBITS,
    _SKATES,
    SKATING_CONTROL,
    SKATING_CONVERGED_TOL,
    SKATING_DESIGN,
    SKATING_FIXED_POINT_TOL,
    SKATING_MIN_SLIDE_M,
    SKATING_ORBIT,
    SKATING_REFUSAL,
    SKATING_START_PERTURBATION,
    _scaled_stored_orbit,
    _skate,
    _skate_uncached,
    skating_orbit,
    stance_slides,
)
from .template import GaitDesign, design_template
from .truth import _decided_by, _truth  # noqa: F401 - re-exported
from .writers import _harness_channel, _scalar, _write_c3d, _write_trial  # noqa: F401 - re-exported

__all__ = ["SCENARIOS", "SimulatedTrial", "simulate_trial", "SimulationError", "skating_orbit", "stance_slides"]

#: Template design of each scenario at the paper's subject (1.75 m). The template is kinematic; the closed
#: loop walks slower than it (impact losses, zero dynamics of single stance), so its speed and double-stance
#: fraction are chosen so that the *measured* walk has the paper's figures: walk 1.19 m/s, 28.0 % double
#: stance, left and right steps within 1 ms (2026-12-15). The slip-recovery design (1.34 m/s, 28 %) gives a
#: clear slip that the closed loop recovers from: on mu 0.04 the heel slid 7.0 cm at up to 0.72 m/s (before the
#: friction-sign fix of 2026-12-24; now 4.9 cm, hence the default patch mu 0.03: 6.6 cm, _DEFAULT_MU) and the
#: recovery needs at most 3.9 N*m/kg (1.30 m/s: 5.4 cm on mu 0.05, fails on 0.04; 1.36 m/s needs 5.4 N*m/kg;
#: the walk design pulls the stance foot off the floor; measured 2026-12-15). The slip-fall keeps the slower
#: 1.30 m/s design. Speeds scale with sqrt(height/1.75) (the same Froude number for every subject).
_DESIGNS = {
    "walk": dict(speed_m_s=1.32, double_stance_fraction=0.31, hip_offset=-0.5),
    "slip-recovery": dict(speed_m_s=1.34, double_stance_fraction=0.28, hip_offset=-0.5),
    "slip-fall": dict(speed_m_s=1.30, double_stance_fraction=0.28, hip_offset=-0.5),
}

#: A slip-fall whose catch the recording ends early (a jammed foot in the collapse, hybrid.COLLAPSE_MAX_FOOT_FORCE_BW)
#: is kept when the rope has carried more than this many body weights (the outcome stage calls a fall above 0.3).
CATCH_MIN_BW = 0.5
#: A slip-recovery trial whose heel slides less than this on the patch is refused (no slip to recover from), m.
MIN_RECOVERY_SLIP_M = 0.01
#: The slip-recovery patch: mu 0.03 since the friction-sign fix of a sliding foot whose velocity reverses (commits
#: 4c65ee5, 34b1d7f; measured 2026-12-24, 1.75 m, 70 kg, 1.34 m/s template, slip step 3): mu 0.04 slid 4.91 cm
#: (below the 5 cm of a clear slip; 6.96 cm before the fix), 0.035 5.60 cm, 0.03 6.59 cm (slip step 4: 6.57 cm),
#: all recovered; a faster template slides less (1.36 m/s on mu 0.04: 4.82 cm).
_DEFAULT_MU = {"walk": None, "slip-recovery": 0.03, "slip-fall": 0.02, "skating": 0.05}
_DRY_MU = 0.8


def simulate_trial(scenario: str, out_dir, *, height_m: float = 1.75, mass_kg: float = 70.0,
                   mu: float | None = None, slip_step: int = 3, n_steps: int = 6, duration_s: float | None = None,
                   marker_noise_m: float = 0.0005, skin_offset_m: float = 0.002, soft_tissue_m: float = 0.0,
                   n_gaps: int = 3, force_noise_n: float = 0.5, shoe_noise_n: float = 0.8,
                   clock_offset_s: float | None = None, clock_drift_ppm: float | None = None,
                   dropped_packets: int = 6, seed: int = 0, subject: str = "sim01", run: int = 1) -> SimulatedTrial:
    """Simulate one trial and write its raw files and truth.

    Parameters
    ----------
    scenario : str
        One of :data:`SCENARIOS`.
    out_dir : str or os.PathLike
        Root of a raw BIDS folder; files go to
        ``sub-<subject>/ses-01/motion/``.
    height_m : float, default 1.75
        Body height, m (anthropometrics: Winter via
        :func:`slippipe.model.from_height_mass`).
    mass_kg : float, default 70.0
        Body mass, kg.
    mu : float, optional
        Friction coefficient of the slippery floor (slip scenarios); default
        0.03 (slip-recovery), 0.05 (skating) or 0.02 (slip-fall). The dry floor
        has 0.8.
    slip_step : int, default 3
        Touchdown (counted from the first one of the simulation) that lands
        on the slippery patch.
    n_steps : int, default 6
        Steps to simulate (walk: all in the capture window; skating: at
        least 8, plus 2).
    duration_s : float, optional
        Walk only: length of the capture window, s (2-120; overrides
        ``n_steps``), e.g. 25 for a trial on which the logger's clock drift
        can be estimated. The committed sample trials are short.
    marker_noise_m : float, default 0.0005
        Standard deviation of white marker noise per axis, m.
    skin_offset_m : float, default 0.002
        Standard deviation of the static offset of each marker from its
        nominal anatomical place, per axis, m.
    soft_tissue_m : float, default 0.0
        Amplitude of soft-tissue artefact on the thigh and shank markers, m
        (a displacement that follows the knee angle); 0 turns it off.
    n_gaps : int, default 3
        Marker gaps (2-8 frames each) on random non-foot markers.
    force_noise_n : float, default 0.5
        Force-plate channel noise, N (moments: 0.5 N*m).
    shoe_noise_n : float, default 0.8
        In-shoe sensor force noise, N (moments: 0.02 N*m).
    clock_offset_s : float, optional
        ``t_mocap = (1 + drift) t_log + offset``; default: random, with the
        logger started before the capture.
    clock_drift_ppm : float, optional
        Logger clock drift, ppm; default: random in [-60, 60].
    dropped_packets : int, default 6
        Bursts of 1-3 missing logger rows.
    seed : int, default 0
        Random seed of noise, offsets, gaps and clock; the same seed gives
        byte-identical files.
    subject : str, default "sim01"
        BIDS subject label.
    run : int, default 1
        BIDS run index.

    Returns
    -------
    SimulatedTrial

    Raises
    ------
    SimulationError
        For an unknown scenario or an out-of-range option; for ``skating``
        when its closed loop has no stable periodic orbit with sliding
        stances for these options, or does not converge to it
        (:data:`SKATING_REFUSAL` and the measured reason); when the closed loop does
        not give the scenario for these options (a walk that does not
        complete, a slip-recovery whose recovery fails, a slip-fall that
        recovers), with the simulation's reason. Nothing is written then.
    """
    mu_slip = _check_options(scenario, height_m=height_m, mass_kg=mass_kg, mu=mu, slip_step=slip_step,
                             n_steps=n_steps, duration_s=duration_s, marker_noise_m=marker_noise_m,
                             skin_offset_m=skin_offset_m, soft_tissue_m=soft_tissue_m)
    rng = np.random.default_rng(seed)
    p = from_height_mass(height_m, mass_kg)
    dt = 1.0 / SIM_RATE_HZ
    options = dict(height_m=height_m, mass_kg=mass_kg, mu=mu_slip, slip_step=slip_step, n_steps=n_steps,
                   duration_s=duration_s, marker_noise_m=marker_noise_m, skin_offset_m=skin_offset_m,
                   soft_tissue_m=soft_tissue_m, n_gaps=n_gaps, force_noise_n=force_noise_n,
                   shoe_noise_n=shoe_noise_n, dropped_packets=dropped_packets, seed=seed)
    if scenario == "skating":
        orbit = skating_orbit(height_m=height_m, mass_kg=mass_kg, mu=mu_slip)
        log, summary = _skate(orbit, n_steps=n_steps)
        return _write_trial(scenario, Path(out_dir), p=p, tp=orbit["map"].tp, log=log, floor=Floor(mu=mu_slip),
                            rng=rng, design=orbit["map"].loop.design, options=options,
                            clock_offset_s=clock_offset_s, clock_drift_ppm=clock_drift_ppm, subject=subject,
                            run=run, slip_step=slip_step, controller=summary["controller"], orbit=summary)
    ask = _Ask(scenario, p, height_m, mass_kg, mu_slip, slip_step, n_steps, duration_s, dt)
    design, tp, floor, log, controller, probe = _find_controller(ask)
    _check_outcome(ask, log, probe)
    return _write_trial(scenario, Path(out_dir), p=p, tp=tp, log=log, floor=floor, rng=rng, design=design,
                        options=options,
                        clock_offset_s=clock_offset_s, clock_drift_ppm=clock_drift_ppm, subject=subject, run=run,
                        slip_step=slip_step, controller=controller)


def _check_options(scenario, *, height_m, mass_kg, mu, slip_step, n_steps, duration_s, marker_noise_m, skin_offset_m,
                   soft_tissue_m) -> float | None:
    """The friction coefficient of the slippery floor (None for the walk); :class:`SimulationError` for a bad
    option (one line naming the option, its value and its range)."""
    if scenario not in SCENARIOS:
        import difflib
        close = difflib.get_close_matches(scenario, list(SCENARIOS), n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SimulationError(f"scenario: unknown {scenario!r}; choose one of {', '.join(SCENARIOS)}.{hint}")
    for name, v, lo, hi in (("height_m", height_m, 1.2, 2.2), ("mass_kg", mass_kg, 30.0, 150.0),
                            ("marker_noise_m", marker_noise_m, 0.0, 0.01), ("skin_offset_m", skin_offset_m, 0.0, 0.02),
                            ("soft_tissue_m", soft_tissue_m, 0.0, 0.03)):
        if not (lo <= float(v) <= hi):
            raise SimulationError(f"{name}: {v!r} is outside [{lo}, {hi}].")
    if not (2 <= int(slip_step) <= 8):
        raise SimulationError(f"slip_step: {slip_step!r} must be between 2 and 8 (touchdown number).")
    if not (3 <= int(n_steps) <= 12):
        raise SimulationError(f"n_steps: {n_steps!r} must be between 3 and 12.")
    if duration_s is not None:
        if scenario != "walk":
            raise SimulationError(f"duration_s: only the walk scenario has a duration option (got {scenario!r}); "
                                  "use n_steps.")
        if not (2.0 <= float(duration_s) <= 120.0):
            raise SimulationError(f"duration_s: {duration_s!r} is outside [2, 120] s.")
    mu_slip = _DEFAULT_MU[scenario] if mu is None else float(mu)
    if mu_slip is not None and not (0.0 <= mu_slip <= 0.5):
        raise SimulationError(f"mu: {mu_slip!r} must be in [0, 0.5] (slippery floor).")
    return mu_slip


@dataclass(frozen=True)
class _Ask:
    """What a walk or slip trial asks of the closed loop: scenario, subject (m, kg), floor and steps, RK4 step (s)."""

    scenario: str
    p: BipedParams
    height_m: float
    mass_kg: float
    mu: float | None
    slip_step: int
    n_steps: int
    duration_s: float | None
    dt: float


#: The output PD gains of the controller at the paper's subject (1.75 m), 1/s^2 and 1/s (simulate_hybrid's
#: defaults); a subject's are scaled by :func:`_gains` to the same values in the time unit sqrt(l / g).
_GAINS_175 = (400.0, 40.0)


def _scaled_design(name: str, height_m: float) -> GaitDesign:
    """The template design ``name`` for a subject of ``height_m``: dynamically similar to the 1.75 m one.

    Lengths scale with the height (the step length 0.343 H in :func:`design_template`, the hip bob and the swing
    clearance here), speeds with sqrt(H / 1.75 m) (the same Froude number v^2 / (g l)), angles and fractions of the
    cycle not at all. At 1.75 m every factor is exactly 1.
    """
    r = height_m / 1.75
    kw = dict(_DESIGNS[name])
    kw["speed_m_s"] *= math.sqrt(r)
    base = GaitDesign()
    kw["hip_bob_m"] = base.hip_bob_m * r
    kw["clearance_m"] = base.clearance_m * r
    kw["heel_velocity_m_s"] = tuple(v * math.sqrt(r) for v in base.heel_velocity_m_s)
    return GaitDesign(**kw)


def _gains(height_m: float) -> tuple:
    """Output PD gains (kp 1/s^2, kd 1/s) of a subject of ``height_m``: the 1.75 m gains in the time unit
    sqrt(l / g) (kp ~ g / l, kd ~ sqrt(g / l)); the same closed-loop damping ratio and, in step times, bandwidth."""
    r = height_m / 1.75
    return _GAINS_175[0] / r, _GAINS_175[1] / math.sqrt(r)


def _setup(ask: _Ask, name: str, similar: bool = True):
    """Design, template, virtual constraints and simulated time (s) of the template ``name`` for this trial
    (``similar``: dynamically similar to the 1.75 m design, else its lengths with the speed scaled only)."""
    design = _scaled_design(name, ask.height_m) if similar else _scaled_design(name, 1.75)
    if not similar:
        design = GaitDesign(**{**design.__dict__, "speed_m_s": design.speed_m_s * math.sqrt(ask.height_m / 1.75)})
    tp = design_template(ask.p, design, height_m=ask.height_m)
    if ask.scenario == "walk":
        if ask.duration_s is not None:  # the capture starts after about one step and ends 0.15 s before the end
            duration = float(ask.duration_s) + 0.5 + 2.5 * tp.step_time_s
        else:
            duration = (ask.n_steps + 1.5) * tp.step_time_s * 1.12
    else:
        duration = (max(ask.n_steps, ask.slip_step + 3) + 1.0) * tp.step_time_s * 1.12
    return design, tp, build_constraints(tp), duration


def _find_controller(ask: _Ask):
    """The controller of a walk or slip trial and its closed loop: design, template, floor, log, the truth's
    ``controller`` (with every controller tried and its result) and the dry-floor probe of a slip (else None).

    The scenario's template with the firm weight transfer (the trailing foot nearly unloaded at toe-off) unless
    the closed loop does not sustain it for this subject on the dry floor (the dry walk of the whole trial does
    not complete); then the gentler, constant transfer, and for the slips the walk's template. A slip-fall takes
    the first controller that walks the dry floor, whatever the slip does; a slip-recovery (a recovered slip asked
    for) goes on to the next controller that walks the dry floor when the recovery fails (measured 2026-12-24:
    1.75 m on mu 0.1 recovers with the constant transfer, not with the firm one), and a slip-fall when its
    collapse misses the harness catch (:func:`_caught`). The templates and gains are dynamically similar to the
    1.75 m ones (:func:`_scaled_design`, :func:`_gains`); away from 1.75 m the slips then try the scenario's
    template with the 1.75 m proportions and gains (the speed scaled only; ``dynamically_similar: false``).
    """
    scenario, p, dt = ask.scenario, ask.p, ask.dt
    candidates = [(scenario, LOAD_SIGMA_END, True), (scenario, 1.0, True)]
    if scenario != "walk":
        candidates += [("walk", LOAD_SIGMA_END, True), ("walk", 1.0, True)]
    if scenario in ("slip-recovery", "slip-fall") and ask.height_m != 1.75:
        # then the scenario's template with the 1.75 m proportions and gains (the speed scaled only): the recovery
        # and the catch are marginal near the ends of the range (measured 2026-12-25: 1.95 m, 110 kg on mu 0.05
        # recovers with it and fails with the lengths or the gains scaled, each alone or both; 1.55 m slip-falls
        # on mu 0.05 and 0.1 reach the catch with it, not with the scaled template)
        candidates += [(scenario, LOAD_SIGMA_END, False), (scenario, 1.0, False)]
    tried = []
    floor = Floor(mu=_DRY_MU)
    log = probe = uncaught = None
    for name, sigma_end, similar in candidates:
        tried.append({"template": name, "weight_transfer_force_scale_end": sigma_end})
        if not similar:
            tried[-1]["dynamically_similar"] = False
        gains = _gains(ask.height_m) if similar else _GAINS_175
        design, tp, vc, duration = _setup(ask, name, similar)
        if scenario in ("slip-recovery", "slip-fall"):
            # a probe on the dry floor finds where the slip step lands, then the patch is put there; the
            # controller must walk the whole trial on the dry floor (a template that does not for this subject is
            # not the subject's walk: the next candidate is tried)
            probe = _simulate_cached(p, vc, tp, Floor(mu=_DRY_MU), duration, dt, design, sigma_end, gains)
            patched = _patch_floor(ask, probe)
            if patched is None:
                tried[-1]["result"] = f"the dry walk does not complete ({probe.message})"
                continue
            floor = patched
            log = _simulate_cached(p, vc, tp, floor, duration, dt, design, sigma_end, gains)
            if scenario == "slip-recovery" and log.outcome != "completed":
                # the recovery failed with this controller: the subject's next controller that walks the dry floor
                # is tried on the same slip (the truth's controller.tried lists each and its result)
                tried[-1]["result"] = f"the recovery fails ({log.message})"
                continue
            tried[-1]["result"] = "recovered" if log.outcome == "completed" else f"fall ({log.message})"
            if scenario == "slip-fall" and log.outcome == "fall" and not _caught(log, p):
                # the collapse of this controller's fall ends outside the harness catch (the feet leave the floor
                # first, or the model leaves its range): the next controller that walks the dry floor is tried
                uncaught = uncaught or (design, tp, floor, log, probe, name, sigma_end, similar)
                continue
            break
        log = _simulate_cached(p, vc, tp, floor, duration, dt, design, sigma_end, gains)
        if log.outcome == "completed":
            break
    else:
        if uncaught is None:
            _refuse_without_controller(ask, log, probe, tried)
        # no controller's fall reaches the catch: the first one is refused by _check_outcome with its reason
        design, tp, floor, log, probe, name, sigma_end, similar = uncaught
    controller = {"template": name, "weight_transfer_force_scale_end": sigma_end, "tried": tried}
    if not similar:
        controller["dynamically_similar"] = False
    return design, tp, floor, log, controller, probe


def _patch_floor(ask: _Ask, probe: HybridLog) -> Floor | None:
    """The floor with the slippery patch where the dry walk ``probe`` lands touchdown ``slip_step``; None when the
    dry walk does not get there or does not complete."""
    strikes = [e for e in probe.events if e["kind"] == "foot_strike"]
    if len(strikes) < ask.slip_step or probe.outcome != "completed":
        return None
    x_td = strikes[ask.slip_step - 1]["x_contact_m"]
    if ask.scenario == "slip-recovery":
        # the heel lands in the lubricated regime; once the foot stops, the squeezed-out film leaves
        # the dry coefficient (see hybrid.Floor)
        return Floor(mu=_DRY_MU, patches=((x_td - 0.06, x_td + 0.20, ask.mu, _DRY_MU),))
    # a long patch that stays slippery: the slip does not stop
    return Floor(mu=_DRY_MU, patches=((x_td - 0.06, x_td + 2.0, ask.mu, ask.mu),))


def _refuse_without_controller(ask: _Ask, log: HybridLog | None, probe: HybridLog | None, tried: list) -> None:
    """Raise :class:`SimulationError` when no controller gives a slip trial (a walk is checked later)."""
    scenario, height_m, mass_kg, mu_slip, slip_step = ask.scenario, ask.height_m, ask.mass_kg, ask.mu, ask.slip_step
    if scenario == "slip-recovery" and log is not None:
        raise SimulationError(
            f"slip-recovery: not generated for {height_m} m, {mass_kg} kg, mu {mu_slip}: the recovery fails with "
            f"every controller that walks the dry floor ({'; '.join(t['result'] for t in tried)}); use the "
            "slip-fall scenario or a larger mu")
    if scenario != "walk":
        raise SimulationError(f"{scenario}: not generated for {height_m} m, {mass_kg} kg: no controller walks this "
                              f"subject on the dry floor through touchdown {slip_step} and the trial (tried the "
                              f"{scenario} and walk templates with the firm and the constant weight transfer; last: "
                              f"{probe.message})")


def _check_outcome(ask: _Ask, log: HybridLog, probe: HybridLog | None = None) -> None:
    """Raise :class:`SimulationError` when the closed loop does not give the scenario (a walk that does not complete,
    a slip-recovery without a clear slip, a slip-fall that recovers or whose collapse ends outside the harness)."""
    scenario, p, height_m, mass_kg, mu_slip = ask.scenario, ask.p, ask.height_m, ask.mass_kg, ask.mu
    if scenario == "walk" and log.outcome != "completed":
        raise SimulationError(f"walk: not generated for {height_m} m, {mass_kg} kg: the closed loop did not complete "
                              f"({log.message}); try a height nearer 1.75 m")
    if scenario == "slip-fall" and log.outcome != "fall":
        raise SimulationError(f"slip-fall: not generated for {height_m} m, {mass_kg} kg: the walker recovered from "
                              f"this slip (mu {mu_slip}); lower mu")
    if scenario == "slip-recovery":
        slid = _heel_slide_m(log, p, ask.slip_step)
        if slid < MIN_RECOVERY_SLIP_M:
            rcof = "" if probe is None else _rcof_clause(strike_rcof(probe, ask.slip_step, p), mu_slip)
            raise SimulationError(f"slip-recovery: not generated for {height_m} m, {mass_kg} kg, mu {mu_slip}: the heel "
                                  f"slides only {slid * 100:.2f} cm on the patch (no slip to recover from; at least "
                                  f"{MIN_RECOVERY_SLIP_M * 100:g} cm){rcof}; lower mu")
    if scenario == "slip-fall" and not any(e["kind"] == "harness_catch" for e in log.events):
        # the collapse ended before the rope was taut (the feet leave the floor: the model has no flight phase), so
        # the harness channel would not show the catch of this fall
        raise SimulationError(f"slip-fall: not generated for {height_m} m, {mass_kg} kg, mu {mu_slip}: the recovery "
                              f"fails but the collapse ends before the harness rope is taut ({log.message})")
    caught = ("harness holds the body", "hangs in the harness")
    if scenario == "slip-fall" and "the recording ends" in log.message and "harness catch" in log.message:
        # the catch ended by a jam of a sliding foot: kept when the rope has already carried a fall's catch
        peak_bw = float(np.max(log.harness)) / (p.total_mass * p.gravity)
        if _caught(log, p):
            return
        raise SimulationError(f"slip-fall: not generated for {height_m} m, {mass_kg} kg, mu {mu_slip}: the catch ends "
                              f"before the rope carries {CATCH_MIN_BW:g} body weights (peak {peak_bw:.2f}; "
                              f"{log.message})")
    if scenario == "slip-fall" and not any(k in log.message for k in caught):
        raise SimulationError(f"slip-fall: not generated for {height_m} m, {mass_kg} kg, mu {mu_slip}: the collapse "
                              f"into the harness leaves the model's valid range ({log.message})")


def _caught(log: HybridLog, p: BipedParams) -> bool:
    """The fall's collapse reached the harness catch and the recording shows it: the rope became taut and then held
    the body for HARNESS_HOLD_S, the body hung in it, or a jammed foot ended it after the rope had carried more than
    CATCH_MIN_BW."""
    if not any(e["kind"] == "harness_catch" for e in log.events):
        return False
    if any(k in log.message for k in ("harness holds the body", "hangs in the harness")):
        return True
    return ("the recording ends" in log.message
            and float(np.max(log.harness)) > CATCH_MIN_BW * p.total_mass * p.gravity)


_CACHE: dict = {}


def _simulate_cached(p, vc, tp, floor, duration, dt, design, sigma_end, gains=_GAINS_175) -> HybridLog:
    """simulate_hybrid, memoized in this process (the simulation is deterministic; noise comes later)."""
    key = (tuple(p.to_array()), design, floor, round(duration, 9), dt, sigma_end, gains)
    if key not in _CACHE:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = simulate_hybrid(p, vc, tp, floor=floor, duration_s=duration, dt_s=dt, load_sigma_end=sigma_end,
                                      kp=gains[0], kd=gains[1])
    return _CACHE[key]


def _heel_slide_m(log: HybridLog, p: BipedParams, slip_step: int) -> float:
    """Largest |x_s - x_s(touchdown)| of the foot that lands on the patch (touchdown ``slip_step``) while it is in
    contact, m."""
    strikes = [e for e in log.events if e["kind"] == "foot_strike"]
    if len(strikes) < slip_step:
        return 0.0
    td = strikes[slip_step - 1]
    off = [e["time"] for e in log.events if e["kind"] == "foot_off" and e["side"] == td["side"]
           and e["time"] > td["time"]]
    xs = _slip_coordinate(log, p)[td["side"]]
    sel = (log.time >= td["time"]) & (log.time <= (off[0] if off else log.time[-1]))
    seg = xs[sel]
    seg = seg[np.isfinite(seg)]
    return float(np.max(np.abs(seg - seg[0]))) if seg.size else 0.0


#: The weight-acceptance window of :func:`strike_rcof`: the first this fraction of the step time after the strike, and
#: the least normal force (fraction of body weight) at which the ratio counts.
RCOF_WINDOW_STEPS = 0.5
RCOF_MIN_LOAD_BW = 0.1


def strike_rcof(probe: HybridLog, slip_step: int, p: BipedParams) -> float:
    """Peak required coefficient of friction |F_x| / F_n of the foot of touchdown ``slip_step`` on the dry floor.

    The gait's friction demand at weight acceptance: the largest ratio over the first ``RCOF_WINDOW_STEPS`` step
    times after the strike while the foot carries at least ``RCOF_MIN_LOAD_BW`` body weights (below that the ratio
    of a landing heel is that of a few newtons). A patch whose mu is above it is not slippery for this gait. NaN when
    the probe does not reach the touchdown.
    """
    from .record import foot_forces

    strikes = [e for e in probe.events if e["kind"] == "foot_strike"]
    if len(strikes) < slip_step or len(strikes) < 2:
        return math.nan
    td = strikes[slip_step - 1]
    step = float(np.median(np.diff([e["time"] for e in strikes])))
    f = foot_forces(probe.forces, probe.stance_right, probe.mode)[td["side"]]
    sel = (probe.time >= td["time"]) & (probe.time <= td["time"] + RCOF_WINDOW_STEPS * step)
    sel &= f[:, 1] >= RCOF_MIN_LOAD_BW * p.total_mass * p.gravity
    return float(np.max(np.abs(f[sel, 0]) / f[sel, 1])) if np.any(sel) else math.nan


def _rcof_clause(rcof: float, mu: float) -> str:
    """The refusal's clause on the gait's friction demand at the slip step (empty when it is unknown)."""
    if not math.isfinite(rcof):
        return ""
    if rcof < mu:
        return (f"; this floor is not slippery for this gait: the required coefficient of friction at weight "
                f"acceptance peaks at {rcof:.3f} on the dry floor, below the patch's mu")
    return f"; the required coefficient of friction at weight acceptance peaks at {rcof:.3f} on the dry floor"
