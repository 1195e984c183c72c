"""A ROS face executable run as a subprocess, and the cycle process it starts.

The composed suite and the standalone bridge are each a face (`python -m <module>
--ros-args ...`) that starts its 1 kHz cycle in a child process; the tests that kill or
stop the face find that child by the pid it logs and read its record ring through
/proc/<pid>/fd (the same memory file the face maps), so what the cycle did without its
face is seen from the cycle's own records.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from biped_balance.loop.ipc import RecordLayout, RingReader

#: The repository (its packages on the child's PYTHONPATH).
REPO = Path(__file__).resolve().parents[2]


class FaceProcess:
    """A face executable with its cycle process; the face's stderr (and the child's) in a file.

    Args:
        tmp_path: where its stderr file goes.
        module: the face's module (`python -m module --ros-args ...`).
        ros_args: what follows --ros-args (e.g. ['-p', 'mock:=true']).
        layout: the cycle's record layout (its host fields first).
        started_text: what the face logs once its cycle runs.
    """

    def __init__(self, tmp_path: Path, module: str, ros_args: Sequence[str],
                 layout: RecordLayout, started_text: str) -> None:
        env = dict(os.environ,
                   PYTHONPATH=f'{REPO}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
        self.err_path = tmp_path / 'stderr.txt'
        self.layout = layout
        self.started_text = started_text
        self.err = self.err_path.open('w')
        cmd = [sys.executable, '-m', module, '--ros-args', *ros_args]
        # a session of its own: a Ctrl-C (SIGINT to the process group) can be sent to it
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=self.err,
                                     start_new_session=True)
        self.cycle_pid = 0

    def text(self) -> str:
        """What the face and its cycle process wrote on stderr so far."""
        return self.err_path.read_text()

    def wait_text(self, text: str, timeout_s: float = 60.0, *,
                  face_alive: bool = False) -> None:
        """Wait until `text` is on stderr.

        Fails after timeout_s, or as soon as the face has ended when `face_alive`.
        """
        deadline = time.monotonic() + timeout_s
        while text not in self.text():
            assert time.monotonic() < deadline, f'{text!r} not logged:\n{self.text()}'
            assert not face_alive or self.proc.poll() is None, f'the face ended:\n{self.text()}'
            time.sleep(0.1)

    def started(self, timeout_s: float = 60.0) -> FaceProcess:
        """Wait for the face's cycle to run; its cycle process's pid from the log."""
        self.wait_text(self.started_text, timeout_s, face_alive=True)
        found = re.search(r'cycle process (\d+):', self.text())
        assert found is not None, self.text()
        self.cycle_pid = int(found.group(1))
        assert self.cycle_pid != self.proc.pid
        return self

    def ring(self) -> RingReader:
        """The cycle process's ring, opened through /proc (from its newest record on)."""
        cmdline = Path(f'/proc/{self.cycle_pid}/cmdline').read_bytes().split(b'\0')
        ring_fd = int(cmdline[cmdline.index(b'--ring-fd') + 1])
        fd = os.open(f'/proc/{self.cycle_pid}/fd/{ring_fd}', os.O_RDWR)
        try:
            return RingReader(fd, self.layout)
        finally:
            os.close(fd)  # the mapping stays

    def cycle_alive(self) -> bool:
        """The cycle process runs (neither gone nor a zombie)."""
        try:
            os.kill(self.cycle_pid, 0)
        except ProcessLookupError:
            return False
        stat = Path(f'/proc/{self.cycle_pid}/stat').read_text()
        return stat.rsplit(')', 1)[1].split()[0] != 'Z'

    def close(self) -> None:
        """End what is left of it (by pid)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if self.cycle_pid and self.cycle_alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.cycle_pid, signal.SIGKILL)
        self.err.close()
