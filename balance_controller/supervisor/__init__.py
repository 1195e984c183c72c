"""Balance supervisor core: law (20) in both planes, hip PD, INIT/HOLD/BALANCE/FAULT/ESTOP."""

from balance_controller.supervisor.config import (
    DEFAULT_PLANT_DAMPING_NMS_PER_RAD,
    DEFAULT_TORQUE_LIMIT_NM,
    PAPER_PILOT_LAW,
    PLANES,
    SupervisorCommand,
    SupervisorConfig,
    SupervisorInputs,
    SupervisorState,
)
from balance_controller.supervisor.core import LAW_FIELDS, BalanceSupervisor
from balance_controller.supervisor.gains import (
    gain_refusal,
    gain_value_refusal,
    stability_refusal,
)
from balance_controller.supervisor.handover import (
    COMMAND_FAULT_KINDS,
    RESET_WINDOW_CYCLES,
    CommandHandover,
    controller_faults,
)

__all__ = [
    'COMMAND_FAULT_KINDS',
    'DEFAULT_PLANT_DAMPING_NMS_PER_RAD',
    'DEFAULT_TORQUE_LIMIT_NM',
    'LAW_FIELDS',
    'PAPER_PILOT_LAW',
    'PLANES',
    'RESET_WINDOW_CYCLES',
    'BalanceSupervisor',
    'CommandHandover',
    'SupervisorCommand',
    'SupervisorConfig',
    'SupervisorInputs',
    'SupervisorState',
    'controller_faults',
    'gain_refusal',
    'gain_value_refusal',
    'stability_refusal',
]
