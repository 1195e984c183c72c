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

__all__ = [
    'DEFAULT_PLANT_DAMPING_NMS_PER_RAD',
    'DEFAULT_TORQUE_LIMIT_NM',
    'LAW_FIELDS',
    'PAPER_PILOT_LAW',
    'PLANES',
    'BalanceSupervisor',
    'SupervisorCommand',
    'SupervisorConfig',
    'SupervisorInputs',
    'SupervisorState',
    'gain_refusal',
    'gain_value_refusal',
    'stability_refusal',
]
