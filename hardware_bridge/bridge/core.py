"""The bridge core: one cycle per call (time passed in) from sensor frames to D/A frames."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final, cast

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
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord, utc_now_iso
from hardware_bridge.calibration.scale import ScaleCalibrationError, Stance, solve_scale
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

#: DAC_ACK lag (frames) from which it is a fault (`dac_ack_mismatch`): the D/A board's
#: own watchdog (10 ms) zeroes its outputs by then, so the board is not following us.
ACK_LAG_FAULT: Final[int] = 10

#: Consecutive cycles with a failed send on a bus (its sockets kept open and the zero
#: frames retried every cycle) after which the bus is closed and reopened with back-off.
#: 10 cycles: the D/A board's watchdog (10 ms) has zeroed the outputs by then.
SEND_FAILS_BEFORE_REOPEN: Final[int] = 10

#: Tolerance on scheduled times (float sums of cycle times), s.
_TIME_EPS_S: Final[float] = 1e-9

#: Tolerance on a step limit computed from a float number of sample periods, counts.
_PERIOD_EPS: Final[float] = 1e-6

#: Rejected encoder samples in a row from which a joint is "off track" (an offset, not a
#: spike): only a frame that jumps back within the joint's reach is accepted again.
OFFSET_FRAMES: Final[int] = 3

#: A repeated or older rolling counter keeps the sequence unless it happens this many
#: times in a row (then the sequence is resynchronised to the new counter).
RESYNC_REJECTS: Final[int] = 3

#: Cycles a bus must run without error before its reopen back-off is reset.
_BACKOFF_RESET_CYCLES: Final[int] = 100


def default_bus_factory(bus: BusConfig) -> can.BusABC:
    """Open a bus with python-can from its layout entry."""
    return can.Bus(**bus.bus_kwargs())  # type: ignore[arg-type]  # python-can checks them


def _wrap(counter_bits: int) -> tuple[int, int]:
    """The mask and half range of a wrapping counter of `counter_bits` bits."""
    return (1 << counter_bits) - 1, 1 << (counter_bits - 1)


def _suffix(signals: Sequence[str], suffix: str) -> str | None:
    found = [s for s in signals if s.endswith(suffix)]
    return found[0] if len(found) == 1 else None


#: What `_receive` leaves for `_transmit`: now, faults, sensors valid, positions,
#: velocities, the two wrenches, the cells and the total vertical force.
_Pending = tuple[float, list[str], bool, tuple[float, ...], tuple[float, ...],
                 WrenchStampedData, WrenchStampedData, Float64MultiArrayData, float]


@dataclass
class _Command:
    stamp_s: float
    efforts_nm: list[float]  # in configured joint order
    error: str  # '' when valid
    cycle: int = 0  # cycles transmitted when it was set


def _real(value: object) -> float | None:
    """`value` as a float if it is a finite real number (not a bool), else None."""
    if type(value) is float:  # the common case, first
        return value if math.isfinite(value) else None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None  # str, None, complex, numpy.bool_, Decimal ...
    try:
        x = float(value)
    except (OverflowError, TypeError, ValueError):  # 10**400
        return None
    return x if math.isfinite(x) else None


def _safe_repr(value: object, limit: int = 80) -> str:
    """`repr(value)` for a message, cut to `limit` characters; never raises.

    An int beyond Python's digit limit (10**5000) raises ValueError in repr, and any object's
    __repr__ may raise: the message then names the type.
    """
    try:
        text = repr(value)
    except Exception:  # the int digit limit, a broken __repr__
        return f'<{type(value).__name__} that cannot be shown>'
    return text if len(text) <= limit else text[:limit - 3] + '...'


class _BusState:
    __slots__ = (
        'backoff_s',
        'bus',
        'config',
        'good_cycles',
        'reopen_at_s',
        'rx',
        'rx_failed',
        'send_fail_run',
        'send_failed',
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
        self.rx_failed = False  # a receive failed this cycle: closed after the send
        self.send_failed = False  # a send failed this cycle
        self.send_fail_run = 0  # consecutive cycles with a failed send


class _RxMessage:
    """Per received message: its board, counter/status signals and what it carries."""

    __slots__ = (
        'alarm_mask',
        'board',
        'cells',
        'counter',
        'counter_i',
        'encoders',
        'fresh',
        'heard',
        'heard_s',
        'heard_seq',
        'late_gap',
        'name',
        'reject_cycles',
        'rejects_in_row',
        'seq',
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
        self.reject_cycles: list[int] = []  # distinct cycles of the last counter rejects
        self.status = 0
        # the status bits `_check_message` reports (the D/A ack's 0x02 is its enable bit)
        self.alarm_mask = STATUS_FAULT | STATUS_OVERRANGE | STATUS_WATCHDOG
        self.fresh = 0
        # in a late cycle, until its first frame: the largest counter step that is frames
        # the board sent while the PC was late (0: not late, the normal counter check)
        self.late_gap = 0
        self.heard: int | None = None  # cycle of the last frame taken
        # frames the board sent (by its rolling counter, lost ones included) up to the last
        # one that passed the counter check; its value when the last frame was taken, and
        # the stamp (now_s) of that cycle
        self.seq = 0
        self.heard_seq = 0
        self.heard_s: float | None = None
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
        self._joint_order = tuple(config.joint_names)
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
        if self._ack is not None:
            self._ack.alarm_mask = STATUS_FAULT | STATUS_WATCHDOG
        self._ack_last_i: int | None = None
        self._ack_sat_i: int | None = None
        if self._ack is not None:
            ack_sigs = self._codec.spec(self._ack.name).signal_names
            last_sig = _suffix(ack_sigs, '_LAST_COMMAND')
            sat_sig = _suffix(ack_sigs, '_SATURATED')
            self._ack_last_i = ack_sigs.index(last_sig) if last_sig else None
            self._ack_sat_i = ack_sigs.index(sat_sig) if sat_sig else None
        # The enable bit sent with each counter of the first D/A frame (what DAC_ACK's
        # LAST_COMMAND names); None: not sent in the last 128 frames.
        self._sent_enabled: list[bool | None] = [None] * 256
        self._sent_codes: list[list[int] | None] = [None] * 256  # ... and the codes
        # each DAC channel's converter range (DACACK_SATURATED bit k: channel k at an end)
        self._dac_rails = []
        for sig in config.dac_signals:
            owner = next(m for m in layout.codec.message_names
                         if sig in self._codec.spec(m).signal_names)
            signal = next(x for x in self._codec.spec(owner).signals if x.name == sig)
            self._dac_rails.append((signal.raw_min, signal.raw_max))
        self._ack_fault = ''  # this cycle's DAC_ACK mismatch ('' if none)
        self._ack_lag_only = False  # ... and it is only the lag (old acks of a backlog?)
        self._late_at = 0  # the cycle of the last late cycle
        self._ack_mismatches = 0
        self._conflicts: list[str] = []  # this cycle's counter_conflict faults
        self._foreign: dict[str, int] = {}  # this cycle's frames on ids the bridge sends
        self._last_now_s: float | None = None
        self._clock_stalls = 0
        self._late_cycles = 0  # cycles that came late (a period or more missed)
        self._late_max_missed = 0  # the most periods one late cycle missed
        self._late_missed = 0  # periods this cycle missed (0: on time)
        self._close_sent: bool | None = None
        self._close_error = ''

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
        # rail zones of the dead check (a cell at or beyond them counts as at the rail)
        self._dead_lo = lc.dead_low_counts + lc.rail_margin_counts
        self._dead_hi = lc.dead_high_counts - lc.rail_margin_counts
        self._cell_msgs = [r for r in self._rx.values() if r.cells]
        self._tare: TareAccumulator | None = None
        self._tare_check_force = True
        # known-weight scale calibration: the stance being averaged, its request, the
        # stances kept for the solve, the calibration in use and its revision
        self._stance: TareAccumulator | None = None
        self._stance_request: tuple[float, tuple[float, float] | None,
                                    tuple[tuple[float, float], ...]] | None = None
        self._stances: list[Stance] = []
        #: The calibration in use (the configured one until a tare, a scale or a file).
        self.calibration_record = LoadCellCalibrationRecord(
            tuple(config.cell_names), tuple(lc.newtons_per_count), tuple(lc.offset_counts))
        #: Incremented by every change of the calibration in use (tare, scale, set).
        self.calibration_revision = 0
        #: The last scale calibration's outcome ('' before any).
        self.scale_status = ''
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
        self._max_step = list(config.max_step_counts)
        self._pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t: list[float | None] = [None] * n
        self._vel_dt = [-1.0] * n
        self._vel_a = [0.0] * n
        self._wc = 2.0 * math.pi * config.velocity_cutoff_hz
        self._enc_fresh = [False] * n
        self._enc_heard = [0] * n  # cycle of each joint's last encoder sample
        self._off_run = [0] * n  # consecutive rejected (implausible) samples per joint
        self._any_off = False  # some joint has rejected samples (the slow path)
        self._rej_raw = [0] * n  # raw counts of the last rejected sample
        self._rej_cycle = [0] * n  # ... and its cycle
        self._rej_seq = [0] * n  # ... its message's frame sequence number
        self._rej_s = [0.0] * n  # ... and the stamp of its cycle
        self._rate_hz = config.loop_rate_hz
        self._cycle_step = [0] * n
        self._cells_fresh = False
        self._frozen_run = [0] * n
        # the partner's lowest / highest unwrapped counts since the joint's last change
        self._partner_lo = [0] * n
        self._partner_hi = [0] * n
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
        self._timeout_cycles = config.command_timeout_cycles
        self._timeout_hi_s = config.command_timeout_s + _TIME_EPS_S
        # a cycle this long after the previous one missed a period: `cycle_late`
        self._late_after_s = 1.5 / config.loop_rate_hz

        self._command: _Command | None = None
        self._cycle = 0  # cycles begun (receive)
        self._transmits = 0  # cycles whose transmit ran (a command's age counts from them)
        # receive's results awaiting transmit (None: no cycle half-way)
        self._pending: _Pending | None = None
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
        # latching (docs/hardware-bridge.md): the first fault that zeroed an enabled torque is kept
        self._armed = False  # torque was enabled at least once since start
        self._latched = ''  # the first reason, '' when not latched
        self._reset_requested = False
        self._external = ''  # a fault the caller holds (hold_fault), '' when none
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
        """Store the latest joint torque command (checked now, applied by the next transmit).

        The next transmit is `cycle`'s, or, set between `receive` and `transmit`, this
        cycle's (its D/A frames go out in the period of the sample they were computed from).

        A command naming other joints than the configured set, with a length mismatch, or
        with an effort or stamp that is not a finite real number (a bool, a string, None,
        a complex, an int too large for a float, NaN, inf) replaces the previous one as an
        invalid command: the next cycles send zero torque with a `command_invalid` fault
        until a valid command arrives. Never raises.

        A valid command is used by the next `config.command_timeout_cycles` cycles at most
        (5 at 1 kHz and 5 ms: counted in cycles, so the count does not depend on the float
        rounding of absolute times) and only while its stamp is at most
        `command_timeout_s` old. The cycles count from the last transmit before the call:
        set between `receive` and `transmit`, the command's first cycle is that one.

        Args:
            stamp_s: stamp of the sample the command was computed from, s.
            names: joint names (any order, exactly the configured set).
            efforts_nm: torque per named joint, N·m.
        """
        stamp = _real(stamp_s)
        try:  # names' elements compare themselves: an array's or a foreign __eq__ may raise
            fast = (type(names) is tuple and names == self._joint_order and stamp is not None
                    and type(efforts_nm) in (tuple, list))
        except Exception:  # the full check below names what is wrong
            fast = False
        if fast and stamp is not None:
            # the common case (the in-process supervisor): the configured order, floats;
            # anything else takes the full check below
            efforts = list(efforts_nm)
            if len(efforts) == self._n_joints:
                isfinite = math.isfinite
                for v in efforts:
                    if type(v) is not float or not isfinite(v):
                        break
                else:
                    self._command = _Command(stamp, efforts, '', self._transmits)
                    return
        error = ''
        efforts = [0.0] * self._n_joints
        try:
            names = list(names)
            raw = list(efforts_nm)
            name_set = set(names)
        except Exception as exc:  # not iterables, unhashable names ...
            names, raw, name_set = [], [], set()
            error = f'command_invalid: names / efforts are not sequences ({exc})'
        if not error and stamp is None:
            error = f'command_invalid: stamp {_safe_repr(stamp_s)} is not a finite real number'
        if not error and len(names) != len(raw):
            error = f'command_invalid: {len(names)} names but {len(raw)} efforts'
        if not error and (len(name_set) != len(names) or name_set != self._joint_set):
            missing = sorted(self._joint_set - name_set, key=str)
            try:
                unknown = _safe_repr(sorted(name_set - self._joint_set, key=str), 400)
            except Exception:  # str() of a name raises (an int beyond the digit limit)
                unknown = '<names that cannot be shown>'
            error = (
                f'command_invalid: joint names {_safe_repr(names, 400)} are not the configured '
                f'set (missing {missing}, unknown {unknown}, duplicates '
                f'{len(names) != len(name_set)})'
            )
        if not error:
            index = self._joint_index
            for name, v in zip(names, raw, strict=True):
                x = _real(v)
                if x is None:
                    error = (f'command_invalid: effort of {name} is {_safe_repr(v)}, not a finite '
                             'real number')
                    break
                efforts[index[name]] = x
        if error:
            self._command_rejects += 1
        self._command = _Command(-math.inf if stamp is None or error else stamp, efforts,
                                 error, self._transmits)

    @property
    def latched_fault(self) -> str:
        """The first fault that zeroed the torque ('' when not latched)."""
        return self._latched

    def reset_faults(self) -> None:
        """Ask to clear the latched fault (the operator's explicit reset).

        Applied by the next transmit (`cycle`'s or `transmit`'s): if that cycle detects no
        fault, the latch is cleared and torque is enabled again in the same cycle (warning
        `fault_reset`); if a fault is still active the reset is refused (warning
        `fault_reset_refused`), the latch stays and the reset must be asked again once the
        cause is gone.
        """
        self._reset_requested = True

    def hold_fault(self, reason: str) -> None:
        """Hold a fault the caller found (e.g. its controller reports FAULT); '' releases it.

        While held, every transmit sends zero torque with the outputs disabled and reports
        `reason` as a fault (latched like any other once the torque was enabled; a release
        does not clear the latch: `reset_faults()` does). Takes effect at the next transmit.

        Raises:
            ValueError: `reason` is not a string, or does not start with `kind:` ('' releases).
        """
        if not isinstance(reason, str) or (reason and ':' not in reason):
            msg = f"hold_fault reason must be '' or 'kind: text', got {_safe_repr(reason)}"
            raise ValueError(msg)
        self._external = reason

    @property
    def held_fault(self) -> str:
        """The fault held by `hold_fault` ('' when none)."""
        return self._external

    def clear_command(self) -> None:
        """Forget the command (the next cycles send zero torque: `command_missing`)."""
        self._command = None

    def rezero_encoders(self) -> None:
        """Make the next encoder sample the new zero of every joint (as at start-up).

        For a counter board that restarted (its counts no longer relate to the old zero):
        the angles restart at their zero offsets, the velocity filters at 0. Not needed
        after a spike or an outage: the step limit grows with the sample periods since a
        joint's last accepted sample, so the true counts are accepted again by themselves.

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
        n = self._n_joints
        self._last_raw = [None] * n
        self._unwrapped = [0] * n
        self._pos = list(self._zero_rad)
        self._vel = [0.0] * n
        self._vel_t = [None] * n
        self._frozen_run = [0] * n
        self._partner_lo = [0] * n
        self._partner_hi = [0] * n
        self._off_run = [0] * n
        self._any_off = False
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

    @property
    def newtons_per_count(self) -> tuple[float, ...]:
        """The current load-cell gains, N/count."""
        return self._cal.newtons_per_count

    # -- known-weight scale calibration ---------------------------------------------------

    def start_scale_stance(self, mass_kg: float,
                           cell_positions_in_base_m: Sequence[tuple[float, float]],
                           cop_in_base_m: Sequence[float] | None = None,
                           n_samples: int | None = None) -> None:
        """Average the next `n_samples` samples of a still stance, then solve the gains.

        The robot stands still on its cells with the torque off, `mass_kg` on them
        (hardware_bridge.calibration.scale: what one stance identifies). When the samples
        are in, the stance joins the ones kept and the gains are solved from all of them:
        applied if identified (the stances are then cleared), else kept for the next
        stance, the reason in `scale_status` and a `scale_calibration_failed` warning.
        Refused, and aborted, as a tare is (torque on, a cell fault, a cell not sampled
        yet) and while a tare runs or the measured load is far from `mass_kg`.

        Args:
            mass_kg: the total mass on the cells, kg.
            cell_positions_in_base_m: (x, y) of each cell in base_footprint, m.
            cop_in_base_m: the stance's known CoP (x, y) in base_footprint, m; None: unknown.
            n_samples: samples to average (default `load_cells.tare_samples`).

        Raises:
            ValueError: a bad mass, CoP, positions or sample count.
            RuntimeError: refused now (the reason is in the message).
        """
        if isinstance(mass_kg, bool) or not isinstance(mass_kg, numbers.Real) or not (
                math.isfinite(mass_kg) and mass_kg > 0.0):
            msg = f'scale calibration needs the mass on the cells > 0 kg, got {mass_kg!r}'
            raise ValueError(msg)
        positions = tuple((float(x), float(y)) for x, y in cell_positions_in_base_m)
        if len(positions) != self._n_cells:
            msg = f'{len(positions)} cell positions for {self._n_cells} cells'
            raise ValueError(msg)
        cop = None
        if cop_in_base_m is not None and len(cop_in_base_m) > 0:
            cop = tuple(float(v) for v in cop_in_base_m)
            if len(cop) != 2 or not all(math.isfinite(v) for v in cop):
                msg = f'the known CoP must be two finite numbers (x, y) in m, got {cop!r}'
                raise ValueError(msg)
        n = self.config.load_cells.tare_samples if n_samples is None else int(n_samples)
        accumulator = TareAccumulator(self._n_cells, n)
        request = (float(mass_kg), cop, positions)
        self._stance_request = request
        reason = self._stance_refusal(self._active_faults)
        if reason:
            msg = f'scale calibration refused: {reason}'
            raise RuntimeError(msg)
        self._stance = accumulator
        self.scale_status = f'collecting {n} samples of a stance with {mass_kg:g} kg'

    def clear_stances(self) -> int:
        """Forget the stances kept for the next solve; return how many there were."""
        n = len(self._stances)
        self._stances.clear()
        return n

    @property
    def scale_stance_active(self) -> bool:
        """True while a stance is collecting samples."""
        return self._stance is not None

    @property
    def scale_stances(self) -> int:
        """Stances kept for the next solve."""
        return len(self._stances)

    def set_calibration(self, record: LoadCellCalibrationRecord) -> None:
        """Use a stored calibration (a file's): its gains and offsets, from the next sample.

        Raises:
            ValueError: other cells than the bridge's.
            RuntimeError: the torque is enabled, or a tare or a stance is running.
        """
        if tuple(record.cell_names) != tuple(self.config.cell_names):
            msg = (f'calibration cells {list(record.cell_names)} are not the bridge\'s '
                   f'{list(self.config.cell_names)} (in order)')
            raise ValueError(msg)
        if self._torque_enabled:
            msg = 'calibration refused: the torque is enabled (disable the outputs first)'
            raise RuntimeError(msg)
        if self._tare is not None or self._stance is not None:
            msg = 'calibration refused: a tare or a scale stance is running'
            raise RuntimeError(msg)
        self._cal = LoadCellCalibration(record.newtons_per_count, record.offset_counts)
        self.calibration_record = record
        self.calibration_revision += 1

    def _stance_refusal(self, faults: Sequence[str]) -> str:
        """Why a scale stance must not run now ('' when it may)."""
        if self._tare is not None:
            return 'a tare is running'
        check, self._tare_check_force = self._tare_check_force, False
        try:
            reason = self._tare_refusal(faults)  # torque, cell faults, cells seen
        finally:
            self._tare_check_force = check
        if reason:
            return reason
        req = self._stance_request
        if req is not None:
            weight = req[0] * 9.80665
            if not 0.5 * weight <= self._total_force_n <= 1.5 * weight:
                return (f'the measured load {self._total_force_n:.1f} N is not the weight of '
                        f'{req[0]:g} kg ({weight:.1f} N) within 50 % (robot on its feet? '
                        'tared?)')
        return ''

    def _finish_stance(self, accumulator: TareAccumulator) -> str:
        """A stance is in: keep it, solve, apply if identified; the event's text."""
        assert self._stance_request is not None
        mass, cop, positions = self._stance_request
        self._stances.append(Stance(accumulator.offsets(), mass, cop, accumulator.count))
        cal = self._cal
        try:
            sol = solve_scale(self._stances, cal.newtons_per_count, cal.offset_counts,
                              positions)
        except ScaleCalibrationError as exc:
            self.scale_status = f'not applied ({len(self._stances)} stance(s) kept): {exc}'
            return f'scale_calibration_failed: {exc}'
        self._cal = LoadCellCalibration(sol.newtons_per_count, cal.offset_counts)
        self._stances.clear()
        self._calibration_changed('scale', {
            'mass_kg': mass, 'known_cop_in_base_m': list(cop) if cop else None,
            'stances': sol.stances, 'rank': sol.rank, 'unknowns': sol.unknowns,
            'residual_rms_n': sol.residual_rms_n, 'relative_change': list(sol.relative_change),
            'samples': accumulator.count})
        change = max(abs(u - 1.0) for u in sol.relative_change)
        self.scale_status = (f'applied: gains from {sol.stances} stance(s), largest change '
                             f'{change:.2%}, residual {sol.residual_rms_n:.3g} N')
        return f'scale_calibration_done: {self.scale_status}'

    def _calibration_changed(self, method: str, details: dict) -> None:
        self.calibration_record = LoadCellCalibrationRecord(
            tuple(self.config.cell_names), self._cal.newtons_per_count, self._cal.offset_counts,
            utc_now_iso(), method, details)
        self.calibration_revision += 1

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

    def close(self) -> bool | None:
        """Send one round of zero-torque frames (outputs disabled), then close the buses.

        The zero frames are always tried, also after a completed shutdown and during a
        reopen back-off (a closed bus is opened once more for them, ignoring the
        back-off). Never raises for a bus error: the outcome is returned and kept in
        `diagnostics().close_zero_sent` / `close_error`.

        Returns:
            True if every zero frame went out, False if one could not be sent, None if the
            core was never opened (nothing was ever sent) or was already closed.
        """
        if self._closed:
            return None
        sent: bool | None = None
        if self._opened:
            for b in self._buses:
                if b.bus is None:
                    self._open_bus(b, math.nan)
            before = self._frames_sent
            errors = self._send_round([0] * self._n_joints, enabled=False, now_s=math.nan)
            sent = not errors and self._frames_sent - before == len(self._tx)
            if not sent:
                down = [b.config.name for b in self._buses if b.bus is None]
                self._close_error = '; '.join(errors) or f'bus(es) {down} could not be opened'
        for b in self._buses:
            self._shutdown_bus(b)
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

        The D/A frames carry the command stored before the call (the previous cycle's).
        No exception raised by a bus (python-can, OS or any other error of its `recv` /
        `send` / factory) escapes: it is reported as a fault and the outputs are returned.
        A `now_s` not later than the previous cycle's is the fault `clock_stalled`.

        Raises:
            ValueError: now_s is not finite (a caller bug; nothing is sent).
            RuntimeError: the bridge was closed, or a `receive` awaits its `transmit`.
        """
        self._receive(now_s)
        return self._transmit()

    def receive(self, now_s: float) -> BridgeOutputs:
        """First half of a cycle at `now_s`: receive, decode, check the sensors, calibrate.

        Nothing is sent: `transmit()` must follow, after the command of this very sample
        was stored (`set_command` / `clear_command`), to check it and send its D/A frames
        in the same period. `cycle(now_s)` is exactly `receive(now_s)` then `transmit()`.

        The returned outputs are provisional, for the controller: the sensor fields are
        final, `faults` holds the faults found so far plus `fault_latched: <reason>` if a
        latch is held from earlier cycles (`transmit` may still clear it by a pending
        `reset_faults()`), `torque_enabled` is False and the efforts are zero (the outputs
        are not decided yet). Publish the outputs `transmit()` returns instead.

        Raises:
            ValueError: now_s is not finite (a caller bug; nothing is sent).
            RuntimeError: the bridge was closed, or the previous `receive` awaits its
                `transmit`.
        """
        self._receive(now_s)
        p = self._pending
        assert p is not None  # set by _receive
        faults = tuple(p[1])
        if self._latched:
            faults += (f'fault_latched: {self._latched}',)
        cfg = self.config
        now_s = p[0]
        return BridgeOutputs(
            now_s,
            JointStateData(now_s, '', cfg.joint_names, p[3], p[4], (0.0,) * self._n_joints),
            p[5], p[6], p[7], p[2], False, faults, tuple(self._events),
        )

    def transmit(self) -> BridgeOutputs:
        """Second half of the cycle begun by `receive`: check the command, send, report.

        Checks the latest command (missing, invalid, `command_timeout_cycles` / stamp age),
        the latch and its reset, saturates, encodes and sends the D/A frame(s) (zero
        frames, outputs disabled, on any fault or during the shutdown), latches the first
        fault that zeroed an enabled torque, and counts the shutdown's zero rounds. A
        command set between `receive` and `transmit` counts this cycle as the first of
        its `command_timeout_cycles`, as a command set just before `cycle` does.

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
        """Steps 1-4 of a cycle; what `_transmit` needs is kept in `_pending`."""
        if self._pending is not None:
            msg = 'receive() / cycle() while a receive() awaits its transmit()'
            raise RuntimeError(msg)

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
            rx.late_gap = 0
        self._cycle_step = [0] * n
        self._enc_fresh = [False] * n
        self._cells_fresh = False
        self._jump_event = ''
        self._ack_fault = ''
        self._ack_lag_only = False
        if self._conflicts:
            self._conflicts = []
        if self._foreign:
            self._foreign = {}
        last_now = self._last_now_s
        self._last_now_s = now_s
        self._late_missed = 0
        if last_now is not None:
            if now_s <= last_now:
                self._clock_stalls += 1
                faults.append(
                    f'clock_stalled: cycle time {now_s!r} s does not advance past the '
                    f'previous {last_now!r} s'
                )
            elif now_s - last_now > self._late_after_s:
                self._late_cycle(now_s - last_now, faults)

        # 1. receive and apply the frames waiting on every bus
        max_frames = cfg.max_frames_per_cycle
        backlog = False
        decode = self._codec.decode_values
        rx_map = self._rx
        take = self._take
        for b in self._buses:
            b.rx_failed = b.send_failed = False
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
            # One frame more than the bound is read: exactly `max_frames` waiting is no
            # backlog; a (max_frames + 1)-th frame is (it is still used).
            for _ in range(max_frames + 1):
                try:
                    got = recv(timeout=0.0)
                    if got is None:
                        break
                    frame = decode(got)
                except Exception as exc:  # any bus error: reported, never raised
                    self._bus_error(b, now_s, 'receive', exc, close=False)
                    b.rx_failed = True
                    faults.append(f'bus_error: {b.config.name} receive: '
                                  f'{type(exc).__name__}: {exc}')
                    break
                if frame is not None:
                    target = rx_map.get(frame[0].name)
                    if target is not None:
                        # the bridge's received signals are raw integers (identity scaling)
                        take(target, cast('tuple[int, ...]', frame[1]))
                    else:  # a frame on an id the bridge sends: another sender on the bus
                        name = frame[0].name
                        self._ignored[name] = self._ignored.get(name, 0) + 1
                        self._foreign[name] = self._foreign.get(name, 0) + 1
            else:  # more than the bound was waiting: what was read is old
                backlog = True
                late = (f' (the frames of the late cycle {cyc - self._late_at} cycle(s) ago)'
                        if self._late_at and cyc - self._late_at <= 256 else '')
                faults.append(
                    f'rx_backlog: {b.config.name} has more than {max_frames} frames '
                    f'waiting{late}'
                )
        if backlog and self._ack_lag_only:
            # the acks read are old ones of the backlog, not a board that stopped following:
            # the backlog is the fault (its frames are old); the lag is judged once read
            self._ack_fault = ''
        if self._foreign:
            faults.extend(
                f'foreign_command: {k} x{v} received from another sender (the bridge alone '
                'sends this id)' for k, v in self._foreign.items()
            )

        # 2. per-message and per-board checks (strings only built when something is wrong)
        for rx in rx_list:
            if rx.fresh != 1 or rx.status & rx.alarm_mask:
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
        if self._conflicts:
            faults.extend(self._conflicts)
        if self._ack_fault:
            faults.append(self._ack_fault)

        # 3. encoders: angle, velocity (DifferentiatingFilter inlined), frozen counter
        pos = self._pos
        vel = self._vel
        fresh = self._enc_fresh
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
        if self._partner_pairs:
            self._check_frozen(faults)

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
            self._calibration_changed('tare', {'samples': tare.count})
            events.append('tare_done: new load-cell offsets stored')
        stance = self._stance
        if stance is not None:
            reason = self._stance_refusal(faults)
            if reason:
                self._stance = stance = None
                self.scale_status = f'stance aborted: {reason}'
                events.append(f'scale_stance_aborted: {reason}')
        if self._cells_fresh and stance is not None and self._ready and stance.add(counts):
            self._stance = None
            events.append(self._finish_stance(stance))
        forces = self._cal.forces_n(counts)
        fz, mx, my = wrench_sums(forces, self._left_tab)
        rfz, rmx, rmy = wrench_sums(forces, self._right_tab)
        sensors_valid = not faults

        # A joint whose frame is merely missing this cycle (jitter: a warning) keeps its
        # last position and filtered velocity; once its frame is silent for more than
        # `board_silent_cycles` (a fault, torque zero) it reports velocity 0, so a frozen
        # velocity is never published as live.
        if all(fresh):
            vel_out = tuple(vel)
        else:
            silent_before = self._cycle - cfg.board_silent_cycles
            enc_heard = self._enc_heard
            vel_out = tuple(
                v if f or enc_heard[j] >= silent_before else 0.0
                for j, (v, f) in enumerate(zip(vel, fresh, strict=True))
            )
        self._pending = (
            now_s, faults, sensors_valid, tuple(pos), vel_out,
            WrenchStampedData(now_s, 'left_sole', (0.0, 0.0, fz), (mx, my, 0.0)),
            WrenchStampedData(now_s, 'right_sole', (0.0, 0.0, rfz), (rmx, rmy, 0.0)),
            Float64MultiArrayData(cfg.cell_names, tuple(forces)),
            fz + rfz,
        )

    def _transmit(self) -> BridgeOutputs:
        """Step 5-6 of the cycle `_receive` began: command, send, latch, bookkeeping."""
        pending = self._pending
        assert pending is not None  # set by _receive
        now_s, faults, sensors_valid, pos, vel_out, left, right, cells, total = pending
        self._pending = None
        cyc = self._cycle
        cfg = self.config
        n = self._n_joints
        events = self._events

        # 5. command: check, saturate (DacCalibration.convert inlined), encode, send
        cmd = self._command
        if cmd is None:
            faults.append('command_missing: no command received')
        elif cmd.error:
            faults.append(cmd.error)
        else:
            # Counted in cycles (exact, and immune to a frozen clock) and in stamp age
            # (a command computed from an old sample), with 1 ns of float tolerance.
            age = now_s - cmd.stamp_s
            held = cyc - cmd.cycle
            if held > self._timeout_cycles:
                faults.append(
                    f'command_stale: set {held} cycles ago > timeout '
                    f'{self._timeout_cycles} cycles'
                )
            elif age > self._timeout_hi_s:
                faults.append(
                    f'command_stale: age {age * 1e3:.1f} ms > timeout '
                    f'{cfg.command_timeout_s * 1e3:.1f} ms'
                )
            elif age < -self._timeout_hi_s:
                faults.append(f'command_stale: stamp {-age * 1e3:.1f} ms in the future')
        if self._external:
            faults.append(self._external)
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
        send_errors = self._send_round(codes, enabled=enabled, now_s=now_s)
        if send_errors:
            faults.extend(send_errors)
            if enabled:
                # A frame of this round failed: the round's frames already out (classic
                # layout: DAC_COMMAND_A before a failed _B) are superseded at once by zero
                # frames with the outputs disabled, on every command id; the cycle reports
                # the fault with the torque disabled.
                enabled = False
                applied = [0.0] * n
                faults.extend(self._send_round([0] * n, enabled=False, now_s=now_s))
        # An orderly shutdown is not a fault: its stale command (no one commands any more)
        # must not leave a latched fault behind.
        if faults and self._armed and not self._latched and not shutting:
            self._latched = faults[0]
        if shutting and not self.shutdown_complete:
            self._shutdown_step(self._frames_sent - sent_before)

        # 6. bookkeeping. A bus whose receive failed, or whose sends failed for
        # SEND_FAILS_BEFORE_REOPEN cycles in a row, is closed now (after this cycle's zero
        # frames were tried on it) and reopened with back-off; a send error alone keeps
        # the bus open so that the zero frames are retried every cycle.
        reset_backoff = self.config.reopen_backoff_initial_s
        for b in self._buses:
            if b.bus is None:
                continue
            if b.send_failed:
                b.send_fail_run += 1
            elif b.send_fail_run:
                b.send_fail_run = 0
            if b.rx_failed or b.send_fail_run >= SEND_FAILS_BEFORE_REOPEN:
                self._close_failed(b, now_s)
                continue
            if b.send_failed:
                b.good_cycles = 0
            else:
                b.good_cycles += 1
                if b.good_cycles == _BACKOFF_RESET_CYCLES:
                    b.backoff_s = reset_backoff
        if faults:
            fc = self._fault_cycles
            for f in faults:
                kind = f.split(':', 1)[0]
                fc[kind] = fc.get(kind, 0) + 1
        if events:
            wcount = self._warning_counts
            for w in events:
                kind = w.split(':', 1)[0]
                wcount[kind] = wcount.get(kind, 0) + 1
        self._active_faults = tuple(faults)
        self._torque_enabled = enabled
        self._total_force_n = total
        self._transmits = cyc

        return BridgeOutputs(
            now_s,
            JointStateData(now_s, '', cfg.joint_names, pos, vel_out, tuple(applied)),
            left,
            right,
            cells,
            sensors_valid,
            enabled,
            tuple(faults),
            tuple(events),
        )

    # -- receive helpers ------------------------------------------------------------------

    def _late_cycle(self, gap_s: float, faults: list[str]) -> None:
        """This cycle comes `gap_s` after the previous one: one period or more missed.

        The boards went on sending: the counters of their first frames of this cycle may
        jump over the frames lost meanwhile (`_take` allows it: `late_gap`), and the frames
        of the missed periods may all be waiting (read in order; beyond the per-cycle
        bound `rx_backlog`). A gap up to the command timeout is a warning `cycle_late`
        (the newest frame of each board is used, the command of this sample is sent). A
        longer gap is the fault `cycle_late` (first of the cycle's faults: the latched
        reason): the D/A board held the last command for longer than a command may be
        used at all; its watchdog zeroes the outputs after 10 ms anyway.
        """
        missed = round(gap_s * self._rate_hz) - 1
        if missed < 1:
            return
        self._late_missed = missed
        self._late_at = self._cycle
        self._late_cycles += 1
        if missed > self._late_max_missed:
            self._late_max_missed = missed
        allow = missed + self.config.max_counter_gap
        for rx in self._rx_list:
            rx.late_gap = allow
        if gap_s > self._timeout_hi_s:
            faults.insert(0, (
                f'cycle_late: {gap_s * 1e3:.1f} ms since the previous cycle ({missed} periods '
                f'missed) > command timeout {self.config.command_timeout_s * 1e3:.1f} ms: the '
                'D/A outputs were held that long'
            ))
        else:
            self._events.append(
                f'cycle_late: {missed} period(s) missed ({gap_s * 1e3:.1f} ms since the '
                'previous cycle)'
            )

    def _take(self, rx: _RxMessage, values: tuple[int, ...]) -> None:
        """Check one decoded frame (counter, plausibility) and apply all of it or none."""
        ci = rx.counter_i
        late_gap = rx.late_gap
        if ci is not None:
            c = values[ci]
            last = rx.counter
            if last is not None:
                step = (c - last) % 256
                if step != 1:
                    if late_gap and (0 < step <= late_gap or late_gap >= 255):
                        # jumps in a late cycle, wherever they fall in the backlog (a frame
                        # sent before the stall may come first, a stall may come twice),
                        # up to the missed periods in all: the frames the board sent while
                        # the PC was late are lost, not a second sender's. A jump is seen
                        # modulo 256, never more than the frames it stands for, so what is
                        # left of the allowance still bounds the next jump; from 255 left
                        # on, any jump is explained (the counter may have wrapped).
                        step = step or 256
                        rx.late_gap = max(0, late_gap - step)
                        self._frames_lost[rx.name] += step - 1
                        self._events.append(
                            f'frames_lost: {rx.name} {step - 1} before counter {c} '
                            '(late cycle)')
                        if late_gap >= 255:
                            # the sequence (the encoders' reach, `_periods_since`) counts
                            # the most frames the allowance holds that this jump, seen
                            # modulo 256, can stand for: a late cycle's joints moved
                            rx.seq += step + 256 * max(0, (late_gap - step) // 256)
                            step = 0
                    elif step == 0 or step > self.config.max_counter_gap:
                        # A repeat or an older counter (step > 128: a stale, out-of-order
                        # frame) keeps the sequence, unless it happens 3 times in a row;
                        # a jump ahead resynchronises at once (the next frame must follow).
                        rx.rejects_in_row += 1
                        if (step != 0 and step <= 128) or rx.rejects_in_row >= RESYNC_REJECTS:
                            rx.counter = c
                            rx.rejects_in_row = 0
                        self._counter_rejects[rx.name] += 1
                        self._events.append(
                            f'counter_reject: {rx.name} counter {c} after {last} (frame dropped)'
                        )
                        self._note_reject(rx)
                        return
                    else:
                        self._frames_lost[rx.name] += step - 1
                        self._events.append(
                            f'frames_lost: {rx.name} {step - 1} before counter {c}')
                rx.seq += step
            rx.counter = c
            rx.rejects_in_row = 0
        else:
            rx.seq += 1
        if rx.encoders:
            last_raw = self._last_raw
            max_step = self._max_step
            any_off = self._any_off
            steps = []
            for j, s, mask, half in rx.encoders:
                raw = values[s] & mask
                lr = last_raw[j]
                d = 0 if lr is None else ((raw - lr + half) & mask) - half
                ms = max_step[j]
                # beyond one cycle's motion, or a joint off track: the full check
                if (d > ms or d < -ms or any_off) and not self._plausible(
                        rx, j, raw, d, mask, half):
                    return
                steps.append((j, raw, d))
            unwrapped = self._unwrapped
            cstep = self._cycle_step
            efresh = self._enc_fresh
            heard = self._enc_heard
            cyc = self._cycle
            for j, raw, d in steps:
                last_raw[j] = raw
                unwrapped[j] += d
                cstep[j] += d
                efresh[j] = True
                heard[j] = cyc
            if any_off:
                off = self._off_run
                for j, _, _ in steps:
                    off[j] = 0
                self._any_off = any(off)
        rx.fresh += 1
        rx.heard = self._cycle
        rx.heard_seq = rx.seq
        rx.heard_s = self._last_now_s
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
            li = self._ack_last_i
            if li is not None and self._tx:
                last = values[li]
                if self._frames_sent:
                    lag = (self._tx[0].counter - 1 - last) & 0xFF
                    self._ack_lag = lag
                else:
                    lag = 0
                sent = self._sent_enabled[last]
                st = rx.status
                if lag >= _ACK_LAG_WARN or sent is None or sent != bool(
                        st & ACK_OUTPUTS_ENABLED):
                    self._check_ack(last, st, lag)
            if self._ack_sat_i is not None:
                self._ack_saturated = sat = values[self._ack_sat_i]
                if sat:
                    self._events.append(f'dac_saturated: channel mask 0x{sat:02X}')
                    if li is not None:
                        self._check_saturation(values[li], sat)

    def _check_frozen(self, faults: list[str]) -> None:
        """The dead-encoder check: a joint unchanged while its partner ankle really moved.

        The partner's motion is the range (highest - lowest unwrapped counts) it covered
        since the joint's last change, not the sum of its |steps|: a still partner
        dithering across a count boundary (+1, -1, +1 ...) covers 1 count however long it
        dithers, so it never trips the check on a healthy, still joint, while real motion
        counts in full. The range rather than the net displacement |now - then|: a partner
        that swings out and back (rocking) while the joint shows nothing is caught too, and
        the range only grows, so once the partner moved `encoder_partner_motion_counts` the
        fault stays until the joint changes.
        """
        cfg = self.config
        fresh = self._enc_fresh
        step = self._cycle_step
        unwrapped = self._unwrapped
        run = self._frozen_run
        lo = self._partner_lo
        hi = self._partner_hi
        frozen_n = cfg.encoder_frozen_cycles
        motion_n = cfg.encoder_partner_motion_counts
        for j, p in self._partner_pairs:
            u = unwrapped[p]
            if fresh[j] and step[j]:
                run[j] = 0
                lo[j] = hi[j] = u
                continue
            if fresh[j]:
                run[j] += 1
            if u < lo[j]:
                lo[j] = u
            elif u > hi[j]:
                hi[j] = u
            moved = hi[j] - lo[j]
            if run[j] >= frozen_n and moved >= motion_n:
                faults.append(
                    f'encoder_frozen: {cfg.joint_names[j]} unchanged for {run[j]} samples '
                    f'while {cfg.joint_names[p]} moved through a range of {moved} counts'
                )

    def _plausible(
        self, rx: _RxMessage, j: int, raw: int, d: int, mask: int, half: int
    ) -> bool:
        """The full plausibility check of joint j's step `d`; False: frame rejected.

        Plausible: within the joint's fastest motion over the sample periods since its
        last accepted sample (`_periods_since`: so the true counts are accepted again
        after a spike, an outage or a stall of the bridge's own cycle, however the joint
        moved meanwhile); see `_back_on_track` for a joint whose last samples were
        rejected.
        """
        periods = self._periods_since(rx, self._enc_heard[j], rx.heard_seq, rx.heard_s)
        lim = math.ceil(self._max_step[j] * periods - _PERIOD_EPS)
        if self._off_run[j]:
            ok = self._back_on_track(rx, j, raw, d, lim, mask, half)
        else:
            ok = -lim <= d <= lim
        if not ok:
            self._reject_step(rx, j, raw, d, lim, periods)
        return ok

    def _periods_since(self, rx: _RxMessage, cycle: int, seq: int, stamp_s: float | None
                       ) -> float:
        """Sample periods (at least 1) since a sample of `rx` taken in `cycle` at `stamp_s`.

        The most of three counts, each a lower bound of the time between the two samples
        that one failure mode hides from the others: the bridge's cycles (a board outage:
        its counter resumes +1 after it, but the joint moved meanwhile), the frames the
        board sent by its rolling counter, `seq` then (frames queued during a stall of
        the bridge's cycle and read in one cycle, one of them lost on the wire), and the
        time between the two cycles' stamps x the loop rate (a stall whose old frames were
        not queued: the newest frame's counter jump is a reject and resynchronises, so
        only the stamps tell that 50 ms went by in one cycle).
        """
        k = self._cycle - cycle
        frames = rx.seq - seq
        if frames > k:
            k = frames
        if stamp_s is not None:
            t = (self._last_now_s - stamp_s) * self._rate_hz  # type: ignore[operator]
            if t > k:
                return t
        return k if k > 1 else 1

    def _back_on_track(self, rx: _RxMessage, j: int, raw: int, d: int, lim: int, mask: int,
                       half: int) -> bool:
        """After rejected frames of joint j: is this one plausible again?

        It must lie within the joint's reach from its last accepted sample (`d` within
        `lim`). After `OFFSET_FRAMES` or more rejected frames that followed each other
        smoothly (an offset, e.g. a counter board reset, not a spike), it must also jump
        back from them: a smooth continuation of the offset track is never taken for
        motion, however long the outage made the reach.
        """
        if d > lim or d < -lim:
            return False
        if self._off_run[j] < OFFSET_FRAMES:
            return True
        periods = self._periods_since(rx, self._rej_cycle[j], self._rej_seq[j], self._rej_s[j])
        back = ((raw - self._rej_raw[j] + half) & mask) - half
        reach = math.ceil(self._max_step[j] * periods - _PERIOD_EPS)
        return back > reach or back < -reach

    def _reject_step(self, rx: _RxMessage, j: int, raw: int, d: int, lim: int, periods: float
                     ) -> None:
        """Drop a frame whose step of joint j is implausible; report it (fault)."""
        self._implausible[rx.name] += 1
        run = self._off_run[j] + 1
        self._off_run[j] = run
        self._any_off = True
        self._rej_raw[j] = raw
        self._rej_cycle[j] = self._cycle
        self._rej_seq[j] = rx.seq
        self._rej_s[j] = self._last_now_s  # type: ignore[assignment]
        held = (f'; {run} frames off track: counter board reset? rezero_encoders() with '
                'the outputs disabled' if run >= OFFSET_FRAMES else '')
        self._jump_event = (
            f'encoder_jump: {self.config.joint_names[j]} jumped {d} counts '
            f'(> {lim} in {periods:.4g} sample period(s)) in {rx.name} (frame dropped{held})'
        )

    def _note_reject(self, rx: _RxMessage) -> None:
        """Count a counter reject; rejects in many recent cycles: two senders on one id."""
        cyc = self._cycle
        log = rx.reject_cycles
        if log and log[-1] == cyc:
            return
        log.append(cyc)
        n = self.config.counter_conflict_rejects
        if len(log) > n:
            del log[0]
        window = self.config.counter_conflict_window_cycles
        if len(log) == n and cyc - log[0] < window:
            self._conflicts.append(
                f'counter_conflict: {rx.name} counters rejected in {n} of the last '
                f'{cyc - log[0] + 1} cycles (<= {window}): a second sender on this id?'
            )

    def _check_ack(self, last: int, status: int, lag: int) -> None:
        """Compare DAC_ACK (last applied counter, outputs-enabled bit) with what was sent.

        Called when the ack lags or disagrees with the frame it names (`_take` checks the
        common, agreeing case inline).
        """
        if lag >= _ACK_LAG_WARN:
            self._events.append(
                f'dac_ack_lag: the D/A board applies commands {lag} frames behind'
            )
        ack_on = bool(status & ACK_OUTPUTS_ENABLED)
        sent = self._sent_enabled[last]
        why = ''
        if sent is None:
            if ack_on:  # (an idle board at start-up reports disabled: nothing to compare)
                why = f'outputs enabled by a command {last} this bridge did not send'
        elif ack_on != sent and (ack_on or not status & STATUS_WATCHDOG):
            # (disabled by its watchdog: reported as the warning dac_watchdog)
            why = (f'outputs {"enabled" if ack_on else "disabled"} by command {last}, '
                   f'sent with the outputs {"enabled" if sent else "disabled"}')
        if not why and lag >= ACK_LAG_FAULT:
            why = f'its last applied command {last} is {lag} frames old'
            self._ack_lag_only = True
        elif why:
            self._ack_lag_only = False
        if why:
            self._ack_mismatches += 1
            self._ack_fault = f'dac_ack_mismatch: the D/A board reports {why}'

    def _check_saturation(self, last: int, sat: int) -> None:
        """DAC_ACK's saturated channels must be ones command `last` put at a range end."""
        codes = self._sent_codes[last]
        commanded = 0
        if codes is not None:
            for j, (lo, hi) in enumerate(self._dac_rails):
                if codes[j] <= lo or codes[j] >= hi:
                    commanded |= 1 << j
        extra = sat & ~commanded
        if extra and not self._ack_fault:
            self._ack_mismatches += 1
            self._ack_fault = (
                f'dac_ack_mismatch: the D/A board reports channels 0x{extra:02X} at the end '
                f'of their range, which command {last} did not put there'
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
            if rx.fresh > self._late_missed + 1:  # more than a late cycle explains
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
                    f'for {self._dead_run[i]} samples (rail zones <= {self._dead_lo}, '
                    f'>= {self._dead_hi})'
                )
            if same[i] >= lc.stuck_cycles:
                others = min(same[k] for k in range(self._n_cells) if k != i)
                if others < lc.stuck_cycles:
                    faults.append(
                        f'load_cell_stuck: {names[i]} frozen at {self._counts[i]} counts '
                        f'for {same[i]} samples while other cells vary'
                    )
        # A frozen board (or frame): every cell of a frame identical while its counter
        # advances; real converters always show some noise.
        for rx in self._cell_msgs:
            run = min(same[i] for i, _ in rx.cells)
            if run >= lc.stuck_cycles:
                faults.append(
                    f'load_cells_frozen: all {len(rx.cells)} cells of {rx.name} ({rx.board}) '
                    f'unchanged for {run} samples while its counter advanced'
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

    def _send_round(self, codes: list[int], *, enabled: bool, now_s: float) -> list[str]:
        """Send one D/A frame per command message; return the errors ('' list if none).

        With `enabled`, the round stops at the first failure (no later frame goes out
        enabled); the caller then sends a zero round. Never raises.
        """
        errors = []
        encode = self._codec.encode_values
        status = CMD_OUTPUTS_ENABLED if enabled else 0
        sent_enabled = self._sent_enabled
        sent_codes = self._sent_codes
        first = self._tx[0] if self._tx else None
        for tx in self._tx:
            b = self._buses[tx.bus_index]
            if b.bus is None:
                continue
            values = [0] * tx.n_values
            for j, k in tx.joints:
                values[k] = codes[j]
            if tx.counter_i is not None:
                values[tx.counter_i] = tx.counter
            if tx.status_i is not None:
                values[tx.status_i] = status
            try:
                b.bus.send(encode(tx.name, values), timeout=0.0)
            except Exception as exc:  # any bus error: reported, never raised
                errors.append(f'bus_error: {b.config.name} send {tx.name}: '
                              f'{type(exc).__name__}: {exc}')
                self._bus_error(b, now_s, f'send {tx.name}', exc, close=False)
                b.send_failed = True
                if enabled:
                    break
                continue
            self._frames_sent += 1
            c = tx.counter
            if tx is first:
                sent_enabled[c] = enabled
                sent_codes[c] = codes
                old = (c + 128) & 0xFF
                sent_enabled[old] = sent_codes[old] = None
            tx.counter = (c + 1) & 0xFF
        return errors

    def _open_bus(self, b: _BusState, now_s: float) -> None:
        try:
            b.bus = self._factory(b.config)
        except Exception as exc:  # any error of the factory: reported, retried with back-off
            self._bus_error(b, now_s, 'open', exc)
            return
        b.good_cycles = 0
        b.send_fail_run = 0
        if b.was_open:
            self._bus_reopens += 1
        b.was_open = True

    def _bus_error(
        self, b: _BusState, now_s: float, op: str, exc: BaseException, *, close: bool = True
    ) -> None:
        """Count and describe a bus error; `close`: close the bus and schedule a reopen."""
        self._bus_errors += 1
        self._last_error = f'{b.config.name}: {op} failed: {type(exc).__name__}: {exc}'
        if close:
            self._close_failed(b, now_s)

    def _close_failed(self, b: _BusState, now_s: float) -> None:
        """Close a failed bus and schedule its reopen after the back-off (doubling)."""
        self._shutdown_bus(b)
        b.reopen_at_s = (now_s if math.isfinite(now_s) else 0.0) + b.backoff_s
        b.backoff_s = min(2.0 * b.backoff_s, self.config.reopen_backoff_max_s)
        b.good_cycles = 0
        b.send_fail_run = 0

    def _shutdown_bus(self, b: _BusState) -> None:
        """Shut a bus down (a dead bus may fail to: reported, never raised)."""
        if b.bus is None:
            return
        try:
            b.bus.shutdown()
        except Exception as exc:
            self._last_error += f' ({b.config.name}: shutdown failed: {type(exc).__name__}: {exc})'
        b.bus = None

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
            close_zero_sent=self._close_sent,
            close_error=self._close_error,
            clock_stalls=self._clock_stalls,
            late_cycles=self._late_cycles,
            late_max_missed_periods=self._late_max_missed,
            dac_ack_mismatches=self._ack_mismatches,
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
