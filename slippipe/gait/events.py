"""Gait events, force-plate contacts, slips, phases and the per-step table.

Events
------
Foot strike and foot off come, per foot, from the best source available:

1. an in-shoe normal-force signal, if given (:func:`detect_force_events`,
   threshold 20 N by default);
2. accepted force-plate contacts (:func:`assign_plate_contacts`: one foot on
   one plate; each rejected contact says why): a plate contact gives the
   strike and the off of the foot that stood on it;
3. otherwise marker kinematics after Zeni, Richards & Higginson (2008,
   *Gait Posture* 27:710-714): foot strike at the maxima of
   ``heel_x - pelvis_x``, foot off at the minima of ``toe_x - pelvis_x``
   (:func:`detect_kinematic_events`), x along the walker's facing direction
   (the body heading, so a treadmill works); by default the strikes are then
   moved to the heel's landing from its velocity, relative to the belt on a
   treadmill (:func:`refine_foot_strikes`, ``kinematic_method``).

Kinematic events are computed for every foot; a force event of the same
foot and kind within ``match_window_s`` (0.1 s) replaces the kinematic one
(source ``"force"``), otherwise it is added. The events stored in the C3D
file are kept unchanged for comparison, as rows of the one ``/events`` table
with ``source = "c3d"``.

Where both kinematic and accepted plate events exist, the kinematic ones are
scored against the plate's (:func:`slippipe.gait.eventscore.match_events`) and
the bias is stored (``EventsResult.kinematic_check``, ``/events`` attribute
``kinematic_vs_plate``).

Slips
-----
See :func:`detect_slips`. On a treadmill every position is taken relative to
the foot's belt (:mod:`slippipe.gait.treadmill`). The slip distance is reported both as heel-marker
displacement and as the model-consistent slip coordinate of
``docs/model.md`` §5: ``x_s = x_o + R (phi - phi0)``, ``x_o = ankle +
Rot(phi) c``, ``phi`` the foot angle, ``phi0`` its value at that foot's
strike (defaults ``R = 0.22 m``, ``c = (0.015, 0.096) m``, the paper's).

Phases
------
Per motion frame (paper Fig. 2): ``S1`` single stance without slip, ``S2``
double stance without slip, ``S3`` single stance while the stance foot
slips, ``S4`` double stance while either foot slips; ``""`` where no foot
is on the ground or the events do not cover the frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import SlippipeError
from .contacts import PlateContact, assign_plate_contacts, detect_force_events
from .eventscore import EventScore, match_events
from .kinematic_events import detect_kinematic_events, refine_foot_strikes
from .phases import PHASES, compute_phases, events_by_kind, other_side, stance_side
from .sagittal import Q_NAMES, compute_sagittal, q_from_segment_angles
from .slide_markers import onset_markers
from .slides_two_way import two_way_slides
from .slips import (DEFAULT_CLASS_THRESHOLDS_M, Slide, SlipResult, check_class_thresholds,
                    detect_slips, slip_class, slip_coordinate)
from ..trial import EVENT_KINDS, SIDES, Channel, Event, Group, Table, Trial

__all__ = [
    "PlateContact",
    "SlipResult",
    "Slide",
    "EventParams",
    "EventsResult",
    "assign_plate_contacts",
    "detect_force_events",
    "detect_kinematic_events",
    "refine_foot_strikes",
    "detect_slips",
    "slip_coordinate",
    "compute_events",
    "compute_phases",
    "stance_side",
    "PHASES",
    "EventParameterError",
]

STAGE_VERSION = 2
#: Phase labels of paper Fig. 2, in code order 1..4 (0 = none).



# ----------------------------------------------------------------------------------------------
# The events stage
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EventParams:
    """Parameters of :func:`compute_events`.

    Parameters
    ----------
    source : {"auto", "force", "kinematic", "c3d"}, default "auto"
        ``"auto"``: kinematic events, replaced or completed by force events
        (shoe sensors, clean plate contacts) where available; ``"force"``:
        force events only; ``"kinematic"``: Zeni only; ``"c3d"``: the
        file's own foot strike / foot off events.
    threshold_n : float, default 20.0
        Vertical force threshold for contacts, N.
    match_window_s : float, default 0.1
        A force event replaces a kinematic one of the same foot and kind
        within this time, s.
    zeni_min_separation_s : float, default 0.5
        See :func:`detect_kinematic_events`.
    zeni_min_prominence_m : float, default 0.05
        See :func:`detect_kinematic_events`.
    kinematic_method : {"zeni-velocity", "zeni"}, default "zeni-velocity"
        ``"zeni"``: Zeni et al. (2008) as published; ``"zeni-velocity"``:
        its strikes moved to the heel's landing
        (:func:`refine_foot_strikes`, relative to the belt on a treadmill).
    heel_lift_m, stop_velocity_m_s, slip_velocity_m_s, min_distance_m : float
        Slip detection, see :func:`detect_slips` (0.02, 0.05, 0.2, 0.03).
    foot_radius_m : float, default 0.22
        Foot circle radius R for ``x_s``, m.
    foot_centre_m : tuple of float, default (0.015, 0.096)
        Foot circle centre c in the foot frame for ``x_s``, m.
    slide_velocity_m_s, join_gap_s, slide_report_min_m : float
        Two-way slide detection, see :func:`slippipe.gait.slips.detect_slides` (0.1 m/s, 0.1 s,
        0.005 m; its rest speed is ``stop_velocity_m_s``).
    slip_classes_m : tuple of 3 float, default (0.01, 0.03, 0.10)
        Class boundaries no slip / microslip / slide / slip, m (docs/slips.md).
    toe_check : bool, default True
        A slide starting with the heel lifted must move the toe marker the same way.
    two_way_slides : bool, default True
        Run the two-way slide detector (off for calibration trials, whose
        "stances" are not contacts).
    """

    source: str = "auto"
    threshold_n: float = 20.0
    match_window_s: float = 0.1
    zeni_min_separation_s: float = 0.5
    zeni_min_prominence_m: float = 0.05
    kinematic_method: str = "zeni-velocity"
    heel_lift_m: float = 0.02
    stop_velocity_m_s: float = 0.05
    slip_velocity_m_s: float = 0.2
    min_distance_m: float = 0.03
    foot_radius_m: float = 0.22
    foot_centre_m: tuple[float, float] = (0.015, 0.096)
    slide_velocity_m_s: float = 0.1
    join_gap_s: float = 0.1
    slide_report_min_m: float = 0.005
    slip_classes_m: tuple[float, float, float] = DEFAULT_CLASS_THRESHOLDS_M
    toe_check: bool = True
    two_way_slides: bool = True

    def __post_init__(self):
        allowed = ("auto", "force", "kinematic", "c3d")
        if self.source not in allowed:
            close = [a for a in allowed if a[0] == str(self.source)[:1]]
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise EventParameterError(f"source must be one of {allowed}, got {self.source!r}.{hint}")
        if not self.threshold_n > 0:
            raise EventParameterError(f"threshold_n must be > 0 N, got {self.threshold_n!r}")
        try:
            check_class_thresholds(self.slip_classes_m)
        except SlippipeError as e:
            raise EventParameterError(str(e)) from None
        if self.kinematic_method not in ("zeni-velocity", "zeni"):
            raise EventParameterError(f"kinematic_method must be 'zeni-velocity' or 'zeni', got "
                                      f"{self.kinematic_method!r}.")


class EventParameterError(SlippipeError, ValueError):
    """An event-detection parameter is out of range."""


_C3D_KIND = {
    "foot strike": "foot_strike", "foot_strike": "foot_strike", "heel strike": "foot_strike", "hs": "foot_strike",
    "foot off": "foot_off", "foot_off": "foot_off", "toe off": "foot_off", "to": "foot_off",
}
_C3D_SIDE = {"left": "left", "right": "right", "l": "left", "r": "right"}


def _normalise_c3d_event(e: Event) -> Event | None:
    kind = _C3D_KIND.get(e.kind.strip().lower())
    side = _C3D_SIDE.get(e.side.strip().lower(), e.side)
    if kind is None:
        lab = e.kind.strip().upper()
        if lab in ("LHS", "RHS", "LFS", "RFS"):
            kind, side = "foot_strike", "left" if lab[0] == "L" else "right"
        elif lab in ("LTO", "RTO", "LFO", "RFO"):
            kind, side = "foot_off", "left" if lab[0] == "L" else "right"
    if kind is None or side not in SIDES:
        return None
    return Event(float(e.time), kind, side, "c3d")


@dataclass(frozen=True)
class EventsResult:
    """Output of :func:`compute_events`.

    Parameters
    ----------
    events : tuple of Event
        Foot strikes/offs and slip starts/ends, time-sorted; ``source`` is
        ``"force"``, ``"shoe"``, ``"kinematic"`` or ``"c3d"``.
    c3d_events : tuple of Event
        The file's own events, unchanged.
    plate_contacts : tuple of PlateContact
        All plate contacts found.
    slips : tuple of SlipResult
        Detected slips.
    time : ndarray, shape (n,)
        Motion frame times, s.
    phase : ndarray of str, shape (n,)
        Phase per frame (``S1``..``S4`` or ``""``).
    phase_code : ndarray of int8, shape (n,)
        1..4, 0 for none.
    stance : ndarray of str, shape (n,)
        Stance side per frame.
    x_s : dict of str to ndarray, shape (n,)
        Slip coordinate of each foot during its stances, m.
    steps : Table
        One row per foot strike.
    params : EventParams
        Parameters used.
    q : ndarray, shape (n, 7)
        Generalized coordinates q1..q7 in rad (model.md §1.2), stance and
        swing relabelled at each step (:func:`stance_side`).
    kinematic_check : EventScore or None
        The kinematic events scored against the accepted plate contacts of
        the same trial (signed errors kinematic - plate, within
        ``match_window_s``): the kinematic detector's bias in this trial.
        None without both.
    shoe_event_rate : mapping of side to str or None, default None
        Per foot with a shoe, where its shoe events were detected: ``"log"``
        (the log's own rate, ``shoe_events``) or ``"frames"`` (the
        frame-rate shoe force).
    slides : tuple of (Slide, bool, SlipResult or None), default ()
        Every slide found in both directions and every phase
        (:func:`slippipe.gait.slips.detect_slides`), each with whether it is
        one of the model's slips (``slips``, which make the S3/S4 phases) and
        that slip: the rows of ``/slips``.
    """

    events: tuple[Event, ...]
    c3d_events: tuple[Event, ...]
    plate_contacts: tuple[PlateContact, ...]
    slips: tuple[SlipResult, ...]
    time: np.ndarray
    phase: np.ndarray
    phase_code: np.ndarray
    stance: np.ndarray
    x_s: dict[str, np.ndarray]
    steps: Table
    params: EventParams
    q: np.ndarray | None = None
    kinematic_check: EventScore | None = None
    shoe_event_rate: Mapping[str, str] | None = None
    slides: tuple = ()

    def params_attrs(self) -> dict[str, object]:
        """Parameters as a JSON-able dict."""
        d = asdict(self.params)
        d["foot_centre_m"] = list(self.params.foot_centre_m)
        d["slip_classes_m"] = list(self.params.slip_classes_m)
        d["zeni"] = "Zeni et al. 2008: strike at max(heel_x - pelvis_x), off at min(toe_x - pelvis_x)"
        return d

    def events_table(self) -> Table:
        """The ``/events`` table: the events used and the C3D file's own events.

        Returns
        -------
        Table
            Columns ``time`` (s), ``kind``, ``side``, ``source``; one row per
            event, time-sorted. The events used (sources ``force``, ``shoe``,
            ``kinematic``) come with the C3D's events (``source="c3d"``,
            labels as read). With ``EventParams(source="c3d")`` the events used
            are the C3D's, and each appears once.
        """
        rows = [(float(e.time), e.kind, e.side, e.source) for e in self.events]
        seen = {r for r in rows if r[3] == "c3d"}
        rows += [r for e in self.c3d_events
                 if (r := (float(e.time), e.kind, e.side, "c3d")) not in seen]
        rows.sort(key=lambda r: (r[0], r[3] != "c3d", r[1], r[2]))
        return Table(
            columns={"time": np.array([r[0] for r in rows], dtype=float),
                     "kind": np.array([r[1] for r in rows], dtype=str),
                     "side": np.array([r[2] for r in rows], dtype=str),
                     "source": np.array([r[3] for r in rows], dtype=str)},
            units={"time": "s", "kind": "1", "side": "1", "source": "1"},
            attrs={"stage_version": STAGE_VERSION, "params": self.params_attrs(), "inputs": ["raw", "kinematics"],
                   "kinds": list(EVENT_KINDS),
                   "kinematic_vs_plate": (self.kinematic_check.to_attrs() if self.kinematic_check is not None
                                          else "not checked: no accepted plate contact or no kinematic events"),
                   "sources": "force (plate), shoe (in-shoe sensor), kinematic (markers), c3d (the file's own "
                              "events, labels as read)",
                   "shoe_events_detected_at": dict(self.shoe_event_rate or {})},
        )

    def slips_table(self) -> Table:
        """The ``/slips`` table: one row per slide of any class, direction and phase (docs/slips.md).

        Returns
        -------
        Table
            The model's columns (``side``, ``strike_time``, ``t_start``, ``t_end``,
            ``distance_heel``, ``distance_xs``, ``peak_velocity``: for a model slip the values of
            :func:`detect_slips`, else those of the slide) and the two-way detector's (``onset_s``,
            ``end_s``, ``direction``, ``phase``, ``contact``, ``distance_m``, ``distance_toe_m``,
            ``duration_s``, ``peak_velocity_m_s``, ``peak_velocity_s``, ``heel_speed_at_onset_m_s``,
            ``heel_speed_at_peak_m_s``, ``foot_angle_deg_at_onset``, ``foot_angle_deg_at_peak``,
            ``class``, ``model_phase``, ``n_fragments``, ``fragments``).
        """
        rows = list(self.slides)
        if not rows and self.slips:  # an EventsResult made without the two-way detector
            rows = [(None, True, m) for m in self.slips]

        def col(get, dtype=float):
            return np.array([get(sd, mp, m) for sd, mp, m in rows], dtype=dtype)

        def legacy(name_m, name_s):
            return col(lambda sd, mp, m: getattr(m, name_m) if m is not None else getattr(sd, name_s))

        def slide(name, dtype=float, default=np.nan):
            return col(lambda sd, mp, m: getattr(sd, name) if sd is not None else default, dtype)

        import json as _json

        p = self.params
        columns = {
            "side": col(lambda sd, mp, m: (m or sd).side, str),
            "strike_time": col(lambda sd, mp, m: (m or sd).strike_time),
            "t_start": legacy("t_start", "onset_s"),
            "t_end": legacy("t_end", "end_s"),
            "distance_heel": legacy("distance_heel_m", "distance_heel_m"),
            "distance_xs": legacy("distance_xs_m", "distance_xs_m"),
            "peak_velocity": col(lambda sd, mp, m: m.peak_velocity_m_s if m is not None else abs(sd.peak_velocity_m_s)),
            "onset_s": col(lambda sd, mp, m: sd.onset_s if sd is not None else m.t_start),
            "end_s": col(lambda sd, mp, m: sd.end_s if sd is not None else m.t_end),
            "direction": col(lambda sd, mp, m: sd.direction if sd is not None else "forward", str),
            "phase": col(lambda sd, mp, m: sd.phase if sd is not None else "strike", str),
            "contact": slide("contact", str, "heel"),
            "distance_m": col(lambda sd, mp, m: sd.distance_m if sd is not None else m.distance_xs_m),
            "distance_toe_m": slide("distance_toe_m"),
            "duration_s": col(lambda sd, mp, m: sd.duration_s if sd is not None else m.t_end - m.t_start),
            "peak_velocity_m_s": col(lambda sd, mp, m: sd.peak_velocity_m_s if sd is not None else m.peak_velocity_m_s),
            "peak_velocity_s": slide("peak_velocity_s"),
            "heel_speed_at_onset_m_s": slide("heel_speed_at_onset_m_s"),
            "heel_speed_at_peak_m_s": slide("heel_speed_at_peak_m_s"),
            "foot_angle_deg_at_onset": slide("foot_angle_deg_at_onset"),
            "foot_angle_deg_at_peak": slide("foot_angle_deg_at_peak"),
            "class": col(lambda sd, mp, m: sd.slip_class if sd is not None
                         else slip_class(m.distance_xs_m if np.isfinite(m.distance_xs_m) else m.distance_heel_m,
                                         p.slip_classes_m), str),
            "model_phase": col(lambda sd, mp, m: bool(mp), bool),
            "n_fragments": col(lambda sd, mp, m: len(sd.fragments) if sd is not None else 1, np.int64),
            "fragments": col(lambda sd, mp, m: _json.dumps([[round(f.onset_s, 6), round(f.end_s, 6),
                                                               round(f.distance_m, 6)] for f in sd.fragments])
                             if sd is not None else "[]", str),
        }
        units = {"strike_time": "s", "t_start": "s", "t_end": "s", "distance_heel": "m", "distance_xs": "m",
                 "peak_velocity": "m/s", "onset_s": "s", "end_s": "s", "distance_m": "m", "distance_toe_m": "m",
                 "duration_s": "s", "peak_velocity_m_s": "m/s", "peak_velocity_s": "s",
                 "heel_speed_at_onset_m_s": "m/s", "heel_speed_at_peak_m_s": "m/s", "foot_angle_deg_at_onset": "deg",
                 "foot_angle_deg_at_peak": "deg"}
        return Table(columns, units, attrs={
            "stage_version": STAGE_VERSION, "inputs": ["raw", "kinematics"],
            "params": {k: v for k, v in self.params_attrs().items()
                       if k in ("heel_lift_m", "stop_velocity_m_s", "slip_velocity_m_s", "min_distance_m",
                                "slide_velocity_m_s", "join_gap_s", "slide_report_min_m", "toe_check",
                                "foot_radius_m", "foot_centre_m")},
            "class_thresholds_m": list(p.slip_classes_m),
            "classes": "no slip < t0 <= microslip < t1 <= slide < t2 <= slip (|distance_m|); defaults 1, 3, 10 cm "
                       "(Liu et al. 2013 PLOS ONE 8:e68989, after Leamon & Li 1990 and Lockhart et al. 2003)",
            "definition": "one row per slide of a foot in contact, either direction, any phase (docs/slips.md): the "
                          "contact coordinate x_s moving faster than stop_velocity_m_s and reaching slide_velocity_m_s; "
                          "stick-slip fragments (stops <= join_gap_s) joined, kept in 'fragments' as JSON "
                          "[[onset_s, end_s, distance_m], ...]; distance_m signed along the walking direction (relative "
                          "to the belt on a treadmill); onset_s is slip start (SS), peak_velocity_s peak sliding speed "
                          "(PSS, Iraqi et al. 2018)",
            "model_phase": "True for the model's slips (forward heel slides >= min_distance_m from the strike, "
                           "slippipe.gait.slips.detect_slips): only these make S3/S4 phases and slip events; their "
                           "t_start, t_end, distance_heel, distance_xs, peak_velocity are that detector's "
                           "(distance_xs from the strike); for the other rows these columns repeat the slide's",
            "force_columns": "fn_bw, cop and rcof at SS and PSS, and friction utilisation: /kinetics/slips "
                             "(one row per /slips row; the reader's TrialFile.slips joins them)",
        })

    def to_groups(self) -> dict[str, object]:
        """The trees of the events stage.

        Returns
        -------
        dict
            ``"events"`` (Table, :meth:`events_table`); ``"plate_contacts"``
            (Table, one row per plate contact, with the reason it was
            rejected); ``"slips"`` (Table); ``"phases"`` (Group); ``"steps"``
            (Table, one row per foot strike); ``"coordinates"`` (Group:
            ``time`` s, ``q`` (n, 7) rad, ``stance`` side per frame,
            ``x_s/<side>`` m).
        """
        pc = self.plate_contacts
        contacts = Table(
            columns={
                "side": np.array([c.side for c in pc], dtype=str),
                "plate": np.array([c.plate for c in pc], dtype=str),
                "i_on": np.array([c.i_on for c in pc], dtype=np.int64),
                "i_off": np.array([c.i_off for c in pc], dtype=np.int64),
                "t_on": np.array([c.t_on for c in pc], dtype=float),
                "t_off": np.array([c.t_off for c in pc], dtype=float),
                "clean": np.array([c.clean for c in pc], dtype=bool),
                "note": np.array([c.note for c in pc], dtype=str),
            },
            units={"t_on": "s", "t_off": "s"},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["raw", "kinematics"],
                   "i_on": "first analog sample at or above threshold (inclusive)",
                   "i_off": "first analog sample below threshold after the contact (exclusive)",
                   "note": "why the contact was not accepted as one foot on one plate (empty when accepted)",
                   "threshold_n": float(self.params.threshold_n)},
        )
        slips = self.slips_table()
        n = self.time.size
        q = self.q if self.q is not None else np.full((n, 7), np.nan)
        coordinates = Group(
            {"time": Channel(self.time, "s"),
             "q": Channel(q, "rad", "sagittal", Q_NAMES,
                          attrs={"convention": "docs/model.md §1.2; angles counter-clockwise positive about +z "
                                               "(seen from the walker's right); stance/swing relabelled at each "
                                               "step"}),
             "stance": Channel(np.asarray(self.stance, dtype=str), "1",
                               attrs={"definition": "stance leg per frame ('' unknown), docs/model.md §1.2, §8.2"}),
             "x_s": Group({k: Channel(v, "m", "sagittal") for k, v in self.x_s.items()},
                          attrs={"definition": "x_s = ankle_x + (Rot(phi) c)_x + R (phi - phi0), phi0 at strike "
                                               "(docs/model.md §5)",
                                 "foot_radius_m": float(self.params.foot_radius_m),
                                 "foot_centre_m": list(self.params.foot_centre_m)})},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["kinematics", "events"],
                   "params": self.params_attrs()},
        )
        # phase intervals
        rows = []
        code = self.phase_code
        if code.size:
            change = np.flatnonzero(np.diff(code) != 0) + 1
            starts = np.concatenate(([0], change))
            stops = np.concatenate((change, [code.size]))
            for a, b in zip(starts, stops):
                if code[a]:
                    t1 = self.time[b] if b < code.size else self.time[-1]
                    rows.append((PHASES[code[a] - 1], float(self.time[a]), float(t1)))
        intervals = Table(
            columns={"phase": np.array([r[0] for r in rows], dtype=str),
                     "t_start": np.array([r[1] for r in rows], dtype=float),
                     "t_end": np.array([r[2] for r in rows], dtype=float)},
            units={"t_start": "s", "t_end": "s"},
        )
        phases_group = Group(
            {"time": Channel(self.time, "s"), "phase": Channel(self.phase.astype(str), "1"),
             "code": Channel(self.phase_code, "1"), "stance_side": Channel(self.stance.astype(str), "1"),
             "intervals": intervals},
            attrs={"stage_version": STAGE_VERSION, "inputs": ["events"], "params": self.params_attrs(),
                   "definition": "S1 single stance, S2 double stance, S3 single-stance slip, S4 double-stance slip "
                                 "(paper Fig. 2); '' no foot down or no events"},
        )
        return {"events": self.events_table(), "plate_contacts": contacts, "slips": slips, "phases": phases_group,
                "steps": Table(self.steps.columns, self.steps.units,
                               {**self.steps.attrs, "stage_version": STAGE_VERSION, "inputs": ["kinematics", "events"],
                                "params": self.params_attrs()}),
                "coordinates": coordinates}


def _merge(kin: np.ndarray, force: np.ndarray, window: float) -> list[tuple[float, str]]:
    """Kinematic times with force times substituted (or added) within ``window``."""
    out = [(float(t), "kinematic") for t in kin]
    for tf, src in force:
        if out:
            d = np.abs(np.array([t for t, _ in out]) - tf)
            j = int(np.argmin(d))
            if d[j] <= window and out[j][1] == "kinematic":
                out[j] = (float(tf), src)
                continue
        out.append((float(tf), src))
    return sorted(out)


_SOURCE_RANK = {"force": 0, "shoe": 1, "kinematic": 2, "c3d": 3}


def _alternate(strikes: list[tuple[float, str]], offs: list[tuple[float, str]]
               ) -> tuple[list[tuple[float, str]], list[tuple[float, str]]]:
    """Make one foot's strikes and offs alternate: of two strikes with no off between them (or two
    offs with no strike between), keep the better-sourced one (force plate, shoe, kinematic).

    A foot cannot strike twice without lifting off; such pairs come from two sources seeing the same
    contact at times further apart than ``match_window_s`` (e.g. a Zeni strike 0.14 s from the shoe's).
    """
    seq = sorted([(t, "s", src) for t, src in strikes] + [(t, "o", src) for t, src in offs])
    out: list[tuple[float, str, str]] = []
    for ev in seq:
        if out and out[-1][1] == ev[1]:
            if _SOURCE_RANK.get(ev[2], 9) < _SOURCE_RANK.get(out[-1][2], 9):
                out[-1] = ev
            continue
        out.append(ev)
    return [(t, src) for t, k, src in out if k == "s"], [(t, src) for t, k, src in out if k == "o"]


def _steps_table(time: np.ndarray, events: Sequence[Event], heel: Mapping[str, np.ndarray],
                 pelvis_x: np.ndarray, direction: float, slips: Sequence[SlipResult]) -> Table:
    kinds = events_by_kind(events)
    src = {(e.kind, e.side, float(e.time)): e.source for e in events}
    strikes = sorted((float(t), s) for s in SIDES for t in kinds.get(("foot_strike", s), []))
    cols: dict[str, list] = {k: [] for k in (
        "side", "strike_time", "off_time", "step_length", "step_time", "speed", "double_stance_fraction",
        "slip", "slip_distance_heel", "slip_distance_xs", "slip_peak_velocity", "slip_start_time", "slip_end_time",
        "strike_source", "off_source")}

    def at(arr, t):
        k = int(np.clip(np.searchsorted(time, t), 0, time.size - 1))
        return arr[k]

    for t, s in strikes:
        o = other_side(s)
        offs = kinds.get(("foot_off", s), np.array([]))
        nxt = offs[offs > t]
        t_off = float(nxt[0]) if nxt.size else np.nan
        ostr = kinds.get(("foot_strike", o), np.array([]))
        prev = ostr[ostr < t]
        t_c = float(prev[-1]) if prev.size else np.nan
        step_time = t - t_c
        length = float(direction * (at(heel[s][:, 0], t) - at(heel[o][:, 0], t)))
        if np.isfinite(t_c):
            speed = float(direction * (at(pelvis_x, t) - at(pelvis_x, t_c)) / step_time)
            own_off = offs[(offs > t_c) & (offs < t)]
            dsf = float((own_off[0] - t_c) / step_time) if own_off.size else np.nan
        else:
            speed, dsf = np.nan, np.nan
        mine = [sl for sl in slips if sl.side == s and sl.strike_time == t]
        cols["side"].append(s)
        cols["strike_time"].append(t)
        cols["off_time"].append(t_off)
        cols["step_length"].append(length)
        cols["step_time"].append(step_time)
        cols["speed"].append(speed)
        cols["double_stance_fraction"].append(dsf)
        cols["slip"].append(bool(mine))
        cols["slip_distance_heel"].append(mine[0].distance_heel_m if mine else 0.0)
        cols["slip_distance_xs"].append(mine[0].distance_xs_m if mine else np.nan)
        cols["slip_peak_velocity"].append(mine[0].peak_velocity_m_s if mine else np.nan)
        cols["slip_start_time"].append(mine[0].t_start if mine else np.nan)
        cols["slip_end_time"].append(mine[0].t_end if mine else np.nan)
        cols["strike_source"].append(src.get(("foot_strike", s, t), ""))
        cols["off_source"].append(src.get(("foot_off", s, t_off), "") if np.isfinite(t_off) else "")
    arrays = {}
    for k, v in cols.items():
        if k in ("side", "strike_source", "off_source"):
            arrays[k] = np.array(v, dtype=str)
        elif k == "slip":
            arrays[k] = np.array(v, dtype=bool)
        else:
            arrays[k] = np.array(v, dtype=float)
    units = {"strike_time": "s", "off_time": "s", "step_length": "m", "step_time": "s", "speed": "m/s",
             "double_stance_fraction": "1", "slip_distance_heel": "m", "slip_distance_xs": "m",
             "slip_peak_velocity": "m/s", "slip_start_time": "s", "slip_end_time": "s"}
    return Table(arrays, units=units, attrs={
        "definition": "one row per foot strike; step = previous contralateral strike to this strike; "
                      "step_length = forward heel-to-heel distance at this strike; speed = pelvis-centre forward "
                      "displacement / step_time; double_stance_fraction = (this foot's off after the contralateral "
                      "strike - contralateral strike) / step_time; slip columns refer to the stance starting at "
                      "this strike (slip_distance_heel 0 when no slip)",
    })


def _minus_belt(p: np.ndarray, time: np.ndarray, v: float, t_ref: float) -> np.ndarray:
    """Positions (n, 3) in the frame of a belt moving at ``v`` m/s along x: ``x - v (t - t_ref)``."""
    if v == 0.0:
        return p
    out = np.array(p, dtype=float, copy=True)
    out[:, 0] -= v * (np.asarray(time, dtype=float) - t_ref)
    return out


@dataclass(frozen=True)
class _Feet:
    """The sagittal markers the events stage reads (m), lab and belt-relative, and the belt speeds (m/s)."""

    time: np.ndarray
    direction: float
    heel: dict
    toe: dict
    ankle: dict
    pelvis: np.ndarray
    belt: dict
    t_ref: float
    treadmill: bool
    heel_belt: dict
    toe_belt: dict
    ankle_belt: dict


def _feet(sag) -> _Feet:
    """The markers of :func:`compute_events`; on a treadmill, slips, slip coordinates and speeds are measured
    relative to each foot's belt."""
    time = sag.time
    heel = {s: sag.in_plane(f"{s}_heel") for s in SIDES}
    toe = {s: sag.in_plane(f"{s}_toe") for s in SIDES}
    ankle = {s: sag.in_plane(f"{s}_ankle") for s in SIDES}
    tm = getattr(sag, "treadmill", None)
    belt = {s: (float(tm.belt_velocity_m_s[s]) if tm is not None and tm.treadmill else 0.0) for s in SIDES}
    t_ref = float(time[0]) if time.size else 0.0
    return _Feet(time=time, direction=sag.direction, heel=heel, toe=toe, ankle=ankle,
                 pelvis=sag.in_plane("pelvis_centre"), belt=belt, t_ref=t_ref,
                 treadmill=bool(tm is not None and tm.treadmill),
                 heel_belt={s: _minus_belt(heel[s], time, belt[s], t_ref) for s in SIDES},
                 toe_belt={s: _minus_belt(toe[s], time, belt[s], t_ref) for s in SIDES},
                 ankle_belt={s: _minus_belt(ankle[s], time, belt[s], t_ref) for s in SIDES})


def _side_events(s: str, feet: _Feet, params: EventParams, contacts, shoe_forces, shoe_events,
                 kin_events: list[Event], shoe_rate: dict[str, str]) -> list[Event]:
    """One foot's strikes and offs from its clean plate contacts, its shoe and (unless ``source`` is "force")
    Zeni's kinematics; its kinematic events are appended to ``kin_events``, its shoe's rate to ``shoe_rate``."""
    fs: list[tuple[float, str]] = []
    fo: list[tuple[float, str]] = []
    for c in contacts:
        if c.side == s and c.clean:
            fs.append((c.t_on, "force"))
            fo.append((c.t_off, "force"))
    on = off = None
    if shoe_events and s in shoe_events:
        on, off = (np.asarray(v, dtype=float) for v in shoe_events[s])
        shoe_rate[s] = "log"
    elif shoe_forces and s in shoe_forces:
        t_sh, f_sh = shoe_forces[s]
        on, off = detect_force_events(t_sh, f_sh, threshold_n=params.threshold_n)
        shoe_rate[s] = "frames"
    if on is not None:
        # a contact seen by a clean plate and by the shoe is one event: the plate's, which is on
        # the motion-capture clock already (the shoe's carries the sync uncertainty)
        fs += [(t, "shoe") for t in on if not any(abs(t - tp) <= params.match_window_s for tp, _ in fs)]
        fo += [(t, "shoe") for t in off if not any(abs(t - tp) <= params.match_window_s for tp, _ in fo)]
    if params.source == "force":
        strikes, offs = sorted(fs), sorted(fo)
    else:
        ks, ko = detect_kinematic_events(feet.time, feet.heel[s], feet.toe[s], feet.pelvis,
                                         min_separation_s=params.zeni_min_separation_s,
                                         min_prominence_m=params.zeni_min_prominence_m, direction=feet.direction)
        if params.kinematic_method == "zeni-velocity":
            ks = refine_foot_strikes(feet.time, feet.heel_belt[s], ks)
        kin_events += [Event(t, "foot_strike", s, "kinematic") for t in ks]
        kin_events += [Event(t, "foot_off", s, "kinematic") for t in ko]
        if params.source == "kinematic":
            fs, fo = [], []
        strikes = _merge(ks, sorted(fs), params.match_window_s)
        offs = _merge(ko, sorted(fo), params.match_window_s)
    strikes, offs = _alternate(strikes, offs)
    return [Event(t, "foot_strike", s, src) for t, src in strikes] + [Event(t, "foot_off", s, src) for t, src in offs]


def _foot_events(feet: _Feet, params: EventParams, events, c3d_events, contacts, shoe_forces, shoe_events):
    """Foot strikes and offs (given, from the C3D, or detected per foot), the kinematic ones, the shoe rates."""
    kin_events: list[Event] = []
    shoe_rate: dict[str, str] = {}
    time = feet.time
    if events is not None:
        return [e for e in events if e.kind in ("foot_strike", "foot_off")], kin_events, shoe_rate
    if params.source == "c3d":
        # C3D files keep unset events at t = 0 (before the first frame): only events inside the recording
        t_lo, t_hi = (float(time[0]), float(time[-1])) if time.size else (0.0, 0.0)
        return ([ne for e in c3d_events if (ne := _normalise_c3d_event(e)) is not None and t_lo <= ne.time <= t_hi],
                kin_events, shoe_rate)
    foot_events: list[Event] = []
    for s in SIDES:
        foot_events += _side_events(s, feet, params, contacts, shoe_forces, shoe_events, kin_events, shoe_rate)
    return foot_events, kin_events, shoe_rate


def _slip_coordinates(feet: _Feet, sag, kinds, params: EventParams) -> dict[str, np.ndarray]:
    """x_s of each foot over each of its stances (strike to its next off), NaN elsewhere."""
    time = feet.time
    x_s: dict[str, np.ndarray] = {}
    for s in SIDES:
        xs = np.full(time.size, np.nan)
        phi = sag.angles[f"{s}_foot"]
        strikes = kinds.get(("foot_strike", s), np.array([]))
        offs = kinds.get(("foot_off", s), np.array([]))
        for j, ts in enumerate(strikes):
            k0 = int(np.searchsorted(time, ts))
            later = offs[offs > ts]
            te = later[0] if later.size else (strikes[j + 1] if j + 1 < strikes.size else np.inf)
            k1 = int(np.searchsorted(time, te)) if np.isfinite(te) else time.size
            if k0 >= time.size:
                continue
            seg = slice(k0, max(k0 + 1, k1))
            xs[seg] = slip_coordinate(feet.ankle_belt[s][seg, 0], phi[seg], phi0=float(phi[k0]),
                                      radius_m=params.foot_radius_m, centre_m=params.foot_centre_m)
        x_s[s] = xs
    return x_s


def _slips_and_slides(trial, feet: _Feet, sag, kinds, x_s, params: EventParams, given_slips):
    """The model's slips, the two-way slides (rows of ``/slips``) and the slip events (given ones are kept)."""
    slips: list[SlipResult] = []
    slides: list = []
    if given_slips:
        return slips, slides, list(given_slips)
    time, direction = feet.time, feet.direction
    for s in SIDES:
        slips += detect_slips(time, feet.heel_belt[s], kinds.get(("foot_strike", s), []),
                              kinds.get(("foot_off", s), []),
                              side=s, direction=direction, x_s=x_s[s], heel_lift_m=params.heel_lift_m,
                              stop_velocity_m_s=params.stop_velocity_m_s,
                              slip_velocity_m_s=params.slip_velocity_m_s, min_distance_m=params.min_distance_m)
    if params.two_way_slides:
        om = onset_markers(trial, sag)
        onset = None if om is None else {
            s: (_minus_belt(h, time, feet.belt[s], feet.t_ref), _minus_belt(t, time, feet.belt[s], feet.t_ref), phi)
            for s, (h, t, phi) in om.items()}
        slides, promoted = two_way_slides(trial, time, sag, kinds, x_s, feet.heel_belt, feet.toe_belt,
                                          feet.ankle_belt, direction, params, slips, onset=onset)
        slips = sorted(slips + promoted, key=lambda m: (m.t_start, m.side))
    else:
        slides = [(None, True, m) for m in slips]
    slip_events = []
    for sl in slips:
        slip_events.append(Event(sl.t_start, "slip_start", sl.side, "kinematic"))
        slip_events.append(Event(sl.t_end, "slip_end", sl.side, "kinematic"))
    return slips, slides, slip_events


def _belt_steps(feet: _Feet, all_events, slips) -> Table:
    """The per-step table, with the belt speeds (speeds and slips relative to the belt)."""
    time, belt = feet.time, feet.belt
    steps = _steps_table(time, all_events, feet.heel,
                         _minus_belt(feet.pelvis, time, float(np.mean(list(belt.values()))), feet.t_ref)[:, 0],
                         feet.direction, slips)
    return Table(steps.columns, steps.units, {**steps.attrs, "treadmill": feet.treadmill,
                                              **{f"belt_velocity_{s}_m_s": belt[s] for s in SIDES},
                                              "belt": "speeds, slip distances and slip velocities are relative to "
                                                      "the belt (x - v_belt t); step_length is heel to heel at the "
                                                      "strike, which is the belt-relative footprint distance"})


def compute_events(
    trial: Trial,
    *,
    sagittal=None,
    params: EventParams = EventParams(),
    events: Sequence[Event] | None = None,
    shoe_forces: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    shoe_events: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> EventsResult:
    """Gait events, slips, phases and steps of one trial.

    Parameters
    ----------
    trial : Trial
        Markers (m, lab frame) and force plates.
    sagittal : Sagittal or None, default None
        Output of :func:`slippipe.gait.sagittal.compute_sagittal`; computed
        with default parameters when None.
    params : EventParams, default EventParams()
        Detection options.
    events : sequence of Event or None, default None
        Use these foot strikes/offs instead of detecting them (slips are still
        detected unless slip events are given too).
    shoe_forces : mapping of side to (time, fn), optional
        In-shoe normal force per foot: time (s, already on the motion clock)
        and force (N); its events complete those of clean plate contacts
        (where both see a contact within ``match_window_s``, the plate's
        event is kept: it needs no clock synchronization).
    shoe_events : mapping of side to (on_times, off_times), optional
        In-shoe contact onsets and ends already found at the log's own rate
        (s, motion clock: ``/forces/<foot>/contact_events`` of
        :func:`slippipe.shoe.groups.forces_group`). For a side given here
        they replace the detection on ``shoe_forces``, whose anti-alias
        filter and frame sampling put a fast unloading up to two frames late.

    Returns
    -------
    EventsResult

    Raises
    ------
    MarkerSetError
        If markers needed are missing.
    """
    sag = sagittal if sagittal is not None else compute_sagittal(trial)
    feet = _feet(sag)
    time = feet.time
    c3d_events = tuple(trial.events)
    contacts: tuple[PlateContact, ...] = ()
    if trial.forceplates and trial.analog is not None:
        contacts = tuple(assign_plate_contacts(trial, threshold_n=params.threshold_n,
                                               markers=sag.resolved.markerset))
    given_slips = [e for e in (events or ()) if e.kind in ("slip_start", "slip_end")]
    foot_events, kin_events, shoe_rate = _foot_events(feet, params, events, c3d_events, contacts, shoe_forces,
                                                      shoe_events)
    plate_events = [Event(t, k, c.side, "force") for c in contacts if c.clean
                    for t, k in ((c.t_on, "foot_strike"), (c.t_off, "foot_off"))]
    kinematic_check = match_events(kin_events, plate_events, tolerance_s=params.match_window_s) \
        if kin_events and plate_events else None
    kinds = events_by_kind(foot_events)
    x_s = _slip_coordinates(feet, sag, kinds, params)
    slips, slides, slip_events = _slips_and_slides(trial, feet, sag, kinds, x_s, params, given_slips)
    all_events = tuple(sorted(foot_events + slip_events, key=lambda e: (e.time, e.kind, e.side)))
    phase, code = compute_phases(time, all_events)
    stance = stance_side(time, all_events)
    steps = _belt_steps(feet, all_events, slips)
    q = q_from_segment_angles(sag.angles, stance)
    return EventsResult(events=all_events, c3d_events=c3d_events, plate_contacts=contacts, slips=tuple(slips),
                        time=time, phase=phase, phase_code=code, stance=stance, x_s=x_s, steps=steps,
                        params=params, q=q, kinematic_check=kinematic_check, shoe_event_rate=shoe_rate,
                        slides=tuple(slides))
