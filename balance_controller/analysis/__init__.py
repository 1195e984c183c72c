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
    LawLoop,
    Load,
    LoopGains,
    StabilityReport,
    analyze,
    analyze_law,
    characteristic_polynomial,
    equilibrium,
    gain_margin,
    linearized_matrix,
    loop_from_law,
    open_loop_h,
    open_loop_matrices,
    routh_hurwitz_stable,
)

__all__ = [
    'PAPER_INPUT_WEIGHT',
    'PAPER_STATE_WEIGHTS',
    'Equilibrium',
    'GainMargin',
    'LawLoop',
    'Load',
    'LoopGains',
    'LqrResult',
    'StabilityReport',
    'analyze',
    'analyze_law',
    'characteristic_polynomial',
    'equilibrium',
    'gain_margin',
    'linearized_matrix',
    'loop_from_law',
    'lqr_gains',
    'open_loop_h',
    'open_loop_matrices',
    'routh_hurwitz_stable',
]
