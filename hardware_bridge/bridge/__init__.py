"""The bridge core (one cycle per call), its configuration, outputs and the live 1 kHz loop."""

from hardware_bridge.bridge.config import (
    DEFAULT_CONFIG,
    BridgeConfig,
    LoadCellConfig,
    bridge_config_from_params,
    load_bridge_config,
)
from hardware_bridge.bridge.core import BridgeCore, BusFactory, default_bus_factory
from hardware_bridge.bridge.live import LiveLoop, LoopStats
from hardware_bridge.bridge.outputs import (
    BridgeDiagnostics,
    BridgeOutputs,
    Float64MultiArrayData,
    JointStateData,
    WrenchStampedData,
)

__all__ = [
    'DEFAULT_CONFIG',
    'BridgeConfig',
    'BridgeCore',
    'BridgeDiagnostics',
    'BridgeOutputs',
    'BusFactory',
    'Float64MultiArrayData',
    'JointStateData',
    'LiveLoop',
    'LoadCellConfig',
    'LoopStats',
    'WrenchStampedData',
    'bridge_config_from_params',
    'default_bus_factory',
    'load_bridge_config',
]
