"""The bridge core: one cycle per call (time passed in) from sensor frames to D/A frames."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

import can

from hardware_bridge.bridge.config import BRIDGE_NODE, NO_PARTNER, BridgeConfig
from hardware_bridge.bridge.outputs import (
    BridgeDiagnostics,
    BridgeOutputs,
    Float64MultiArrayData,
    JointStateData,
    WrenchStampedData,
)
from hardware_bridge.calibration import (
    LoadCellCalibration,
    TareAccumulator,
    wrench_sums,
)
from hardware_bridge.codec.frames import FrameCodec
from hardware_bridge.codec.layout import BusConfig

#: Opens one bus of the layout; raise can.CanError / OSError when it cannot.
BusFactory = Callable[[BusConfig], can.BusABC]

#: Status bits of the sensor boards and of the D/A acknowledgement.
STATUS_FAULT: Final[int] = 0x01
STATUS_OVERRANGE: Final[int] = 0x02
STATUS_WATCHDOG: Final[int] = 0x04
ACK_OUTPUTS_ENABLED: Final[int] = 0x02
#: DAC_COMMAND status bit0: outputs enabled.
CMD_OUTPUTS_ENABLED: Final[int] = 0x01

#: DAC_ACK lag (frames) from which a warning is raised (the mock and the boards answer
#: the previous cycle's command: lag 0).
_ACK_LAG_WARN: Final[int] = 2

#: Tolerance on scheduled times (float sums of cycle times), s.
_TIME_EPS_S: Final[float] = 1e-9

#: Cycles a bus must run without error before its reopen back-off is reset.
_BACKOFF_RESET_CYCLES: Final[int] = 100


def default_bus_factory(bus: BusConfig) -> can.BusABC:
    """Open a bus with python-can from its layout entry."""
    return can.Bus(**bus.bus_kwargs())


def _wrap(counter_bits: int) -> tuple[int, int]:
    """The mask and half range of a wrapping counter of `counter_bits` bits."""
    return (1 << counter_bits) - 1, 1 << (counter_bits - 1)


def _suffix(signals: Sequence[str], suffix: str) -> str | None:
    found = [s for s in signals if s.endswith(suffix)]
    return found[0] if len(found) == 1 else None


@dataclass
class _Command:
    stamp_s: float
    efforts_nm: list[float]  # in configured joint order
    error: str  # '' when valid


class _BusState:
    __slots__ = (
        'backoff_s',
        'bus',
        'config',
        'good_cycles',
        'reopen_at_s',
        'rx',
        'tx',
        'was_open',
    )

    def __init__(self, config: BusConfig, backoff_s: float) -> None:
        self.config = config
        self.bus: can.BusABC | None = None
        self.reopen_at_s = -math.inf
        self.backoff_s = backoff_s
        self.good_cycles = 0
        self.was_open = False
        self.rx: list[str] = []
        self.tx: list[str] = []


class _RxMessage:
    """Per received message: its board, counter/status signals and what it carries."""

    __slots__ = (
        'board',
        'cells',
        'counter',
        'counter_i',
        'encoders',
        'fresh',
        'heard',
        'name',
        'rejects_in_row',
        'status',
        'status_i',
    )

    def __init__(self, name: str, board: str, counter_i: int | None, status_i: int | None) -> None:
        self.name = name
        self.board = board
        self.counter_i = counter_i  # position of the rolling counter in the value tuple
        self.status_i = status_i
        self.counter: int | None = None
        self.rejects_in_row = 0
        self.status = 0
        self.fresh = 0
        self.heard: int | None = None  # cycle of the last frame taken
        self.cells: list[tuple[int, int]] = []  # (cell index, value position)
        # (joint index, value position, counter mask, half range)
        self.encoders: list[tuple[int, int, int, int]] = []


class _TxMessage:
    """Per sent message: value positions of its DAC codes, counter and status."""

    __slots__ = ('bus_index', 'counter', 'counter_i', 'joints', 'n_values', 'name', 'status_i')

    def __init__(
        self, name: str, bus_index: int, counter_i: int | None, status_i: int | None, n: int
    ) -> None:
        self.name = name
        self.bus_index = bus_index
        self.counter_i = counter_i
        self.status_i = status_i
        self.n_values = n
        self.counter = 0
        self.joints: list[tuple[int, int]] = []  # (joint index, value position)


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
        self.config = config
        self._factory = bus_factory or default_bus_factory
        layout = config.layout
        # A private codec: its decode counters are this bridge's own.
        self._codec = FrameCodec(layout.codec.database, layout.codec.message_names)
        n = len(config.joint_names)
        self._n_joints = n
        self._joint_index = {j: i for i, j in enumerate(config.joint_names)}
        self._joint_set = frozenset(config.joint_names)
        self._buses = [_BusState(b, config.reopen_backoff_initial_s) for b in layout.buses]
        self._opened = False
        self._closed = False

        cell_of = {s: i for i, s in enumerate(config.cell_signals)}
        enc_of = {s: i for i, s in enumerate(config.encoder_signals)}
        dac_of = {s: i for i, s in enumerate(config.dac_signals)}
        self._rx: dict[str, _RxMessage] = {}
        self._tx: list[_TxMessage] = []
        for bi, bus in enumerate(layout.buses):
            for name in bus.messages:
                spec = self._codec.spec(name)
                sigs = spec.signal_names
                counter = _suffix(sigs, '_COUNTER')
                status = _suffix(sigs, '_STATUS')
                idx = {s: k for k, s in enumerate(sigs)}  # position in the value tuples
                counter_i = idx[counter] if counter else None
                status_i = idx[status] if status else None
                if BRIDGE_NODE in spec.senders:
                    tx = _TxMessage(name, bi, counter_i, status_i, len(sigs))
                    tx.joints = [(dac_of[s], idx[s]) for s in sigs if s in dac_of]
                    self._tx.append(tx)
                    self._buses[bi].tx.append(name)
                else:
                    board = spec.senders[0] if spec.senders else name
                    rx = _RxMessage(name, board, counter_i, status_i)
                    rx.cells = [(cell_of[s], idx[s]) for s in sigs if s in cell_of]
                    rx.encoders = [
                        (enc_of[s], idx[s], *_wrap(config.encoders[enc_of[s]].counter_bits))
                        for s in sigs
                        if s in enc_of
                    ]
                    self._rx[name] = rx
                    self._buses[bi].rx.append(name)
        self._rx_list = list(self._rx.values())
        self._boards = sorted({r.board for r in self._rx.values()})
        self._board_heard: dict[str, int | None] = dict.fromkeys(self._boards)
        self._ack = self._rx.get(config.dac_ack_message) if config.dac_ack_message else None
        self._ack_last_i: int | None = None
        self._ack_sat_i: int | None = None
        if self._ack is not None:
            ack_sigs = self._codec.spec(self._ack.name).signal_names
            last_sig = _suffix(ack_sigs, '_LAST_COMMAND')
            sat_sig = _suffix(ack_sigs, '_SATURATED')
            self._ack_last_i = ack_sigs.index(last_sig) if last_sig else None
            self._ack_sat_i = ack_sigs.index(sat_sig) if sat_sig else None

        lc = config.load_cells
        m = len(config.cell_names)
        self._n_cells = m
        self._cal = LoadCellCalibration(lc.newtons_per_count, lc.offset_counts)
        # Until the first A/D frame the counts sit at the offsets, so the (invalid,
        # `sensors_valid` False) outputs read 0 N rather than -offset N.
        self._counts: list[int] = [round(o) for o in lc.offset_counts]
        self._cell_seen = [False] * m
        self._same_run = [0] * m
        self._dead_run = [0] * m
        self._left = [i for i, c in enumerate(config.cell_names) if c.startswith('left_')]
        self._right = [i for i, c in enumerate(config.cell_names) if c.startswith('right_')]
        self._left_tab = tuple((i, lc.x_in_sole_m[i], lc.y_in_sole_m[i]) for i in self._left)
        self._right_tab = tuple((i, lc.x_in_sole_m[i], lc.y_in_sole_m[i]) for i in self._right)
        self._dead_lo = lc.dead_low_counts
        self._dead_hi = lc.dead_high_counts
        self._tare: TareAccumulator | None = None
        self._tare_check_force = True
        self._total_force_n = 0.0  # both feet, last cycle, current calibration
        self._torque_enabled = False  # last cycle
        # what a cell fault names: the cell messages and their boards
        self._cell_sources = tuple(
            sorted({r.name for r in self._rx.values() if r.cells}
                   | {r.board for r in self._rx.values() if r.cells})
        )

        # encoders (EncoderUnwrapper / DifferentiatingFilter inlined for speed; tested equal)
        self._rad_per_count = [c.rad_per_count for c in config.encoders]
        self._zero_rad = [c.zero_offset_rad for c in config.encoders]
        self._last_raw: list[int | None] = [None] * n
        self._unwrapped = [0] * n
        self._max_step = config.max_step_counts
        self._pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t: list[float | None] = [None] * n
        self._vel_dt = [-1.0] * n
        self._vel_a = [0.0] * n
        self._wc = 2.0 * math.pi * config.velocity_cutoff_hz
        self._enc_fresh = [False] * n
        self._enc_heard = [0] * n  # cycle of each joint's last encoder sample
        self._cycle_step = [0] * n
        self._cells_fresh = False
        self._frozen_run = [0] * n
        self._partner_motion = [0] * n
        self._partner_pairs = [
            (j, self._joint_index[p])
            for j, p in enumerate(config.encoder_partners)
            if p != NO_PARTNER
        ]
        self._jump_event: str = ''
        self._dacs = config.dacs
        # (N m per code, torque limit, code min, code max) per joint, for the inline convert
        self._dac_tab = [
            (d.torque_per_code_nm, d.torque_limit_nm, d.code_min, d.code_max) for d in config.dacs
        ]
        self._ready = False

        self._command: _Command | None = None
        self._cycle = 0
        self._shutdown_left: int | None = None  # zero rounds still to deliver
        self._shutdown_cycles = 0  # cycles run since begin_shutdown
        self._shutdown_frames = 0  # zero frames delivered since begin_shutdown
        self._shutdown_error = ''
        self._events: list[str] = []  # warnings raised while receiving

        # diagnostics
        names = list(self._rx)
        self._frames_received = dict.fromkeys(names, 0)
        self._frames_lost = dict.fromkeys(names, 0)
        self._counter_rejects = dict.fromkeys(names, 0)
        self._implausible = dict.fromkeys(names, 0)
        self._missing = dict.fromkeys(names, 0)
        self._late = dict.fromkeys(names, 0)
        self._frames_sent = 0
        self._ignored: dict[str, int] = {}
        self._bus_errors = 0
        self._bus_reopens = 0
        self._last_error = ''
        self._fault_cycles: dict[str, int] = {}
        self._warning_counts: dict[str, int] = {}
        self._active_faults: tuple[str, ...] = ()
        # latching (DESIGN §6): the first fault that zeroed an enabled torque is kept
        self._armed = False  # torque was enabled at least once since start
        self._latched = ''  # the first reason, '' when not latched
        self._reset_requested = False
        self._command_rejects = 0
        self._ack_lag: int | None = None
        self._ack_status = 0
        self._ack_saturated = 0

    # -- public API -----------------------------------------------------------------------

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The configured joints, in output order."""
        return self.config.joint_names

    @property
    def shutdown_complete(self) -> bool:
        """True once the shutdown is over: its zero frames delivered, or given up.

        The zero-torque frames of `shutdown_zero_cycles` cycles must each be sent
        successfully (a cycle whose send failed or whose bus was down does not count).
        After `shutdown_max_cycles` cycles the shutdown gives up: complete, with
        `diagnostics().shutdown_error` saying how many frames could not be delivered.
        """
        return self._shutdown_left == 0 or bool(self._shutdown_error)

    def set_command(
        self, stamp_s: float, names: Sequence[str], efforts_nm: Sequence[float]
    ) -> None:
        """Store the latest joint torque command (checked now, applied by `cycle`).

        A command naming other joints than the configured set, with a length mismatch or a
        non-finite value replaces the previous one as an invalid command: the next cycles
        send zero torque with a `command_invalid` fault until a valid command arrives.

        Args:
            stamp_s: stamp of the sample the command was computed from, s.
            names: joint names (any order, exactly the configured set).
            efforts_nm: torque per named joint, N·m.
        """
        error = ''
        efforts = [0.0] * self._n_joints
        try:
            names = list(names)
            values = [float(v) for v in efforts_nm]
            stamp = float(stamp_s)
        except (TypeError, ValueError) as exc:
            names, values, stamp = [], [], math.nan
            error = f'command_invalid: not numbers ({exc})'
        if not error and not math.isfinite(stamp):
            error = f'command_invalid: stamp {stamp} is not finite'
        if not error and len(names) != len(values):
            error = f'command_invalid: {len(names)} names but {len(values)} efforts'
        if not error and (len(set(names)) != len(names) or set(names) != self._joint_set):
            missing = sorted(self._joint_set - set(names))
            unknown = sorted(set(names) - self._joint_set)
            error = (
                f'command_invalid: joint names {names} are not the configured set '
                f'(missing {missing}, unknown {unknown}, duplicates '
                f'{len(names) != len(set(names))})'
            )
        if not error:
            for name, v in zip(names, values, strict=True):
                if not math.isfinite(v):
                    error = f'command_invalid: effort of {name} is {v}'
                    break
                efforts[self._joint_index[name]] = v
        if error:
            self._command_rejects += 1
        self._command = _Command(stamp if math.isfinite(stamp) else -math.inf, efforts, error)

    @property
    def latched_fault(self) -> str:
        """The first fault that zeroed the torque ('' when not latched)."""
        return self._latched

    def reset_faults(self) -> None:
        """Ask to clear the latched fault (the explicit reset of DESIGN §6).

        Applied by the next `cycle`: if that cycle detects no fault, the latch is cleared
        and torque is enabled again in the same cycle (warning `fault_reset`); if a fault
        is still active the reset is refused (warning `fault_reset_refused`), the latch
        stays and the reset must be asked again once the cause is gone.
        """
        self._reset_requested = True

    def clear_command(self) -> None:
        """Forget the command (the next cycles send zero torque: `command_missing`)."""
        self._command = None

    def rezero_encoders(self) -> None:
        """Make the next encoder sample the new zero of every joint (as at start-up).

        The way out of a persistent `encoder_jump` (e.g. a counter board reset, or an outage
        long enough for a counter to move more than `max_step_counts`): the angles restart
        at their zero offsets, the velocity filters at 0.
        """
        n = self._n_joints
        self._last_raw = [None] * n
        self._unwrapped = [0] * n
        self._pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t = [None] * n
        self._frozen_run = [0] * n
        self._partner_motion = [0] * n
        self._ready = False

    def start_tare(self, n_samples: int | None = None, *, unloaded_confirmed: bool = False
                   ) -> None:
        """Start a tare: average the next `n_samples` load-cell samples into new offsets.

        Only on unloaded, healthy cells: refused while the torque is enabled, while a cell
        fault is active (a `load_cell_*` fault or a fault of a cell frame or its board),
        before every cell was sampled, or while the total measured force (both feet, the
        current calibration) exceeds `load_cells.tare_max_force_n`, which would turn the
        robot's weight into the offsets. The same conditions abort a running tare
        (warning `tare_aborted`, offsets unchanged).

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
        n = self.config.load_cells.tare_samples if n_samples is None else int(n_samples)
        accumulator = TareAccumulator(self._n_cells, n)
        self._tare_check_force = not unloaded_confirmed
        reason = self._tare_refusal(self._active_faults)
        if reason:
            msg = f'tare refused: {reason}'
            raise RuntimeError(msg)
        self._tare = accumulator

    def _tare_refusal(self, faults: Sequence[str]) -> str:
        """Why a tare must not run now ('' when it may)."""
        if self._torque_enabled:
            return 'the torque is enabled (disable the outputs first)'
        for f in faults:
            kind = f.split(':', 1)[0]
            if kind.startswith('load_cell_') or (
                kind != 'fault_latched' and any(s in f for s in self._cell_sources)
            ):
                return f'a load-cell fault is active ({f})'
        if not all(self._cell_seen):
            return 'no sample of every load cell yet'
        limit = self.config.load_cells.tare_max_force_n
        if self._tare_check_force and abs(self._total_force_n) > limit:
            return (
                f'total measured force {self._total_force_n:.1f} N > {limit:.1f} N '
                '(unload the feet, or start_tare(unloaded_confirmed=True) if they are)'
            )
        return ''

    @property
    def tare_active(self) -> bool:
        """True while a tare is collecting samples."""
        return self._tare is not None

    @property
    def offset_counts(self) -> tuple[float, ...]:
        """The current load-cell offsets, counts."""
        return self._cal.offset_counts

    def begin_shutdown(self) -> None:
        """Send zero torque with outputs disabled for `shutdown_zero_cycles` more cycles."""
        if self._shutdown_left is None:
            self._shutdown_left = self.config.shutdown_zero_cycles
            self._shutdown_cycles = 0
            self._shutdown_frames = 0

    def open(self, now_s: float = 0.0) -> None:
        """Open every bus now (a bus that fails is reported and retried with back-off).

        Raises:
            RuntimeError: the bridge was closed (a closed bridge never reopens its buses).
        """
        if self._closed:
            msg = 'BridgeCore is closed: open() / cycle() after close() (make a new core)'
            raise RuntimeError(msg)
        self._opened = True
        for b in self._buses:
            if b.bus is None:
                self._open_bus(b, now_s)

    def close(self) -> None:
        """Close the buses; if the shutdown frames were not all sent, send one zero frame each."""
        if self._opened and not self.shutdown_complete:
            self._send_commands([0] * self._n_joints, enabled=False, now_s=math.nan)
        for b in self._buses:
            if b.bus is not None:
                try:
                    b.bus.shutdown()
                except Exception as exc:  # closing must not raise; report it
                    self._last_error = f'{b.config.name}: shutdown failed: {exc}'
                b.bus = None
        self._closed = True
        self._opened = False

    def __enter__(self) -> BridgeCore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the cycle ------------------------------------------------------------------------

    def cycle(self, now_s: float) -> BridgeOutputs:
        """Run one cycle at time `now_s` and return its outputs.

        Raises:
            ValueError: now_s is not finite (a caller bug; nothing is sent).
            RuntimeError: the bridge was closed.
        """
        if not math.isfinite(now_s):
            msg = f'cycle time {now_s} is not finite'
            raise ValueError(msg)
        if not self._opened:
            self.open(now_s)
        self._cycle += 1
        cyc = self._cycle
        cfg = self.config
        n = self._n_joints
        events = self._events
        events.clear()
        faults: list[str] = []
        rx_list = self._rx_list
        for rx in rx_list:
            rx.fresh = 0
        self._cycle_step = [0] * n
        self._enc_fresh = [False] * n
        self._cells_fresh = False
        self._jump_event = ''

        # 1. receive and apply the frames waiting on every bus
        max_frames = cfg.max_frames_per_cycle
        decode = self._codec.decode_values
        rx_map = self._rx
        take = self._take
        for b in self._buses:
            if b.bus is None:
                if now_s >= b.reopen_at_s - _TIME_EPS_S:
                    self._open_bus(b, now_s)
                if b.bus is None:
                    faults.append(
                        f'bus_down: {b.config.name} (reopen in '
                        f'{max(0.0, b.reopen_at_s - now_s) * 1e3:.0f} ms): {self._last_error}'
                    )
                    continue
            recv = b.bus.recv
            for _ in range(max_frames):  # bounded: a backlog is never read in one cycle
                try:
                    msg = recv(timeout=0.0)
                except (can.CanError, OSError, ValueError) as exc:
                    self._bus_error(b, now_s, 'receive', exc)
                    faults.append(f'bus_error: {b.config.name} receive: {exc}')
                    break
                if msg is None:
                    break
                frame = decode(msg)
                if frame is not None:
                    rx = rx_map.get(frame[0].name)
                    if rx is not None:
                        take(rx, frame[1])
                    else:  # a frame the bridge sends (another sender on the bus): ignored
                        name = frame[0].name
                        self._ignored[name] = self._ignored.get(name, 0) + 1
            else:  # the bound was hit: frames are still waiting, what was read is old
                faults.append(
                    f'rx_backlog: {b.config.name} has more than {max_frames} frames waiting'
                )

        # 2. per-message and per-board checks (strings only built when something is wrong)
        for rx in rx_list:
            if rx.fresh != 1 or rx.status:
                self._check_message(rx, faults)
        silent = cfg.board_silent_cycles
        for board, heard in self._board_heard.items():
            if heard is None:
                if cyc > silent:
                    faults.append(f'board_silent: {board} never heard in {cyc} cycles')
            elif cyc - heard > silent:
                faults.append(f'board_silent: {board} unheard for {cyc - heard} cycles')
        if not self._ready:
            waiting = [
                r.name for r in rx_list if r.counter is None and (r.cells or r.encoders)
            ]
            if waiting or not all(self._cell_seen) or None in self._last_raw:
                faults.append(f'sensors_not_ready: waiting for {waiting}')
            else:
                self._ready = True
        if self._jump_event:
            faults.append(self._jump_event)

        # 3. encoders: angle, velocity (DifferentiatingFilter inlined), frozen counter
        pos = self._pos
        vel = self._vel
        fresh = self._enc_fresh
        step = self._cycle_step
        vel_t = self._vel_t
        vel_dt = self._vel_dt
        vel_a = self._vel_a
        unwrapped = self._unwrapped
        k_rad = self._rad_per_count
        zero = self._zero_rad
        for j in range(n):
            if fresh[j]:
                x = k_rad[j] * unwrapped[j] + zero[j]
                t0 = vel_t[j]
                vel_t[j] = now_s
                if t0 is not None:
                    dt = now_s - t0
                    if dt > 0:
                        if abs(dt - vel_dt[j]) > _TIME_EPS_S:  # exp only when T changes
                            vel_dt[j] = dt
                            vel_a[j] = math.exp(-self._wc * dt)
                        a = vel_a[j]
                        vel[j] = a * vel[j] + (1.0 - a) * (x - pos[j]) / dt
                pos[j] = x
        frozen_n = cfg.encoder_frozen_cycles
        for j, p in self._partner_pairs:
            if fresh[j]:
                if step[j] == 0:
                    self._frozen_run[j] += 1
                    self._partner_motion[j] += abs(step[p])
                else:
                    self._frozen_run[j] = 0
                    self._partner_motion[j] = 0
            if (
                self._frozen_run[j] >= frozen_n
                and self._partner_motion[j] >= cfg.encoder_partner_motion_counts
            ):
                faults.append(
                    f'encoder_frozen: {cfg.joint_names[j]} unchanged for '
                    f'{self._frozen_run[j]} samples while {cfg.joint_names[p]} moved '
                    f'{self._partner_motion[j]} counts'
                )

        # 4. load cells: plausibility, tare, forces, wrenches
        lc = cfg.load_cells
        if max(self._dead_run) >= lc.dead_cycles or max(self._same_run) >= lc.stuck_cycles:
            self._check_cells(faults)
        counts = self._counts
        tare = self._tare
        if tare is not None:
            reason = self._tare_refusal(faults)
            if reason:
                self._tare = tare = None
                events.append(f'tare_aborted: {reason}')
        if self._cells_fresh and tare is not None and self._ready and tare.add(counts):
            self._cal.set_offsets(tare.offsets())
            self._tare = None
            events.append('tare_done: new load-cell offsets stored')
        forces = self._cal.forces_n(counts)
        fz, mx, my = wrench_sums(forces, self._left_tab)
        rfz, rmx, rmy = wrench_sums(forces, self._right_tab)
        sensors_valid = not faults

        # 5. command: check, saturate (DacCalibration.convert inlined), encode, send
        cmd = self._command
        if cmd is None:
            faults.append('command_missing: no command received')
        elif cmd.error:
            faults.append(cmd.error)
        else:
            age = now_s - cmd.stamp_s
            timeout = cfg.command_timeout_s
            if age > timeout:
                faults.append(
                    f'command_stale: age {age * 1e3:.1f} ms > timeout {timeout * 1e3:.1f} ms'
                )
            elif age < -timeout:
                faults.append(f'command_stale: stamp {-age * 1e3:.1f} ms in the future')
        shutting = self._shutdown_left is not None
        if self._reset_requested:
            self._reset_requested = False
            if self._latched and faults:
                events.append(f'fault_reset_refused: still active: {faults[0]}')
            elif self._latched:
                events.append(f'fault_reset: cleared the latched {self._latched}')
                self._latched = ''
        if self._latched:
            faults.append(f'fault_latched: {self._latched}')
        enabled = not faults and not shutting
        if enabled:
            self._armed = True
        if enabled:
            codes = []
            applied = []
            efforts = cmd.efforts_nm  # type: ignore[union-attr]
            for j, (k, lim, cmin, cmax) in enumerate(self._dac_tab):
                t = efforts[j]
                t = lim if t > lim else (-lim if t < -lim else t)
                code = round(t / k)
                code = cmax if code > cmax else (cmin if code < cmin else code)
                codes.append(code)
                applied.append(code * k)
        else:
            codes = [0] * n
            applied = [0.0] * n
        sent_before = self._frames_sent
        send_errors = self._send_commands(codes, enabled=enabled, now_s=now_s)
        if send_errors:
            faults.extend(send_errors)
        # An orderly shutdown is not a fault: its stale command (no one commands any more)
        # must not leave a latched fault behind.
        if faults and self._armed and not self._latched and not shutting:
            self._latched = faults[0]
        if shutting and not self.shutdown_complete:
            self._shutdown_step(self._frames_sent - sent_before)

        # 6. bookkeeping
        reset_backoff = self.config.reopen_backoff_initial_s
        for b in self._buses:
            if b.bus is not None:
                b.good_cycles += 1
                if b.good_cycles == _BACKOFF_RESET_CYCLES:
                    b.backoff_s = reset_backoff
        if faults:
            fc = self._fault_cycles
            for f in faults:
                k = f.split(':', 1)[0]
                fc[k] = fc.get(k, 0) + 1
        if events:
            wcount = self._warning_counts
            for w in events:
                k = w.split(':', 1)[0]
                wcount[k] = wcount.get(k, 0) + 1
        self._active_faults = tuple(faults)
        self._torque_enabled = enabled
        self._total_force_n = fz + rfz

        # A joint whose frame is merely missing this cycle (jitter: a warning) keeps its
        # last position and filtered velocity; once its frame is silent for more than
        # `board_silent_cycles` (a fault, torque zero) it reports velocity 0, so a frozen
        # velocity is never published as live.
        if all(fresh):
            vel_out = tuple(vel)
        else:
            silent_before = self._cycle - cfg.board_silent_cycles
            heard = self._enc_heard
            vel_out = tuple(
                v if f or heard[j] >= silent_before else 0.0
                for j, (v, f) in enumerate(zip(vel, fresh, strict=True))
            )
        return BridgeOutputs(
            now_s,
            JointStateData(now_s, '', cfg.joint_names, tuple(pos), vel_out, tuple(applied)),
            WrenchStampedData(now_s, 'left_sole', (0.0, 0.0, fz), (mx, my, 0.0)),
            WrenchStampedData(now_s, 'right_sole', (0.0, 0.0, rfz), (rmx, rmy, 0.0)),
            Float64MultiArrayData(cfg.cell_names, tuple(forces)),
            sensors_valid,
            enabled,
            tuple(faults),
            tuple(events),
        )

    # -- receive helpers ------------------------------------------------------------------

    def _take(self, rx: _RxMessage, values: tuple[int | float, ...]) -> None:
        """Check one decoded frame (counter, plausibility) and apply all of it or none."""
        ci = rx.counter_i
        if ci is not None:
            c = values[ci]
            last = rx.counter
            if last is not None:
                step = (c - last) % 256
                if step != 1:
                    if step == 0 or step > self.config.max_counter_gap:
                        # A repeat or an older counter (step > 128: a stale, out-of-order
                        # frame) keeps the sequence, unless it happens 3 times in a row;
                        # a jump ahead resynchronises at once (the next frame must follow).
                        rx.rejects_in_row += 1
                        if (step != 0 and step <= 128) or rx.rejects_in_row >= 3:
                            rx.counter = c
                            rx.rejects_in_row = 0
                        self._counter_rejects[rx.name] += 1
                        self._events.append(
                            f'counter_reject: {rx.name} counter {c} after {last} (frame dropped)'
                        )
                        return
                    self._frames_lost[rx.name] += step - 1
                    self._events.append(f'frames_lost: {rx.name} {step - 1} before counter {c}')
            rx.counter = c
            rx.rejects_in_row = 0
        if rx.encoders:
            last_raw = self._last_raw
            steps = []
            for j, s, mask, half in rx.encoders:
                raw = values[s] & mask
                lr = last_raw[j]
                d = 0 if lr is None else ((raw - lr + half) & mask) - half
                if d > self._max_step or d < -self._max_step:
                    self._implausible[rx.name] += 1
                    self._jump_event = (
                        f'encoder_jump: {self.config.joint_names[j]} jumped {d} counts '
                        f'(> {self._max_step}) in {rx.name} (frame dropped)'
                    )
                    return
                steps.append((j, raw, d))
            unwrapped = self._unwrapped
            cstep = self._cycle_step
            efresh = self._enc_fresh
            for j, raw, d in steps:
                last_raw[j] = raw
                unwrapped[j] += d
                cstep[j] += d
                efresh[j] = True
                self._enc_heard[j] = self._cycle
        rx.fresh += 1
        rx.heard = self._cycle
        self._frames_received[rx.name] += 1
        self._board_heard[rx.board] = self._cycle
        if rx.status_i is not None:
            rx.status = values[rx.status_i]
        if rx.cells:
            self._cells_fresh = True
            lo, hi = self._dead_lo, self._dead_hi
            counts = self._counts
            seen = self._cell_seen
            same = self._same_run
            dead = self._dead_run
            for i, s in rx.cells:
                c = values[s]
                same[i] = same[i] + 1 if (seen[i] and c == counts[i]) else 0
                dead[i] = dead[i] + 1 if (c <= lo or c >= hi) else 0
                counts[i] = c
                seen[i] = True
        if rx is self._ack:
            if self._ack_last_i is not None and self._tx and self._frames_sent:
                lag = (self._tx[0].counter - 1 - values[self._ack_last_i]) % 256
                self._ack_lag = lag
                if lag >= _ACK_LAG_WARN:
                    self._events.append(
                        f'dac_ack_lag: the D/A board applies commands {lag} frames behind'
                    )
            if self._ack_sat_i is not None:
                self._ack_saturated = values[self._ack_sat_i]
                if self._ack_saturated:
                    self._events.append(
                        f'dac_saturated: channel mask 0x{self._ack_saturated:02X}'
                    )

    def _check_message(self, rx: _RxMessage, faults: list[str]) -> None:
        events = self._events
        if rx.fresh == 0:
            if rx.counter is not None:
                self._missing[rx.name] += 1
                events.append(f'frame_missing: {rx.name}')
            # Freshness per message: one frame of a board that sends several may stop
            # while the board's other frames keep it "heard" (board_silent misses that).
            cyc = self._cycle
            silent = self.config.board_silent_cycles
            board_heard = self._board_heard[rx.board]
            if board_heard is not None and cyc - board_heard <= silent:
                if rx.heard is None:
                    if cyc > silent:
                        faults.append(f'frame_silent: {rx.name} never heard in {cyc} cycles')
                elif cyc - rx.heard > silent:
                    faults.append(f'frame_silent: {rx.name} unheard for {cyc - rx.heard} cycles')
        elif rx.fresh > 1:
            self._late[rx.name] += rx.fresh - 1
            events.append(f'frames_late: {rx.name} x{rx.fresh} in one cycle')
        st = rx.status
        if rx is self._ack:
            if st & STATUS_FAULT:
                faults.append(f'dac_fault: D/A board status 0x{st:02X}')
            if st & STATUS_WATCHDOG:
                events.append(f'dac_watchdog: D/A board status 0x{st:02X}')
        elif st:
            if st & STATUS_FAULT:
                faults.append(f'board_fault: {rx.board} status 0x{st:02X} in {rx.name}')
            if st & STATUS_OVERRANGE:
                events.append(f'board_overrange: {rx.board} in {rx.name}')
            if st & STATUS_WATCHDOG:
                events.append(f'board_watchdog: {rx.board} in {rx.name}')

    def _check_cells(self, faults: list[str]) -> None:
        lc = self.config.load_cells
        names = self.config.cell_names
        same = self._same_run
        for i in range(self._n_cells):
            if self._dead_run[i] >= lc.dead_cycles:
                faults.append(
                    f'load_cell_dead: {names[i]} at {self._counts[i]} counts '
                    f'for {self._dead_run[i]} samples'
                )
            if same[i] >= lc.stuck_cycles:
                others = min(same[k] for k in range(self._n_cells) if k != i)
                if others < lc.stuck_cycles:
                    faults.append(
                        f'load_cell_stuck: {names[i]} frozen at {self._counts[i]} counts '
                        f'for {same[i]} samples while other cells vary'
                    )

    # -- send / bus helpers ---------------------------------------------------------------

    def _shutdown_step(self, sent: int) -> None:
        """Count a shutdown cycle: a zero round only when all its frames were sent."""
        self._shutdown_cycles += 1
        self._shutdown_frames += sent
        if sent == len(self._tx):
            self._shutdown_left -= 1  # type: ignore[operator]
        if self._shutdown_left and self._shutdown_cycles >= self.config.shutdown_max_cycles:
            need = self.config.shutdown_zero_cycles * len(self._tx)
            self._shutdown_error = (
                f'shutdown gave up after {self._shutdown_cycles} cycles: '
                f'{self._shutdown_left} of {self.config.shutdown_zero_cycles} zero-torque '
                f'cycles not delivered ({self._shutdown_frames} frames sent, {need} needed)'
                f'; last error: {self._last_error or "none"}'
            )

    def _send_commands(self, codes: list[int], *, enabled: bool, now_s: float) -> list[str]:
        errors = []
        encode = self._codec.encode_values
        status = CMD_OUTPUTS_ENABLED if enabled else 0
        for tx in self._tx:
            b = self._buses[tx.bus_index]
            values = [0] * tx.n_values
            for j, k in tx.joints:
                values[k] = codes[j]
            if tx.counter_i is not None:
                values[tx.counter_i] = tx.counter
            if tx.status_i is not None:
                values[tx.status_i] = status
            msg = encode(tx.name, values)
            if b.bus is None:
                continue
            try:
                b.bus.send(msg, timeout=0.0)
            except (can.CanError, OSError, ValueError) as exc:
                errors.append(f'bus_error: {b.config.name} send {tx.name}: {exc}')
                self._bus_error(b, now_s, f'send {tx.name}', exc)
                continue
            self._frames_sent += 1
            tx.counter = (tx.counter + 1) % 256
        return errors

    def _open_bus(self, b: _BusState, now_s: float) -> None:
        try:
            b.bus = self._factory(b.config)
        except (can.CanError, OSError, ValueError) as exc:
            self._bus_error(b, now_s, 'open', exc)
            return
        b.good_cycles = 0
        if b.was_open:
            self._bus_reopens += 1
        b.was_open = True

    def _bus_error(self, b: _BusState, now_s: float, op: str, exc: BaseException) -> None:
        self._bus_errors += 1
        self._last_error = f'{b.config.name}: {op} failed: {type(exc).__name__}: {exc}'
        if b.bus is not None:
            try:
                b.bus.shutdown()
            except Exception as close_exc:  # a dead bus may fail to close; keep going
                self._last_error += f' (and shutdown failed: {close_exc})'
            b.bus = None
        b.reopen_at_s = (now_s if math.isfinite(now_s) else 0.0) + b.backoff_s
        b.backoff_s = min(2.0 * b.backoff_s, self.config.reopen_backoff_max_s)
        b.good_cycles = 0

    # -- diagnostics ----------------------------------------------------------------------

    def diagnostics(self) -> BridgeDiagnostics:
        """Return a snapshot of the counters and state (plain data)."""
        counters = self._codec.counters
        return BridgeDiagnostics(
            cycles=self._cycle,
            decode=counters.as_dict(),
            last_decode_error=counters.last_error,
            frames_received=dict(self._frames_received),
            frames_lost=dict(self._frames_lost),
            counter_rejects=dict(self._counter_rejects),
            implausible_frames=dict(self._implausible),
            cycles_without_frame=dict(self._missing),
            late_frames=dict(self._late),
            frames_sent=self._frames_sent,
            ignored_frames=dict(self._ignored),
            bus_errors=self._bus_errors,
            bus_reopens=self._bus_reopens,
            buses_up={b.config.name: b.bus is not None for b in self._buses},
            last_error=self._last_error,
            fault_cycles=dict(self._fault_cycles),
            warning_counts=dict(self._warning_counts),
            active_faults=self._active_faults,
            latched_fault=self._latched,
            shutdown_frames_sent=self._shutdown_frames,
            shutdown_error=self._shutdown_error,
            command_rejects=self._command_rejects,
            dac_ack_lag=self._ack_lag,
            dac_saturated_mask=self._ack_saturated,
            tare_active=self._tare is not None,
            offset_counts=self._cal.offset_counts,
        )

    def bus_backoff_s(self, bus_name: str) -> float:
        """The current reopen back-off of a bus, s (doubles per error, reset after a good run).

        Raises:
            KeyError: unknown bus.
        """
        for b in self._buses:
            if b.config.name == bus_name:
                return b.backoff_s
        msg = f'no bus {bus_name!r}'
        raise KeyError(msg)
