"""Kinetics from force plates: the clean plate contacts of a trial through the per-stance and circle-fit steps."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from ...errors import ShapeError, SlippipeError, SlippipeWarning
from ...frames import Transform
from ...trial import SIDES, Group, Trial
from .assemble import KineticsOptions, SourceLabels, StanceSpan, stage_attrs, stances_to_items
from .forces import (GRAVITY_M_S2, _check_positive, _check_transform, _n_frames, estimate_body_weight_n,
                     resample_transform)

__all__ = ["compute_kinetics"]

PLATE_LABELS = SourceLabels(
    id_columns=("side", "plate", "t_strike", "t_off", "clean"),
    what="foot contact",
    no_data="no clean plate contact",
    grf_description="GRF on the {side} foot during its clean plate contacts",
    contact_description="row of /kinetics/steps; -1 none",
    count_keys=("n_contacts", "n_clean_contacts"),
)


def _plate_of(trial: Trial, contact):
    idx = getattr(contact, "plate_index", None)
    names = [p.name for p in trial.forceplates]
    if isinstance(idx, (int, np.integer)) and 0 <= idx < len(trial.forceplates) \
            and trial.forceplates[idx].name == contact.plate:
        return trial.forceplates[idx]
    if contact.plate in names:
        return trial.forceplates[names.index(contact.plate)]
    raise SlippipeError(f"{trial.trial_id}: contact on plate {contact.plate!r}, but the trial has plates {names}")


def _frames_on_analog(ankle_frames: Mapping[str, Transform], ftime: np.ndarray, atime: np.ndarray,
                      stances: Sequence[StanceSpan] | None = None) -> dict:
    """The ankle frames, checked against their clock and resampled onto the analog one.

    With `stances`, a side's frame is resampled only at the samples of its clean stances, the only ones
    :func:`stances_to_items` reads, and is NaN elsewhere (each sample is resampled on its own, so those
    samples get the numbers of the whole resampling).
    """
    frames = {}
    for side, tf in ankle_frames.items():
        m = _n_frames(tf)
        _check_transform(tf, m or 0, f"ankle_frames[{side!r}]")
        if m is not None and m != ftime.shape[0]:
            raise ShapeError(f"ankle_frames[{side!r}] has {m} samples but frames_time has {ftime.shape[0]}; "
                             "pass frames_time= with the frames' sample times")
        if not atime.shape[0]:
            frames[side] = None
        elif stances is None:
            frames[side] = resample_transform(tf, time_src=ftime, time_dst=atime)
        else:
            frames[side] = _resampled_at_stances(tf, ftime, atime, [st.sl for st in stances
                                                                    if st.clean and st.side == side])
    return frames


def _resampled_at_stances(tf: Transform, ftime: np.ndarray, atime: np.ndarray, slices: list[slice]) -> Transform:
    """`tf` resampled onto `atime` at the samples of `slices` only, NaN elsewhere."""
    need = np.zeros(atime.shape[0], dtype=bool)
    for sl in slices:
        need[sl] = True
    idx = np.flatnonzero(need)
    part = resample_transform(tf, time_src=ftime, time_dst=atime[idx])
    rot, tr = np.full((atime.shape[0], 3, 3), np.nan), np.full((atime.shape[0], 3), np.nan)
    rot[idx], tr[idx] = part.rotation, part.translation
    return Transform(part.src, part.dst, rot, tr)


def _plate_body_weight(trial: Trial, contacts: Sequence, body_mass_kg: float | None) -> tuple[float, str, int]:
    """(body weight in N, its source, number of clean contacts): the argument, the trial's subject, or an estimate."""
    clean = [c for c in contacts if c.clean and c.side in SIDES]
    mass_trial = float(getattr(trial.subject, "mass_kg", np.nan))
    if body_mass_kg is not None:
        return _check_positive("body_mass_kg", body_mass_kg) * GRAVITY_M_S2, "body_mass_kg argument", len(clean)
    if np.isfinite(mass_trial) and mass_trial > 0:
        return mass_trial * GRAVITY_M_S2, "trial subject mass", len(clean)
    fn_clean = [np.asarray(_plate_of(trial, c).force, dtype=float)[c.i_on:c.i_off, 1] for c in clean]
    return (estimate_body_weight_n(fn_clean),
            f"estimated: median peak vertical force of {len(fn_clean)} clean contacts "
            "(no body mass for this trial; give `slippipe ingest --mass KG` or a participants.tsv)", len(clean))


def _plate_stances(trial: Trial, contacts: Sequence, atime: np.ndarray) -> list[StanceSpan]:
    """Every contact as a stance, in time order; only clean single-foot contacts carry the plate's signals."""
    order = sorted(range(len(contacts)), key=lambda k: (contacts[k].t_on, str(contacts[k].plate)))
    stances = []
    for k in order:
        c = contacts[k]
        ok = bool(c.clean and c.side in SIDES)
        plate = _plate_of(trial, c) if ok else None
        stances.append(StanceSpan(
            side=c.side, clean=ok, sl=slice(int(c.i_on), int(c.i_off)), time=atime,
            force=np.asarray(plate.force, dtype=float) if ok else None,
            cop=np.asarray(plate.cop, dtype=float) if ok else None, t_strike=float(c.t_on), t_off=float(c.t_off),
            ids={"side": c.side, "plate": str(c.plate), "t_strike": float(c.t_on), "t_off": float(c.t_off),
                 "clean": ok}))
    return stances


def compute_kinetics(trial: Trial, *, contacts: Sequence, ankle_frames: Mapping[str, Transform],
                     body_mass_kg: float | None = None, frames_time: np.ndarray | None = None,
                     **options) -> Group:
    """Kinetics stage: per-foot GRF, ankle-frame COP, RCOF, circle fits, per-step RCOF.

    Parameters
    ----------
    trial : Trial
        With ``forceplates`` (GRF on the subject, lab frame) on
        ``trial.analog.time``.
    contacts : sequence of PlateContact
        Foot contacts on plates (:func:`slippipe.gait.contacts.assign_plate_contacts`):
        fields ``side``, ``plate``, ``i_on``, ``i_off`` (exclusive), ``t_on``,
        ``t_off``, ``clean``. Only clean contacts contribute samples.
    ankle_frames : mapping of str to Transform
        Per side (``"left"``, ``"right"``), the ankle frame -> ``"lab"``
        (:func:`slippipe.frames.foot_frames` with the ankle joint centre),
        sampled on `frames_time`. A side may be missing: its COP and signed
        RCOF are then NaN (the resultant RCOF is still computed).
    body_mass_kg : float, optional
        Body mass, kg. Default: ``trial.subject.mass_kg`` when known, else
        the body weight is estimated (:func:`estimate_body_weight_n`).
    frames_time : ndarray, shape (m,), optional
        Sample times of `ankle_frames`, s; default ``trial.points.time``.
    **options
        The options of :class:`KineticsOptions` (``threshold_bw``,
        ``wa_fraction``, ``available_cof``, ``fit_window``, the circle-fit and
        bootstrap options, ``warn_poorly_conditioned``, ``skip_transient``),
        shared with :func:`compute_shoe_kinetics`.

    Returns
    -------
    Group
        ``<side>/{time, grf, cop, cop_ankle, rcof, rcof_shear, contact}`` on
        the analog clock (NaN outside the side's clean contacts; ``contact``
        is the row in ``steps``, -1 elsewhere), ``<side>/circle`` (attrs
        ``radius_m``, ``center_m``, ``rms_m``, ``n_samples``, CI,
        ``stance_fraction_used``, ``success``, ``message``, and the
        conditioning: ``conditioning``, ``well_conditioned``, ``reason``,
        ``arc_span_rad``/``arc_span_deg``, ``radius_se_m``; a flat fit has NaN
        radius and centre, see :mod:`slippipe.methods.circlefit`), ``circle``
        (both feet pooled) and ``steps`` (a Table, one row per contact: side,
        plate, t_strike, t_off, clean, n_samples, peak_rcof, t_peak_rcof,
        peak_rcof_x, mean_rcof, mean_rcof_x, exceeds_available). Parameters
        and the body weight used are in the group attrs.

    Raises
    ------
    TypeError
        If an option is not one of :class:`KineticsOptions`.
    SlippipeError
        If an option is invalid, a contact names an unknown plate, or the
        trial has contacts but no analog stream.
    ShapeError
        If an ankle frame does not match `frames_time`.
    FrameError
        If an ankle frame is not a transform to ``"lab"``.

    Warns
    -----
    SlippipeWarning
        When a side's circle fit is flat or poorly conditioned (silence with
        ``warn_poorly_conditioned=False``); the text holds limits and counts,
        no fitted number.
    """
    repeat = "fit_window" in options   # the stage's rollover run repeats the same plates: one problem line is enough
    opts = KineticsOptions.from_options(options, ankle_frames, function="compute_kinetics")
    contacts = list(contacts)
    trial, belts = _corrected_belts(trial, warn=not repeat)
    if trial.analog is None:
        if contacts:
            raise SlippipeError(f"{trial.trial_id}: {len(contacts)} plate contacts but no analog stream")
        atime = np.empty(0)
    else:
        atime = np.asarray(trial.analog.time, dtype=float)
    ftime = np.asarray(trial.points.time if frames_time is None else frames_time, dtype=float)
    stances = _plate_stances(trial, contacts, atime)
    frames = _frames_on_analog(ankle_frames, ftime, atime, stances)
    bw, bw_source, n_clean = _plate_body_weight(trial, contacts, body_mass_kg)
    fn_min = opts.threshold_bw * bw
    items = stances_to_items(stances, sides=SIDES, clocks={s: atime for s in SIDES},
                             frames=frames, fn_min=fn_min, opts=opts, labels=PLATE_LABELS)
    attrs = stage_attrs(opts, items, params=opts.params(body_mass_kg=body_mass_kg), bw=bw, bw_source=bw_source,
                        fn_min=fn_min, n_contacts=len(contacts), n_clean_contacts=n_clean)
    for corr in belts.values():
        attrs.update(corr.attrs())
    return Group(items=items, attrs=attrs)


def _corrected_belts(trial: Trial, *, warn: bool) -> tuple[Trial, dict]:
    """The trial with its treadmill belts corrected as the contacts saw them, and one warning per belt saying how."""
    from ..contacts import belt_corrected_trial

    if not trial.forceplates or trial.analog is None:
        return trial, {}
    trial, belts = belt_corrected_trial(trial)
    if warn:
        for name, c in belts.items():
            warnings.warn(f"treadmill belt {name}: low-passed at {c.cutoff_hz:g} Hz, unloaded level "
                          f"{np.linalg.norm(c.level_n):.1f} N / {np.linalg.norm(c.level_n_m):.2f} N*m removed "
                          f"({c.n_unloaded} samples); {c.reason}", SlippipeWarning, stacklevel=3)
    return trial, belts
