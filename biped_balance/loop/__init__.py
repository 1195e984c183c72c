"""The control cycle written once (no ROS): ControlCycle, its spec and its builder.

The lockstep runner, the composed suite and the benchmarks drive a `ControlCycle`; the
distributed nodes share its stage functions (`controller_faults`, `CommandHandover`, in
`balance_controller.supervisor`). Never imports rclpy: the cycle may run in a process of
its own, built from a `CycleSpec` sent over a pipe.
"""

from balance_controller.supervisor import CommandHandover, controller_faults
from biped_balance.loop.cycle import (
    BOARDS_AFTER_WRITE,
    BOARDS_BEFORE_READ,
    BOARDS_NONE,
    BOARDS_PLACEMENTS,
    CYCLE_STAGES,
    ControlCycle,
    CycleRecord,
)
from biped_balance.loop.spec import (
    CoreDefaults,
    CycleSpec,
    build_cycle,
    core_defaults,
    law_of,
    load_bridge,
    lockstep_spec,
    mock_plane_params,
    suite_spec,
    supervisor_config_of,
)

__all__ = [
    'BOARDS_AFTER_WRITE',
    'BOARDS_BEFORE_READ',
    'BOARDS_NONE',
    'BOARDS_PLACEMENTS',
    'CYCLE_STAGES',
    'CommandHandover',
    'ControlCycle',
    'CoreDefaults',
    'CycleRecord',
    'CycleSpec',
    'build_cycle',
    'controller_faults',
    'core_defaults',
    'law_of',
    'load_bridge',
    'lockstep_spec',
    'mock_plane_params',
    'suite_spec',
    'supervisor_config_of',
]
