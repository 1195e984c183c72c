"""The 1 kHz cycle in a process of its own that never imports rclpy, and its host in the face.

The parent (the ROS face: publishers, bag, parameters, services, diagnostics) starts the
child with `CycleProcess(spec).start()`; the child (`python -m
biped_balance.loop.process_host`, started explicitly: no multiprocessing, which would
re-import the parent's `__main__` or fork a process with DDS threads) builds its cycle from
the factory named in the picklable `ProcessSpec`, runs it in a `DeadlineLoop` with the
real-time settings, and after every period writes one record (this module's host fields,
then the cycle's) into the shared ring (`biped_balance.loop.ipc`). Requests go the other
way through a pipe the cycle polls without blocking at the start of each period and are
answered with None (accepted) or the refusal's reason (notifications, request id 0, are
not answered); answers and rare events go back
through a pipe the cycle never waits on (full: dropped and counted).

A cycle is any object with:

- `step(now_s) -> record | None`: one period (now_s: CLOCK_MONOTONIC at the cycle start,
  s); the record is a mapping field name -> value of the spec's fields (or what the
  spec's `pack` function writes into the slot); None: no record this period;
- `request(name, args) -> str | None`: a request of the face, None = accepted;
- `shutdown()`: the zero-torque shutdown cycles (in the loop thread, after the last step,
  also when a step raised);
- optional `open(now_s)`: before the first cycle, in the loop thread (e.g. open the buses);
- optional `bind_events(emit)`: receives `emit(kind, text) -> bool`, which queues an event
  for the face (e.g. a supervisor transition or a log line) and never blocks.

What the child does when the face dies or hangs, and on signals:

- **Face dies** (SIGKILL, crash): the request pipe reaches its end (and the parent pid
  changes). The cycle keeps running (the robot keeps balancing: a fall is worse than a
  controller without its ROS face), the child says so on stderr once with its pid, and
  the operator stops it with SIGINT / SIGTERM (Ctrl-C on the terminal reaches it: it stays
  in the face's process group). `on_face_lost='stop'` makes it stop at once instead.
- **Face hangs** (SIGSTOP, a publisher stuck in DDS): nothing to detect: the ring
  overwrites the records nobody reads (the reader counts them lost when it resumes) and
  events that find the pipe full are dropped and counted; the cycle never waits.
- **SIGINT / SIGTERM**: the loop stops after the current cycle, `shutdown()` sends its
  zero-torque cycles, the child exits 0.
- **The cycle fails** (a step raises): `shutdown()` runs at once in the loop thread
  (zero torque), the error goes to stderr and to the face as an event, exit code 1.

The parts: the spec and the host's fields (`process_spec`), the child's host and entry
(`process_child`), the stand-in `EchoCycle` (`echo`); this module is the parent's handle
(`CycleProcess`), the child's command (``python -m biped_balance.loop.process_host``) and
re-exports their names.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Mapping, Sequence
from typing import IO, cast

from biped_balance.loop.echo import ECHO_FIELDS, EchoCycle, echo_spec
from biped_balance.loop.ipc import (
    MessagePipe,
    Records,
    RingReader,
    Wakeup,
    create_ring_file,
)
from biped_balance.loop.process_child import child_main
from biped_balance.loop.process_spec import (
    FACE_LOST_POLICIES,
    HOST_FIELDS,
    HOST_REQUESTS,
    MAX_TEXT_BYTES,
    START_TIMEOUT_S,
    Cycle,
    ProcessSpec,
    Resolved,
    resolve,
)

__all__ = [
    'ECHO_FIELDS',
    'FACE_LOST_POLICIES',
    'HOST_FIELDS',
    'HOST_REQUESTS',
    'MAX_TEXT_BYTES',
    'START_TIMEOUT_S',
    'Cycle',
    'CycleProcess',
    'EchoCycle',
    'ProcessSpec',
    'Resolved',
    'child_main',
    'echo_spec',
    'resolve',
    'stop_process',
]


def stop_process(proc: subprocess.Popen, sig: int, timeout_s: float) -> int | None:
    """Send `sig` to a running child, wait up to timeout_s, then SIGKILL; its exit code."""
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
    return proc.returncode


class CycleProcess:
    """The parent's handle on the cycle process: the ring's reader, requests, events, stop.

    Args:
        spec: what the child runs.
        stderr: the child's stderr (None: the parent's, e.g. the terminal or the launch log).
        env: the child's environment (None: the parent's).
        python: the interpreter, or a command prefix that runs `-m module args` as it
            would (e.g. a recording wrapper of bench/ros_loop.py).

    Attributes:
        reader: the ring's reader (after `start()`).
        events: events received and not yet taken (kind, text, t_s), oldest first.
        pid: the child's pid (after `start()`).
    """

    def __init__(self, spec: ProcessSpec, *, stderr: int | IO[bytes] | None = None,
                 env: Mapping[str, str] | None = None,
                 python: str | Sequence[str] = sys.executable) -> None:
        self.spec = spec
        self.layout = spec.layout()
        self.stderr = stderr
        self.env = None if env is None else dict(env)
        self.python = python
        self.reader: RingReader | None = None
        self.events: deque[tuple[str, str, float]] = deque(maxlen=10000)
        self.proc: subprocess.Popen | None = None
        self.pid = 0
        self._answers: dict[int, str | None] = {}
        self._next_id = 0
        self._fds: list[int] = []

    def start(self, timeout_s: float = START_TIMEOUT_S) -> CycleProcess:
        """Start the child and wait for its first cycle.

        Raises:
            RuntimeError: it did not start (its reason, from its error event or exit code).
        """
        ring_fd = create_ring_file(self.layout, self.spec.slots)
        self._fds = [ring_fd]
        self.wakeup = Wakeup()
        req_r, req_w = os.pipe()
        evt_r, evt_w = os.pipe()
        prefix = [self.python] if isinstance(self.python, str) else list(self.python)
        cmd = [*prefix, '-m', 'biped_balance.loop.process_host', '--ring-fd', str(ring_fd),
               '--wake-fd', str(self.wakeup.fd), '--req-fd', str(req_r), '--evt-fd', str(evt_w),
               '--parent-pid', str(os.getpid())]
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=self.stderr,
                                         env=self.env,
                                         pass_fds=(ring_fd, self.wakeup.fd, req_r, evt_w))
        except BaseException:
            for fd in (req_w, evt_r):
                os.close(fd)
            self.close()
            raise
        finally:
            os.close(req_r)
            os.close(evt_w)
        self.pid = self.proc.pid
        self.requests = MessagePipe(req_w)
        self.event_pipe = MessagePipe(evt_r)
        try:
            stdin = self.proc.stdin
            assert stdin is not None  # opened with stdin=PIPE
            stdin.write(pickle.dumps(self.spec))
            stdin.close()
        except BrokenPipeError:
            pass  # it died at once: its exit code says why below
        deadline = time.monotonic() + timeout_s
        while True:
            self.poll()
            kinds = [e[0] for e in self.events]
            if 'ready' in kinds:
                break
            if 'error' in kinds or self.proc.poll() is not None:
                reason = next((e[1] for e in self.events if e[0] == 'error'), '')
                self.stop()
                msg = (f'the cycle process did not start (exit {self.proc.returncode}): '
                       f'{reason or "see its stderr"}')
                raise RuntimeError(msg)
            if time.monotonic() > deadline:
                self.stop()
                msg = f'the cycle process did not start within {timeout_s} s'
                raise RuntimeError(msg)
            self.event_pipe.wait(0.05)
        self.reader = RingReader(ring_fd, self.layout, from_start=True)
        return self

    @property
    def alive(self) -> bool:
        """The child runs."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        """The child's exit code (None while it runs)."""
        return None if self.proc is None else self.proc.poll()

    @property
    def ring_fd(self) -> int:
        """The shared ring's descriptor in this process (-1 before `start` and after `close`)."""
        return self._fds[0] if self._fds else -1

    @property
    def unclaimed_answers(self) -> int:
        """Answers received (`poll`) and not taken yet (`answer`); notifications get none."""
        return len(self._answers)

    def poll(self) -> list[tuple[str, str, float]]:
        """Take the answers and events the child sent (never blocks); the new events."""
        new: list[tuple[str, str, float]] = []
        for message in self.event_pipe.receive():
            # the child sends ('answer', id, reason) and ('event', kind, text, t_s) tuples
            m = cast('tuple[object, ...]', message)
            if m[0] == 'answer':
                self._answers[m[1]] = m[2]  # type: ignore[index,assignment]
            elif m[0] == 'event':
                new.append(cast('tuple[str, str, float]', m[1:]))
        self.events.extend(new)
        return new

    def send_request(self, name: str, args: object = None) -> int | None:
        """Send a request without waiting; its id (None: the pipe is full, not sent)."""
        self._next_id += 1
        rid = self._next_id
        return rid if self.requests.send(('request', rid, name, args)) else None

    def notify(self, name: str, args: object = None) -> bool:
        """Send a request nobody waits for (no answer comes back); False: the pipe is full.

        For the many small messages of a face (e.g. each torque command received): the cycle
        runs it as a request at the start of its next period; a refusal is dropped.
        """
        requests = self.__dict__.get('requests')  # None once stopped (closed)
        return requests is not None and requests.send(('request', 0, name, args))

    def answer(self, rid: int) -> tuple[bool, str | None]:
        """(answered, reason) of request `rid` (poll first); an answer is taken once."""
        if rid in self._answers:
            return True, self._answers.pop(rid)
        return False, None

    def request(self, name: str, args: object = None, timeout_s: float = 2.0) -> str | None:
        """Send a request and wait for its answer: None = accepted, else the reason.

        A request the child cannot take or does not answer in time gets a reason saying so.
        """
        if not self.alive:
            return f'{name}: the cycle process is not running'
        rid = self.send_request(name, args)
        if rid is None:
            return f'{name}: the cycle process is not taking requests (queue full)'
        deadline = time.monotonic() + timeout_s
        while True:
            self.poll()
            done, reason = self.answer(rid)
            if done:
                return reason
            left = deadline - time.monotonic()
            if left <= 0 or not self.alive:
                return f'{name}: no answer from the cycle process within {timeout_s:g} s'
            self.event_pipe.wait(min(left, 0.05))

    def records(self, timeout_s: float, limit: int | None = None) -> Records:
        """Wait (eventfd) up to timeout_s for records; the ones not read yet."""
        reader = self.reader
        assert reader is not None  # set by start()
        out = reader.read(limit)
        if out.size:
            return out
        self.wakeup.wait(timeout_s)
        return reader.read(limit)

    def stop(self, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int | None:
        """Signal the child (its zero-torque shutdown), wait, SIGKILL after timeout_s; exit code."""
        p = self.proc
        if p is not None:
            stop_process(p, sig, timeout_s)
        if p is not None and 'event_pipe' in self.__dict__:
            self.poll()  # its last events (stopped, error)
        self.close()
        return None if p is None else p.returncode

    def close(self) -> None:
        """Close the descriptors and the ring's mapping (the child keeps its own)."""
        if self.reader is not None:
            self.reader.close()
            self.reader = None
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = []
        for name in ('requests', 'event_pipe', 'wakeup'):
            obj = self.__dict__.pop(name, None)
            if obj is not None:
                obj.close()


if __name__ == '__main__':
    sys.exit(child_main())
