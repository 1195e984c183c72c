"""Stage 2 of the bridge cycle: the command guard (which torques may be sent this cycle).

`set_command` checks a command when it is stored (names exactly the configured joints,
finite real efforts and stamp; never raises: a bad command is stored as invalid); `check`
judges the stored command in each cycle: missing, invalid, or stale (held more than
`command_timeout_cycles` cycles, or its stamp more than `command_timeout_s` old or ahead).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from biped_common.faults import Fault, FaultKind
from hardware_bridge.bridge.buses import TIME_EPS_S
from hardware_bridge.bridge.config import BridgeConfig

#: The fault of every cycle without a command (one value, built once).
_COMMAND_MISSING: Final[Fault] = Fault(FaultKind.COMMAND_MISSING, 'no command received')


@dataclass
class StoredCommand:
    """The latest command, as stored by `CommandStage.set_command`."""

    stamp_s: float
    efforts_nm: list[float]  # in configured joint order
    error: Fault | None  # None when valid
    cycle: int = 0  # cycles transmitted when it was set


def real(value: object) -> float | None:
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


def safe_repr(value: object, limit: int = 80) -> str:
    """`repr(value)` for a message, cut to `limit` characters; never raises.

    An int beyond Python's digit limit (10**5000) raises ValueError in repr, and any object's
    __repr__ may raise: the message then names the type.
    """
    try:
        text = repr(value)
    except Exception:  # the int digit limit, a broken __repr__
        return f'<{type(value).__name__} that cannot be shown>'
    return text if len(text) <= limit else text[:limit - 3] + '...'


class CommandStage:
    """The stored command and its checks.

    Args:
        config: the bridge configuration (joints, command timeout).
    """

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self._n_joints = len(config.joint_names)
        self._joint_index = {j: i for i, j in enumerate(config.joint_names)}
        self._joint_set = frozenset(config.joint_names)
        self._joint_order = tuple(config.joint_names)
        self._timeout_cycles = config.command_timeout_cycles
        self._timeout_hi_s = config.command_timeout_s + TIME_EPS_S
        self.command: StoredCommand | None = None
        self.rejects = 0  # commands refused by the checks of set_command

    def set_command(self, stamp_s: float, names: Sequence[str], efforts_nm: Sequence[float],
                    transmits: int) -> None:
        """Store a command (see `BridgeCore.set_command`); `transmits`: cycles sent so far."""
        stamp = real(stamp_s)
        try:  # names' elements compare themselves: an array's or a foreign __eq__ may raise
            fast = (type(names) is tuple and names == self._joint_order and stamp is not None
                    and type(efforts_nm) in (tuple, list))
        except Exception:  # the full check below names what is wrong
            fast = False
        if fast:
            # the common case (the in-process supervisor): the configured order, floats;
            # anything else takes the full check below
            efforts = list(efforts_nm)
            if len(efforts) == self._n_joints:
                isfinite = math.isfinite
                for v in efforts:
                    if type(v) is not float or not isfinite(v):
                        break
                else:
                    self.command = StoredCommand(stamp, efforts, None, transmits)  # type: ignore[arg-type]
                    return
        error = ''  # the detail of a command_invalid fault
        efforts = [0.0] * self._n_joints
        try:
            names = list(names)
            raw = list(efforts_nm)
            name_set = set(names)
        except Exception as exc:  # not iterables, unhashable names ...
            names, raw, name_set = [], [], set()
            error = f'names / efforts are not sequences ({exc})'
        if not error and stamp is None:
            error = f'stamp {safe_repr(stamp_s)} is not a finite real number'
        if not error and len(names) != len(raw):
            error = f'{len(names)} names but {len(raw)} efforts'
        if not error and (len(name_set) != len(names) or name_set != self._joint_set):
            missing = sorted(self._joint_set - name_set, key=str)
            try:
                unknown = safe_repr(sorted(name_set - self._joint_set, key=str), 400)
            except Exception:  # str() of a name raises (an int beyond the digit limit)
                unknown = '<names that cannot be shown>'
            error = (
                f'joint names {safe_repr(names, 400)} are not the configured '
                f'set (missing {missing}, unknown {unknown}, duplicates '
                f'{len(names) != len(name_set)})'
            )
        if not error:
            index = self._joint_index
            for name, v in zip(names, raw, strict=True):
                x = real(v)
                if x is None:
                    error = (f'effort of {name} is {safe_repr(v)}, not a finite '
                             'real number')
                    break
                efforts[index[name]] = x
        fault = None
        if error:
            self.rejects += 1
            fault = Fault(FaultKind.COMMAND_INVALID, error)
        self.command = StoredCommand(-math.inf if stamp is None or error else stamp, efforts,
                                     fault, transmits)

    def check(self, now_s: float, cycle: int) -> Fault | None:
        """This cycle's fault of the stored command (None: it may be sent).

        Counted in cycles (exact, and immune to a frozen clock) and in stamp age (a command
        computed from an old sample), with 1 ns of float tolerance.
        """
        cmd = self.command
        if cmd is None:
            return _COMMAND_MISSING
        if cmd.error is not None:
            return cmd.error
        age = now_s - cmd.stamp_s
        held = cycle - cmd.cycle
        if held > self._timeout_cycles:
            return Fault(FaultKind.COMMAND_STALE,
                         f'set {held} cycles ago > timeout {self._timeout_cycles} cycles')
        if age > self._timeout_hi_s:
            return Fault(FaultKind.COMMAND_STALE, f'age {age * 1e3:.1f} ms > timeout '
                         f'{self.config.command_timeout_s * 1e3:.1f} ms')
        if age < -self._timeout_hi_s:
            return Fault(FaultKind.COMMAND_STALE, f'stamp {-age * 1e3:.1f} ms in the future')
        return None
