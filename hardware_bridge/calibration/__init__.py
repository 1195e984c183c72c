"""Calibration of the bridge: load cells and wrenches, encoders and velocity, D/A conversion."""

from hardware_bridge.calibration.dac import DacCalibration, DacOutput
from hardware_bridge.calibration.encoders import (
    DifferentiatingFilter,
    EncoderCalibration,
    EncoderUnwrapper,
)
from hardware_bridge.calibration.loadcells import (
    FootWrench,
    LoadCellCalibration,
    TareAccumulator,
    foot_wrench,
    wrench_sums,
)

__all__ = [
    'DacCalibration',
    'DacOutput',
    'DifferentiatingFilter',
    'EncoderCalibration',
    'EncoderUnwrapper',
    'FootWrench',
    'LoadCellCalibration',
    'TareAccumulator',
    'foot_wrench',
    'wrench_sums',
]
