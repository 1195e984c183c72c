"""Closed-loop simulation of the balance core: single RK4 runs and vectorised batches."""

from balance_controller.simulation.batch import BatchResult, simulate_batch
from balance_controller.simulation.single import (
    SUMMARY_KEYS,
    SimulationResult,
    settling_time,
    simulate,
)

__all__ = [
    'SUMMARY_KEYS',
    'BatchResult',
    'SimulationResult',
    'settling_time',
    'simulate',
    'simulate_batch',
]
