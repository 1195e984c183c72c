"""What the mock tells about itself: its traffic counters and the ground truth of a cycle.

`MockStats` counts the frames (mutated by `MockHardware` every cycle); `GroundTruth` is
built on demand (`MockHardware.truth`, by `ground_truth` here), never in the cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.model import Contact
from hardware_bridge.mock.motor import DacBoard
from hardware_bridge.mock.physics import PlaneReport, RobotPhysics

#: Minimum foot load for a per-sole CoP, N.
MIN_COP_FORCE_N = 1e-6


@dataclass
class MockStats:
    """Counters of the mock's traffic (mutable, owned by one MockHardware).

    Attributes:
        cycles: cycles run.
        frames_sent: frames handed to the buses (or returned by `step`).
        frames_received: frames read from the buses (or passed to `step`).
        commands_applied: D/A command frames latched.
        frames_ignored: received frames that are not command frames of the layout.
        frames_rejected: received frames the codec rejected (see `codec.counters`).
        send_errors: python-can errors while sending.
        receive_errors: python-can errors while receiving (the bus is read again next cycle).
        frames_lost: sensor frames of the periods `skip` ran past (never on the bus).
    """

    cycles: int = 0
    frames_sent: int = 0
    frames_received: int = 0
    commands_applied: int = 0
    frames_ignored: int = 0
    frames_rejected: int = 0
    send_errors: int = 0
    receive_errors: int = 0
    frames_lost: int = 0


@dataclass(frozen=True)
class GroundTruth:
    """What really happened in the mock, at `time_s` (the end of the last cycle).

    Attributes:
        time_s: mock time, s.
        joint_angle_rad: true joint angles, rad.
        joint_velocity_radps: true joint velocities, rad/s.
        motor_torque_nm: drive torque at each joint from the D/A code, N m.
        friction_torque_nm: friction at each joint (opposing its motion), N m.
        joint_torque_nm: net torque applied at each joint (motor - friction), N m.
        sagittal: the sagittal plane (theta = ankle pitch), reactions at heel/toe rows.
        frontal: the frontal plane (theta = -ankle roll), heel = right edge, toe = left.
        ground_pitch_rad: ground pitch (REP-103, + = toe down), rad.
        ground_roll_rad: ground roll (REP-103, + = left up), rad.
        push_n: push on the body CoM (x, y, z) in base_footprint, N.
        cell_force_n: true normal force on each cell, N.
        cell_counts: A/D counts before faults (noise included), the board's true reading.
        encoder_counts: counter values before faults.
        total_force_n: sum of the cell forces, N.
        cop_in_base_m: whole-robot CoP (x, y) in base_footprint, m (None if unloaded).
        cop_in_left_sole_m: left foot CoP (x, y) in the left sole frame (None if unloaded).
        cop_in_right_sole_m: right foot CoP in the right sole frame (None if unloaded).
        dac_output_codes: codes at the D/A outputs (after enable and watchdog).
        dac_applied_codes: codes that drove the last physics step (after the delay).
        outputs_enabled: the D/A outputs are enabled and not tripped.
        watchdog_tripped: the D/A board's watchdog has tripped.
    """

    time_s: float
    joint_angle_rad: dict[str, float]
    joint_velocity_radps: dict[str, float]
    motor_torque_nm: dict[str, float]
    friction_torque_nm: dict[str, float]
    joint_torque_nm: dict[str, float]
    sagittal: PlaneReport
    frontal: PlaneReport
    ground_pitch_rad: float
    ground_roll_rad: float
    push_n: tuple[float, float, float]
    cell_force_n: dict[str, float]
    cell_counts: dict[str, int]
    encoder_counts: dict[str, int]
    total_force_n: float
    cop_in_base_m: tuple[float, float] | None
    cop_in_left_sole_m: tuple[float, float] | None
    cop_in_right_sole_m: tuple[float, float] | None
    dac_output_codes: dict[str, int]
    dac_applied_codes: dict[str, int]
    outputs_enabled: bool
    watchdog_tripped: bool

    @property
    def contact(self) -> dict[str, Contact]:
        """Contact state per plane."""
        return {'sagittal': self.sagittal.contact, 'frontal': self.frontal.contact}



def ground_truth(time_s: float, physics: RobotPhysics, dac: DacBoard, sole_y_m: float,
                 motor_nm: Sequence[float], ground_pitch_rad: float, ground_roll_rad: float,
                 push_n: tuple[float, float, float], cell_counts: Sequence[int],
                 encoder_counts: Sequence[int]) -> GroundTruth:
    """The ground truth of the mock at `time_s` from its parts (see `MockHardware.truth`).

    Args:
        time_s: mock time, s.
        physics: the robot's physics at `time_s`.
        dac: the D/A board.
        sole_y_m: |y| of each sole centre in base_footprint, m.
        motor_nm: the drive torque of the last physics step per joint, N m.
        ground_pitch_rad: ground pitch at `time_s`, rad.
        ground_roll_rad: ground roll at `time_s`, rad.
        push_n: push on the body CoM (x, y, z) at `time_s`, N.
        cell_counts: the A/D counts of the last sample (before faults).
        encoder_counts: the counter values of the last sample (before faults).
    """
    ph = physics
    angles = ph.joint_angles_rad()
    forces = list(ph.cell_forces_n)
    total = sum(forces)
    positions = ph.cell_positions_m
    sole_y = sole_y_m

    def cop(indices: list[int], y0: float) -> tuple[float, float] | None:
        load = sum(forces[i] for i in indices)
        if load <= MIN_COP_FORCE_N:
            return None
        x = sum(forces[i] * positions[i][0] for i in indices) / load
        y = sum(forces[i] * positions[i][1] for i in indices) / load
        return (x, y - y0)

    left = [i for i, c in enumerate(CELL_NAMES) if c.startswith('left')]
    right = [i for i, c in enumerate(CELL_NAMES) if c.startswith('right')]
    return GroundTruth(
        time_s=time_s,
        joint_angle_rad=dict(zip(JOINT_NAMES, angles, strict=True)),
        joint_velocity_radps=dict(zip(JOINT_NAMES, ph.joint_velocities_radps(), strict=True)),
        motor_torque_nm=dict(zip(JOINT_NAMES, motor_nm, strict=True)),
        friction_torque_nm=dict(zip(JOINT_NAMES, ph.friction_nm, strict=True)),
        joint_torque_nm=dict(zip(JOINT_NAMES, ph.joint_torque_nm, strict=True)),
        sagittal=ph.report('sagittal'),
        frontal=ph.report('frontal'),
        ground_pitch_rad=ground_pitch_rad,
        ground_roll_rad=ground_roll_rad,
        push_n=push_n,
        cell_force_n=dict(zip(CELL_NAMES, forces, strict=True)),
        cell_counts=dict(zip(CELL_NAMES, cell_counts, strict=True)),
        encoder_counts=dict(zip(JOINT_NAMES, encoder_counts, strict=True)),
        total_force_n=total,
        cop_in_base_m=cop(left + right, 0.0),
        cop_in_left_sole_m=cop(left, sole_y),
        cop_in_right_sole_m=cop(right, -sole_y),
        dac_output_codes=dict(zip(JOINT_NAMES, dac.output_codes, strict=True)),
        dac_applied_codes=dict(zip(JOINT_NAMES, dac.applied_codes, strict=True)),
        outputs_enabled=dac.outputs_enabled,
        watchdog_tripped=dac.watchdog_tripped,
    )
