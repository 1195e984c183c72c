"""Stage 3 of the bridge cycle: the fault latch (zero torque until an explicit reset).

Once the torque was enabled, the first fault of a cycle that zeroes it is latched: every
later cycle lists its latch (`fault_latched: <first reason>`) and keeps the torque at zero,
even when the cause is gone, until `request_reset()` is applied by a cycle that detects no
fault. A fault a caller holds (`hold`) is one more fault of every cycle until released. An
orderly shutdown latches nothing.
"""

from __future__ import annotations

from biped_common.faults import Fault, FaultSource
from hardware_bridge.bridge.command import safe_repr


class FaultLatch:
    """The latched fault, its reset and the caller's held fault."""

    __slots__ = ('_armed', '_reset_requested', 'held', 'latched', 'listing')

    def __init__(self) -> None:
        self._armed = False  # torque was enabled at least once since start
        self.latched: Fault | None = None  # the first reason, None when not latched
        self.listing: Fault | None = None  # ... as listed: fault_latched: <reason>
        self._reset_requested = False
        self.held: Fault | None = None  # a fault the caller holds (hold), None when none

    def request_reset(self) -> None:
        """Ask to clear the latch; applied by the next `apply`."""
        self._reset_requested = True

    def hold(self, reason: Fault | str) -> None:
        """Hold `reason` as a fault of every cycle ('' releases it).

        Raises:
            ValueError: `reason` is not a string, or does not start with `kind:` ('' releases).
        """
        if not isinstance(reason, str) or (reason and ':' not in reason):
            msg = f"hold_fault reason must be '' or 'kind: text', got {safe_repr(reason)}"
            raise ValueError(msg)
        self.held = Fault.parse(reason, FaultSource.HELD) if reason else None

    def apply(self, faults: list[Fault], events: list[str], shutting: bool) -> bool:
        """This cycle's held fault, the reset and the latch; True: the torque may be enabled.

        `faults` are the cycle's faults so far (sensors, command); the held fault and the
        latch's listing are appended to them. A reset asked for is applied if no fault is
        active (warning `fault_reset`), else refused (warning `fault_reset_refused`).
        """
        if self.held is not None:
            faults.append(self.held)
        if self._reset_requested:
            self._reset_requested = False
            if self.latched and faults:
                events.append(f'fault_reset_refused: still active: {faults[0]}')
            elif self.latched:
                events.append(f'fault_reset: cleared the latched {self.latched}')
                self.latched = self.listing = None
        if self.latched:
            faults.append(self.listing)  # type: ignore[arg-type]
        enabled = not faults and not shutting
        if enabled:
            self._armed = True
        return enabled

    def latch(self, faults: list[Fault], shutting: bool) -> None:
        """After the send: latch the cycle's first fault if the torque was ever enabled.

        An orderly shutdown is not a fault: its stale command (no one commands any more)
        must not leave a latched fault behind.
        """
        if faults and self._armed and not self.latched and not shutting:
            self.latched = faults[0]
            self.listing = faults[0].as_latched()

