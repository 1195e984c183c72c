"""The cycle process's side: the host stepping the cycle in a DeadlineLoop, and its entry.

Started by `CycleProcess` as ``python -m biped_balance.loop.process_host`` (whose
docstring describes what the child does when its face dies, hangs or signals it).
"""

from __future__ import annotations

import argparse
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import cast

from biped_balance.loop.ipc import MessagePipe, RingWriter, Wakeup, fit_text
from biped_balance.loop.process_spec import (
    HOST_FIELDS,
    MAX_TEXT_BYTES,
    Cycle,
    ProcessSpec,
    resolve,
)
from biped_common.realtime import DeadlineLoop, freeze_heap, lock_memory, try_realtime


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


def match_loop_scheduling(loop: DeadlineLoop, priority: int,
                          ask: Callable[[int], str] = try_realtime) -> str:
    """Give the calling thread (the child's main thread) the loop thread's SCHED_FIFO.

    Both threads run Python, so they share the GIL. The main thread wakes every 50 ms
    (signals, the face's end) and holds the GIL for a few µs each time; as SCHED_OTHER it
    can be preempted right there by any busy process of the machine (a compile, a CPU
    hog), for a scheduler time slice of several ms, and the loop thread, real-time or not,
    waits that long for the GIL at its next deadline: a priority inversion that cost the
    composed suite a few lost periods a minute beside two CPU hogs, which a lone
    SCHED_FIFO loop does not have. At the loop's priority the main thread is never
    preempted by a SCHED_OTHER process; it runs microseconds every 50 ms, so it takes
    nothing from the loop.

    Args:
        loop: the started loop (its `granted` text says what it got).
        priority: the loop's SCHED_FIFO priority (0: none asked).
        ask: what sets the calling thread's policy (`try_realtime`; a test passes its own).

    Returns:
        What the main thread got (text), or 'SCHED_OTHER (the loop has no SCHED_FIFO)'.
    """
    if priority <= 0 or not loop.granted.startswith('SCHED_FIFO'):
        return 'SCHED_OTHER (the loop has no SCHED_FIFO)'
    return ask(priority)


def _stderr(text: str) -> None:
    """One line on stderr, prefixed with this process's pid."""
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
    received: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        # only a list append: a handler runs in the main thread between two bytecodes, and
        # setting a threading.Event here deadlocks when the signal lands while the main
        # thread is inside that event's wait (holding its lock): the stop never came
        received.append(signum)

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
    memory = lock_memory(spec.lock_memory)  # before the cycle: locking faults every page in
    loop.start()
    main_granted = match_loop_scheduling(loop, spec.realtime_priority)
    _stderr(f'{spec.name} at {1 / spec.period_s:g} Hz ({loop.granted}; main thread '
            f'{main_granted}; {memory}); no rclpy in this process; face pid {args.parent_pid}')
    host.emit('ready', f'{os.getpid()} {loop.granted}; {memory}')
    told = False
    while True:
        if not received:
            time.sleep(0.05)  # a signal ends the sleep early
        if received:
            break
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
