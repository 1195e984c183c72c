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
