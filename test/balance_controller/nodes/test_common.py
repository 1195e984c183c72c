"""The shared adapter pieces: the hand-off never blocks and counts drops, the core gate, stats."""

from __future__ import annotations

import math
import threading
import time

import pytest


def test_handoff_drops_and_counts_when_full(ros_env):
    from balance_controller.nodes.common import HandOff

    q = HandOff(3)
    assert [q.put(i) for i in range(5)] == [True, True, True, False, False]
    assert q.dropped == 2 and len(q) == 3
    assert q.drain() == [0, 1, 2] and q.drain() == []
    with pytest.raises(ValueError, match='capacity'):
        HandOff(0)


def test_core_gate_runs_calls_in_the_owner_thread_and_hands_errors_back(ros_env):
    from balance_controller.nodes.common import CoreGate

    gate = CoreGate(timeout_s=5.0)
    assert gate.call(threading.get_ident) == threading.get_ident()  # not attached: at once
    gate.attached = True
    owner: list[int] = []
    stop = threading.Event()

    def cycle() -> None:
        owner.append(threading.get_ident())
        while not stop.is_set():
            gate.run_pending()
            time.sleep(0.001)

    t = threading.Thread(target=cycle)
    t.start()
    try:
        assert gate.call(threading.get_ident) == owner[0]
        with pytest.raises(ZeroDivisionError):
            gate.call(lambda: 1 / 0)
    finally:
        stop.set()
        t.join()
    gate.timeout_s = 0.05
    with pytest.raises(TimeoutError, match='did not answer'):
        gate.call(lambda: None)  # attached but nobody runs the queue


def test_window_stats_cover_the_samples_since_the_last_summary(ros_env):
    from balance_controller.nodes.common import WindowStats

    w = WindowStats(size=8)
    assert math.isnan(w.summary()[1])
    for v in (1.0, 2.0, 3.0):
        w.add(v)
    n, mean, p99, mx = w.summary()
    assert (n, mean, mx) == (3, 2.0, 3.0) and 2.9 < p99 <= 3.0
    for v in range(20):  # more than the ring: the latest 8 are summarised
        w.add(float(v))
    assert w.summary() == (20, pytest.approx(15.5), pytest.approx(18.93), 19.0)


def test_deadline_loop_runs_after_even_when_the_step_raises(ros_env):
    from balance_controller.nodes.common import DeadlineLoop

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
def test_deadline_loop_busy_waits_the_last_microseconds(ros_env, monkeypatch, busy_wait_us,
                                                       wake_late_us, start_late_max_us):
    from balance_controller.nodes import common

    fake = _FakeTime(wake_late_us * 1000)
    monkeypatch.setattr(common, 'time', fake)
    starts: list[int] = []
    loop = common.DeadlineLoop(lambda now_s: starts.append(round(now_s * 1e9)), 0.001,
                               busy_wait_us=busy_wait_us)
    loop._stop.is_set = lambda: len(starts) >= 20  # a bounded run in this thread
    loop._run_held('test')
    t0 = starts[0] - 1_000  # the first cycle starts at once: one clock read after t0
    late_us = [(s - (t0 + k * 1_000_000)) / 1e3 for k, s in enumerate(starts)]
    assert min(late_us) >= 0  # never before its deadline
    assert max(late_us[1:]) <= start_late_max_us
    # every sleep was asked to end busy_wait_us before its deadline
    assert all((t0 + k * 1_000_000 - u) == round(busy_wait_us * 1000)
               for k, u in enumerate(fake.sleeps_until, start=1))


@pytest.mark.parametrize('busy_wait_us', [-1.0, 1000.0, math.nan, math.inf])
def test_deadline_loop_refuses_a_busy_wait_outside_the_period(ros_env, busy_wait_us):
    from balance_controller.nodes.common import DeadlineLoop

    with pytest.raises(ValueError, match='busy_wait_us must be >= 0 and below the period'):
        DeadlineLoop(lambda now_s: None, 0.001, busy_wait_us=busy_wait_us)


def test_handoff_wakes_a_waiting_consumer_at_once_and_times_out_without_items(ros_env):
    from balance_controller.nodes.common import HandOff

    q = HandOff(4)
    assert q.wait(0.01) is False  # nothing put: a timeout
    woke: list[float] = []

    def consumer() -> None:
        woke.append(float(q.wait(10.0)))

    t = threading.Thread(target=consumer)
    t.start()
    time.sleep(0.05)
    q.put('x')
    t.join(5.0)
    assert not t.is_alive() and woke == [1.0]  # woken by the put, not by the 10 s timeout
    assert q.drain() == ['x']
    for i in range(3):  # several puts: one wake-up drains them all, the next wait times out
        q.put(i)
    assert q.wait(0.0) is True and q.drain() == [0, 1, 2]
    assert q.wait(0.01) is False


def test_drainer_consumes_each_item_once_counts_errors_and_stops_promptly(ros_env):
    from balance_controller.nodes.common import Drainer, HandOff

    q = HandOff(100)
    seen: list[int] = []

    def consume(item: int) -> None:
        if item == 3:
            msg = 'bad item'
            raise ValueError(msg)
        seen.append(item)

    d = Drainer(q, consume, poll_s=30.0).start()  # a long poll: only the puts wake it
    for i in range(6):
        q.put(i)
    deadline = time.monotonic() + 5.0
    while len(seen) < 5 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert seen == [0, 1, 2, 4, 5] and d.errors == 1 and 'bad item' in d.last_error
    t0 = time.monotonic()
    d.stop(timeout_s=5.0)  # the stop wakes it: no 30 s poll to wait for
    assert not d._thread.is_alive() and time.monotonic() - t0 < 5.0


def test_hold_cpu_latency_writes_the_value_and_reports_a_refusal(tmp_path):
    import os
    import sys

    from balance_controller.nodes.realtime import hold_cpu_latency

    assert hold_cpu_latency(-1) == (None, 'cpu latency not requested')
    dev = tmp_path / 'cpu_dma_latency'
    dev.write_bytes(b'')
    fd, text = hold_cpu_latency(25, str(dev))
    assert fd is not None and text == 'cpu latency <= 25 us held'
    os.close(fd)
    assert int.from_bytes(dev.read_bytes(), sys.byteorder, signed=True) == 25
    fd, text = hold_cpu_latency(0, str(tmp_path / 'missing'))
    assert fd is None and 'refused' in text and 'No such file' in text


def test_deadline_loop_reports_what_was_granted(ros_env, tmp_path, monkeypatch):
    import sys

    from balance_controller.nodes import realtime
    from balance_controller.nodes.common import DeadlineLoop

    dev = tmp_path / 'cpu_dma_latency'
    dev.write_bytes(b'')
    monkeypatch.setattr(realtime, 'CPU_LATENCY_DEVICE', str(dev))
    loop = DeadlineLoop(lambda now_s: None, 0.001, cpu_latency_us=7).start()
    time.sleep(0.02)
    loop.stop()
    assert loop.cycles > 0
    assert loop.granted == 'SCHED_OTHER (not requested), cpu latency <= 7 us held'
    assert int.from_bytes(dev.read_bytes(), sys.byteorder, signed=True) == 7


class _Logger:
    """An rclpy logger stand-in that keeps (level, text)."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, level: str):
        return lambda text: self.lines.append((level, text))


def test_bus_watch_logs_a_bus_going_down_at_once_again_while_down_and_back_up(ros_env):
    from balance_controller.nodes.common import BusWatch

    log = _Logger()
    watch = BusWatch(log, {'can0': 'socketcan/can0'}, repeat=3)
    watch.update({'can0': True}, '')
    assert log.lines == []
    watch.update({'can0': False}, 'can0: open failed: OSError: [Errno 19] No such device')
    assert log.lines == [('error', 'bus socketcan/can0 is down (can0: open failed: OSError: '
                          '[Errno 19] No such device): no sensor data, torque off; the bridge '
                          'keeps trying to reopen it')]
    for _ in range(3):
        watch.update({'can0': False}, '')
    assert [k for k, _ in log.lines] == ['error', 'error']  # once more after `repeat` updates
    watch.update({'can0': True}, '')
    assert log.lines[-1] == ('info', 'bus socketcan/can0 is up again')
    watch.update({'can0': True}, '')
    assert len(log.lines) == 3


@pytest.mark.parametrize(('state', 'level'), [
    ('fault', 'warning'), ('estop', 'warning'), ('hold', 'info'), ('balance', 'info')])
def test_a_stop_is_logged_as_a_warning_with_its_reason(state, level) -> None:
    from balance_controller.nodes.common import log_transition
    from balance_controller.supervisor import SupervisorState

    logger = _Logger()
    log_transition(logger, 12.3456, SupervisorState(state), 'fall: CoP at the edge')
    assert logger.lines == [(level, f'balance state {state} at 12.346 s: fall: CoP at the edge')]
