"""Faults as values: a kind from an enum, its detail, latched or not, and where it came from.

Plain data, no ROS and no bridge import: the bridge, the supervisor, the cycle and the
nodes all import it. A `Fault` is a frozen `str` whose text is the line a user reads
(`'kind: detail'`, or `'fault_latched: kind: detail'` for a latch), exactly as the logs,
`/diagnostics`, the balance/state strings and the bag's run_info show it; code that
decides anything reads its fields (`kind`, `latched`, `source`, `subjects`), never its text.

Text that arrives without a value (a JSON state of another process, a test, a caller's
`hold_fault('kind: text')`) becomes one through `Fault.parse`, the one place where text is
read back: its kind is the enum member named by the text before the first ':'
(`FaultKind.OTHER` for a kind this project does not define) and its text is kept as it was.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import StrEnum
from typing import Any, Final


class FaultKind(StrEnum):
    """What went wrong; the value is the word the fault's text starts with."""

    # the bridge: time and buses
    CLOCK_STALLED = 'clock_stalled'
    CYCLE_LATE = 'cycle_late'
    BUS_DOWN = 'bus_down'
    BUS_ERROR = 'bus_error'
    RX_BACKLOG = 'rx_backlog'
    FOREIGN_COMMAND = 'foreign_command'
    # the bridge: boards and frames
    FRAME_SILENT = 'frame_silent'
    BOARD_SILENT = 'board_silent'
    BOARD_FAULT = 'board_fault'
    SENSORS_NOT_READY = 'sensors_not_ready'
    COUNTER_CONFLICT = 'counter_conflict'
    # the bridge: sensor plausibility
    ENCODER_JUMP = 'encoder_jump'
    ENCODER_FROZEN = 'encoder_frozen'
    LOAD_CELL_DEAD = 'load_cell_dead'
    LOAD_CELL_STUCK = 'load_cell_stuck'
    LOAD_CELLS_FROZEN = 'load_cells_frozen'
    # the bridge: the D/A board
    DAC_FAULT = 'dac_fault'
    DAC_ACK_MISMATCH = 'dac_ack_mismatch'
    # the bridge: the controller's command in this cycle
    COMMAND_MISSING = 'command_missing'
    COMMAND_STALE = 'command_stale'
    COMMAND_INVALID = 'command_invalid'
    # the bridge's load-cell scale calibration: warnings (its `warnings`), never faults
    SCALE_CALIBRATION_DONE = 'scale_calibration_done'
    SCALE_CALIBRATION_FAILED = 'scale_calibration_failed'
    SCALE_STANCE_ABORTED = 'scale_stance_aborted'
    # the distributed bridge's command guard: the commanding node reports FAULT / ESTOP
    COMMANDER_FAULT = 'commander_fault'
    # the supervisor
    UPSTREAM = 'upstream'
    BAD_INPUT = 'bad_input'
    NON_FINITE = 'non_finite'
    STALE = 'stale'
    CLOCK = 'clock'
    FALL = 'fall'
    LOW_FORCE = 'low_force'
    INTERNAL = 'internal'
    #: a kind this project does not define (text from elsewhere); its text is kept
    OTHER = 'other'


class FaultSource(StrEnum):
    """Which part of the loop found the fault."""

    BRIDGE = 'bridge'
    SUPERVISOR = 'supervisor'
    ESTIMATOR = 'estimator'
    CYCLE = 'cycle'
    #: the distributed bridge's command guard (the commanding node's reported state)
    GUARD = 'guard'
    #: a fault a caller holds on the bridge (`BridgeCore.hold_fault`)
    HELD = 'held'
    #: read back from text (`Fault.parse`): where it came from is not known
    TEXT = 'text'


#: The word a latch's text starts with: `fault_latched: <the latched fault's text>`.
LATCHED_LABEL: Final[str] = 'fault_latched'

#: Bridge fault kinds about the controller's own command in this cycle (what it sent, or did
#: not send): consequences of the controller, not inputs to it.
COMMAND_FAULT_KINDS: Final[frozenset[FaultKind]] = frozenset(
    {FaultKind.COMMAND_MISSING, FaultKind.COMMAND_STALE, FaultKind.COMMAND_INVALID})

#: Kinds that are about the load cells themselves (a tare must not run while one is active).
LOAD_CELL_FAULT_KINDS: Final[frozenset[FaultKind]] = frozenset(
    {FaultKind.LOAD_CELL_DEAD, FaultKind.LOAD_CELL_STUCK, FaultKind.LOAD_CELLS_FROZEN})

_KIND_OF: Final[dict[str, FaultKind]] = {k.value: k for k in FaultKind if k is not FaultKind.OTHER}
_FIELDS: Final[tuple[str, ...]] = ('kind', 'label', 'detail', 'latched', 'source', 'subjects')


class Fault(str):
    """One fault: a frozen value whose `str` is its text for logs and diagnostics.

    Build one with `Fault(kind, detail)` (the text is `'<kind>: <detail>'`), its latch with
    `fault.as_latched()` (the text `'fault_latched: <text>'`), or read text back with
    `Fault.parse`. Equal to, and hashed as, its text (so a fault compares with the line a
    user reads); the fields are what code decides on.

    Args:
        kind: what went wrong.
        detail: the human-readable rest of the text (after `'<kind>: '`).
        source: which part of the loop found it.
        subjects: the messages, boards or buses it is about (for rules such as "a fault of
            a load-cell frame or its board"); not part of the text.

    Attributes:
        kind: the `FaultKind` (`FaultKind.OTHER` for text of a kind not defined here).
        label: the word the text of the (unlatched) fault starts with: `kind.value`, or an
            OTHER fault's own word.
        detail: the text after `'<label>: '`.
        latched: True for a latch (`'fault_latched: ...'`): the bridge holds zero torque
            for this fault until its reset.
        source: the `FaultSource`.
        subjects: what it is about (messages, boards, buses), possibly ().

    Raises:
        TypeError: kind is not a FaultKind, or source not a FaultSource.
    """

    kind: FaultKind
    label: str
    detail: str
    latched: bool
    source: FaultSource
    subjects: tuple[str, ...]

    def __new__(cls, kind: FaultKind, detail: str, *, source: FaultSource = FaultSource.BRIDGE,
                subjects: Iterable[str] = ()) -> Fault:
        """A fault of `kind` whose text is `'<kind>: <detail>'` (see the class)."""
        if not isinstance(kind, FaultKind) or kind is FaultKind.OTHER:
            msg = (f'Fault kind must be a FaultKind other than OTHER (read text with '
                   f'Fault.parse), got {kind!r}')
            raise TypeError(msg)
        return cls._make(kind, kind.value, str(detail), False, source, tuple(subjects))

    @classmethod
    def _make(cls, kind: FaultKind, label: str, detail: str, latched: bool,
              source: FaultSource, subjects: tuple[str, ...], text: str | None = None) -> Fault:
        if not isinstance(source, FaultSource):
            msg = f'Fault source must be a FaultSource, got {source!r}'
            raise TypeError(msg)
        if text is None:
            text = f'{label}: {detail}'
            if latched:
                text = f'{LATCHED_LABEL}: {text}'
        self = str.__new__(cls, text)
        put = object.__setattr__
        put(self, 'kind', kind)
        put(self, 'label', label)
        put(self, 'detail', detail)
        put(self, 'latched', latched)
        put(self, 'source', source)
        put(self, 'subjects', subjects)
        return self

    @classmethod
    def parse(cls, text: str, source: FaultSource = FaultSource.TEXT) -> Fault:
        """The fault a text names (a Fault is returned as it is); never changes the text.

        `'kind: detail'` gives that kind (OTHER for a word this project does not define),
        `'fault_latched: kind: detail'` its latch. Text of another shape (no ': ') is an
        OTHER fault whose label is the text before its first ':'.

        Raises:
            ValueError: text is not a string.
        """
        if isinstance(text, Fault):
            return text
        if not isinstance(text, str):
            msg = f"a fault's text must be a str 'kind: detail', got {type(text).__name__}"
            raise ValueError(msg)
        text = str(text)
        label, _, detail = text.partition(': ')
        latched = label == LATCHED_LABEL and bool(detail)
        if latched:
            label, _, detail = detail.partition(': ')
        if ':' in label or not detail:  # not 'kind: detail': keep it whole
            label, _, detail = text.partition(':')
            latched = False
        return cls._make(_KIND_OF.get(label, FaultKind.OTHER), label, detail, latched, source,
                         (), text)

    def as_latched(self) -> Fault:
        """This fault as the bridge's latch of it (text `'fault_latched: <text>'`)."""
        if self.latched:
            return self
        return self._make(self.kind, self.label, self.detail, True, self.source, self.subjects,
                          f'{LATCHED_LABEL}: {self}')

    @property
    def list_label(self) -> str:
        """The word this fault's text starts with (`'fault_latched'` for a latch)."""
        return LATCHED_LABEL if self.latched else self.label

    def fields(self) -> dict[str, Any]:
        """The value's fields as plain data (enums as their text)."""
        return {'kind': str(self.kind), 'label': self.label, 'detail': self.detail,
                'latched': self.latched, 'source': str(self.source),
                'subjects': list(self.subjects), 'text': str(self)}

    def __setattr__(self, name: str, value: object) -> None:
        msg = f'Fault is frozen: cannot set {name}'
        raise AttributeError(msg)

    def __delattr__(self, name: str) -> None:
        msg = f'Fault is frozen: cannot delete {name}'
        raise AttributeError(msg)

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (_rebuild, (*(getattr(self, f) for f in _FIELDS), str(self)))


def _rebuild(kind: FaultKind, label: str, detail: str, latched: bool, source: FaultSource,
             subjects: tuple[str, ...], text: str) -> Fault:
    """Unpickle a Fault (another process's, e.g. the cycle process's diagnostics)."""
    return Fault._make(kind, label, detail, latched, source, subjects, text)


def as_fault(value: str, source: FaultSource = FaultSource.TEXT) -> Fault:
    """`value` as a Fault: a Fault as it is, text through `Fault.parse`.

    Raises:
        ValueError: value is not a string.
    """
    return value if isinstance(value, Fault) else Fault.parse(value, source)
