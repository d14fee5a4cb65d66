"""Simulated walking and slipping trials with known truth (``slippipe simulate``).

The closed-loop 9-DOF model of :mod:`slippipe.model` walks under its own
controller (:mod:`.hybrid`): Bezier virtual constraints fitted to a
hand-designed periodic template (:mod:`.template`), feedback linearization in
single stance, fully actuated tracking in double stance, the model's impact
maps at every touchdown and Coulomb friction with a slippery patch. What a lab
would record is then synthesized from the simulated state (:mod:`.record`):

* a Vicon-style C3D file (py-c3d's writer): Plug-in Gait lower-body and trunk
  markers on the model's segments with static skin offsets, 100 Hz,
  millimetres, marker noise, a few gaps, the subject's mass and height in
  ``PROCESSING`` and ``SUBJECTS``, and type-2 force plates under chosen
  contacts;
* an in-shoe force log (``docs/forcelog.md``): two 6-axis sensors in their
  mounting frames on the logger's own clock (offset and drift), 1000 Hz,
  sensor noise, dropped packets;
* a truth file (JSON): the model parameters, joint trajectories per motion
  frame, events, slips (onset, end, model-consistent distance), contact
  forces, the clock offset and drift.

Scenarios (:data:`SCENARIOS`): ``walk`` (1.19 m/s, 28.0 % double stance, symmetric; ``duration_s`` gives
trials of 20 s and more for the clock-drift check), ``slip-recovery`` (S1 -> S4 -> S3 -> S1), ``slip-fall``
(a failed recovery: the subject's joint strength is exceeded, the body collapses and is recorded until the
safety harness catches it) and ``skating`` (mu 0.05 everywhere: the periodic orbit of the slippery-floor closed
loop, computed by :mod:`.periodic` as the fixed point of its step-to-step map, multipliers 0.371 and 0.006;
every stance slides about 3 cm back and 2 cm forward; raw/README.md, Skating). The slippery-floor controller
pieces are opt-in (:func:`.hybrid.build_constraints` ``phase_slip_gain_rad_per_m``; :func:`.hybrid.simulate_hybrid`
``liftoff_blend_s``, ``trailing_slide_impacts``, ``glide_double_stance``, ``speed_feedback``,
``consistent_slip_sign``, ``start``, ``stop_at_touchdown``, ``step_control``) and leave the other scenarios
unchanged.

This package is a test-data generator: it imports only :mod:`slippipe.model`
(the physics), py-c3d and the force-log writer, and no stage imports it.
"""

from __future__ import annotations

from .scenarios import SCENARIOS, SimulatedTrial, simulate_trial

__all__ = ["SCENARIOS", "SimulatedTrial", "simulate_trial"]
