"""The shared adapter pieces: the hand-off never blocks and counts drops, the core gate, stats."""

from __future__ import annotations

import threading
import time

import pytest


def test_handoff_drops_and_counts_when_full(ros_env):
    from biped_common.nodes.handoff import HandOff

    q = HandOff(3)
    assert [q.put(i) for i in range(5)] == [True, True, True, False, False]
    assert q.dropped == 2 and len(q) == 3
    assert q.drain() == [0, 1, 2] and q.drain() == []
    with pytest.raises(ValueError, match='capacity'):
        HandOff(0)


def test_core_gate_runs_calls_in_the_owner_thread_and_hands_errors_back(ros_env):
    from biped_common.nodes.handoff import CoreGate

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


def test_handoff_wakes_a_waiting_consumer_at_once_and_times_out_without_items(ros_env):
    from biped_common.nodes.handoff import HandOff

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
    from biped_common.nodes.handoff import Drainer, HandOff

    q = HandOff(100)
    seen: list[int] = []

    def consume(item: int) -> None:
        if item == 3:
            msg = 'bad item'
            raise ValueError(msg)
        seen.append(item)

    # a poll far longer than any wait here: only the puts (and the stop) can wake it
    d = Drainer(q, consume, poll_s=3600.0).start()
    assert d.running
    for i in range(6):
        q.put(i)
    deadline = time.monotonic() + 60.0  # generous: a loaded machine is slower, not wrong
    while len(seen) < 5 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert seen == [0, 1, 2, 4, 5] and d.errors == 1 and 'bad item' in d.last_error
    d.stop(timeout_s=60.0)  # the stop wakes it: ended long before the hour-long poll
    assert not d.running


class _Logger:
    """An rclpy logger stand-in that keeps (level, text)."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, level: str):
        return lambda text: self.lines.append((level, text))


def test_bus_watch_logs_a_bus_going_down_at_once_again_while_down_and_back_up(ros_env):
    from biped_common.nodes.health import BusWatch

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
    from balance_controller.supervisor import SupervisorState
    from biped_common.nodes.health import log_transition

    logger = _Logger()
    log_transition(logger, 12.3456, SupervisorState(state), 'fall: CoP at the edge')
    assert logger.lines == [(level, f'balance state {state} at 12.346 s: fall: CoP at the edge')]
