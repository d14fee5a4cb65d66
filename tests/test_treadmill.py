"""Treadmill detection, belt velocity and belt-relative gait measures (slippipe.gait.treadmill)."""

import dataclasses
import warnings

import numpy as np
import pytest
from conftest import read_public_trial

from slippipe.errors import SlippipeWarning
from slippipe.gait.events import EventParams, compute_events
from slippipe.gait.sagittal import KinematicsParams, compute_sagittal
from slippipe.gait.treadmill import TreadmillResult, belt_velocity, treadmill_plates
from slippipe.trial import Channel, ForcePlate, Stream, Trial

EMULATED = ["btkdata/FunctionalWalk.c3d", "c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d",
            "btkdata/PiG_Motion-FlatFoot-Full.c3d"]


def emulate_treadmill(trial, speed_m_s):
    """The trial on a belt: a constant velocity `speed_m_s` backwards along the walking direction subtracted from
    every marker and every plate COP (time origin at the first frame), as the issue prescribes.

    The walking direction is the pelvis markers' net horizontal travel. The plates stay where they are.
    """
    xyz = trial.points.channels["xyz"].data
    labels = [lab.rsplit(":", 1)[-1] for lab in trial.marker_labels]
    pel = np.nanmean(xyz[:, [labels.index(k) for k in ("LASI", "RASI")], :], axis=1)
    ok = np.flatnonzero(np.all(np.isfinite(pel), axis=1))
    d = pel[ok[-1]] - pel[ok[0]]
    d[1] = 0.0
    u = d / np.linalg.norm(d)
    t0 = float(trial.points.time[0])
    shift_pts = np.outer(trial.points.time - t0, u) * speed_m_s
    pts = trial.points
    ch = pts.channels["xyz"]
    channels = dict(pts.channels)
    channels["xyz"] = Channel(xyz - shift_pts[:, None, :], ch.unit, ch.frame, ch.components, ch.attrs)
    plates = []
    if trial.analog is not None:
        shift_an = np.outer(trial.analog.time - t0, u) * speed_m_s
        plates = [dataclasses.replace(p, cop=p.cop - shift_an) for p in trial.forceplates]
    return Trial(trial.trial_id + "_belt", Stream(pts.time, channels, pts.rate_hz, pts.attrs), trial.analog,
                 tuple(plates), trial.events, trial.subject, trial.lab_rotation, trial.provenance), u


def _pelvis_speed(trial):
    xyz = trial.points.channels["xyz"].data
    labels = [lab.rsplit(":", 1)[-1] for lab in trial.marker_labels]
    pel = np.nanmean(xyz[:, [labels.index(k) for k in ("LASI", "RASI")], :], axis=1)
    ok = np.flatnonzero(np.all(np.isfinite(pel), axis=1))
    d = pel[ok[-1]] - pel[ok[0]]
    return float(np.hypot(d[0], d[2]) / (trial.points.time[ok[-1]] - trial.points.time[ok[0]]))


@pytest.mark.parametrize("rel", EMULATED)
def test_treadmill_emulation_of_an_overground_walk(rel, tmp_path):
    trial = read_public_trial(rel, tmp_path)
    speed = round(_pelvis_speed(trial), 2)  # the belt runs at the walking speed: the walker stays in place
    belt_trial, _ = emulate_treadmill(trial, speed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        ref = compute_sagittal(trial)
        emu = compute_sagittal(belt_trial)
    assert not ref.treadmill.treadmill and ref.treadmill.source == "markers"
    tm = emu.treadmill
    assert tm.treadmill and tm.source == "markers", tm.reason
    err = abs(tm.belt_speed_m_s - speed) / speed
    print(f"\n{rel}: belt {speed:.2f} m/s, estimated {tm.belt_speed_m_s:.3f} m/s ({100 * err:.2f} %); "
          f"per side {tm.belt_velocity_m_s}")
    assert err < 0.01  # the issue asks for 2 %; 0.2-0.4 % measured on these three walks
    for side in ("left", "right"):
        assert abs(-tm.belt_velocity_m_s[side] - speed) / speed < 0.01
    # angles: the same within 1 degree
    worst = 0.0
    for k in ref.angles:
        a, b = ref.angles[k], emu.angles[k]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.any():
            worst = max(worst, float(np.degrees(np.max(np.abs(np.angle(np.exp(1j * (a[ok] - b[ok]))))))))
    print(f"largest segment-angle difference {worst:.4f} deg")
    assert worst < 1.0
    # events: the kinematic events are the original's within one frame, and no slips either way
    params = EventParams(source="kinematic")
    ev_ref = compute_events(trial, sagittal=ref, params=params)
    ev_emu = compute_events(belt_trial, sagittal=emu, params=params)
    dt = 1.0 / trial.points.rate_hz
    for kind in ("foot_strike", "foot_off"):
        for side in ("left", "right"):
            a = [e.time for e in ev_ref.events if e.kind == kind and e.side == side]
            b = [e.time for e in ev_emu.events if e.kind == kind and e.side == side]
            assert len(a) == len(b) and len(a) > 0, (kind, side, a, b)
            assert np.max(np.abs(np.subtract(a, b))) <= dt + 1e-9
    assert ev_ref.slips == () and ev_emu.slips == ()
    # speeds relative to the belt equal the overground speeds; step lengths are unchanged
    s0, s1 = ev_ref.steps.to_pandas(), ev_emu.steps.to_pandas()
    np.testing.assert_allclose(s1["speed"], s0["speed"], atol=0.03)
    np.testing.assert_allclose(s1["step_length"], s0["step_length"], atol=0.005)
    assert ev_emu.steps.attrs["treadmill"] and not ev_ref.steps.attrs["treadmill"]
    # the x_s slip coordinate is relative to the belt: within each stance it changes as overground, up to the
    # belt-speed error (< 1 %, i.e. < 0.014 m/s x a 0.7 s stance)
    for side in ("left", "right"):
        a, b = ev_ref.x_s[side], ev_emu.x_s[side]
        ok = np.isfinite(a) & np.isfinite(b)
        d = np.diff(np.concatenate(([0], ok.astype(np.int8), [0])))
        for i0, i1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            da, db = a[i0:i1] - a[i0], b[i0:i1] - b[i0]
            assert np.max(np.abs(da - db)) < 0.01
    # the default (auto) events of the emulated trial: its COP runs off the overground plates (which do not move
    # with the belt), so those contacts are rejected, each saying why; a contact still accepted is one the
    # original accepts too, with the same foot and times
    auto = compute_events(belt_trial, sagittal=emu)
    orig = {(c.plate, c.i_on, c.i_off, c.side) for c in compute_events(trial, sagittal=ref).plate_contacts if c.clean}
    for c in auto.plate_contacts:
        if c.clean:
            assert (c.plate, c.i_on, c.i_off, c.side) in orig
        else:
            assert "off the plate" in c.note or "outside the plate" in c.note, c.note


def test_overground_override_and_treadmill_override(tmp_path):
    trial = read_public_trial("btkdata/FunctionalWalk.c3d", tmp_path)
    belt_trial, _ = emulate_treadmill(trial, 1.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SlippipeWarning)
        over = compute_sagittal(belt_trial, params=KinematicsParams(treadmill=False))
        forced = compute_sagittal(trial, params=KinematicsParams(treadmill=True))
    assert not over.treadmill.treadmill and over.treadmill.source == "option"
    assert over.treadmill.belt_velocity_m_s == {"left": 0.0, "right": 0.0}
    assert forced.treadmill.treadmill and forced.treadmill.source == "option"
    # forced on an overground walk, the measured belt is the still stance foot: about 0
    assert abs(forced.treadmill.belt_speed_m_s) < 0.03


def test_belt_velocity_analytic():
    """A foot that stands flat on a belt at -1.1 m/s for 0.6 s of every 1.1 s stride and swings forward."""
    fs = 200.0
    t = np.arange(int(6 * fs)) / fs
    phase = np.mod(t, 1.1)
    stance = phase < 0.6
    x = np.where(stance, 0.33 - 1.1 * phase, 0.33 - 1.1 * 0.6 + 1.1 * 0.6 * (phase - 0.6) / 0.5)
    lift = np.where(stance, 0.0, 0.08 * np.sin(np.pi * (phase - 0.6) / 0.5))
    heel = np.stack([x - 0.1, 0.05 + lift, np.zeros_like(t)], axis=1)
    toe = np.stack([x + 0.1, 0.03 + lift, np.zeros_like(t)], axis=1)
    v, spread, n = belt_velocity(t, heel, toe)
    assert abs(v + 1.1) < 1e-9 and spread < 1e-9 and n > 100


def test_treadmill_plates_geometry():
    def plate(name, x0, x1, z0, z1):
        c = np.array([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]], dtype=float)
        z = np.zeros((2, 3))
        return ForcePlate(name, 4, z, z, z, np.zeros(2), c, c.mean(axis=0), 20.0)

    # vanderzee-like: two 1.9 x 0.55 m plates side by side, 5 cm apart
    assert treadmill_plates([plate("fp1", 0.03, 0.58, -1.84, 0.06), plate("fp2", -0.58, -0.03, -1.84, 0.06)]) \
        == ["fp1", "fp2"]
    # overground: 1.2 x 0.6 m plates side by side (FunctionalWalk) and 0.6 x 0.4 m plates in a row
    assert treadmill_plates([plate("fp1", 0, 1.2, -0.6, 0), plate("fp2", 0, 1.2, -1.2, -0.6)]) == []
    assert treadmill_plates([plate("fp1", 0, 0.6, 0, 0.4), plate("fp2", 0.6, 1.2, 0, 0.4)]) == []
    # two long plates one behind the other are not a treadmill's pair
    assert treadmill_plates([plate("fp1", 0, 1.9, 0, 0.5), plate("fp2", 2.0, 3.9, 0, 0.5)]) == []


def test_treadmill_result_round_trip():
    r = TreadmillResult(True, "markers", "x", {"left": -1.2, "right": -1.25}, {"left": -1.2, "right": -1.25},
                        {"left": 0.01, "right": float("nan")}, {"left": 10, "right": 0}, 0.01, ["fp1", "fp2"])
    back = TreadmillResult.from_group(r.to_group())
    assert back.belt_velocity_m_s == r.belt_velocity_m_s and back.plates == r.plates and back.n_frames == r.n_frames
    assert np.isnan(back.spread_m_s["right"]) and back.belt_speed_m_s == pytest.approx(1.225)


@pytest.mark.parametrize("turn", [False, True])
def test_lab_frame_forward_axis_on_a_treadmill(turn, tmp_path):
    """Net travel cannot give the walking direction on a treadmill: the feet's fast forward swings do."""
    from slippipe.methods.labframe import detect_lab_frame

    trial = read_public_trial("c3dorg/pyCGM2_lower_limb_CGM24_Walking01.c3d", tmp_path)
    belt_trial, u = emulate_treadmill(trial, round(_pelvis_speed(trial), 2))
    xyz = belt_trial.points.channels["xyz"].data
    if turn:  # the same treadmill recording with the C3D axes turned 180 degrees about the vertical
        xyz = xyz * np.array([-1.0, 1.0, -1.0])
    # the emulated walker drifts 0.46 m over 4.9 s (a rounded belt speed): min_travel_m above it takes the
    # treadmill path, as the real treadmill trials (0.16 and 0.17 m of travel) do with the default 0.3 m
    res = detect_lab_frame(xyz, plate_down=[np.array([0.0, -1.0, 0.0])], min_travel_m=1.0)
    assert res.travel_m < 1.0 and res.forward_source == "swing", res.notes
    axis = int(np.argmax(np.abs(u)))
    expected = ("-" if (u[axis] < 0) != turn else "+") + "XYZ"[axis]
    assert res.forward_axis == expected


# ----------------------------------------------------------------------------------------------
# instrumented treadmills: belt contacts (slippipe.gait.contacts, issue 26 item 5)
# ----------------------------------------------------------------------------------------------
TREADMILL_WALKS = ["gaitkit/fukuchi_WBDS19walkT01.c3d", "gaitkit/vanderzee_p10_trial3.c3d"]


def test_belt_threshold_counts_from_the_unloaded_level():
    """A belt whose unloaded level is +30 N (noise SD 5 N): the threshold is 30 + max(20, 5 x 5) = 55 N (+ ramps)."""
    from slippipe.gait.contacts import belt_threshold_n

    rng = np.random.default_rng(3)
    t = np.arange(0.0, 10.0, 0.001)
    stance = (np.mod(t, 1.0) < 0.6) * 700.0 * np.sin(np.pi * np.mod(t, 1.0) / 0.6) ** 2
    fy = 30.0 + stance + rng.normal(0.0, 5.0, t.size)
    thr = belt_threshold_n(fy, 20.0)
    # 4000 unloaded samples fix level and SD to +-0.1 N; the cluster also holds the loading ramps' first
    # samples (within 20 N of the level, ~0.2 ms each): SD 5.7 N measured, so 5 SD = 28.5 N
    assert 55.0 <= thr <= 60.0
    # a belt that is never unloaded (standing on it all along) keeps the given threshold
    assert belt_threshold_n(400.0 + rng.normal(0.0, 5.0, t.size), 20.0) == 20.0


@pytest.mark.parametrize("rel", TREADMILL_WALKS)
def test_treadmill_walk_contacts_are_clean(rel, tmp_path):
    """On the public instrumented-treadmill walks at least 80 % of the belt contacts are one foot's (clean).

    Before the belt rules none was (every contact: "COP up to 0.10-0.22 m from the foot"; the right belt of
    vanderzee_p10_trial3 one 60 s contact). Measured after: fukuchi 21/32 -> with the 50 % COP frames 30/32,
    vanderzee 112/119; the refused ones are loaded at the record's ends or shorter than a stance (and, since the
    belt correction of slippipe.gait.belts, vanderzee's 4 stances with a 1.8-2.9 x median peak).
    """
    from slippipe.gait.contacts import assign_plate_contacts

    trial = read_public_trial(rel, tmp_path)
    contacts = assign_plate_contacts(trial)
    clean = [c for c in contacts if c.clean]
    assert len(clean) >= 0.8 * len(contacts) and len(contacts) >= 30
    # each belt carries one foot: fp1 the left, fp2 the right
    assert {(c.plate, c.side) for c in clean} == {("fp1", "left"), ("fp2", "right")}
    assert all(c.note for c in contacts if not c.clean)


def test_both_feet_on_one_belt_are_refused_with_the_reason(tmp_path):
    """The two belts of the split-belt walk merged into one (forces summed, COP load-weighted): the truth is that
    both feet load it in every double stance, and its contacts are refused as two feet's load."""
    from slippipe.gait.contacts import assign_plate_contacts

    trial = read_public_trial("gaitkit/vanderzee_p10_trial3.c3d", tmp_path)
    p1, p2 = trial.forceplates
    f1, f2 = np.asarray(p1.force, dtype=float), np.asarray(p2.force, dtype=float)
    w1, w2 = np.clip(f1[:, 1:2], 1.0, None), np.clip(f2[:, 1:2], 1.0, None)
    cop = (w1 * np.asarray(p1.cop) + w2 * np.asarray(p2.cop)) / (w1 + w2)
    c = np.concatenate([np.asarray(p1.corners, dtype=float), np.asarray(p2.corners, dtype=float)])
    (x0, z0), (x1, z1), y = c[:, [0, 2]].min(axis=0), c[:, [0, 2]].max(axis=0), c[0, 1]
    corners = np.array([[x0, y, z0], [x0, y, z1], [x1, y, z1], [x1, y, z0]])   # the two belts' outline
    merged = dataclasses.replace(p1, name="belt", force=f1 + f2, cop=cop, corners=corners)
    empty = dataclasses.replace(p2, force=np.zeros_like(f2), cop=np.full_like(f2, np.nan))
    trial2 = dataclasses.replace(trial, forceplates=(merged, empty))
    contacts = [c for c in assign_plate_contacts(trial2, belts=["belt"]) if c.plate == "belt"]
    assert contacts and not any(c.clean for c in contacts)
    # the merged belt is never unloaded between double stances: its stance-long contacts are all refused as shared
    long = [c for c in contacts if c.t_off - c.t_on >= 0.2]
    assert long and all("both feet on belt belt" in c.note for c in long)
