"""ControlCycle: the 1 kHz control cycle, written once for every driver (no ROS).

One `step(now_s)` is one period of the robot's loop:

    (simulated boards) -> bus read + BridgeCore.receive -> CopEstimator.update
    -> controller_faults -> BalanceSupervisor.update -> CommandHandover.hand_over
    -> BridgeCore.transmit (D/A write) -> (simulated boards of the next period)

A sample's command is written in the sample's own period. The requests that touch the cores
(start, stop, reset, tare, gains, estimator configuration) are methods called between steps;
each returns None when accepted or the refusal's reason.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final, NamedTuple

from balance_controller.cop_estimator import CopEstimate, CopEstimator, CopEstimatorConfig
from balance_controller.supervisor import (
    RESET_WINDOW_CYCLES,
    BalanceSupervisor,
    CommandHandover,
    SupervisorCommand,
    controller_faults,
)
from balance_controller.supervisor.inputs import supervisor_inputs
from hardware_bridge.bridge import BridgeCore, BridgeOutputs
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord
from hardware_bridge.calibration.scale import cell_positions_in_base_m

#: Where the simulated boards run in a cycle: before the bus read (their frames of this
#: period, then the read), after the D/A write (their frames wait on the bus for the next
#: read, as real boards' do), or not at all (real boards, or none).
BOARDS_BEFORE_READ: Final[str] = 'before_read'
BOARDS_AFTER_WRITE: Final[str] = 'after_write'
BOARDS_NONE: Final[str] = 'none'
BOARDS_PLACEMENTS: Final[tuple[str, ...]] = (BOARDS_BEFORE_READ, BOARDS_AFTER_WRITE,
                                             BOARDS_NONE)

#: Timed stages of a cycle (`ControlCycle.stage_ns` keys, in cycle order).
CYCLE_STAGES: Final[tuple[str, ...]] = ('boards', 'bridge', 'estimator', 'balance')


class CycleRecord(NamedTuple):
    """What one cycle did (plain references, nothing copied).

    Attributes:
        now_s: the cycle's time (its deadline), s.
        read_s: the bus read's stamp, s (the sample's stamp).
        out: the bridge's final outputs (`transmit`: what was sent, the cycle's faults).
        est: the CoP estimate.
        cmd: the supervisor's command of this sample.
    """

    now_s: float
    read_s: float
    out: BridgeOutputs
    est: CopEstimate
    cmd: SupervisorCommand


class ControlCycle:
    """The control cycle of the robot: bridge, estimator, supervisor, hand-over, one place.

    The cores are single-threaded: call `step` and the request methods from one thread (the
    cycle's), or between steps.

    Args:
        bridge: the bridge core (opened by `open`).
        estimator: the CoP estimator.
        supervisor: the balance supervisor.
        boards: runs the simulated boards up to a time, s (e.g. `Rig.mock_cycle`); None:
            none.
        boards_at: where `boards` runs (`BOARDS_PLACEMENTS`).
        boards_catch_up: with boards before the read, runs the periods they sent between
            `now_s` and a later read stamp (`Rig.mock_catch_up`); None: none.
        clock: the read stamp after boards that ran before the read (e.g. time.monotonic:
            the boards' own time is not the PC's latency); None: the read is stamped
            `now_s` (simulated time, or no boards before the read).
        reset_window_cycles: cycles a reset asks the bridge to clear its latch.
        stage_clock: with stage timing, an integer ns clock (time.perf_counter_ns) whose
            deltas add up in `stage_ns`; None: no timing.
        on_close: called by `close` after the bridge is closed (e.g. the mock's buses).
        after_write: called with the cycle's record right after the D/A write, before the
            boards that run after it (a driver's bookkeeping: latency, hand-off of the
            sample with the mock's truth of that sample); None: nothing.

    Raises:
        ValueError: a bad `boards_at`, or boards without a placement.
    """

    def __init__(self, bridge: BridgeCore, estimator: CopEstimator,
                 supervisor: BalanceSupervisor, *,
                 boards: Callable[[float], object] | None = None,
                 boards_at: str = BOARDS_BEFORE_READ,
                 boards_catch_up: Callable[[float], object] | None = None,
                 clock: Callable[[], float] | None = None,
                 reset_window_cycles: int = RESET_WINDOW_CYCLES,
                 stage_clock: Callable[[], int] | None = None,
                 on_close: Callable[[], object] | None = None,
                 after_write: Callable[[CycleRecord], object] | None = None) -> None:
        if boards_at not in BOARDS_PLACEMENTS:
            msg = f'boards_at must be one of {BOARDS_PLACEMENTS}, got {boards_at!r}'
            raise ValueError(msg)
        self.bridge = bridge
        self.estimator = estimator
        self.supervisor = supervisor
        self.boards = boards
        self.boards_at = boards_at if boards is not None else BOARDS_NONE
        self.boards_catch_up = boards_catch_up if boards is not None else None
        self.clock = clock
        self.period_s = 1.0 / bridge.config.loop_rate_hz
        self.cell_names = tuple(bridge.config.cell_names)
        self.handover = CommandHandover(reset_window_cycles)
        self.cycles = 0
        self.last: CycleRecord | None = None
        self.timed = stage_clock is not None
        # without timing `int` (int() is 0): a C call, no Python frame per stage boundary
        self._stage_clock = stage_clock or int
        self.stage_ns = dict.fromkeys(CYCLE_STAGES, 0)
        self._on_close = on_close
        self.after_write = after_write
        self._closed = False

    # -- life cycle ---------------------------------------------------------------------

    def open(self, now_s: float = 0.0) -> None:
        """Open the bridge's buses."""
        self.bridge.open(now_s)

    def close(self) -> None:
        """Close the bridge (its last zero frames), then `on_close` (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.bridge.close()
        finally:
            if self._on_close is not None:
                self._on_close()

    # -- the cycle ----------------------------------------------------------------------

    def step(self, now_s: float) -> CycleRecord:
        """Run one period at `now_s`; return its record.

        If the estimator, the supervisor or the hand-over raises, the cycle is finished at
        zero torque (the command withdrawn, the D/A frames sent) and the error re-raised,
        so that the bridge is never left between its read and its write.
        """
        bridge = self.bridge
        tick = self._stage_clock
        c0 = tick()
        self.handover.before_receive(bridge)
        at = self.boards_at
        if at == BOARDS_BEFORE_READ:
            self.boards(now_s)  # type: ignore[misc]
            clock = self.clock
            read_s = now_s if clock is None else clock()
            if self.boards_catch_up is not None and read_s - now_s >= self.period_s:
                # the thread stalled between the boards and the read (a loaded machine):
                # real boards kept sending, so their frames of the stall are on the bus
                # now, for this late read, not for the next cycle's, which is on time and
                # would take their counter jump for a second sender's
                self.boards_catch_up(read_s)
        else:
            read_s = now_s
        c1 = tick()
        sample = bridge.receive(read_s)
        c2 = tick()
        try:
            lw, rw = sample.left_wrench, sample.right_wrench
            est = self.estimator.update(sample.stamp_s,
                                        (lw.force[2], lw.torque[0], lw.torque[1]),
                                        (rw.force[2], rw.torque[0], rw.torque[1]))
            c3 = tick()
            js = sample.joint_state
            cmd = self.supervisor.update(read_s, supervisor_inputs(
                sample.stamp_s, js.name, js.position, js.velocity, est, self.cell_names,
                sample.load_cells.data, sample.sensors_valid,
                controller_faults(sample.faults)))
            self.handover.hand_over(bridge, cmd)
        except BaseException:
            bridge.clear_command()
            bridge.transmit()
            raise
        c4 = tick()
        out = bridge.transmit()
        c5 = tick()
        record = self.last = CycleRecord(now_s, read_s, out, est, cmd)
        if self.after_write is not None:
            self.after_write(record)
        if at == BOARDS_AFTER_WRITE:
            # the boards' frames of the next period, on the bus before its deadline
            self.boards(now_s + self.period_s)  # type: ignore[misc]
        if self.timed:
            c6 = tick()
            st = self.stage_ns
            st['boards'] += (c1 - c0) + (c6 - c5)
            st['bridge'] += (c2 - c1) + (c5 - c4)
            st['estimator'] += c3 - c2
            st['balance'] += c4 - c3
        self.cycles += 1
        return record

    # -- requests (between steps) -------------------------------------------------------

    def start(self) -> str | None:
        """Arm INIT -> HOLD (``auto_start=False``); None = accepted, else why not."""
        return self.supervisor.start()

    def stop(self, reason: str = 'estop requested', now_s: float | None = None) -> None:
        """E-stop: the supervisor's ESTOP (latched), the command withdrawn now, no reset.

        Always accepted (returns None).
        """
        self.supervisor.stop(reason, now_s)
        self.handover.cancel()
        self.bridge.clear_command()  # (before the next read: its D/A frames carry zero)

    def reset(self) -> str | None:
        """The operator's reset: the supervisor to INIT, then the bridge's latch.

        Returns:
            None when accepted (the reset protocol begins: see `CommandHandover`), else the
            supervisor's reason (nothing is changed).
        """
        reason = self.supervisor.reset()
        if reason is None:
            self.handover.begin_reset()
        return reason

    def reset_bridge(self) -> None:
        """The bridge's own reset: the reset protocol without a supervisor reset.

        Always accepted (returns None): the latch clears only if no fault is active, the
        controller's missing command included (a supervisor in FAULT / ESTOP keeps it).
        """
        self.handover.begin_reset()

    def tare(self) -> str | None:
        """Start a load-cell tare; None = started, else the bridge's refusal."""
        try:
            self.bridge.start_tare()
        except (RuntimeError, ValueError) as exc:
            return str(exc)
        return None

    def calibrate_scale(self, mass_kg: float, cop_in_base_m: tuple[float, float] | None = None,
                        n_samples: int | None = None) -> str | None:
        """Start a known-weight stance of the scale calibration (`BridgeCore.start_scale_stance`).

        The cells' positions in base_footprint are the estimator's (its soles and cells).
        Refused while the supervisor holds or balances (the torque is on, or comes on with
        its next command). None = started (the outcome is in `bridge.scale_status` once
        the samples are in), else the refusal's reason.
        """
        running = self._torque_refusal('scale calibration')
        if running:
            return running
        est = self.estimator.config
        lc = self.bridge.config.load_cells
        try:
            positions = cell_positions_in_base_m(self.cell_names, lc.x_in_sole_m,
                                                 lc.y_in_sole_m, est.left_sole_in_base_m,
                                                 est.right_sole_in_base_m)
            self.bridge.start_scale_stance(mass_kg, positions, cop_in_base_m, n_samples)
        except (RuntimeError, ValueError, TypeError) as exc:
            return str(exc)
        return None

    def set_calibration(self, record: LoadCellCalibrationRecord) -> str | None:
        """Use a stored load-cell calibration; None = accepted, else the refusal's reason."""
        running = self._torque_refusal('calibration')
        if running:
            return running
        try:
            self.bridge.set_calibration(record)
        except (RuntimeError, ValueError) as exc:
            return str(exc)
        return None

    def _torque_refusal(self, what: str) -> str:
        """Why a calibration must wait: the supervisor commands torque ('' if it does not)."""
        state = str(self.supervisor.state)
        if state in ('hold', 'balance'):
            return (f'{what} refused: the torque is enabled (the balance controller is in '
                    f'{state}: ~/stop, then ~/reset to INIT with auto_start false)')
        return ''

    def set_gains(self, plane: str, **gains: object) -> str | None:
        """Change a plane's gains (`BalanceSupervisor.set_gains`); None = accepted."""
        return self.supervisor.set_gains(plane, **gains)

    def set_estimator_config(self, config: CopEstimatorConfig) -> str | None:
        """Replace the estimator by one of `config` (validated); None = accepted."""
        if config is self.estimator.config:
            return None
        try:
            self.estimator = CopEstimator(config)
        except (TypeError, ValueError) as exc:
            return str(exc)
        return None
