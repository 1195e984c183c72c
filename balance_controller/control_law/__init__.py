"""Balance laws (1), (2), (19), (20), (22) and the discrete-time controller core."""

from balance_controller.control_law.controller import BalanceController
from balance_controller.control_law.laws import (
    EQUATION_KINDS,
    BalanceLaw,
    LawKind,
    cop_gain_from_force_gain,
    law_coefficients,
)

__all__ = [
    'EQUATION_KINDS',
    'BalanceController',
    'BalanceLaw',
    'LawKind',
    'cop_gain_from_force_gain',
    'law_coefficients',
]
