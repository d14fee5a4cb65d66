"""Hybrid zero dynamics of walking with foot slip (paper Sec. 4; model.md §4).

- :mod:`.gait`: virtual constraints of one phase (:class:`Gait`).
- :mod:`.nonslip`: non-slip zero dynamics, closed form with integrating factor and potential.
- :mod:`.poincare`: restricted Poincaré map, fixed point, multiplier, invariant region (Eq. 35-37).
- :mod:`.slip`: slip zero dynamics (Eq. 23-27) with terminal events.
- :mod:`.impacts`: hybrid invariance, impulsive torques, invariant gait construction (Eq. 20, 29).
- :mod:`.chain`: the recovery chain S1 -> S3 -> S1 -> S1 and its verdict (Eq. 28-34).
- :mod:`.sweep`: recovery boundary over the pre-slip ``xi2`` or ``b_n``.
- :mod:`.portrait`: measured trajectories in zero-dynamics coordinates.
- :mod:`.results`: result objects and the ``/hzd`` group.
- :mod:`.demo`: hand-built demonstration gaits.
"""

from .chain import FAILURE_EVENTS, PHASES, PhaseRecord, RecoveryChain, RecoveryResult
from .demo import DemoGaits, demo_gaits
from .gait import C_DEFAULT, H0, Gait, HzdError
from .impacts import (
    ImpactOnSurface,
    InvariantGaitInfo,
    check_invariance,
    hybrid_invariant_gait,
    impact_on_surface,
    invariance_torques,
)
from .nonslip import NonslipZeroDynamics, zero_dynamics_terms
from .poincare import PoincareResult, poincare_map, xi2_after_impact
from .slip import SLIP_EVENTS, SlipPhaseResult, SlipZeroDynamics, slip_terms

__all__ = [
    "C_DEFAULT", "DemoGaits", "FAILURE_EVENTS", "Gait", "H0", "HzdError", "ImpactOnSurface", "InvariantGaitInfo",
    "NonslipZeroDynamics", "PHASES", "PhaseRecord", "PoincareResult", "RecoveryChain", "RecoveryResult",
    "SLIP_EVENTS", "SlipPhaseResult", "SlipZeroDynamics", "check_invariance", "demo_gaits", "hybrid_invariant_gait",
    "impact_on_surface", "invariance_torques", "poincare_map", "slip_terms", "xi2_after_impact",
    "zero_dynamics_terms",
]
