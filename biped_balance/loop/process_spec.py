"""What the face hands the cycle process: the picklable spec, the host's fields and requests.

The protocol between the face and its cycle process is described in
`biped_balance.loop.process_host`.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Final, Protocol, TypedDict, cast

from biped_balance.loop.ipc import PIPE_BUF, Field, RecordLayout

#: The fields the host writes at the start of every record (all int64 scalars).
HOST_FIELDS: Final = (
    Field('seq', 'i8', description='record number, 1, 2, ...: a gap is a lost record'),
    Field('t_start_ns', 'i8', unit='ns', description='cycle start (CLOCK_MONOTONIC)'),
    Field('deadline_ns', 'i8', unit='ns', description="the cycle's deadline (CLOCK_MONOTONIC)"),
    Field('period_ns', 'i8', unit='ns', description='start-to-start period (0: first cycle)'),
    Field('step_ns', 'i8', unit='ns', description="the cycle's step, start to record"),
    Field('put_ns', 'i8', unit='ns', description='record written (CLOCK_MONOTONIC)'),
    Field('overruns', 'i8', description='cycles so far that ended after the next deadline'),
    Field('missed', 'i8', description='deadlines skipped so far'),
    Field('events_dropped', 'i8', description='answers / events dropped so far (pipe full)'),
    Field('face_lost', 'i8', description='1 once the face (parent) is gone'),
)
#: Requests the host answers itself (the cycle never sees them).
HOST_REQUESTS: Final = ('process.ping', 'process.exit')
#: What the child does once the face is gone.
FACE_LOST_POLICIES: Final = ('keep', 'stop')
#: Largest event / answer text, UTF-8 bytes (a message stays one atomic pipe write).
MAX_TEXT_BYTES: Final = PIPE_BUF - 512
#: Seconds the child may take from its start to its first cycle.
START_TIMEOUT_S: Final = 30.0



class Cycle(Protocol):
    """What a cycle object offers the host (see the module's docstring)."""

    def step(self, now_s: float) -> object:
        """One period; the record (or None)."""

    def request(self, name: str, args: object) -> str | None:
        """A request of the face; None = accepted, else the refusal's reason."""

    def shutdown(self) -> None:
        """The zero-torque shutdown cycles."""


@dataclass(frozen=True)
class ProcessSpec:
    """Everything the child needs, picklable.

    Args:
        factory: 'module:callable' returning the cycle (called with `kwargs`).
        kwargs: the factory's keyword arguments (picklable).
        fields: the cycle's record fields (after `HOST_FIELDS`).
        pack: 'module:callable' `pack(record, out)` writing a step's record into the slot
            (`out`, a 0-d array of the layout, holding the record of a lap ago: write every
            field); '' = the record is a mapping (fields it leaves out are zero).
        period_s: the cycle period, s.
        slots: records the ring holds (the face may fall this many periods behind).
        realtime_priority: SCHED_FIFO priority of the cycle thread (0: none).
        cpu_latency_us: PM QoS CPU wake-up latency held (-1: none).
        busy_wait_us: the clock polled instead of sleeping the last µs before a deadline.
        lock_memory: lock the process's pages in RAM before the cycle starts (mlockall).
        on_face_lost: 'keep' (run on, the default) or 'stop' (zero-torque stop, exit 0).
        name: the cycle thread's name (and the log's).
    """

    factory: str
    kwargs: Mapping[str, object] = field(default_factory=dict)
    fields: tuple[Field, ...] = ()
    pack: str = ''
    period_s: float = 0.001
    slots: int = 4096
    realtime_priority: int = 0
    cpu_latency_us: int = -1
    busy_wait_us: float = 0.0
    lock_memory: bool = False
    on_face_lost: str = 'keep'
    name: str = 'cycle'

    def __post_init__(self) -> None:
        for name in ('factory', *(('pack',) if self.pack else ())):
            value = getattr(self, name)
            if value.count(':') != 1 or not all(value.split(':')):
                msg = f"{name} must be 'module:callable', got {value!r}"
                raise ValueError(msg)
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            msg = f'period_s must be finite and > 0, got {self.period_s}'
            raise ValueError(msg)
        if self.slots < 2:
            msg = f'slots must be >= 2, got {self.slots}'
            raise ValueError(msg)
        if self.on_face_lost not in FACE_LOST_POLICIES:
            msg = f'on_face_lost must be one of {FACE_LOST_POLICIES}, got {self.on_face_lost!r}'
            raise ValueError(msg)
        self.layout()  # field errors now, in the parent

    def layout(self) -> RecordLayout:
        """The record layout: `HOST_FIELDS`, then the cycle's fields."""
        return RecordLayout((*HOST_FIELDS, *self.fields))


class RealtimeSettings(TypedDict):
    """`ProcessSpec`'s real-time keywords."""

    realtime_priority: int
    cpu_latency_us: int
    busy_wait_us: float
    lock_memory: bool


def realtime_settings(realtime: Mapping[str, float] | None) -> RealtimeSettings:
    """A `ProcessSpec`'s real-time keywords from a node's `declare_realtime` parameters.

    Args:
        realtime: `realtime_priority`, `cpu_latency_us`, `busy_wait_us`, `lock_memory`;
            a missing one takes the ProcessSpec's default (none asked).
    """
    rt = dict(realtime or {})
    return {'realtime_priority': int(rt.get('realtime_priority', 0)),
            'cpu_latency_us': int(rt.get('cpu_latency_us', -1)),
            'busy_wait_us': float(rt.get('busy_wait_us', 0.0)),
            'lock_memory': bool(rt.get('lock_memory', False))}


class Resolved(Protocol):
    """A callable named by a `ProcessSpec` (its factory or its pack)."""

    def __call__(self, *args: object, **kwargs: object) -> object:
        """Call it."""
        ...


def resolve(target: str) -> Resolved:
    """The callable named 'module:attribute'."""
    module, _, attr = target.partition(':')
    found = getattr(importlib.import_module(module), attr)
    if not callable(found):
        msg = f'{target} is not callable'
        raise TypeError(msg)
    return cast('Resolved', found)
