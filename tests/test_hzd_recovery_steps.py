"""The recovery step after a slip is a recorded single stance over which theta increases (slippipe.hzd.recovery)."""

from types import SimpleNamespace

from slippipe.hzd.recovery import steps_after


def _phase(name, theta_plus, theta_minus):
    return (name, "S1", SimpleNamespace(theta_plus=theta_plus, theta_minus=theta_minus))


def test_a_collapse_after_the_fall_is_not_a_step():
    # sub-sim04: S1_10 runs from 1.550 to 1.539 rad (the body collapsed over the stance foot)
    phases = [_phase("S1_08", 0.14, 0.64), _phase("S1_10", 1.550, 1.539), _phase("S1_12", 0.15, 0.60)]
    problems = []
    assert steps_after(phases, [0, 1, 2], problems) == [0]  # S1_12 after the collapse is not taken either
    assert len(problems) == 1 and "S1_10" in problems[0] and "does not increase" in problems[0]


def test_walking_steps_are_kept():
    phases = [_phase("S1_04", 0.26, 0.66), _phase("S1_06", -0.07, 0.65)]
    problems = []
    assert steps_after(phases, [0, 1], problems) == [0, 1]
    assert problems == []
