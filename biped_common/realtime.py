"""The real-time loop of a cycle and its settings, free of ROS (any process may use it).

`DeadlineLoop` runs a step at absolute monotonic deadlines in a thread of its own, with
windowed statistics; `try_realtime` (SCHED_FIFO), `hold_cpu_latency` (the PM QoS CPU
wake-up latency) and `freeze_heap` are the settings a cycle thread asks for. The rclpy
adapters' cycle threads and the cycle process (`biped_balance.loop.process_host`) use them.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import resource
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Final

import numpy as np

#: mlockall(2)'s flags (linux/mman.h): the pages mapped now, and every page mapped later.
MCL_CURRENT: Final = 1
MCL_FUTURE: Final = 2


#: CAP_IPC_LOCK's bit in /proc/self/status's CapEff (linux/capability.h).
CAP_IPC_LOCK_BIT: Final = 14


def _can_lock_any(status: str = '/proc/self/status') -> bool:
    """Whether this process holds CAP_IPC_LOCK (no RLIMIT_MEMLOCK applies to it)."""
    try:
        with open(status) as f:
            for line in f:
                if line.startswith('CapEff:'):
                    return bool(int(line.split()[1], 16) >> CAP_IPC_LOCK_BIT & 1)
    except (OSError, ValueError, IndexError):
        pass
    return False


def lock_memory(enabled: bool) -> str:
    """Lock the calling process's pages in RAM (mlockall); return what was granted (text).

    A page of a cycle process that the kernel evicts (a code page of the interpreter or a
    library the cycle runs rarely: reclaim, or a kernel that pages out cold memory on its
    own, as DAMON's `pageout` scheme does) costs a disk read on its next use, while the
    cycle waits. Locked, every mapped page stays resident. Later mappings are locked too
    (MCL_FUTURE) only when that cannot fail an allocation later: RLIMIT_MEMLOCK unlimited,
    or the capability CAP_IPC_LOCK (root's, not always a container root's); otherwise the
    pages mapped now only (the cycle thread's stack and what is allocated later are then
    not locked).

    Args:
        enabled: False = do not ask.
    """
    if not enabled:
        return 'memory not locked (not requested)'
    soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    future_safe = soft == resource.RLIM_INFINITY or _can_lock_any()
    flags = MCL_CURRENT | (MCL_FUTURE if future_safe else 0)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        failed = libc.mlockall(flags) != 0
    except (OSError, AttributeError) as exc:  # no libc mlockall (not Linux)
        return f'memory not locked (mlockall unavailable: {exc})'
    if failed:
        err = ctypes.get_errno()
        limit = 'unlimited' if soft == resource.RLIM_INFINITY else f'{soft // 1024} KiB'
        return (f'memory not locked (mlockall refused: {os.strerror(err)}; RLIMIT_MEMLOCK '
                f'{limit})')
    return 'memory locked' if flags & MCL_FUTURE else 'memory locked (the pages mapped now)'


def try_realtime(priority: int) -> str:
    """Ask SCHED_FIFO `priority` for the calling thread; return what was granted (text).

    Args:
        priority: 0 = do not ask (keep SCHED_OTHER).
    """
    if priority <= 0:
        return 'SCHED_OTHER (not requested)'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f'SCHED_OTHER (SCHED_FIFO {priority} refused: {exc})'
    return f'SCHED_FIFO {priority}'


#: The kernel's PM QoS interface: a process holding it open with a value asks every CPU to
#: wake from idle within that many µs (Documentation/power/pm_qos_interface.rst).
CPU_LATENCY_DEVICE: Final = '/dev/cpu_dma_latency'


def hold_cpu_latency(max_latency_us: int,
                     device: str | None = None) -> tuple[int | None, str]:
    """Ask the kernel for at most `max_latency_us` CPU wake-up latency (PM QoS).

    While the returned file descriptor stays open, idle CPUs use only the idle states
    that wake within that time (0: poll instead of halting: no C-state exit, and on a VM
    with the haltpoll driver no hypervisor round trip; measured here: a Python cycle after
    a 0.7 ms sleep ran 1.4x faster, the composed suite's CPU and period error fell). It
    holds for the whole machine and costs power; the kernel drops it when the fd closes
    (also when the process dies). Usually needs root or a udev rule on the device.

    Args:
        max_latency_us: the latency asked, µs (< 0: do not ask).
        device: the PM QoS device (None: `CPU_LATENCY_DEVICE`).

    Returns:
        (fd or None, what was granted, as text for the log).
    """
    if max_latency_us < 0:
        return None, 'cpu latency not requested'
    device = CPU_LATENCY_DEVICE if device is None else device
    try:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
    except OSError as exc:
        return None, f'cpu latency {max_latency_us} us refused ({device}: {exc.strerror})'
    try:
        os.write(fd, int(max_latency_us).to_bytes(4, sys.byteorder, signed=True))
    except OSError as exc:
        os.close(fd)
        return None, f'cpu latency {max_latency_us} us refused ({device}: {exc.strerror})'
    return fd, f'cpu latency <= {max_latency_us} us held'


def freeze_heap() -> None:
    """Collect, then move every object alive now out of the collector's passes.

    What a node builds at start-up lives as long as the process; a full collection over it
    holds the GIL for tens of ms (30-90 ms seen in the balance process, longer than the
    50 ms command watchdog), during which no cycle thread runs.
    """
    gc.collect()
    gc.freeze()


class WindowStats:
    """Samples of one quantity (µs) since the last `summary()`: mean, p99, max.

    The writer (cycle thread) stores into a preallocated ring and never allocates or
    locks; the reader copies. At most `size` samples of a window are kept (the latest).

    Args:
        size: ring size.
    """

    def __init__(self, size: int = 4096) -> None:
        self._ring = np.zeros(size, dtype=np.float64)
        self._size = size
        self._n = 0
        self._read = 0
        self.total = 0

    def add(self, value_us: float) -> None:
        """Record one sample."""
        self._ring[self._n % self._size] = value_us
        self._n += 1

    def summary(self) -> tuple[int, float, float, float]:
        """(count, mean, p99, max) of the samples since the previous call (NaN when none)."""
        n, start = self._n, self._read
        self._read = n
        count = n - start
        if count <= 0:
            return 0, math.nan, math.nan, math.nan
        k = min(count, self._size)
        lo, hi = (n - k) % self._size, n % self._size
        ring = self._ring
        v = ring[lo:hi].copy() if lo < hi else np.concatenate((ring[lo:], ring[:hi]))
        return count, float(v.mean()), float(np.percentile(v, 99)), float(v.max())


class DeadlineLoop:
    """A thread calling `step(now_s)` at absolute monotonic deadlines t0 + k * period.

    Like hardware_bridge.bridge.LiveLoop (sleep to the next absolute deadline, a late
    cycle starts at once, deadlines more than a period gone are skipped and counted) but
    running in its own thread with windowed statistics readable while it runs.

    Args:
        step: the cycle, called with time.monotonic() at the cycle start; an exception
            stops the loop (kept in `error`) so the owner's shutdown still runs.
        period_s: the period, s.
        name: thread name.
        realtime_priority: SCHED_FIFO priority asked by the thread (0: none).
        cpu_latency_us: CPU wake-up latency held while the loop runs (`hold_cpu_latency`;
            < 0: none).
        before: called once in the thread before the first cycle (e.g. open the buses).
        after: called once in the thread after the last cycle (e.g. the zero-torque
            shutdown cycles), also when `step` raised.
        busy_wait_us: the last µs before each deadline are spent polling the clock instead
            of sleeping: the thread wakes that much early and holds the GIL until the
            deadline, so a wake-up delayed by the scheduler or by another thread holding
            the GIL (up to that long) still starts the cycle on time; costs that share of
            a core (0: sleep all the way).

    Attributes:
        period_err: |start - deadline| per cycle, µs.
        period: start-to-start period, µs.
        busy: step duration, µs.
        overruns: cycles ending after the next deadline.
        missed: deadlines skipped.
        cycles: cycles run.
        granted: the scheduling policy and CPU latency granted (text).
        deadline_ns: the CLOCK_MONOTONIC deadline of the cycle running (or last run), ns
            (0 before the first): a step may read it to report its own start error.
    """

    def __init__(self, step: Callable[[float], object], period_s: float = 0.001,
                 name: str = 'cycle', realtime_priority: int = 0,
                 before: Callable[[], object] | None = None,
                 after: Callable[[], object] | None = None,
                 cpu_latency_us: int = -1, busy_wait_us: float = 0.0) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            msg = f'cycle period must be finite and > 0 s, got {period_s}'
            raise ValueError(msg)
        if not (0.0 <= busy_wait_us < period_s * 1e6):
            msg = (f'busy_wait_us must be >= 0 and below the period ({period_s * 1e6:g} µs), '
                   f'got {busy_wait_us}')
            raise ValueError(msg)
        self.busy_wait_ns = round(busy_wait_us * 1e3)
        self.step = step
        self.cpu_latency_us = cpu_latency_us
        self.period_ns = round(period_s * 1e9)
        self.realtime_priority = realtime_priority
        self.before = before
        self.after = after
        self.period_err = WindowStats()
        self.period = WindowStats()
        self.busy = WindowStats()
        self.overruns = 0
        self.missed = 0
        self.cycles = 0
        self.granted = ''
        self.deadline_ns = 0
        self.error: BaseException | None = None
        self.after_error: BaseException | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self.run, name=name, daemon=True)

    def start(self) -> DeadlineLoop:
        """Start the thread (returns once it runs)."""
        self._thread.start()
        self._started.wait(5.0)
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop after the current cycle, run `after`, join.

        Called from `step` (in the loop's own thread), it only asks: the loop ends after
        that cycle.
        """
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        """The thread is alive."""
        return self._thread.is_alive()

    def run(self) -> None:
        """Run the cycles in the calling thread until `stop` (what `start`'s thread runs).

        `start` is the way to run the loop; calling `run` directly runs it in the caller's
        thread (e.g. a test with a fake clock, whose `step` calls `stop` to end it).
        """
        latency_fd, latency = hold_cpu_latency(self.cpu_latency_us)
        try:
            self._run_held(latency)
        finally:
            if latency_fd is not None:
                os.close(latency_fd)

    def _run_held(self, latency: str) -> None:
        self.granted = f'{try_realtime(self.realtime_priority)}, {latency}' + (
            f', busy-waits the last {self.busy_wait_ns / 1e3:g} us' if self.busy_wait_ns else '')
        try:
            if self.before is not None:
                self.before()
        except BaseException as exc:
            self.error = exc
            self._started.set()
            return
        self._started.set()
        clock = time.monotonic_ns
        period = self.period_ns
        busy_wait = self.busy_wait_ns
        stop = self._stop
        t0 = clock()
        k = 0
        last = None
        try:
            while not stop.is_set():
                deadline = t0 + k * period
                now = clock()
                if now < deadline - busy_wait:
                    time.sleep((deadline - busy_wait - now) * 1e-9)
                    now = clock()
                while now < deadline:  # busy_wait_us: the GIL is held from here on
                    now = clock()
                self.deadline_ns = deadline
                self.step(now * 1e-9)
                end = clock()
                self.period_err.add((now - deadline) * 1e-3)
                self.busy.add((end - now) * 1e-3)
                if last is not None:
                    self.period.add((now - last) * 1e-3)
                last = now
                self.cycles += 1
                k += 1
                if end > t0 + k * period:
                    self.overruns += 1
                    behind = (end - t0) // period
                    if behind > k:
                        self.missed += behind - k
                        k = behind
        except BaseException as exc:  # kept for the owner; the shutdown below still runs
            self.error = exc
        finally:
            if self.after is not None:
                try:
                    self.after()
                except BaseException as exc:
                    self.after_error = exc


def loop_values(loop: DeadlineLoop) -> tuple[tuple[str, Any], ...]:
    """The /diagnostics key-values of a cycle loop over the last window (µs)."""
    n, err_mean, err_p99, err_max = loop.period_err.summary()
    _, per_mean, per_p99, per_max = loop.period.summary()
    _, busy_mean, busy_p99, busy_max = loop.busy.summary()
    return (('cycles_in_window', n), ('period_mean_us', per_mean), ('period_p99_us', per_p99),
            ('period_max_us', per_max), ('period_error_mean_us', err_mean),
            ('period_error_p99_us', err_p99), ('period_error_max_us', err_max),
            ('cycle_busy_mean_us', busy_mean), ('cycle_busy_p99_us', busy_p99),
            ('cycle_busy_max_us', busy_max), ('overruns', loop.overruns),
            ('missed_deadlines', loop.missed), ('cycles', loop.cycles),
            ('scheduling', loop.granted))
