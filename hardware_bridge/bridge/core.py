"""The bridge core: one cycle per call (time passed in) from sensor frames to D/A frames.

`BridgeCore` is the public face; the cycle runs through its stages in this order, one
module each (read them in this order):

1. `decode` - the clock, the frames on the buses, counters, per-message and per-board checks;
   the frames' values go to `encoder_checks` (plausibility, angles, velocities, the dead
   encoder check) and `cell_checks` (dead, stuck and frozen cells, the tare, the wrenches);
2. `command` - the command guard: the stored command missing, invalid or stale;
3. `latch` - the fault latch: a held fault, the reset, the latch of the first fault;
4. `dac_stage` - the D/A conversion (`calibration/dac.py`), or zero codes in a faulted cycle;
5. `send` - encode and send the D/A frames, and check the D/A board's acknowledgement.

`buses` opens, reopens and closes the buses for stages 1 and 5; `frames` describes the
layout's messages for them.

Why this module stays one (about 545 lines, a third of them the docstrings of its 35 public
calls): it is the facade of the bridge's 1 kHz cycle, whose stages already live apart; what
is left here is the cycle's call order and the state the stages share, which a mixin split
would only scatter (the long explanations are in docs/hardware-bridge.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from biped_common.faults import Fault
from hardware_bridge.bridge.buses import (
    SEND_FAILS_BEFORE_REOPEN,
    Buses,
    BusFactory,
    default_bus_factory,
)
from hardware_bridge.bridge.cell_checks import CellStage
from hardware_bridge.bridge.command import CommandStage
from hardware_bridge.bridge.config import BridgeConfig
from hardware_bridge.bridge.dac_stage import DacStage
from hardware_bridge.bridge.decode import Decoder
from hardware_bridge.bridge.encoder_checks import EncoderStage
from hardware_bridge.bridge.frames import layout_messages
from hardware_bridge.bridge.latch import FaultLatch
from hardware_bridge.bridge.outputs import (
    BridgeDiagnostics,
    BridgeOutputs,
    Float64MultiArrayData,
    JointStateData,
    WrenchStampedData,
)
from hardware_bridge.bridge.send import ACK_LAG_FAULT, AckCheck, Sender
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord
from hardware_bridge.codec.frames import FrameCodec

#: What `_receive` leaves for `_transmit`: now, faults, sensors valid, positions,
#: velocities, the two wrenches, the cells and the total vertical force.
_Pending = tuple[float, list[Fault], bool, tuple[float, ...], tuple[float, ...],
                 WrenchStampedData, WrenchStampedData, Float64MultiArrayData, float]

#: Re-exported: the thresholds callers (tests, tools) name through the core.
__all__ = ['ACK_LAG_FAULT', 'SEND_FAILS_BEFORE_REOPEN', 'BridgeCore', 'BusFactory',
           'default_bus_factory']


class BridgeCore:
    """The hardware bridge, driven one cycle per call with the time passed in.

    No thread, no sleep, no wall clock: `cycle(now_s)` receives (non-blocking) and decodes
    the frames waiting on the buses, calibrates, computes the outputs, checks the latest
    command, saturates, encodes and sends the D/A frame(s). Buses are opened lazily on the
    first cycle through `bus_factory` and reopened with exponential back-off after a
    python-can error. Call `begin_shutdown()` then keep cycling until `shutdown_complete`
    (zero-torque frames with outputs disabled), then `close()`.

    Args:
        config: the validated configuration (`load_bridge_config`).
        bus_factory: opens one bus of the layout (default: `can.Bus(**bus.bus_kwargs())`).
    """

    def __init__(self, config: BridgeConfig, bus_factory: BusFactory | None = None) -> None:
        self._config = config
        layout = config.layout
        # A private codec: its decode counters are this bridge's own.
        self._codec = FrameCodec(layout.codec.database, layout.codec.message_names)
        self._n_joints = len(config.joint_names)
        self._buses = Buses(layout.buses, bus_factory or default_bus_factory,
                            config.reopen_backoff_initial_s, config.reopen_backoff_max_s)
        self._opened = False
        self._closed = False
        rx, tx = layout_messages(config, self._codec, self._buses.states)
        self._events: list[str] = []  # this cycle's warnings, shared by the stages
        # the stages, in the order of the cycle
        self._encoders = EncoderStage(config)
        self._cells = CellStage(config, list(rx.values()))
        self._sender = Sender(config, self._codec, self._buses, tx)
        ack = rx.get(config.dac_ack_message) if config.dac_ack_message else None
        self._ack = AckCheck(config, self._codec, ack, self._sender, self._events)
        self._decoder = Decoder(config, self._codec, self._buses, rx, self._encoders,
                                self._cells, self._ack, self._events)
        self._commands = CommandStage(config)
        self._latch = FaultLatch()
        self._dac = DacStage(config.dacs)

        self._transmits = 0  # cycles whose transmit ran (a command's age counts from them)
        # receive's results awaiting transmit (None: no cycle half-way)
        self._pending: _Pending | None = None
        self._torque_enabled = False  # last cycle
        self._active_faults: tuple[Fault, ...] = ()
        self._fault_cycles: dict[str, int] = {}
        self._warning_counts: dict[str, int] = {}
        self._close_sent: bool | None = None
        self._close_error = ''

    # -- public API -----------------------------------------------------------------------

    @property
    def config(self) -> BridgeConfig:
        """The configuration the stages read.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".
        """
        return self._config

    @config.setter
    def config(self, config: BridgeConfig) -> None:
        self._config = config
        for stage in (self._decoder, self._encoders, self._cells, self._commands,
                      self._sender):
            stage.config = config
        self._buses.backoff_initial_s = config.reopen_backoff_initial_s
        self._buses.backoff_max_s = config.reopen_backoff_max_s

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The configured joints, in output order."""
        return self.config.joint_names

    @property
    def shutdown_complete(self) -> bool:
        """True once the shutdown is over: its zero frames delivered, or given up.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".
        """
        return self._sender.shutdown_complete

    def set_command(
        self, stamp_s: float, names: Sequence[str], efforts_nm: Sequence[float]
    ) -> None:
        """Store the latest joint torque command (checked now, applied by the next transmit).

        Never raises (a bad command is stored as invalid). In detail:
        docs/hardware-bridge.md, "BridgeCore's calls".

        Args:
            stamp_s: stamp of the sample the command was computed from, s.
            names: joint names (any order, exactly the configured set).
            efforts_nm: torque per named joint, N·m.
        """
        self._commands.set_command(stamp_s, names, efforts_nm, self._transmits)

    @property
    def latched_fault(self) -> Fault | str:
        """The first fault that zeroed the torque (a `Fault`; '' when not latched)."""
        return self._latch.latched or ''

    def reset_faults(self) -> None:
        """Ask to clear the latched fault (the operator's explicit reset).

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".
        """
        self._latch.request_reset()

    def hold_fault(self, reason: Fault | str) -> None:
        """Hold a fault the caller found (e.g. its controller reports FAULT); '' releases it.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Raises:
            ValueError: `reason` is not a string, or does not start with `kind:` ('' releases).
        """
        self._latch.hold(reason)

    @property
    def held_fault(self) -> Fault | str:
        """The fault held by `hold_fault` ('' when none)."""
        return self._latch.held or ''

    def clear_command(self) -> None:
        """Forget the command (the next cycles send zero torque: `command_missing`)."""
        self._commands.command = None

    def rezero_encoders(self) -> None:
        """Make the next encoder sample the new zero of every joint (as at start-up).

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Raises:
            RuntimeError: the torque is enabled (moving the angles under a running
                controller would make it jump); disable the outputs first. Or a
                `receive` awaits its `transmit` (whose command used the old zero).
        """
        if self._torque_enabled:
            msg = 'rezero refused: the torque is enabled (disable the outputs first)'
            raise RuntimeError(msg)
        if self._pending is not None:
            msg = 'rezero refused: between receive() and transmit() (call it between cycles)'
            raise RuntimeError(msg)
        self._encoders.rezero()
        self._decoder.ready = False

    def start_tare(self, n_samples: int | None = None, *, unloaded_confirmed: bool = False
                   ) -> None:
        """Start a tare: average the next `n_samples` load-cell samples into new offsets.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Args:
            n_samples: samples to average (default `load_cells.tare_samples`).
            unloaded_confirmed: the operator confirms the feet carry nothing (e.g. the first
                tare of new cells, whose real zero is far from the configured offsets so
                that the unloaded robot reads more than `tare_max_force_n`): skips the
                force check only; torque and cell-fault checks still apply.

        Raises:
            ValueError: n_samples < 1.
            RuntimeError: the tare is refused (the reason is in the message).
        """
        self._cells.start_tare(n_samples, unloaded_confirmed, self._active_faults,
                               self._torque_enabled)

    @property
    def tare_active(self) -> bool:
        """True while a tare is collecting samples."""
        return self._cells.tare is not None

    @property
    def offset_counts(self) -> tuple[float, ...]:
        """The current load-cell offsets, counts."""
        return self._cells.cal.offset_counts

    @property
    def newtons_per_count(self) -> tuple[float, ...]:
        """The current load-cell gains, N/count."""
        return self._cells.cal.newtons_per_count

    # -- known-weight scale calibration ---------------------------------------------------

    def start_scale_stance(self, mass_kg: float,
                           cell_positions_in_base_m: Sequence[tuple[float, float]],
                           cop_in_base_m: Sequence[float] | None = None,
                           n_samples: int | None = None) -> None:
        """Average the next `n_samples` samples of a still stance, then solve the gains.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Args:
            mass_kg: the total mass on the cells, kg.
            cell_positions_in_base_m: (x, y) of each cell in base_footprint, m.
            cop_in_base_m: the stance's known CoP (x, y) in base_footprint, m; None: unknown.
            n_samples: samples to average (default `load_cells.tare_samples`).

        Raises:
            ValueError: a bad mass, CoP, positions or sample count.
            RuntimeError: refused now (the reason is in the message).
        """
        self._cells.start_stance(mass_kg, cell_positions_in_base_m, cop_in_base_m, n_samples,
                                 self._active_faults, self._torque_enabled)

    def clear_stances(self) -> int:
        """Forget the stances kept for the next solve; return how many there were."""
        return self._cells.clear_stances()

    @property
    def scale_stance_active(self) -> bool:
        """True while a stance is collecting samples."""
        return self._cells.stance is not None

    @property
    def scale_stances(self) -> int:
        """Stances kept for the next solve."""
        return self._cells.stances_kept

    @property
    def scale_status(self) -> str:
        """The last scale calibration's outcome ('' before any)."""
        return self._cells.scale_status

    @property
    def calibration_record(self) -> LoadCellCalibrationRecord:
        """The calibration in use (the configured one until a tare, a scale or a file)."""
        return self._cells.calibration_record

    @property
    def calibration_revision(self) -> int:
        """Incremented by every change of the calibration in use (tare, scale, set)."""
        return self._cells.calibration_revision

    def set_calibration(self, record: LoadCellCalibrationRecord) -> None:
        """Use a stored calibration (a file's): its gains and offsets, from the next sample.

        Raises:
            ValueError: other cells than the bridge's.
            RuntimeError: the torque is enabled, or a tare or a stance is running.
        """
        self._cells.set_calibration(record, self._torque_enabled)

    def begin_shutdown(self) -> None:
        """Send zero torque with outputs disabled for `shutdown_zero_cycles` more cycles."""
        self._sender.begin_shutdown()

    def open(self, now_s: float = 0.0) -> None:
        """Open every bus now (a bus that fails is reported and retried with back-off).

        Raises:
            RuntimeError: the bridge was closed (a closed bridge never reopens its buses).
        """
        if self._closed:
            msg = 'BridgeCore is closed: open() / cycle() after close() (make a new core)'
            raise RuntimeError(msg)
        self._opened = True
        for b in self._buses.states:
            if b.bus is None:
                self._buses.open(b, now_s)

    def close(self) -> bool | None:
        """Send one round of zero-torque frames (outputs disabled), then close the buses.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Returns:
            True if every zero frame went out, False if one could not be sent, None if the
            core was never opened (nothing was ever sent) or was already closed.
        """
        if self._closed:
            return None
        sent: bool | None = None
        if self._opened:
            sent, self._close_error = self._sender.close_round(self._n_joints)
        for b in self._buses.states:
            self._buses.shutdown(b)
        self._pending = None  # a receive without its transmit: nothing of it is sent
        self._closed = True
        self._opened = False
        self._close_sent = sent
        return sent

    def __enter__(self) -> BridgeCore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the cycle ------------------------------------------------------------------------

    def cycle(self, now_s: float) -> BridgeOutputs:
        """Run one cycle at time `now_s` and return its outputs: `receive` then `transmit`.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Raises:
            ValueError: now_s is not finite (a caller bug; nothing is sent).
            RuntimeError: the bridge was closed, or a `receive` awaits its `transmit`.
        """
        self._receive(now_s)
        return self._transmit()

    def receive(self, now_s: float) -> BridgeOutputs:
        """First half of a cycle at `now_s`: receive, decode, check the sensors, calibrate.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Raises:
            ValueError: now_s is not finite (a caller bug; nothing is sent).
            RuntimeError: the bridge was closed, or the previous `receive` awaits its
                `transmit`.
        """
        self._receive(now_s)
        p = self._pending
        assert p is not None  # set by _receive
        faults = tuple(p[1])
        listing = self._latch.listing
        if listing is not None:
            faults += (listing,)
        cfg = self._config  # (the property's value, without its call)
        now_s = p[0]
        return BridgeOutputs(
            now_s,
            JointStateData(now_s, '', cfg.joint_names, p[3], p[4], (0.0,) * self._n_joints),
            p[5], p[6], p[7], p[2], False, faults, tuple(self._events),
        )

    def transmit(self) -> BridgeOutputs:
        """Second half of the cycle begun by `receive`: check the command, send, report.

        In detail: docs/hardware-bridge.md, "BridgeCore's calls".

        Returns:
            The cycle's final outputs, the same as `cycle` returns: receive's sensor
            fields, `faults` = receive's faults then the command, latch and send faults,
            `warnings` with the reset warnings appended, `torque_enabled` and the efforts
            of what was sent (False and zero in any faulted cycle).

        Raises:
            RuntimeError: no `receive` awaits its `transmit`.
        """
        if self._pending is None:
            msg = 'transmit() without a receive() before it (or twice for one receive)'
            raise RuntimeError(msg)
        return self._transmit()

    def _receive(self, now_s: float) -> None:
        """Stage 1: read, decode, check and calibrate; what `_transmit` needs in `_pending`."""
        if self._pending is not None:
            msg = 'receive() / cycle() while a receive() awaits its transmit()'
            raise RuntimeError(msg)
        if not math.isfinite(now_s):
            msg = f'cycle time {now_s} is not finite'
            raise ValueError(msg)
        if not self._opened:
            self.open(now_s)
        self._events.clear()
        faults: list[Fault] = []
        decoder = self._decoder
        decoder.begin(now_s, faults)  # the clock: stalled, late
        decoder.read(now_s, faults)  # the frames on every bus, their counters and values
        decoder.check(faults)  # per message and board: silent, status, not ready
        self._encoders.update(now_s, faults)  # angles, velocities, a frozen encoder
        cells = self._cells
        cells.check(faults)  # dead, stuck, frozen cells
        cells.tare_step(faults, self._torque_enabled, decoder.ready, self._events)
        cells.stance_step(faults, self._torque_enabled, decoder.ready, self._events)
        forces, (fz, mx, my), (rfz, rmx, rmy) = cells.wrenches()
        self._pending = (
            now_s, faults, not faults, tuple(self._encoders.pos), self._encoders.velocities(),
            WrenchStampedData(now_s, 'left_sole', (0.0, 0.0, fz), (mx, my, 0.0)),
            WrenchStampedData(now_s, 'right_sole', (0.0, 0.0, rfz), (rmx, rmy, 0.0)),
            Float64MultiArrayData(self._config.cell_names, tuple(forces)),
            fz + rfz,
        )

    def _transmit(self) -> BridgeOutputs:
        """Stages 2-5 of the cycle `_receive` began: command, latch, D/A, send; bookkeeping."""
        pending = self._pending
        assert pending is not None  # set by _receive
        now_s, faults, sensors_valid, pos, vel_out, left, right, cells, total = pending
        self._pending = None
        cyc = self._decoder.cycle
        events = self._events
        sender = self._sender
        fault = self._commands.check(now_s, cyc)  # 2. the command guard
        if fault is not None:
            faults.append(fault)
        shutting = sender.shutdown_left is not None
        enabled = self._latch.apply(faults, events, shutting)  # 3. held fault, reset, latch
        if enabled:  # 4. the D/A conversion
            codes, applied = self._dac.convert(self._commands.command.efforts_nm)  # type: ignore[union-attr]
        else:
            codes, applied = self._dac.zero()
        sent_before = sender.frames_sent
        send_errors = sender.send_round(codes, enabled=enabled, now_s=now_s)  # 5. send
        if send_errors:
            faults.extend(send_errors)
            if enabled:
                # A frame of this round failed: the round's frames already out (classic
                # layout: DAC_COMMAND_A before a failed _B) are superseded at once by zero
                # frames with the outputs disabled, on every command id; the cycle reports
                # the fault with the torque disabled.
                enabled = False
                codes, applied = self._dac.zero()
                faults.extend(sender.send_round(codes, enabled=False, now_s=now_s))
        self._latch.latch(faults, shutting)
        if shutting and not sender.shutdown_complete:
            sender.shutdown_step(sender.frames_sent - sent_before)
        self._buses.end_cycle(now_s)
        if faults:
            fc = self._fault_cycles
            for f in faults:
                k = f.list_label
                fc[k] = fc.get(k, 0) + 1
        if events:
            wcount = self._warning_counts
            for w in events:
                k = w.split(':', 1)[0]
                wcount[k] = wcount.get(k, 0) + 1
        self._active_faults = tuple(faults)
        self._torque_enabled = enabled
        self._cells.total_force_n = total
        self._transmits = cyc
        return BridgeOutputs(
            now_s,
            JointStateData(now_s, '', self._config.joint_names, pos, vel_out, tuple(applied)),
            left,
            right,
            cells,
            sensors_valid,
            enabled,
            tuple(faults),
            tuple(events),
        )

    # -- diagnostics ----------------------------------------------------------------------

    def diagnostics(self) -> BridgeDiagnostics:
        """Return a snapshot of the counters and state (plain data)."""
        counters = self._codec.counters
        dec = self._decoder
        buses = self._buses
        sender = self._sender
        ack = self._ack
        return BridgeDiagnostics(
            cycles=dec.cycle,
            decode=counters.as_dict(),
            last_decode_error=counters.last_error,
            frames_received=dict(dec.frames_received),
            frames_lost=dict(dec.frames_lost),
            counter_rejects=dict(dec.counter_rejects),
            implausible_frames=dict(self._encoders.implausible),
            cycles_without_frame=dict(dec.missing),
            late_frames=dict(dec.late),
            frames_sent=sender.frames_sent,
            ignored_frames=dict(dec.ignored),
            bus_errors=buses.errors,
            bus_reopens=buses.reopens,
            buses_up={b.config.name: b.bus is not None for b in buses.states},
            last_error=buses.last_error,
            fault_cycles=dict(self._fault_cycles),
            warning_counts=dict(self._warning_counts),
            active_faults=self._active_faults,
            latched_fault=self._latch.latched or '',
            shutdown_frames_sent=sender.shutdown_frames,
            shutdown_error=sender.shutdown_error,
            close_zero_sent=self._close_sent,
            close_error=self._close_error,
            clock_stalls=dec.clock_stalls,
            late_cycles=dec.late_cycles,
            late_max_missed_periods=dec.late_max_missed,
            dac_ack_mismatches=ack.mismatches,
            command_rejects=self._commands.rejects,
            dac_ack_lag=ack.lag,
            dac_saturated_mask=ack.saturated,
            tare_active=self._cells.tare is not None,
            offset_counts=self._cells.cal.offset_counts,
        )

    def bus_backoff_s(self, bus_name: str) -> float:
        """The current reopen back-off of a bus, s (doubles per error, reset after a good run).

        Raises:
            KeyError: unknown bus.
        """
        return self._buses.backoff_s(bus_name)
