"""What the machine gives any loop, for bench/ros_loop.py: the plain loop, hogs, sentinel.

The plain 1 kHz sleep loop (`loop_starts`, `baseline`) with the suite's cycle-thread settings
or none, the CPU hogs beside a window (`Hogs`), the sentinel (that loop in a process of its
own, bench/ros_loop.py's `--sentinel S FILE`) and the readings of the real-time settings a
cycle thread logged.
"""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

from ros_loop_figures import PERIOD_NS, period_figures, proc_cpu_s, steal_s, window_ns  # noqa: E402
from ros_loop_graph import SCRIPT, START_TIMEOUT_S, STOP_TIMEOUT_S  # noqa: E402

from hardware_bridge.bridge import LiveLoop  # noqa: E402


def suite_loop_settings() -> dict[str, int]:
    """The cycle-thread settings config/balance_suite.yaml gives balance_suite.

    Returns:
        {'realtime_priority': SCHED_FIFO priority, 'cpu_latency_us': PM QoS latency}
        (0 / -1, nothing asked, for a key the file does not set).
    """
    import yaml

    data = yaml.safe_load((REPO / 'config' / 'balance_suite.yaml').read_text()) or {}
    params = next((v.get('ros__parameters', {}) for k, v in data.items()
                   if str(k).rsplit('/', 1)[-1] == 'balance_suite'), {})
    return {'realtime_priority': int(params.get('realtime_priority', 0)),
            'cpu_latency_us': int(params.get('cpu_latency_us', -1))}


#: What a CPU hog runs: one core's worth of pure Python, forever.
HOG_CODE = 'while True: pass'
#: Stop transitions of the supervisor as the nodes log them (`log_transition`).
STOP_LOG_TEXTS = ('balance state fault', 'balance state estop')


class Hogs:
    """`n` CPU hogs (`python -c 'while True: pass'`) while the `with` block runs.

    Each is a process of its own (own session, nothing inherited on stdin/stdout), ended by
    its PID (SIGKILL) when the block ends, however it ends.

    Args:
        n: how many (0: none, a no-op).

    Raises:
        ValueError: n < 0.
    """

    def __init__(self, n: int) -> None:
        if n < 0:
            msg = f'hogs must be >= 0, got {n}'
            raise ValueError(msg)
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Hogs:
        try:
            for _ in range(self.n):
                self.procs.append(subprocess.Popen(
                    [sys.executable, '-c', HOG_CODE], stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    start_new_session=True))
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def running(self) -> int:
        """How many are still running."""
        return sum(1 for p in self.procs if p.poll() is None)

    def stop(self) -> None:
        """Kill each by its PID and reap it."""
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=STOP_TIMEOUT_S)
        self.procs = []


def settings_granted(text: str) -> dict[str, float]:
    """The real-time settings a cycle thread's `granted` text (or a log holding it) says.

    `try_realtime` writes `SCHED_FIFO <p>` (granted), `SCHED_OTHER (not requested)` or
    `SCHED_OTHER (SCHED_FIFO <p> refused: ...)`; `hold_cpu_latency` writes `cpu latency
    <= <n> us held`, `... refused (...)` or `cpu latency not requested`.

    `lock_memory` writes `memory locked ...`, `memory not locked (...)`.

    Returns:
        {'realtime_granted': 1 / 0, 'cpu_latency_held': 1 / 0, 'memory_locked': 1 / 0};
        -1 for a setting the text does not mention.
    """
    sched = re.search(r'SCHED_OTHER \([^)]*\)|SCHED_FIFO \d+', text)
    latency = re.search(r'cpu latency (<= \d+ us held|\d+ us refused|not requested)', text)
    return {'realtime_granted': -1 if sched is None else
            float(sched.group(0).startswith('SCHED_FIFO')),
            'cpu_latency_held': -1 if latency is None else
            float(latency.group(1).endswith('held')),
            'memory_locked': -1 if 'memory' not in text else float('memory locked' in text)}


def cycle_settings_logged(log_text: str) -> str:
    """The granted text a node logged with its cycle ('cycle at 1000 Hz (<granted>); ...').

    Returns:
        the text, or '' when the log has no such line.
    """
    m = re.search(r'cycle at \d+ Hz \((.*?)\); ', log_text)
    return m.group(1) if m else ''


def loop_starts(duration_s: float, realtime_priority: int = 0,
                cpu_latency_us: int = -1, on_start: Callable[[], object] | None = None) -> dict:
    """Run the plain 1 kHz sleep loop (LiveLoop, empty step) in a thread of its own.

    The thread has the settings given (SCHED_FIFO priority, CPU wake-up latency held;
    `biped_common.realtime`), as the suite's cycle thread has.

    Returns:
        {'starts_ns': CLOCK_MONOTONIC cycle starts, 'granted': what the kernel gave,
        'cpu_percent': this process over the loop, 'steal_ms': the machine's steal then}.
        `on_start` is called in the loop's thread just before the first cycle.
    """
    from biped_common.realtime import hold_cpu_latency, try_realtime

    starts: list[int] = []
    n = max(2, round(duration_s * 1e9 / PERIOD_NS))
    loop = LiveLoop(lambda now_s: starts.append(time.monotonic_ns()), PERIOD_NS * 1e-9)
    box: dict = {'starts_ns': starts}

    def run() -> None:
        fd, latency = hold_cpu_latency(cpu_latency_us)
        try:
            box['granted'] = f'{try_realtime(realtime_priority)}, {latency}'
            if on_start is not None:
                on_start()
            cpu0, wall0, steal0 = proc_cpu_s(os.getpid()), time.perf_counter(), steal_s()
            loop.run(n_cycles=n)
            cpu1, wall1, steal1 = proc_cpu_s(os.getpid()), time.perf_counter(), steal_s()
            box['cpu_percent'] = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
            box['steal_ms'] = 1e3 * (steal1 - steal0)
        finally:
            if fd is not None:
                os.close(fd)

    thread = threading.Thread(target=run, name='baseline')
    thread.start()
    thread.join()
    return box


def baseline(duration_s: float, realtime_priority: int = 0,
             cpu_latency_us: int = -1, hogs: int = 0) -> dict[str, float]:
    """The plain Python 1 kHz absolute-deadline sleep loop's figures (`loop_starts`).

    With `hogs` CPU hogs (`Hogs`) running while it loops.
    """
    with Hogs(hogs) as hog:
        box = loop_starts(duration_s, realtime_priority, cpu_latency_us)
        if hog.running() != hogs:
            msg = f'{hogs - hog.running()} of {hogs} CPU hogs ended during the window'
            raise RuntimeError(msg)
    print(f"ros_loop: baseline loop thread: {box.get('granted')}", file=sys.stderr)
    out: dict[str, float] = {'hogs': hogs, 'cycles': len(box['starts_ns'])}
    out.update(period_figures(np.diff(np.asarray(box['starts_ns'], dtype=np.int64))))
    out['cpu_percent'] = box['cpu_percent']
    out['steal_ms'] = box['steal_ms']
    out.update(settings_granted(box.get('granted', '')))
    out['settings'] = box.get('granted', '')
    return out


def sentinel_main(duration_s: float, out_file: str) -> int:
    """The sentinel process: the `baseline` loop for duration_s; its starts as JSON."""
    def running() -> None:
        print(SENTINEL_RUNNING, flush=True)

    box = loop_starts(duration_s, **suite_loop_settings(), on_start=running)
    Path(out_file).write_text(json.dumps({'starts_ns': box['starts_ns'],
                                          'granted': box.get('granted', '')}))
    return 0


#: The line the sentinel process prints on stdout when its loop starts.
SENTINEL_RUNNING = 'sentinel running'


class Sentinel:
    """The `baseline` loop in a process of its own while a mode is measured.

    It shares no GIL with the measured processes: the cycles it loses in the window are
    the machine's (a hypervisor's preemption, another process), not the suite's.

    Args:
        duration_s: how long its loop runs (longer than the window it watches); the
            constructor returns once the loop runs.
        log_dir: where its starts file goes.

    Raises:
        RuntimeError: its loop did not start within START_TIMEOUT_S.
    """

    def __init__(self, duration_s: float, log_dir: Path) -> None:
        self.out_file = log_dir / 'sentinel.json'
        self.starts_ns = np.zeros(0, dtype=np.int64)
        self.duration_s = duration_s
        self.proc = subprocess.Popen(
            [sys.executable, str(SCRIPT), '--sentinel', str(duration_s),
             str(self.out_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        ready, _, _ = select.select([self.proc.stdout], [], [], START_TIMEOUT_S)
        line = self.proc.stdout.readline().decode().strip() if ready else ''  # type: ignore[union-attr]
        if line != SENTINEL_RUNNING:
            self.kill()
            msg = f'the sentinel loop did not start: {line!r}'
            raise RuntimeError(msg)

    def figures(self, lo_ns: int, hi_ns: int) -> dict[str, float]:
        """Wait for the sentinel's end; its lost cycles and period-error p99 in the window.

        Raises:
            RuntimeError: it failed or did not end in time.
        """
        try:
            _, err = self.proc.communicate(timeout=self.duration_s + STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
            msg = 'the sentinel loop did not end in time'
            raise RuntimeError(msg) from None
        if self.proc.returncode != 0 or not self.out_file.is_file():
            msg = f'the sentinel loop failed ({self.proc.returncode}): {err.decode()[-500:]}'
            raise RuntimeError(msg)
        data = json.loads(self.out_file.read_text())
        starts = window_ns(data['starts_ns'], lo_ns, hi_ns)
        #: its cycle starts in the window (CLOCK_MONOTONIC ns), for `shared_lost_cycles`
        self.starts_ns = starts
        fig = period_figures(np.diff(starts))
        #: what its loop thread was granted (the suite's settings, asked the same way)
        self.granted = str(data.get('granted', ''))
        return {'sentinel_lost_cycles': fig['lost_cycles'],
                'sentinel_period_err_p99_us': fig['period_err_p99_us'],
                'sentinel_period_err_max_us': fig['period_err_max_us']}

    def kill(self) -> None:
        """End it now (a failed measurement)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
