"""What the nodes say about their health: transitions and bus changes logged, /diagnostics."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Final

from rclpy.node import Node

from biped_common.messages import (
    DIAG_ERROR,
    DIAG_OK,
    DIAG_WARN,
    DiagnosticData,
    diagnostic_array,
    ros_types,
)

#: Supervisor states whose entry zeroes the torque: logged as a warning with the reason.
STOP_STATES: Final = frozenset({'fault', 'estop'})


def log_transition(logger: Any, t_s: float, state: str, reason: str) -> None:
    """Log one supervisor state transition: FAULT / ESTOP as a warning, the rest as info.

    The reason of a stop is then in the process's log (and `ros2 launch`'s output), not only
    on balance/state and /diagnostics.
    """
    text = f'balance state {state} at {t_s:.3f} s' + (f': {reason}' if reason else '')
    if str(state) in STOP_STATES:
        logger.warning(text)
    else:
        logger.info(text)


class BusWatch:
    """Logs each bus of a bridge that goes down or comes back, as it happens.

    The bridge keeps the torque off and reopens a dead bus by itself; without this the
    only trace is in /diagnostics (a missing can0 showed in the log only at exit). A bus
    still down is logged again every `repeat` updates.

    Args:
        logger: an rclpy logger.
        labels: bus name -> how to name it in the log (e.g. 'socketcan/can0'); a bus
            without one is named as is.
        repeat: updates between two reports of a bus that stays down.
    """

    def __init__(self, logger: Any, labels: Mapping[str, str] | None = None,
                 repeat: int = 30) -> None:
        self.logger = logger
        self.labels = dict(labels or {})
        self.repeat = repeat
        self._down_for: dict[str, int] = {}

    def update(self, buses_up: Mapping[str, bool], last_error: str) -> None:
        """Log the changes since the last call (buses_up: bus name -> open)."""
        for name, up in buses_up.items():
            if up:
                if self._down_for.pop(name, None) is not None:
                    self.logger.info(f'bus {self.labels.get(name, name)} is up again')
                continue
            n = self._down_for.get(name, 0)
            if n % self.repeat == 0:
                self.logger.error(
                    f'bus {self.labels.get(name, name)} is down ({last_error or "not opened"}): '
                    'no sensor data, torque off; the bridge keeps trying to reopen it')
            self._down_for[name] = n + 1


class Diagnostics:
    """Publishes diagnostic_msgs/DiagnosticArray on /diagnostics from plain statuses.

    Args:
        node: the publishing node.
    """

    def __init__(self, node: Node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.types = ros_types()
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def publish(self, stamp_s: float, statuses: Sequence[DiagnosticData]) -> None:
        """Publish one array."""
        self._pub.publish(diagnostic_array(self.types, stamp_s, statuses))


def level_of(faults: Sequence[str], warnings: Sequence[str] = ()) -> int:
    """DIAG_ERROR with faults, DIAG_WARN with warnings only, else DIAG_OK."""
    if faults:
        return DIAG_ERROR
    return DIAG_WARN if warnings else DIAG_OK
