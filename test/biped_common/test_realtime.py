"""The real-time loop and its settings, without ROS: windowed stats, deadlines, busy wait."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import time

import pytest


def test_window_stats_cover_the_samples_since_the_last_summary():
    from biped_common.realtime import WindowStats

    w = WindowStats(size=8)
    assert math.isnan(w.summary()[1])
    for v in (1.0, 2.0, 3.0):
        w.add(v)
    n, mean, p99, mx = w.summary()
    assert (n, mean, mx) == (3, 2.0, 3.0) and 2.9 < p99 <= 3.0
    for v in range(20):  # more than the ring: the latest 8 are summarised
        w.add(float(v))
    assert w.summary() == (20, pytest.approx(15.5), pytest.approx(18.93), 19.0)


def test_deadline_loop_runs_after_even_when_the_step_raises():
    from biped_common.realtime import DeadlineLoop

    calls: list[str] = []

    def step(now_s: float) -> None:
        calls.append('step')
        if len(calls) >= 3:
            raise RuntimeError('boom')

    loop = DeadlineLoop(step, 0.001, after=lambda: calls.append('after')).start()
    deadline = time.monotonic() + 10.0
    while loop.running and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.stop()
    assert calls == ['step', 'step', 'step', 'after']
    assert isinstance(loop.error, RuntimeError) and loop.cycles == 2


class _FakeTime:
    """The `time` functions DeadlineLoop uses, on a clock that only sleeps and polls move.

    A sleep lands `wake_late_ns` after the time asked; each clock read advances 1 µs.
    """

    def __init__(self, wake_late_ns: int) -> None:
        self.now_ns = 10**12
        self.wake_late_ns = wake_late_ns
        self.sleeps_until: list[int] = []
        self.reads = 0

    def monotonic_ns(self) -> int:
        self.reads += 1
        self.now_ns += 1_000
        return self.now_ns

    def sleep(self, seconds: float) -> None:
        until = self.now_ns + round(seconds * 1e9)
        self.sleeps_until.append(until)
        self.now_ns = until + self.wake_late_ns


@pytest.mark.parametrize(('busy_wait_us', 'wake_late_us', 'start_late_max_us'), [
    (0.0, 40, 42),    # sleep all the way: every start as late as the wake-up
    (60.0, 40, 2),    # wake 60 µs early, poll to the deadline: on time
    (60.0, 100, 42),  # a wake-up later than the busy wait: late by the difference only
])
def test_deadline_loop_busy_waits_the_last_microseconds(monkeypatch, busy_wait_us,
                                                       wake_late_us, start_late_max_us):
    from biped_common import realtime

    fake = _FakeTime(wake_late_us * 1000)
    monkeypatch.setattr(realtime, 'time', fake)
    starts: list[int] = []

    def step(now_s: float) -> None:
        starts.append(round(now_s * 1e9))
        if len(starts) >= 20:
            loop.stop()  # from the step: ends after this cycle (a bounded run)

    loop = realtime.DeadlineLoop(step, 0.001, busy_wait_us=busy_wait_us)
    loop.run()  # in this thread, on the fake clock
    assert len(starts) == 20 and loop.error is None
    t0 = starts[0] - 1_000  # the first cycle starts at once: one clock read after t0
    late_us = [(s - (t0 + k * 1_000_000)) / 1e3 for k, s in enumerate(starts)]
    assert min(late_us) >= 0  # never before its deadline
    assert max(late_us[1:]) <= start_late_max_us
    # every sleep was asked to end busy_wait_us before its deadline
    assert all((t0 + k * 1_000_000 - u) == round(busy_wait_us * 1000)
               for k, u in enumerate(fake.sleeps_until, start=1))


@pytest.mark.parametrize('busy_wait_us', [-1.0, 1000.0, math.nan, math.inf])
def test_deadline_loop_refuses_a_busy_wait_outside_the_period(busy_wait_us):
    from biped_common.realtime import DeadlineLoop

    with pytest.raises(ValueError, match='busy_wait_us must be >= 0 and below the period'):
        DeadlineLoop(lambda now_s: None, 0.001, busy_wait_us=busy_wait_us)


def test_hold_cpu_latency_writes_the_value_and_reports_a_refusal(tmp_path):
    import os
    import sys

    from biped_common.realtime import hold_cpu_latency

    assert hold_cpu_latency(-1) == (None, 'cpu latency not requested')
    dev = tmp_path / 'cpu_dma_latency'
    dev.write_bytes(b'')
    fd, text = hold_cpu_latency(25, str(dev))
    assert fd is not None and text == 'cpu latency <= 25 us held'
    os.close(fd)
    assert int.from_bytes(dev.read_bytes(), sys.byteorder, signed=True) == 25
    fd, text = hold_cpu_latency(0, str(tmp_path / 'missing'))
    assert fd is None and 'refused' in text and 'No such file' in text


def test_deadline_loop_reports_what_was_granted(tmp_path, monkeypatch):
    import sys

    from biped_common import realtime
    from biped_common.realtime import DeadlineLoop

    dev = tmp_path / 'cpu_dma_latency'
    dev.write_bytes(b'')
    monkeypatch.setattr(realtime, 'CPU_LATENCY_DEVICE', str(dev))
    loop = DeadlineLoop(lambda now_s: None, 0.001, cpu_latency_us=7).start()
    time.sleep(0.02)
    loop.stop()
    assert loop.cycles > 0
    assert loop.granted == 'SCHED_OTHER (not requested), cpu latency <= 7 us held'
    assert int.from_bytes(dev.read_bytes(), sys.byteorder, signed=True) == 7


def test_the_realtime_module_imports_no_ros():
    code = ('import sys, biped_common.realtime; print(sorted('
            'm for m in sys.modules if m.split(".")[0] in ("rclpy", "rcl_interfaces")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == '[]'


def test_deadline_loop_exposes_the_deadline_of_the_running_cycle():
    from biped_common.realtime import DeadlineLoop

    seen: list[tuple[int, int]] = []
    holder: list[DeadlineLoop] = []

    def step(now_s: float) -> None:
        seen.append((holder[0].deadline_ns, round(now_s * 1e9)))

    loop = DeadlineLoop(step, 0.001)
    holder.append(loop)
    loop.start()
    deadline = time.monotonic() + 10.0
    while len(seen) < 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    loop.stop()
    assert len(seen) >= 5
    assert all(start >= dl > 0 for dl, start in seen)  # never before its deadline
    steps = {b[0] - a[0] for a, b in itertools.pairwise(seen)}
    assert all(s % 1_000_000 == 0 and s > 0 for s in steps)  # on the period's grid


def test_cap_ipc_lock_is_read_from_the_effective_capabilities(tmp_path) -> None:
    from biped_common.realtime import _can_lock_any

    status = tmp_path / 'status'
    status.write_text('Name:\tpython\nCapEff:\t000001fffeffffff\n')  # root's: bit 14 set
    assert _can_lock_any(str(status))
    status.write_text('Name:\tpython\nCapEff:\t00000000a80425fb\n')  # a container's default
    assert not _can_lock_any(str(status))
    assert not _can_lock_any(str(tmp_path / 'missing'))
    status.write_text('Name:\tpython\n')  # no such line
    assert not _can_lock_any(str(status))
