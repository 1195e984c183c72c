"""The lockstep run's recorded series: its columns, the supervisor state codes, the stages.

Shared by the runner (which fills the series) and the summary (which reads it).
"""

from __future__ import annotations

from typing import Final

from balance_controller.control_law.constrained import MARGIN_LABELS
from biped_common.joints import JOINT_NAMES

#: Stages timed per tick (the keys of `stage_us_per_tick`).
STAGES: Final[tuple[str, ...]] = ('mock', 'can', 'bridge', 'conversion', 'estimator',
                                  'balance', 'bag')

#: Supervisor state -> code in the series.
STATE_CODES: Final[dict[str, int]] = {'init': 0, 'hold': 1, 'balance': 2, 'fault': 3, 'estop': 4}

#: Columns of the recorded series (one row per tick).
COLUMNS: Final[tuple[str, ...]] = (
    't_s',
    *(f'q_{j}' for j in JOINT_NAMES), *(f'v_{j}' for j in JOINT_NAMES),
    'cop_x_m', 'cop_y_m', 'cop_valid', 'total_force_n',
    *(f'cmd_{j}' for j in JOINT_NAMES), *(f'applied_{j}' for j in JOINT_NAMES),
    'sagittal_torque_nm', 'frontal_torque_nm', 'state',
    'true_ankle_pitch_rad', 'true_ankle_roll_rad', 'true_cop_x_m', 'true_cop_y_m',
    'ground_pitch_rad', 'ground_roll_rad', 'push_x_n', 'push_y_n',
    'contact_flat', 'torque_enabled',
    *(f'margin_{label}' for label in MARGIN_LABELS),
)
COL: Final[dict[str, int]] = {name: i for i, name in enumerate(COLUMNS)}
