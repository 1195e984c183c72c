"""The bridge's outputs and diagnostics as plain data, field for field like the ROS messages."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(slots=True)
class JointStateData:
    """Maps 1:1 onto sensor_msgs/JointState.

    Attributes:
        stamp_s: header.stamp, the sample time, s.
        frame_id: header.frame_id ('' for joint states).
        name: joint names.
        position: joint angles, rad.
        velocity: filtered joint velocities, rad/s.
        effort: applied (saturated, quantised) joint torques, N·m.
    """

    stamp_s: float
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


@dataclass(slots=True)
class WrenchStampedData:
    """Maps 1:1 onto geometry_msgs/WrenchStamped.

    Attributes:
        stamp_s: header.stamp, s.
        frame_id: header.frame_id ('left_sole' / 'right_sole').
        force: wrench.force (x, y, z), N (x = y = 0: the cells measure Fz only).
        torque: wrench.torque (x, y, z) about the sole centre, N·m (z = 0).
    """

    stamp_s: float
    frame_id: str
    force: tuple[float, float, float]
    torque: tuple[float, float, float]


@dataclass(slots=True)
class Float64MultiArrayData:
    """Maps onto std_msgs/Float64MultiArray.

    `biped_common.messages.float64_multi_array` writes one dimension of size and
    stride len(data), its label the comma-joined cell names, `data_offset` 0.

    Attributes:
        labels: the cell names.
        data: the calibrated cell forces, N.
    """

    labels: tuple[str, ...]
    data: tuple[float, ...]


@dataclass(slots=True)
class BridgeOutputs:
    """Everything one bridge cycle produces.

    Attributes:
        stamp_s: the sample time (the `now_s` of the cycle), s.
        joint_state: for `joint_states`.
        left_wrench: for `left_foot/wrench`.
        right_wrench: for `right_foot/wrench`.
        load_cells: for `load_cells`.
        sensors_valid: every sensor frame received and no sensor fault.
        torque_enabled: the D/A outputs were enabled with the command's torques this cycle.
        faults: active faults (each 'kind: detail'); any fault -> zero torque. Once a
            fault zeroed an enabled torque it is latched: `fault_latched: <first reason>`
            is listed (and the torque kept at zero) until `reset_faults()`.
        warnings: things reported this cycle that do not zero the torque.
    """

    stamp_s: float
    joint_state: JointStateData
    left_wrench: WrenchStampedData
    right_wrench: WrenchStampedData
    load_cells: Float64MultiArrayData
    sensors_valid: bool
    torque_enabled: bool
    faults: tuple[str, ...]
    warnings: tuple[str, ...]

    def fault_kinds(self) -> set[str]:
        """The kinds (text before ':') of the active faults."""
        return {f.split(':', 1)[0] for f in self.faults}

    def warning_kinds(self) -> set[str]:
        """The kinds of this cycle's warnings."""
        return {w.split(':', 1)[0] for w in self.warnings}


@dataclass(slots=True)
class BridgeDiagnostics:
    """Counters and state for the `/diagnostics` publisher.

    Attributes:
        cycles: cycles run.
        decode: codec counts per kind (decoded, unknown_id, wrong_length, ...).
        last_decode_error: reason of the last rejected frame.
        frames_received: decoded frames per message.
        frames_lost: frames missing from the rolling counter sequence, per message.
        counter_rejects: frames rejected for an implausible rolling counter, per message.
        implausible_frames: frames rejected by a plausibility check (encoder jump).
        cycles_without_frame: cycles in which a message did not arrive, per message.
        late_frames: extra frames of a message arriving in one cycle, per message.
        frames_sent: frames sent.
        ignored_frames: frames of messages the bridge itself sends, received from another
            sender on the bus (e.g. a second commander), per message: never used, and
            each cycle that receives one reports the fault `foreign_command`.
        bus_errors: python-can errors (send, receive, open).
        bus_reopens: successful reopens.
        buses_up: bus name -> open.
        last_error: text of the last python-can error ('' if none).
        fault_cycles: cycles each fault kind was active.
        warning_counts: occurrences of each warning kind.
        active_faults: faults of the last cycle.
        command_rejects: commands refused by `set_command` checks.
        dac_ack_lag: our last command counter minus the D/A board's last applied one
            (mod 256), None before any ack.
        dac_saturated_mask: the D/A board's last saturated-channel mask.
        tare_active: a tare is collecting samples.
        offset_counts: current load-cell offsets.
        latched_fault: the first fault that zeroed the torque, kept until
            `reset_faults()` ('' when not latched).
        shutdown_frames_sent: zero-torque frames delivered since `begin_shutdown()`.
        shutdown_error: why the shutdown gave up without delivering its zero frames
            ('' when delivered or not shutting down).
        close_zero_sent: `close()` delivered its zero-torque frames (True), could not
            (False), or was not called on an opened core (None).
        close_error: why `close()` could not deliver them ('' otherwise).
        clock_stalls: cycles whose `now_s` did not advance (fault `clock_stalled`).
        late_cycles: cycles that came a period or more late (`cycle_late`, a warning up to
            the command timeout, a fault beyond).
        late_max_missed_periods: the most periods one late cycle missed.
        dac_ack_mismatches: D/A acknowledgements that disagreed with what was sent
            (fault `dac_ack_mismatch`).
    """

    cycles: int
    decode: dict[str, int]
    last_decode_error: str
    frames_received: dict[str, int]
    frames_lost: dict[str, int]
    counter_rejects: dict[str, int]
    implausible_frames: dict[str, int]
    cycles_without_frame: dict[str, int]
    late_frames: dict[str, int]
    frames_sent: int
    ignored_frames: dict[str, int]
    bus_errors: int
    bus_reopens: int
    buses_up: dict[str, bool]
    last_error: str
    fault_cycles: dict[str, int]
    warning_counts: dict[str, int]
    active_faults: tuple[str, ...]
    command_rejects: int
    dac_ack_lag: int | None
    dac_saturated_mask: int
    tare_active: bool
    offset_counts: tuple[float, ...] = field(default=())
    latched_fault: str = ''
    shutdown_frames_sent: int = 0
    shutdown_error: str = ''
    close_zero_sent: bool | None = None
    close_error: str = ''
    clock_stalls: int = 0
    late_cycles: int = 0
    late_max_missed_periods: int = 0
    dac_ack_mismatches: int = 0
