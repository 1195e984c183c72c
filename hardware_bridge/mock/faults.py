"""Fault injection: stuck/dead sensors, lost, late and corrupted frames, silent boards."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import can
import numpy as np

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.validation import check_finite, check_int_in_range, check_real
from hardware_bridge.mock.errors import MockConfigError, check_section

#: Fault kinds and what their `target` names.
FAULT_TARGETS: Final[dict[str, str]] = {
    'stuck_cell': 'cell',  # the cell's count freezes at its value when the fault starts
    'dead_cell': 'cell',  # the cell reads 0 (level 'zero') or 65535 (level 'full_scale')
    'dead_encoder': 'joint',  # the joint's counter freezes
    'drop_frame': 'message',  # frames of that message are lost (sent or received)
    'delay_frame': 'message',  # frames of that message arrive `delay_cycles` cycles late
    'silent_board': 'board',  # the board sends nothing (its rolling counter stops)
    'corrupt_frame': 'message',  # a sent frame is mangled (`mode`)
}

#: The boards a `silent_board` fault may name.
BOARDS: Final[tuple[str, ...]] = ('adc', 'counter', 'dac')

#: DBC sender node of each board.
BOARD_NODES: Final[dict[str, str]] = {
    'adc': 'ADC_BOARD',
    'counter': 'COUNTER_BOARD',
    'dac': 'DAC_BOARD',
}

#: `corrupt_frame` modes: wrong data length, random payload, frame sent with an id no DBC has.
CORRUPT_MODES: Final[tuple[str, ...]] = ('wrong_dlc', 'garbage', 'unknown_id')

#: `dead_cell` levels.
DEAD_LEVELS: Final[tuple[str, ...]] = ('zero', 'full_scale')

_KEYS: Final[frozenset[str]] = frozenset(
    ('kind', 'target', 'start_s', 'end_s', 'count', 'level', 'delay_cycles', 'mode',
     'unknown_id')
)


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault.

    A fault is active while `start_s <= now < end_s`; frame faults (`drop_frame`,
    `delay_frame`, `corrupt_frame`) also stop after `count` frames when `count > 0`.

    Attributes:
        kind: one of `FAULT_TARGETS`.
        target: a cell name, a joint name, a DBC message name, or a board ('adc',
            'counter', 'dac') depending on the kind.
        start_s: first instant of the fault, s (mock time).
        end_s: end of the fault, s (inf: never ends).
        count: frame faults: at most this many frames are affected (0: no limit).
        level: dead_cell: 'zero' or 'full_scale'.
        delay_cycles: delay_frame: how many cycles late the frames arrive (>= 1).
        mode: corrupt_frame: 'wrong_dlc' (payload cut short), 'garbage' (random bytes of
            the right length, replacing the frame) or 'unknown_id' (an extra frame, same
            payload, arbitration id `unknown_id`).
        unknown_id: corrupt_frame mode 'unknown_id': the 11-bit id used.
    """

    kind: str
    target: str
    start_s: float
    end_s: float = math.inf
    count: int = 0
    level: str = 'zero'
    delay_cycles: int = 1
    mode: str = 'garbage'
    unknown_id: int = 0x7FF

    def __post_init__(self) -> None:
        """Validate what does not depend on the bus layout (messages are checked later)."""
        where = f'fault {self.kind}:{self.target}'
        if self.kind not in FAULT_TARGETS:
            msg = f'unknown fault kind {self.kind!r} (known: {", ".join(FAULT_TARGETS)})'
            raise MockConfigError(msg)
        what = FAULT_TARGETS[self.kind]
        if not isinstance(self.target, str) or not self.target:
            msg = f'{where}: target must be a non-empty string'
            raise MockConfigError(msg)
        if what == 'cell' and self.target not in CELL_NAMES:
            msg = f'{where}: unknown cell (known: {", ".join(CELL_NAMES)})'
            raise MockConfigError(msg)
        if what == 'joint' and self.target not in JOINT_NAMES:
            msg = f'{where}: unknown joint (known: {", ".join(JOINT_NAMES)})'
            raise MockConfigError(msg)
        if what == 'board' and self.target not in BOARDS:
            msg = f'{where}: unknown board (known: {", ".join(BOARDS)})'
            raise MockConfigError(msg)
        for name in ('start_s', 'end_s'):
            value = check_real(f'{where}: {name}', getattr(self, name), error=MockConfigError,
                               expected='a number')
            object.__setattr__(self, name, value)
        check_finite(f'{where}: start_s', self.start_s, error=MockConfigError)
        if math.isnan(self.end_s) or self.end_s <= self.start_s:
            msg = f'{where}: end_s ({self.end_s}) must be after start_s ({self.start_s})'
            raise MockConfigError(msg)
        check_int_in_range(f'{where}: count', self.count, 0, 1 << 31,
                           error=MockConfigError)
        check_int_in_range(f'{where}: delay_cycles', self.delay_cycles, 1, 1000,
                           error=MockConfigError)
        check_int_in_range(f'{where}: unknown_id', self.unknown_id, 0, 0x7FF,
                           error=MockConfigError)
        if self.level not in DEAD_LEVELS:
            msg = f'{where}: level must be one of {DEAD_LEVELS}, got {self.level!r}'
            raise MockConfigError(msg)
        if self.mode not in CORRUPT_MODES:
            msg = f'{where}: mode must be one of {CORRUPT_MODES}, got {self.mode!r}'
            raise MockConfigError(msg)

    @classmethod
    def from_dict(cls, name: str, data: Mapping[str, object]) -> FaultSpec:
        """Build a fault from its YAML mapping (`faults.<name>: {kind: ..., ...}`).

        Raises:
            MockConfigError: unknown or missing key, or a bad value (naming the fault).
        """
        check_section(f'faults.{name}', data, _KEYS)
        for key in ('kind', 'target', 'start_s'):
            if key not in data:
                msg = f'faults.{name}: missing {key}'
                raise MockConfigError(msg)
        try:
            return cls(**dict(data))  # type: ignore[arg-type]
        except MockConfigError as exc:
            msg = f'faults.{name}: {exc}'
            raise MockConfigError(msg) from None

    def active(self, now_s: float) -> bool:
        """True while the fault's time window holds `now_s`."""
        return self.start_s <= now_s < self.end_s


class FaultState:
    """Run-time state of one scheduled fault (frozen counts, frames affected so far)."""

    __slots__ = ('frozen', 'spec', 'used')

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.used = 0
        self.frozen: int | None = None

    def live(self, now_s: float) -> bool:
        """True if the fault acts now (time window and, for frame faults, frame budget)."""
        spec = self.spec
        if not spec.start_s <= now_s < spec.end_s:
            return False
        return spec.count == 0 or self.used < spec.count


#: CAN FD data lengths, to cut an FD frame to a shorter valid length.
_FD_LENGTHS: Final[tuple[int, ...]] = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


class FaultInjector:
    """Applies the scheduled faults to sensor values and to the frames sent and received.

    Args:
        faults: the schedule.
        board_of: board of each message of the layout ('adc', 'counter', 'dac', 'bridge').
        known_ids: arbitration ids of the layout (an `unknown_id` must not be one of them).
        rng: seeded generator for garbage payloads.

    Raises:
        MockConfigError: a fault naming a message not in the layout, a sensor fault on a
            command frame (or the reverse), an `unknown_id` that the layout uses.
    """

    def __init__(self, faults: tuple[FaultSpec, ...], board_of: Mapping[str, str],
                 known_ids: set[int], rng: np.random.Generator) -> None:
        self._rng = rng
        self.states = [FaultState(f) for f in faults]
        for st in self.states:
            f = st.spec
            where = f'fault {f.kind}:{f.target}'
            if FAULT_TARGETS[f.kind] != 'message':
                continue
            if f.target not in board_of:
                msg = f'{where}: message not in the layout (have {sorted(board_of)})'
                raise MockConfigError(msg)
            if f.kind == 'corrupt_frame' and board_of[f.target] == 'bridge':
                msg = f'{where}: the mock only corrupts frames it sends, not commands'
                raise MockConfigError(msg)
            if f.kind == 'corrupt_frame' and f.mode == 'unknown_id' and f.unknown_id in known_ids:
                msg = f'{where}: unknown_id 0x{f.unknown_id:X} is used by the layout'
                raise MockConfigError(msg)
        self._cells = [s for s in self.states if s.spec.kind in ('stuck_cell', 'dead_cell')]
        self._encoders = [s for s in self.states if s.spec.kind == 'dead_encoder']
        self._silent = [s for s in self.states if s.spec.kind == 'silent_board']
        self._frames = [s for s in self.states
                        if s.spec.kind in ('drop_frame', 'delay_frame', 'corrupt_frame')]
        self._held_out: list[tuple[int, int, can.Message]] = []  # (release cycle, bus, msg)
        self._held_in: list[tuple[int, can.Message]] = []
        #: Frames (frame faults) or samples (sensor faults) affected so far, per kind.
        self.counts: dict[str, int] = {k: 0 for k in FAULT_TARGETS}

    @property
    def idle(self) -> bool:
        """True when no fault is scheduled (the cycle can skip the fault checks)."""
        return not self.states

    # -- values -------------------------------------------------------------------------

    def cell_counts(self, counts: list[int], now_s: float) -> None:
        """Apply stuck and dead cell faults to the A/D counts (CELL_NAMES order), in place."""
        self._apply_value_faults(self._cells, _CELL_INDEX, counts, now_s)

    def encoder_counts(self, counts: list[int], now_s: float) -> None:
        """Apply dead-encoder faults (frozen counts, JOINT_NAMES order), in place."""
        self._apply_value_faults(self._encoders, _JOINT_INDEX, counts, now_s)

    def _apply_value_faults(self, states: list[FaultState], index: Mapping[str, int],
                            counts: list[int], now_s: float) -> None:
        """Freeze (stuck cell, dead encoder) or pin (dead cell) the live faults' counts."""
        for st in states:
            if not st.live(now_s):
                st.frozen = None
                continue
            i = index[st.spec.target]
            if st.spec.kind == 'dead_cell':
                counts[i] = 0 if st.spec.level == 'zero' else 65535
            else:
                if st.frozen is None:
                    st.frozen = counts[i]
                counts[i] = st.frozen
            st.used += 1
            self.counts[st.spec.kind] += 1

    def board_silent(self, board: str, now_s: float) -> bool:
        """True if a silent_board fault holds the board now (counted once per frame)."""
        for st in self._silent:
            if st.spec.target == board and st.live(now_s):
                self.counts['silent_board'] += 1
                return True
        return False

    # -- frames -------------------------------------------------------------------------

    def outgoing(self, frames: list[tuple[int, str, can.Message]], cycle: int,
                 now_s: float) -> list[tuple[int, can.Message]]:
        """Apply frame faults to this cycle's frames; return (bus, message) to send now.

        Frames held back by a delay come out first, at the cycle they are due.
        """
        out: list[tuple[int, can.Message]] = []
        if self._held_out:
            due = [h for h in self._held_out if h[0] <= cycle]
            self._held_out = [h for h in self._held_out if h[0] > cycle]
            out.extend((bus, msg) for _, bus, msg in due)
        for bus, name, msg in frames:
            f = self._frame_fault(name, now_s)
            if f is None:
                out.append((bus, msg))
            elif f.kind == 'delay_frame':
                self._held_out.append((cycle + f.delay_cycles, bus, msg))
            elif f.kind == 'corrupt_frame':
                if f.mode == 'unknown_id':
                    out.append((bus, msg))
                    out.append((bus, _copy(msg, arbitration_id=f.unknown_id)))
                else:
                    out.append((bus, self._corrupt(msg, f.mode)))
        return out

    def incoming(self, name: str, msg: can.Message, cycle: int, now_s: float) -> bool:
        """Apply drop/delay faults to a received command; True if it is processed now."""
        f = self._frame_fault(name, now_s)
        if f is None:
            return True
        if f.kind == 'delay_frame':
            self._held_in.append((cycle + f.delay_cycles, msg))
        return False

    def _frame_fault(self, name: str, now_s: float) -> FaultSpec | None:
        """The first frame fault live now on message `name`, counted as used; None if none."""
        for st in self._frames:
            f = st.spec
            if f.target == name and st.live(now_s):
                st.used += 1
                self.counts[f.kind] += 1
                return f
        return None

    def released_incoming(self, cycle: int) -> list[can.Message]:
        """Received commands whose delay has run out by this cycle, oldest first."""
        if not self._held_in:
            return []
        due = [m for c, m in self._held_in if c <= cycle]
        self._held_in = [(c, m) for c, m in self._held_in if c > cycle]
        return due

    def _corrupt(self, msg: can.Message, mode: str) -> can.Message:
        data = bytes(msg.data)
        if mode == 'garbage':
            noise = self._rng.integers(0, 256, len(data), dtype=np.uint8).tobytes()
            return _copy(msg, data=noise)
        # wrong_dlc: the next shorter valid length (FD), or two bytes short (classic).
        n = len(data)
        if msg.is_fd:
            shorter = [k for k in _FD_LENGTHS if k < n]
            new = shorter[-1] if shorter else 1
        else:
            new = n - 2 if n >= 2 else n + 1
        payload = data[:new] if new <= n else data + b'\x00' * (new - n)
        return _copy(msg, data=payload)


_CELL_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(CELL_NAMES)}
_JOINT_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(JOINT_NAMES)}


def _copy(msg: can.Message, **changes: object) -> can.Message:
    fields = {
        'arbitration_id': msg.arbitration_id,
        'is_extended_id': msg.is_extended_id,
        'is_fd': msg.is_fd,
        'bitrate_switch': msg.bitrate_switch,
        'data': bytes(msg.data),
        'timestamp': msg.timestamp,
    }
    fields.update(changes)
    return can.Message(**fields)  # type: ignore[arg-type]
