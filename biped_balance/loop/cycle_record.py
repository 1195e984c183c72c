"""The period record of the balance cycle: what the ROS face needs for every 1 kHz topic.

One record per period, written by the cycle process into the ring after the D/A write
(`biped_balance.loop.process_host` puts its host fields, timing and counters, in front).
From it the face builds joint_states, the two wrenches, load_cells, the three CoP topics,
joint_commands, the mock's truth topics and the bag, without asking the cycle anything.
Faults travel as a short UTF-8 text (the full list, cut to `fault_text_bytes`); supervisor
transitions and log lines go through the event pipe (their text is not bounded by a slot).
"""

from __future__ import annotations

from typing import Final

from biped_balance.loop.ipc import Field

#: Supervisor states as the record's `supervisor_state` integer (the index).
SUPERVISOR_STATES: Final = ('init', 'hold', 'balance', 'fault', 'estop')


def cycle_fields(n_joints: int, n_cells: int, *, truth: bool = False,
                 fault_text_bytes: int = 256) -> tuple[Field, ...]:
    """The cycle's record fields for a robot of `n_joints` joints and `n_cells` load cells.

    Args:
        n_joints: joints (joint_states, joint_commands), in the bridge's joint order.
        n_cells: load cells (load_cells), in the bridge's cell order.
        truth: add the mock's truth (mock/truth/* topics).
        fault_text_bytes: bytes of the fault list's text.

    Raises:
        ValueError: a count < 1.
    """
    if n_joints < 1 or n_cells < 1 or fault_text_bytes < 1:
        msg = (f'need n_joints, n_cells, fault_text_bytes >= 1, got {n_joints}, {n_cells}, '
               f'{fault_text_bytes}')
        raise ValueError(msg)
    j, c = n_joints, n_cells
    fields = [
        Field('sample_stamp_s', 'f8', 1, 's', 'bus read of the sample (CLOCK_MONOTONIC): '
              'stamp of joint_states, wrenches, load_cells and the CoP'),
        Field('joint_position_rad', 'f8', j, 'rad', 'joint_states position'),
        Field('joint_velocity_radps', 'f8', j, 'rad/s', 'joint_states velocity'),
        Field('joint_effort_nm', 'f8', j, 'N m', 'joint_states effort (torque applied)'),
        Field('left_force_n', 'f8', 3, 'N', 'left_foot/wrench force (sole frame)'),
        Field('left_torque_nm', 'f8', 3, 'N m', 'left_foot/wrench torque (sole frame)'),
        Field('right_force_n', 'f8', 3, 'N', 'right_foot/wrench force (sole frame)'),
        Field('right_torque_nm', 'f8', 3, 'N m', 'right_foot/wrench torque (sole frame)'),
        Field('load_cells_n', 'f8', c, 'N', 'load_cells, calibrated forces'),
        Field('sensors_valid', 'i8', 1, '', '1: every sensor of the sample is valid'),
        Field('torque_enabled', 'i8', 1, '', '1: this period sent torque (D/A written)'),
        Field('fault_latched', 'i8', 1, '', "1: the bridge's fault latch is set"),
        Field('fault_count', 'i8', 1, '', 'faults active this period'),
        Field('faults', 'text', fault_text_bytes, '', "the active faults' text, '; '-joined "
              '(cut to fit)'),
        Field('cop_m', 'f8', 3, 'm', 'cop (base frame; NaN: no contact)'),
        Field('left_cop_m', 'f8', 3, 'm', 'left_foot/cop (sole frame)'),
        Field('right_cop_m', 'f8', 3, 'm', 'right_foot/cop (sole frame)'),
        Field('command_stamp_s', 'f8', 1, 's', 'joint_commands stamp (its sample\'s)'),
        Field('command_effort_nm', 'f8', j, 'N m', 'joint_commands effort'),
        Field('command_enabled', 'i8', 1, '', '1: the command asks torque'),
        Field('supervisor_state', 'i8', 1, '', f'index in {SUPERVISOR_STATES}'),
        Field('transitions', 'i8', 1, '', 'supervisor transitions so far (texts: events)'),
        Field('sample_to_command_ns', 'i8', 1, 'ns', 'bus read to D/A write of its command'),
        Field('margin', 'f8', 8, 'm, N m, N m, 0/1 per plane', 'balance/margin: the '
              'stability margin per plane (control_law.constrained.MARGIN_LABELS order)'),
    ]
    if truth:
        fields += [
            Field('truth_position_rad', 'f8', j, 'rad', 'mock/truth/joint_states position'),
            Field('truth_velocity_radps', 'f8', j, 'rad/s',
                  'mock/truth/joint_states velocity'),
            Field('truth_cell_forces_n', 'f8', c, 'N', "the mock's true cell forces "
                  '(mock/truth/cop is computed from them)'),
            Field('truth_ground_rad', 'f8', 2, 'rad', 'mock/truth/ground roll, pitch'),
            Field('truth_push_n', 'f8', 3, 'N', 'mock/truth/push x, y, z'),
        ]
    return tuple(fields)
