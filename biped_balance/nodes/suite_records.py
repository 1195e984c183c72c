"""The suite's 1 kHz topics, the node publishing each, their CDR bytes from a cycle record."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from biped_balance.recording import (
    stamp_ns_of,
)
from biped_common.messages.cdr import CycleEncoders

#: The 1 kHz topics of one cycle, in the order they are published.
CYCLE_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
                'left_foot/cop', 'right_foot/cop', 'joint_commands',
                'mock/truth/joint_states', 'mock/truth/cop', 'mock/truth/ground',
                'mock/truth/push')


#: The node that publishes each topic in the suite.
PUBLISHER_NODE = {'joint_states': 'hardware_bridge', 'left_foot/wrench': 'hardware_bridge',
                  'right_foot/wrench': 'hardware_bridge', 'load_cells': 'hardware_bridge',
                  'cop': 'cop_estimator', 'left_foot/cop': 'cop_estimator',
                  'right_foot/cop': 'cop_estimator', 'joint_commands': 'balance',
                  'balance/state': 'balance', 'balance/margin': 'balance',
                  'run_info': 'balance_suite'}


class RecordEncoder(CycleEncoders):
    """The CDR bytes of every 1 kHz topic of one period's record (the cycle process's).

    Args:
        joint_names: the bridge's joint order.
        cell_names: the bridge's load cells.
    """

    def __init__(self, joint_names: Sequence[str], cell_names: Sequence[str]) -> None:
        super().__init__(joint_names, cell_names)

    def batch(self, recs: np.ndarray, truth: bool) -> list[tuple[int, list[tuple[str, bytes]]]]:
        """(sample stamp ns, [(topic, CDR bytes)] in `CYCLE_TOPICS` order) of each record.

        The fields are taken out of the batch column by column (one numpy call each), then
        encoded record by record.
        """
        col = {name: recs[name].tolist() for name in self.FIELDS + (self.TRUTH if truth else ())}
        out = []
        for i, stamp in enumerate(col['sample_stamp_s']):
            ns = stamp_ns_of(stamp)
            cop, lcop, rcop = col['cop_m'][i], col['left_cop_m'][i], col['right_cop_m'][i]
            data = [
                self.joint_states.encode(ns, col['joint_position_rad'][i],
                                         col['joint_velocity_radps'][i],
                                         col['joint_effort_nm'][i]),
                self.left_wrench.encode(ns, col['left_force_n'][i], col['left_torque_nm'][i]),
                self.right_wrench.encode(ns, col['right_force_n'][i], col['right_torque_nm'][i]),
                self.load_cells.encode(col['load_cells_n'][i]),
                self.base_cop.encode(ns, *cop), self.left_cop.encode(ns, *lcop),
                self.right_cop.encode(ns, *rcop),
                self.joint_commands.encode(stamp_ns_of(col['command_stamp_s'][i]), (), (),
                                 col['command_effort_nm'][i])]
            if truth:
                b = self.base_cop
                data += [self.truth_joint_states.encode(ns, col['truth_position_rad'][i],
                                               col['truth_velocity_radps'][i]),
                         b.encode(ns, *col['truth_cop_m'][i], 0.0),
                         b.encode(ns, *col['truth_ground_rad'][i], 0.0),
                         b.encode(ns, *col['truth_push_n'][i])]
            out.append((ns, list(zip(CYCLE_TOPICS, data, strict=False))))
        return out

    FIELDS = ('sample_stamp_s', 'joint_position_rad', 'joint_velocity_radps', 'joint_effort_nm',
              'left_force_n', 'left_torque_nm', 'right_force_n', 'right_torque_nm',
              'load_cells_n', 'cop_m', 'left_cop_m', 'right_cop_m', 'command_stamp_s',
              'command_effort_nm')
    TRUTH = ('truth_position_rad', 'truth_velocity_radps', 'truth_cop_m', 'truth_ground_rad',
             'truth_push_n')
