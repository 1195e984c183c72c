"""What both ROS faces of a cycle process do alike: the host's events and the child's end.

The composed suite (`suite.py`) and the standalone bridge (`bridge.py`) each run their
cycle in a child process (`biped_balance.loop.process_host`) and stay its ROS face; the
host's own events (hello, ready, shutdown, error, stopped) and the child ending by itself
mean the same to both.
"""

from __future__ import annotations

import json
import os
import signal
from typing import Any


class CycleFace:
    """Mixin of a face node, listed before rclpy's Node (whose `get_logger` it uses).

    Attributes:
        hello: the child's hello (pid, whether rclpy is imported there, its buses).
        granted: the real-time settings the child was granted (its 'ready' event).
    """

    hello: dict[str, Any]
    granted: str
    _shutdown_report: dict[str, Any] | None

    def host_event(self, kind: str, text: str) -> bool:
        """Take one of the process host's own events; False: not one of them."""
        if kind == 'hello':
            self.hello = json.loads(text)
        elif kind == 'ready':
            self.granted = text.split(' ', 1)[1] if ' ' in text else text
        elif kind == 'shutdown':
            self._shutdown_report = json.loads(text)
        elif kind == 'error':
            self.get_logger().error(f'cycle process: {text}')
        elif kind == 'stopped':
            self.get_logger().info(f'cycle process stopped ({text})')
        else:
            return False
        return True

    def _on_end(self, code: int | None) -> None:
        """The cycle process ended by itself (reader thread).

        Exit 0 is an orderly stop (SIGINT / SIGTERM reached it first, e.g. Ctrl-C, which the
        face gets too): the face stops as on its own signal. Anything else is an error
        (`link.error`: run_standalone exits 1 with it).
        """
        handled = signal.getsignal(signal.SIGINT) not in (signal.default_int_handler,
                                                            signal.SIG_DFL, None)
        if code == 0 and handled:  # (a handler that stops: run_standalone's, not Python's)
            self.get_logger().info('the cycle process stopped (zero-torque shutdown done): '
                                   'stopping the face')
            os.kill(os.getpid(), signal.SIGINT)  # run_standalone's orderly stop, exit 0
