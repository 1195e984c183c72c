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
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO, Final, Protocol, cast

from biped_balance.loop.ipc import (
    PIPE_BUF,
    Field,
    MessagePipe,
    RecordLayout,
    Records,
    RingReader,
    RingWriter,
    Wakeup,
    create_ring_file,
    fit_text,
)
from biped_common.realtime import DeadlineLoop, freeze_heap

#: The fields the host writes at the start of every record (all int64 scalars).
HOST_FIELDS: Final = (
    Field('seq', 'i8', description='record number, 1, 2, ...: a gap is a lost record'),
    Field('t_start_ns', 'i8', unit='ns', description='cycle start (CLOCK_MONOTONIC)'),
    Field('deadline_ns', 'i8', unit='ns', description="the cycle's deadline (CLOCK_MONOTONIC)"),
    Field('period_ns', 'i8', unit='ns', description='start-to-start period (0: first cycle)'),
    Field('step_ns', 'i8', unit='ns', description="the cycle's step, start to record"),
    Field('put_ns', 'i8', unit='ns', description='record written (CLOCK_MONOTONIC)'),
    Field('overruns', 'i8', description='cycles so far that ended after the next deadline'),
    Field('missed', 'i8', description='deadlines skipped so far'),
    Field('events_dropped', 'i8', description='answers / events dropped so far (pipe full)'),
    Field('face_lost', 'i8', description='1 once the face (parent) is gone'),
)
#: Requests the host answers itself (the cycle never sees them).
HOST_REQUESTS: Final = ('process.ping', 'process.exit')
#: What the child does once the face is gone.
FACE_LOST_POLICIES: Final = ('keep', 'stop')
#: Largest event / answer text, UTF-8 bytes (a message stays one atomic pipe write).
MAX_TEXT_BYTES: Final = PIPE_BUF - 512
#: Seconds the child may take from its start to its first cycle.
START_TIMEOUT_S: Final = 30.0


class Cycle(Protocol):
    """What a cycle object offers the host (see the module's docstring)."""

    def step(self, now_s: float) -> object:
        """One period; the record (or None)."""

    def request(self, name: str, args: object) -> str | None:
        """A request of the face; None = accepted, else the refusal's reason."""

    def shutdown(self) -> None:
        """The zero-torque shutdown cycles."""


@dataclass(frozen=True)
class ProcessSpec:
    """Everything the child needs, picklable.

    Args:
        factory: 'module:callable' returning the cycle (called with `kwargs`).
        kwargs: the factory's keyword arguments (picklable).
        fields: the cycle's record fields (after `HOST_FIELDS`).
        pack: 'module:callable' `pack(record, out)` writing a step's record into the slot
            (`out`, a 0-d array of the layout, holding the record of a lap ago: write every
            field); '' = the record is a mapping (fields it leaves out are zero).
        period_s: the cycle period, s.
        slots: records the ring holds (the face may fall this many periods behind).
        realtime_priority: SCHED_FIFO priority of the cycle thread (0: none).
        cpu_latency_us: PM QoS CPU wake-up latency held (-1: none).
        busy_wait_us: the clock polled instead of sleeping the last µs before a deadline.
        on_face_lost: 'keep' (run on, the default) or 'stop' (zero-torque stop, exit 0).
        name: the cycle thread's name (and the log's).
    """

    factory: str
    kwargs: Mapping[str, object] = field(default_factory=dict)
    fields: tuple[Field, ...] = ()
    pack: str = ''
    period_s: float = 0.001
    slots: int = 4096
    realtime_priority: int = 0
    cpu_latency_us: int = -1
    busy_wait_us: float = 0.0
    on_face_lost: str = 'keep'
    name: str = 'cycle'

    def __post_init__(self) -> None:
        for name in ('factory', *(('pack',) if self.pack else ())):
            value = getattr(self, name)
            if value.count(':') != 1 or not all(value.split(':')):
                msg = f"{name} must be 'module:callable', got {value!r}"
                raise ValueError(msg)
        if not (self.period_s > 0 and math.isfinite(self.period_s)):
            msg = f'period_s must be finite and > 0, got {self.period_s}'
            raise ValueError(msg)
        if self.slots < 2:
            msg = f'slots must be >= 2, got {self.slots}'
            raise ValueError(msg)
        if self.on_face_lost not in FACE_LOST_POLICIES:
            msg = f'on_face_lost must be one of {FACE_LOST_POLICIES}, got {self.on_face_lost!r}'
            raise ValueError(msg)
        self.layout()  # field errors now, in the parent

    def layout(self) -> RecordLayout:
        """The record layout: `HOST_FIELDS`, then the cycle's fields."""
        return RecordLayout((*HOST_FIELDS, *self.fields))


class Resolved(Protocol):
    """A callable named by a `ProcessSpec` (its factory or its pack)."""

    def __call__(self, *args: object, **kwargs: object) -> object:
        """Call it."""
        ...


def resolve(target: str) -> Resolved:
    """The callable named 'module:attribute'."""
    module, _, attr = target.partition(':')
    found = getattr(importlib.import_module(module), attr)
    if not callable(found):
        msg = f'{target} is not callable'
        raise TypeError(msg)
    return cast('Resolved', found)


# --- the child --------------------------------------------------------------------------


class _Host:
    """The child's side: polls requests, steps the cycle, writes its record (loop thread)."""

    def __init__(self, spec: ProcessSpec, cycle: Cycle, writer: RingWriter,
                 requests: MessagePipe, events: MessagePipe) -> None:
        self.spec = spec
        self.cycle = cycle
        self.writer = writer
        self.requests = requests
        self.events = events
        self.loop: DeadlineLoop | None = None
        self.pack = resolve(spec.pack) if spec.pack else None
        self.layout = writer.layout
        self.face_lost = False
        self.exit_requested = threading.Event()
        self._last_start_ns = 0
        self._host = writer.fields_view([f.name for f in HOST_FIELDS])

    def emit(self, kind: str, text: str) -> bool:
        """Queue an event for the face; never blocks (False: dropped, counted)."""
        return self.events.send(('event', kind, fit_text(text, MAX_TEXT_BYTES),
                                 time.monotonic()))

    def open(self) -> None:
        """Before the first cycle (loop thread)."""
        opener = getattr(self.cycle, 'open', None)
        if opener is not None:
            opener(time.monotonic())

    def after(self) -> None:
        """After the last cycle (loop thread; also after a failed step): zero torque."""
        self.cycle.shutdown()

    def _poll_requests(self) -> None:
        for message in self.requests.receive():
            if not (isinstance(message, tuple) and len(message) == 4
                    and message[0] == 'request'):
                continue
            _, rid, name, args = message
            if name == 'process.ping':
                reason = None
            elif name == 'process.exit':
                self.exit_requested.set()
                reason = None
            else:
                try:
                    reason = self.cycle.request(name, args)
                except Exception as exc:  # a refusal, never the cycle's end
                    reason = f'{name}: {type(exc).__name__}: {exc}'
            if rid:  # 0: a notification (`CycleProcess.notify`), never answered
                self.events.send(('answer', rid, None if reason is None
                                  else fit_text(str(reason), MAX_TEXT_BYTES)))
        if self.requests.eof:
            self.face_lost = True

    def step(self, now_s: float) -> None:
        """One period (the DeadlineLoop's step)."""
        if not self.face_lost:
            self._poll_requests()
        record = self.cycle.step(now_s)
        if record is None:
            return
        loop = self.loop
        index = self.writer.next_index
        out = self.writer.slot()
        if self.pack is not None:
            self.pack(record, out)
        else:  # fields the mapping leaves out are zero, not a lap-old value
            out[()] = 0
            self.layout.pack(record, out)  # type: ignore[arg-type]  # a mapping, without pack
        start_ns = round(now_s * 1e9)
        period = start_ns - self._last_start_ns if self._last_start_ns else 0
        self._last_start_ns = start_ns
        put_ns = time.monotonic_ns()
        self._host[index] = (self.writer.n + 1, start_ns, loop.deadline_ns if loop else 0, period,
                   put_ns - start_ns, put_ns, loop.overruns if loop else 0,
                   loop.missed if loop else 0, self.events.dropped, int(self.face_lost))
        self.writer.commit()


def _stderr(text: str) -> None:
    print(f'cycle process {os.getpid()}: {text}', file=sys.stderr, flush=True)


def child_main(argv: Sequence[str] | None = None) -> int:
    """The child's entry point: the spec on stdin (pickle), descriptors on the command line.

    Returns:
        0 after a signal, a `process.exit` request or (with on_face_lost='stop') the face's
        end; 1 when the cycle failed; 2 when it could not start.
    """
    parser = argparse.ArgumentParser(description='the cycle process (started by CycleProcess)')
    for name in ('ring-fd', 'wake-fd', 'req-fd', 'evt-fd', 'parent-pid'):
        parser.add_argument(f'--{name}', type=int, required=True)
    args = parser.parse_args(argv)
    stop = threading.Event()
    received: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        received.append(signum)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    events = MessagePipe(args.evt_fd)
    try:
        spec: ProcessSpec = pickle.loads(sys.stdin.buffer.read())
        layout = spec.layout()
        cycle = cast('Cycle', resolve(spec.factory)(**dict(spec.kwargs)))
        writer = RingWriter(args.ring_fd, layout, spec.slots, Wakeup(args.wake_fd))
    except Exception as exc:  # reported to the face, which raises it
        text = f'could not start: {type(exc).__name__}: {exc}'
        _stderr(text)
        events.send(('event', 'error', fit_text(text, MAX_TEXT_BYTES), time.monotonic()))
        return 2
    host = _Host(spec, cycle, writer, MessagePipe(args.req_fd), events)
    bind = getattr(cycle, 'bind_events', None)
    if bind is not None:
        bind(host.emit)
    loop = DeadlineLoop(host.step, spec.period_s, name=spec.name,
                        realtime_priority=spec.realtime_priority,
                        cpu_latency_us=spec.cpu_latency_us, busy_wait_us=spec.busy_wait_us,
                        before=host.open, after=host.after)
    host.loop = loop
    freeze_heap()
    loop.start()
    _stderr(f'{spec.name} at {1 / spec.period_s:g} Hz ({loop.granted}); no rclpy in this '
            f'process; face pid {args.parent_pid}')
    host.emit('ready', f'{os.getpid()} {loop.granted}')
    told = False
    while not stop.wait(0.05):
        if not loop.running or host.exit_requested.is_set():
            break
        if not host.face_lost and os.getppid() != args.parent_pid:
            host.face_lost = True
        if host.face_lost and not told:
            told = True
            if spec.on_face_lost == 'stop':
                _stderr(f'the face (pid {args.parent_pid}) is gone: zero-torque stop')
                break
            _stderr(f'the face (pid {args.parent_pid}) is gone: the cycle keeps running '
                    f'(no topics, no services); stop it with SIGINT or SIGTERM to pid '
                    f'{os.getpid()} (zero-torque shutdown)')
    loop.stop()
    if loop.error is not None or loop.after_error is not None:
        err = loop.error or loop.after_error
        text = f'cycle stopped: {type(err).__name__}: {err} (zero torque sent: shutdown ran)'
        if loop.after_error is not None:
            text = f'shutdown failed: {type(loop.after_error).__name__}: {loop.after_error}'
        _stderr(text)
        host.emit('error', text)
        return 1
    why = (signal.Signals(received[0]).name if received
           else 'exit requested' if host.exit_requested.is_set() else 'face gone')
    _stderr(f'stopped ({why}) after {loop.cycles} cycles, zero-torque shutdown done')
    host.emit('stopped', why)
    return 0


# --- the parent -------------------------------------------------------------------------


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


# --- a cycle for the tests and the benchmark ------------------------------------------------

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
    return ProcessSpec(factory='biped_balance.loop.process_host:EchoCycle', kwargs=cycle_kw,
                       fields=ECHO_FIELDS, **spec_kw)  # type: ignore[arg-type]  # checked there


if __name__ == '__main__':
    # through the package's module, not this __main__ copy (one set of classes)
    from biped_balance.loop.process_host import child_main as _main

    sys.exit(_main())
