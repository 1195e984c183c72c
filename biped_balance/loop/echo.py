"""A stand-in cycle for the tests and the benchmark (bench/ipc.py): counts, answers, fails."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from typing import Final

from biped_balance.loop.ipc import Field
from biped_balance.loop.process_spec import ProcessSpec

#: The record fields of `EchoCycle`.
ECHO_FIELDS: Final = (
    Field('count', 'i8', description='steps so far'),
    Field('value', 'f8', description="the last accepted 'set' request's value"),
    Field('values', 'f8', count=4, description='count, four times (a torn record shows)'),
    Field('note', 'text', count=24, description='str(count)'),
)


class EchoCycle:
    """A stand-in cycle: counts, answers requests, can fail; for tests and bench/ipc.py.

    Requests: 'set' (a finite number: accepted, written in `value`; else refused),
    'refuse' (always refused), 'fail' (the next step raises), 'emit' (an event with args),
    'module_loaded' (refused with '<args> is imported' when module `args` is in this
    process's sys.modules, accepted when not).

    Args:
        progress_path: a file where the step count is written every 50 steps ('' = none).
        shutdown_path: a file written by `shutdown()` ('shutdown <count>').
        fail_after: the step after this many raises (0: never).
        chatty: emit an event every step (fills the event pipe when nobody reads).
    """

    def __init__(self, progress_path: str = '', shutdown_path: str = '',
                 fail_after: int = 0, chatty: bool = False) -> None:
        self.count = 0
        self.value = 0.0
        self.fail_after = fail_after
        self.chatty = chatty
        self.progress_path = progress_path
        self.shutdown_path = shutdown_path
        self._emit: Callable[[str, str], bool] | None = None
        self._fail = False
        self._progress_fd = (os.open(progress_path, os.O_WRONLY | os.O_CREAT, 0o644)
                             if progress_path else None)

    def bind_events(self, emit: Callable[[str, str], bool]) -> None:
        """Keep the host's event sender."""
        self._emit = emit

    def step(self, now_s: float) -> dict[str, object]:
        """Count; the record."""
        if self._fail or (self.fail_after and self.count >= self.fail_after):
            msg = f'EchoCycle failing as asked at step {self.count + 1}'
            raise RuntimeError(msg)
        self.count += 1
        n = self.count
        if self._progress_fd is not None and n % 50 == 0:
            os.pwrite(self._progress_fd, f'{n:>20}\n'.encode(), 0)
        if self.chatty and self._emit is not None:
            self._emit('log', f'step {n}')
        return {'count': n, 'value': self.value, 'values': (n, n, n, n), 'note': str(n)}

    def request(self, name: str, args: object) -> str | None:
        """Accept or refuse (see the class's docstring)."""
        if name == 'set':
            if isinstance(args, (int, float)) and math.isfinite(args):
                self.value = float(args)
                return None
            return f'set: needs a finite number, got {args!r}'
        if name == 'refuse':
            return 'refused as asked'
        if name == 'fail':
            self._fail = True
            return None
        if name == 'module_loaded':
            return f'{args} is imported' if args in sys.modules else None
        if name == 'emit':
            return None if self._emit is not None and self._emit('log', str(args)) else (
                'emit: the event was dropped')
        return f'unknown request {name!r}'

    def shutdown(self) -> None:
        """Write the shutdown file (a real cycle sends its zero-torque frames here)."""
        if self.shutdown_path:
            with open(self.shutdown_path, 'w') as f:
                f.write(f'shutdown {self.count}\n')
        if self._progress_fd is not None:
            os.close(self._progress_fd)
            self._progress_fd = None


def echo_spec(**kwargs: object) -> ProcessSpec:
    """A `ProcessSpec` of `EchoCycle` (keywords: EchoCycle's, or ProcessSpec's after 'spec_')."""
    spec_kw = {k[5:]: v for k, v in kwargs.items() if k.startswith('spec_')}
    cycle_kw = {k: v for k, v in kwargs.items() if not k.startswith('spec_')}
    return ProcessSpec(factory='biped_balance.loop.echo:EchoCycle', kwargs=cycle_kw,
                       fields=ECHO_FIELDS, **spec_kw)  # type: ignore[arg-type]  # checked there
