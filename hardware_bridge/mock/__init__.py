"""Mock hardware: a simulated biped that speaks the A/D, counter and D/A boards' CAN frames."""

from hardware_bridge.mock.config import load_mock_config, mock_config_from_dict
from hardware_bridge.mock.core import MockHardware
from hardware_bridge.mock.errors import MockConfigError
from hardware_bridge.mock.faults import FaultSpec
from hardware_bridge.mock.frames import cell_signal, joint_token
from hardware_bridge.mock.params import (
    DEFAULT_JOINTS,
    JointParams,
    LoadCellParams,
    MockConfig,
    MotorParams,
    RobotParams,
    default_layout,
)
from hardware_bridge.mock.physics import PlaneReport
from hardware_bridge.mock.reports import GroundTruth, MockStats
from hardware_bridge.mock.scenario import PiecewiseLinear, Scenario

__all__ = [
    'DEFAULT_JOINTS',
    'FaultSpec',
    'GroundTruth',
    'JointParams',
    'LoadCellParams',
    'MockConfig',
    'MockConfigError',
    'MockHardware',
    'MockStats',
    'MotorParams',
    'PiecewiseLinear',
    'PlaneReport',
    'RobotParams',
    'Scenario',
    'cell_signal',
    'default_layout',
    'joint_token',
    'load_mock_config',
    'mock_config_from_dict',
]
