"""Stability analysis of the balance loop: equilibrium, linearisation, gain margin, LQR."""

from balance_controller.analysis.lqr import (
    PAPER_INPUT_WEIGHT,
    PAPER_STATE_WEIGHTS,
    LqrResult,
    lqr_gains,
)
from balance_controller.analysis.stability import (
    Equilibrium,
    GainMargin,
    Load,
    LoopGains,
    StabilityReport,
    analyze,
    characteristic_polynomial,
    equilibrium,
    gain_margin,
    linearized_matrix,
    open_loop_h,
    open_loop_matrices,
    routh_hurwitz_stable,
)

__all__ = [
    'PAPER_INPUT_WEIGHT',
    'PAPER_STATE_WEIGHTS',
    'Equilibrium',
    'GainMargin',
    'Load',
    'LoopGains',
    'LqrResult',
    'StabilityReport',
    'analyze',
    'characteristic_polynomial',
    'equilibrium',
    'gain_margin',
    'linearized_matrix',
    'lqr_gains',
    'open_loop_h',
    'open_loop_matrices',
    'routh_hurwitz_stable',
]
