"""The controller's side of the bridge: which bridge faults it reacts to, and the reset protocol.

Written once for every driver of the loop (the composed suite's cycle, the lockstep runner,
the distributed nodes). No bridge import: the bridge is used through four members
(`latched_fault`, `reset_faults`, `set_command`, `clear_command`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, Protocol

from balance_controller.supervisor.config import SupervisorCommand, SupervisorState
from biped_common.faults import COMMAND_FAULT_KINDS, Fault, as_fault


class CommandSink(Protocol):
    """What the hand-over drives: the bridge core's command and fault-reset API."""

    @property
    def latched_fault(self) -> Fault | str:
        """The latched fault ('' when none)."""
        ...

    def reset_faults(self) -> None:
        """Ask the bridge to clear its latched fault."""
        ...

    def set_command(self, stamp_s: float, names: Sequence[str],
                    efforts_nm: Sequence[float]) -> None:
        """Store a joint torque command."""
        ...

    def clear_command(self) -> None:
        """Withdraw the command."""
        ...


#: Cycles a reset keeps asking the bridge to clear its latched fault (2 s at 1 kHz).
RESET_WINDOW_CYCLES: Final[int] = 2000

_INIT = SupervisorState.INIT


def controller_faults(bridge_faults: Sequence[Fault | str]) -> tuple[Fault, ...]:
    """The bridge faults the controller must react to: all but this cycle's command faults.

    The rule, the same in every driver: a fault (not latched) whose kind is one of
    `COMMAND_FAULT_KINDS` (`command_missing`, `command_stale`, `command_invalid`) is
    dropped: it describes what the controller itself sent (nothing, while it waits in
    INIT), and passing it back would keep the controller waiting forever. Every other fault
    stays, a latched one (`fault_latched: <reason>`) whatever its kind: the bridge
    holds zero torque until its latch is reset, and a controller that ignored it would
    command (and integrate) into a dead output. The reset protocol (`CommandHandover`)
    clears such a latch.

    Args:
        bridge_faults: the bridge's faults (`Fault` values; text 'kind: detail' is read
            with `Fault.parse`).

    Returns:
        The faults to pass as `SupervisorInputs.upstream_faults`, in their order.
    """
    if not bridge_faults:  # the common case, every cycle: no generator
        return ()
    kept = []
    for f in bridge_faults:
        fault = as_fault(f)
        if fault.latched or fault.kind not in COMMAND_FAULT_KINDS:
            kept.append(fault)
    return tuple(kept)


class CommandHandover:
    """Hands the supervisor's command to the bridge each cycle; runs the reset protocol.

    Per cycle: `before_receive(bridge)` before the bus read, then, once the supervisor has
    computed this sample's command, `hand_over(bridge, cmd)` before the D/A write.

    Without a reset in progress: an enabled command is stored (`set_command`), any other
    is withdrawn (`clear_command`: the bridge sends zero torque, `command_missing`).

    The reset protocol, counted in cycles (the same in simulated and real time), begins when
    `begin_reset()` is called (an accepted supervisor reset, or the bridge's own reset):

    1. for at most `window_cycles` cycles, each cycle whose bridge holds a latched fault
       asks the bridge to reset it (`reset_faults`, applied by its next D/A write, refused
       while a fault is still active);
    2. while the supervisor is in INIT (waiting, zero torque) a valid zero command is
       stored instead of withdrawing the command, so that the bridge sees no command fault
       and can clear its latch (its outputs are enabled at zero torque);
    3. the reset ends when the supervisor commands (it takes the bridge over), when it
       leaves INIT otherwise (FAULT / ESTOP: the command is withdrawn), by `cancel()` (an
       e-stop), or when the window is over with the latch still held (the reset failed:
       ask again once the cause is gone).

    Args:
        window_cycles: cycles the latch reset is retried (>= 1).

    Raises:
        ValueError: window_cycles < 1.
    """

    __slots__ = ('_left', '_resetting', 'window_cycles')

    def __init__(self, window_cycles: int = RESET_WINDOW_CYCLES) -> None:
        if type(window_cycles) is not int or window_cycles < 1:
            msg = f'window_cycles must be an int >= 1, got {window_cycles!r}'
            raise ValueError(msg)
        self.window_cycles = window_cycles
        self._left = 0
        self._resetting = False

    @property
    def resetting(self) -> bool:
        """True while a reset is in progress."""
        return self._resetting

    def begin_reset(self) -> None:
        """Begin (or restart) the reset protocol at the next cycle."""
        self._left = self.window_cycles
        self._resetting = True

    def cancel(self) -> None:
        """End a reset in progress (an e-stop): the next hand-over withdraws the command."""
        self._left = 0
        self._resetting = False

    def before_receive(self, bridge: CommandSink) -> None:
        """Start of a cycle: during a reset, ask the bridge to reset its latched fault."""
        if self._resetting and bridge.latched_fault:
            if self._left > 0:
                bridge.reset_faults()
            else:
                self.cancel()  # refused for the whole window: the cause is still there

    def hand_over(self, bridge: CommandSink, cmd: SupervisorCommand) -> None:
        """Store (or withdraw) this sample's command; one cycle of the reset protocol."""
        if not self._resetting:
            if cmd.enabled:
                bridge.set_command(cmd.stamp_s, cmd.joint_names, cmd.effort_nm)
            else:
                bridge.clear_command()
            return
        if cmd.enabled:  # the supervisor takes the bridge over: the reset is done
            bridge.set_command(cmd.stamp_s, cmd.joint_names, cmd.effort_nm)
            self.cancel()
            return
        if cmd.state is not _INIT:
            bridge.clear_command()
            self.cancel()
            return
        bridge.set_command(cmd.stamp_s, cmd.joint_names, (0.0,) * len(cmd.joint_names))
        self._left -= 1
