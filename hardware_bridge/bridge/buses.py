"""The bridge's buses: opened lazily, reopened with back-off after an error, never raising.

Shared by the stages that read (`decode`) and write (`send`) the buses. A bus error of any
kind (python-can, the OS, a factory's own exception) is counted and described here, never
raised; the bus whose receive failed, or whose sends failed `SEND_FAILS_BEFORE_REOPEN`
cycles in a row, is closed at the end of the cycle and reopened after its back-off, which
doubles up to `reopen_backoff_max_s` and is reset after a good run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final

import can

from hardware_bridge.codec.layout import BusConfig

#: Opens one bus of the layout; raise can.CanError / OSError when it cannot.
BusFactory = Callable[[BusConfig], can.BusABC]

#: Consecutive cycles with a failed send on a bus (its sockets kept open and the zero
#: frames retried every cycle) after which the bus is closed and reopened with back-off.
#: 10 cycles: the D/A board's watchdog (10 ms) has zeroed the outputs by then.
SEND_FAILS_BEFORE_REOPEN: Final[int] = 10

#: Tolerance on scheduled times (float sums of cycle times), s.
TIME_EPS_S: Final[float] = 1e-9

#: Cycles a bus must run without error before its reopen back-off is reset.
_BACKOFF_RESET_CYCLES: Final[int] = 100


def default_bus_factory(bus: BusConfig) -> can.BusABC:
    """Open a bus with python-can from its layout entry."""
    return can.Bus(**bus.bus_kwargs())  # type: ignore[arg-type]  # python-can checks them


class BusState:
    """One bus of the layout: its python-can bus (None while closed) and its error state."""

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


class Buses:
    """The buses of a layout, their opening, errors and reopen back-off.

    Args:
        buses: the layout's buses.
        factory: opens one bus.
        backoff_initial_s: the first reopen back-off, s.
        backoff_max_s: the largest back-off, s.
    """

    def __init__(self, buses: tuple[BusConfig, ...] | list[BusConfig], factory: BusFactory,
                 backoff_initial_s: float, backoff_max_s: float) -> None:
        self.factory = factory
        self.states = [BusState(b, backoff_initial_s) for b in buses]
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.errors = 0  # python-can errors (send, receive, open)
        self.reopens = 0  # successful reopens
        self.last_error = ''  # text of the last error

    def open(self, b: BusState, now_s: float) -> None:
        """Open `b` (a failure is counted and the reopen scheduled)."""
        try:
            b.bus = self.factory(b.config)
        except Exception as exc:  # any error of the factory: reported, retried with back-off
            self.error(b, now_s, 'open', exc)
            return
        b.good_cycles = 0
        b.send_fail_run = 0
        if b.was_open:
            self.reopens += 1
        b.was_open = True

    def error(self, b: BusState, now_s: float, op: str, exc: BaseException, *,
              close: bool = True) -> None:
        """Count and describe a bus error; `close`: close the bus and schedule a reopen."""
        self.errors += 1
        self.last_error = f'{b.config.name}: {op} failed: {type(exc).__name__}: {exc}'
        if close:
            self.close_failed(b, now_s)

    def close_failed(self, b: BusState, now_s: float) -> None:
        """Close a failed bus and schedule its reopen after the back-off (doubling)."""
        self.shutdown(b)
        b.reopen_at_s = (now_s if math.isfinite(now_s) else 0.0) + b.backoff_s
        b.backoff_s = min(2.0 * b.backoff_s, self.backoff_max_s)
        b.good_cycles = 0
        b.send_fail_run = 0

    def shutdown(self, b: BusState) -> None:
        """Shut a bus down (a dead bus may fail to: reported, never raised)."""
        if b.bus is None:
            return
        try:
            b.bus.shutdown()
        except Exception as exc:
            self.last_error += f' ({b.config.name}: shutdown failed: {type(exc).__name__}: {exc})'
        b.bus = None

    def end_cycle(self, now_s: float) -> None:
        """The cycle's bus bookkeeping, after its frames were sent.

        A bus whose receive failed, or whose sends failed for SEND_FAILS_BEFORE_REOPEN
        cycles in a row, is closed now (after this cycle's zero frames were tried on it) and
        reopened with back-off; a send error alone keeps the bus open so that the zero
        frames are retried every cycle.
        """
        for b in self.states:
            if b.bus is None:
                continue
            if b.send_failed:
                b.send_fail_run += 1
            elif b.send_fail_run:
                b.send_fail_run = 0
            if b.rx_failed or b.send_fail_run >= SEND_FAILS_BEFORE_REOPEN:
                self.close_failed(b, now_s)
                continue
            if b.send_failed:
                b.good_cycles = 0
            else:
                b.good_cycles += 1
                if b.good_cycles == _BACKOFF_RESET_CYCLES:
                    b.backoff_s = self.backoff_initial_s

    def backoff_s(self, bus_name: str) -> float:
        """The current reopen back-off of a bus, s.

        Raises:
            KeyError: unknown bus.
        """
        for b in self.states:
            if b.config.name == bus_name:
                return b.backoff_s
        msg = f'no bus {bus_name!r}'
        raise KeyError(msg)
