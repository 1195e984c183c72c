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
from types import SimpleNamespace
from typing import Any

from biped_balance.loop.cycle_link import CycleLink
from biped_balance.loop.process_host import CycleProcess
from hardware_bridge.nodes.bridge_node import stopped_line
from hardware_bridge.nodes.calibration import CalibrationSaver


class CycleFace:
    """Mixin of a face node, listed before rclpy's Node (whose `get_logger` it uses).

    Attributes:
        hello: the child's hello (pid, whether rclpy is imported there, its buses).
        granted: the real-time settings the child was granted (its 'ready' event).
    """

    hello: dict[str, Any]
    granted: str
    last_record: Any
    link: Any
    process: Any
    process_spec: Any
    bus_watch: Any
    saver: Any
    calibration_save_file: str
    _shutdown_report: dict[str, Any] | None

    @property
    def shutdown_report(self) -> dict[str, Any] | None:
        """The child's zero-torque shutdown report; None until its 'shutdown' event came.

        Keys: cycles, shutdown_frames_sent, shutdown_error.
        """
        return self._shutdown_report

    def start_cycle(self) -> dict[str, Any]:
        """Start the cycle process and its link; its first events; its first snapshot.

        Raises:
            RuntimeError: the cycle process did not start or does not answer (its reason).
        """
        self.process = CycleProcess(self.process_spec).start()
        self.link = CycleLink(self.process, self._on_records, self._on_event, self._on_end)
        for kind, text, t_s in list(self.process.events):  # hello, ready, first transitions
            self._on_event(kind, text, t_s)
        self.process.events.clear()
        snap = self.link.snapshot(timeout_s=10.0)
        if isinstance(snap, str):
            self.process.stop()
            msg = f'the cycle process does not answer: {snap}'
            raise RuntimeError(msg)
        self.bus_watch.labels = dict(snap['bus_labels'])
        self._watch_buses(snap)
        self.saver = CalibrationSaver(self.calibration_save_file,
                                      snap['load_cells']['revision'], self.get_logger())
        return dict(snap)

    def ask(self, name: str, args: Any = None) -> str | None:
        """A request to the cycle; None = accepted, else the refusal's reason."""
        if self.link is None:
            return f'{name}: the cycle process is not running'
        return self.link.request(name, args)

    def log_shutdown(self, code: int | None) -> None:
        """Log the child's zero-torque shutdown from its report (or that none came)."""
        rep = self._shutdown_report
        if rep is None:
            self.get_logger().error(
                f'the cycle process ended (exit {code}) without its shutdown report: its '
                'zero-torque shutdown is not confirmed (the D/A watchdog zeroes the outputs)')
            return
        last = self.last_record
        loop = SimpleNamespace(cycles=rep['cycles'],
                               overruns=int(last['overruns']) if last is not None else 0)
        diag = SimpleNamespace(shutdown_frames_sent=rep['shutdown_frames_sent'],
                               shutdown_error=rep['shutdown_error'])
        self.get_logger().info(stopped_line(loop, SimpleNamespace(diagnostics=lambda: diag)))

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
