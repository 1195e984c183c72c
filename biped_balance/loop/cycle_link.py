"""The face's side of a cycle process, without ROS: its handle, snapshots, timing window.

Shared by the ROS faces of the composed suite (`biped_balance.nodes.suite`) and of the
standalone bridge (`biped_balance.nodes.bridge`), whose cycles run in a process of
their own (`biped_balance.loop.process_host`, docs/processes.md):

- `CycleLink`: the child's handle shared by the face's threads (a reader thread takes the
  records and events, requests wait for their answers, notifications do not);
- `send_snapshot` (child) and `SnapshotAssembler` (face): a picklable dict sent as
  'snapshot' events, each one pipe frame;
- `RecordWindow`: the cycle's timing figures of a /diagnostics window, from the records'
  host fields.

Never imports rclpy.
"""

from __future__ import annotations

import base64
import collections
import math
import pickle
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Final

import numpy as np
import numpy.typing as npt

from biped_balance.loop.process_host import CycleProcess

#: Records of the shared ring (one numpy structured row per period, `RecordLayout`).
Records = npt.NDArray[np.void]
#: The timing columns of a window (ns).
Columns = npt.NDArray[np.int64]
#: A snapshot as the face gets it back (the cycle's plain data; the face knows its keys).
Snapshot = Mapping[str, object]

#: Characters of base64 per snapshot event (an event is one pipe frame).
SNAPSHOT_CHUNK: Final = 2400


def rclpy_modules() -> list[str]:
    """The rclpy modules imported in this process, sorted (a cycle process: none).

    O(1) while there are none: importing any ``rclpy.x`` imports the package ``rclpy``
    first, so without ``sys.modules['rclpy']`` no rclpy module is there; only then are the
    modules listed (a scan of `sys.modules`, ~0.1-0.2 ms, too long for a cycle thread to
    spend at every snapshot).
    """
    if 'rclpy' not in sys.modules:
        return []
    return sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')


def send_snapshot(emit: Callable[[str, str], bool] | None, seq: int,
                  data: Snapshot) -> str | None:
    """Send `data` (picklable) as 'snapshot' events of request `seq`; None, or why not.

    Called in the child, by a cycle's 'snapshot' request; the face's `CycleLink.snapshot`
    puts the events back together.
    """
    if emit is None:
        return 'snapshot: no event pipe'
    text = base64.b64encode(pickle.dumps(data, pickle.HIGHEST_PROTOCOL)).decode()
    chunks = [text[i:i + SNAPSHOT_CHUNK] for i in range(0, len(text), SNAPSHOT_CHUNK)]
    for i, chunk in enumerate(chunks):
        if not emit('snapshot', f'{seq} {i} {len(chunks)} {chunk}'):
            return 'snapshot: the event pipe is full (the face is not reading)'
    return None


class SnapshotAssembler:
    """Puts a snapshot's 'snapshot' events back together (face side)."""

    def __init__(self) -> None:
        self._parts: dict[int, dict[int, str]] = {}
        self.done: dict[int, Snapshot] = {}

    def add(self, text: str) -> None:
        """One event's text: 'seq index count chunk'."""
        seq, index, count, chunk = text.split(' ', 3)
        parts = self._parts.setdefault(int(seq), {})
        parts[int(index)] = chunk
        if len(parts) == int(count):
            del self._parts[int(seq)]
            data = ''.join(parts[i] for i in range(int(count)))
            self.done[int(seq)] = pickle.loads(base64.b64decode(data))  # (the child's dict)
            while len(self.done) > 8:
                self.done.pop(next(iter(self.done)))



class CycleLink:
    """The face's handle on the cycle process, shared by its threads.

    One reader thread (`run_reader`) waits on the ring's wake-up and hands each batch of
    records and the events to callbacks; any thread may `request` (the answer is waited
    for, never longer than timeout_s). The pipe ends are read under one lock.

    Args:
        process: the started cycle process.
        on_records: called by the reader thread with each batch (numpy records).
        on_event: called by the reader thread with each event (kind, text, t_s).
        on_end: called by the reader thread with the exit code when the child ended
            without `stop_reader` (e.g. a Ctrl-C reached it first); None: nothing.

    Attributes:
        error: why the cycle ended on its own (its error event, or its exit: a
            RuntimeError), else None.
    """

    def __init__(self, process: CycleProcess,
                 on_records: Callable[[Records], object],
                 on_event: Callable[[str, str, float], object],
                 on_end: Callable[[int | None], object] | None = None) -> None:
        self.process = process
        self.on_end = on_end
        self.on_records = on_records
        self.on_event = on_event
        self.snapshots = SnapshotAssembler()
        self.error: RuntimeError | None = None
        self.stopped = threading.Event()
        self._lock = threading.Lock()
        self._answered = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._seq = 0

    def start_reader(self) -> CycleLink:
        """Start the reader thread."""
        self._thread = threading.Thread(target=self.run_reader, name='face-reader',
                                        daemon=True)
        self._thread.start()
        return self

    def _poll(self) -> list[tuple[str, str, float]]:
        with self._lock:
            new = self.process.poll()
            self.process.events.clear()
            for kind, text, _ in new:
                if kind == 'snapshot':
                    self.snapshots.add(text)
            self._answered.notify_all()
        return [e for e in new if e[0] != 'snapshot']

    def run_reader(self) -> None:
        """The reader thread: records and events until the child ends or `stop_reader`."""
        p = self.process
        while not self.stopped.is_set():
            p.wakeup.wait(0.1)
            self.deliver()
            if not p.alive:
                self.deliver()
                code = p.returncode
                if not self.stopped.is_set():
                    if self.error is None and code != 0:
                        self.error = RuntimeError(f'the cycle process ended (exit {code})')
                    if self.on_end is not None:
                        self.on_end(code)
                break

    def deliver(self) -> None:
        """Read the records and events now there and hand them over (reader thread)."""
        reader = self.process.reader
        if reader is None:
            return
        records = reader.read()
        self._poll_into_events()
        if records.size:
            self.on_records(records)

    def stop_reader(self) -> None:
        """Stop the reader thread (after its current batch)."""
        self.stopped.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)

    def notify(self, name: str, args: object = None) -> bool:
        """Send a request without an answer (never blocks); False: not sent.

        Not sent: the request pipe is full (the child is not reading) or the child is gone.
        """
        p = self.process
        if not p.alive:
            return False
        with self._lock:
            return p.notify(name, args)

    def request(self, name: str, args: object = None, timeout_s: float = 2.0) -> str | None:
        """Send a request, wait for its answer: None = accepted, else the refusal's reason."""
        p = self.process
        if not p.alive:
            return f'{name}: the cycle process is not running'
        with self._lock:
            rid = p.send_request(name, args)
        if rid is None:
            return f'{name}: the cycle process is not taking requests (queue full)'
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                done, reason = p.answer(rid)
                if done:
                    return reason
            left = deadline - time.monotonic()
            if left <= 0 or not p.alive:
                return f'{name}: no answer from the cycle process within {timeout_s:g} s'
            if self._thread is None or not self._thread.is_alive():
                p.event_pipe.wait(min(left, 0.05))
                self._poll_into_events()
            else:
                with self._lock:
                    self._answered.wait(min(left, 0.05))

    def _poll_into_events(self) -> None:
        for kind, text, t_s in self._poll():
            if kind == 'error':
                self.error = RuntimeError(text)
            self.on_event(kind, text, t_s)

    def snapshot(self, timeout_s: float = 2.0) -> Snapshot | str:
        """The cores' state (`SuiteCycle.snapshot`, `BridgeCycle.snapshot`), or why none."""
        with self._lock:
            self._seq += 1
            seq = self._seq
        reason = self.request('snapshot', seq, timeout_s)
        if reason is not None:
            return reason
        with self._lock:
            snap = self.snapshots.done.pop(seq, None)
        return snap if snap is not None else 'snapshot: incomplete (events dropped)'


class RecordWindow:
    """The cycle's timing over a /diagnostics window, from the records' host fields.

    The same keys as `loop_values` of a DeadlineLoop (period, period error, busy,
    overruns, missed deadlines), sample-to-command (the records' `sample_to_command_ns`;
    0: none that period, left out), and the records the face lost.
    """

    def __init__(self, size: int = 8192) -> None:
        self.size = size
        self._cols: collections.deque[Columns] = collections.deque()
        self._n = 0
        self.last: Records | None = None
        self._lock = threading.Lock()

    def add(self, records: Records) -> None:
        """A batch of records (reader thread)."""
        cols = np.stack([records['period_ns'], records['t_start_ns'] - records['deadline_ns'],
                         records['step_ns'], records['sample_to_command_ns']], axis=1)
        with self._lock:
            self._cols.append(cols)
            self._n += len(cols)
            while self._n - len(self._cols[0]) >= self.size:
                self._n -= len(self._cols.popleft())
            self.last = records[-1].copy()

    def take(self) -> Columns:
        """The window's columns (period, error, busy, s2c in ns) since the last take."""
        with self._lock:
            cols = list(self._cols)
            self._cols.clear()
            self._n = 0
        return np.concatenate(cols) if cols else np.zeros((0, 4), dtype=np.int64)

    def values(self, scheduling: str, lost: int) -> tuple[tuple[str, object], ...]:
        """The /diagnostics key-values of the window (µs), then takes a new one."""
        cols = self.take()

        def stats(col: Columns) -> tuple[float, float, float]:
            if not col.size:
                return math.nan, math.nan, math.nan
            v = col.astype(np.float64) * 1e-3
            return float(v.mean()), float(np.percentile(v, 99)), float(v.max())

        per = stats(cols[:, 0][cols[:, 0] > 0])
        err = stats(np.abs(cols[:, 1]))
        busy = stats(cols[:, 2])
        s2c = stats(cols[:, 3][cols[:, 3] > 0])
        last = self.last
        get = (lambda k: int(last[k])) if last is not None else (lambda _k: 0)
        return (('cycles_in_window', len(cols)), ('period_mean_us', per[0]),
                ('period_p99_us', per[1]), ('period_max_us', per[2]),
                ('period_error_mean_us', err[0]), ('period_error_p99_us', err[1]),
                ('period_error_max_us', err[2]), ('cycle_busy_mean_us', busy[0]),
                ('cycle_busy_p99_us', busy[1]), ('cycle_busy_max_us', busy[2]),
                ('overruns', get('overruns')), ('missed_deadlines', get('missed')),
                ('cycles', get('seq')), ('scheduling', scheduling),
                ('sample_to_command_mean_us', s2c[0]), ('sample_to_command_p99_us', s2c[1]),
                ('sample_to_command_max_us', s2c[2]), ('face_records_lost', lost),
                ('cycle_events_dropped', get('events_dropped')))
