"""Live loop with a fake clock: absolute deadlines, no drift, overruns, missed deadlines."""

from __future__ import annotations

import can
import pytest

from hardware_bridge.bridge import BridgeCore, LiveLoop


class FakeTime:
    """A nanosecond clock; sleep() advances it by the request plus a scripted oversleep."""

    def __init__(self, oversleep_ns=lambda k: 0) -> None:
        self.now = 1_000_000_000
        self.oversleep_ns = oversleep_ns
        self.sleeps = 0

    def clock(self) -> int:
        return self.now

    def sleep(self, s: float) -> None:
        self.now += round(s * 1e9) + self.oversleep_ns(self.sleeps)
        self.sleeps += 1


def test_absolute_deadlines_do_not_drift() -> None:
    t = FakeTime(oversleep_ns=lambda k: (k * 37_000) % 300_000)  # 0..263 us late wake-ups
    starts = []

    def step(now_s: float) -> None:
        starts.append(round(now_s * 1e9))
        t.now += 200_000  # 200 us of work

    loop = LiveLoop(step, 0.001, clock_ns=t.clock, sleep_s=t.sleep)
    stats = loop.run(n_cycles=1000)
    t0 = 1_000_000_000
    for k, s in enumerate(starts):
        late = s - (t0 + k * 1_000_000)
        assert 0 <= late < 300_000  # never accumulates: always within one oversleep
    assert stats.cycles == 1000 and stats.overruns == 0 and stats.missed_deadlines == 0
    assert stats.cycle_p50_us == pytest.approx(200.0)
    assert stats.cycle_max_us == pytest.approx(200.0)
    assert stats.jitter_max_us < 300.0 and stats.drift_us < 300.0
    assert 700.0 < stats.period_p50_us < 1300.0
    assert stats.period_max_us < 1300.0


def test_overruns_counted_and_missed_deadlines_skipped() -> None:
    t = FakeTime()
    work = {3: 1_500_000, 6: 3_500_000}  # cycle 3: 1.5 ms (late start), cycle 6: 3.5 ms
    starts = []

    def step(now_s: float) -> None:
        k = len(starts)
        starts.append(round(now_s * 1e9) - 1_000_000_000)
        t.now += work.get(k, 100_000)

    stats = LiveLoop(step, 0.001, clock_ns=t.clock, sleep_s=t.sleep).run(n_cycles=10)
    # cycle 4 starts late at 4.5 ms (deadline 4 ms, no skip: less than a period late);
    # cycle 6 runs 6.0..9.5 ms: deadlines 7, 8 and 9 ms are gone, 9 ms is taken at once
    # (late), 7 and 8 are skipped.
    assert starts[:6] == [0, 1_000_000, 2_000_000, 3_000_000, 4_500_000, 5_000_000]
    assert starts[6:8] == [6_000_000, 9_500_000]
    assert starts[8:] == [10_000_000, 11_000_000]
    assert stats.overruns == 2
    assert stats.missed_deadlines == 2
    assert stats.cycle_max_us == pytest.approx(3500.0)


def test_stop_and_arguments() -> None:
    t = FakeTime()
    calls = []
    loop = LiveLoop(lambda now: calls.append(now), 0.001, clock_ns=t.clock, sleep_s=t.sleep)
    assert loop.run(should_stop=lambda: len(calls) >= 5).cycles == 5
    loop2 = LiveLoop(lambda now: loop2.stop(), 0.001, clock_ns=t.clock, sleep_s=t.sleep)
    assert loop2.run(n_cycles=100).cycles == 1
    with pytest.raises(ValueError, match='n_cycles or should_stop'):
        loop.run()
    with pytest.raises(ValueError, match='finite and > 0'):
        LiveLoop(lambda now: None, 0.0)
    with pytest.raises(ValueError, match='finite and > 0'):
        LiveLoop(lambda now: None, float('nan'))
    assert LiveLoop(lambda now: None, 0.001).run(n_cycles=0).cycles == 0


def test_real_clock_smoke() -> None:
    # A few real 1 ms cycles: counts only (never wall-clock speed assertions).
    stats = LiveLoop(lambda now: None, 0.001).run(n_cycles=20)
    assert stats.cycles == 20 and stats.period_p50_us > 0


def test_step_exception_stops_the_run_and_the_shutdown_still_runs() -> None:
    t = FakeTime()
    calls = []

    def step(now_s: float) -> None:
        calls.append(now_s)
        t.now += 100_000
        if len(calls) == 5:
            msg = 'boom'
            raise ValueError(msg)

    loop = LiveLoop(step, 0.001, clock_ns=t.clock, sleep_s=t.sleep)
    try:
        stats = loop.run(n_cycles=100)
        error = loop.error
    finally:
        shutdown = []  # the caller's shutdown, e.g. core.begin_shutdown() + zero cycles
        loop.step = shutdown.append
        down = loop.run(n_cycles=3)
    assert len(calls) == 5 and stats.cycles == 4
    assert stats.step_error == 'ValueError: boom in cycle 4'
    assert isinstance(error, ValueError) and loop.error is None  # reset by the next run
    assert len(shutdown) == 3 and down.step_error == '' and down.cycles == 3


def test_step_exception_with_the_bridge_shutdown(fd_config) -> None:
    """A failing step in the live loop: the try/finally shutdown sends the zero frames."""
    rx = can.Bus(interface='virtual', channel='live-exc', fd=True)
    core = BridgeCore(fd_config, lambda b: can.Bus(interface='virtual', channel='live-exc',
                                                   fd=True))
    t = FakeTime()
    k = [0]

    def step(now_s: float) -> None:
        core.cycle(k[0] * 0.001)
        k[0] += 1
        t.now += 100_000
        if k[0] == 3:
            msg = 'estimator blew up'
            raise RuntimeError(msg)

    loop = LiveLoop(step, 0.001, clock_ns=t.clock, sleep_s=t.sleep)
    try:
        stats = loop.run(should_stop=lambda: False)
    finally:
        core.begin_shutdown()
        loop.run(should_stop=lambda: core.shutdown_complete)
        core.close()
    assert stats.step_error == 'RuntimeError: estimator blew up in cycle 2'
    assert core.shutdown_complete and core.diagnostics().shutdown_frames_sent == 10
    frames = []
    while (m := rx.recv(0)) is not None:
        frames.append(m)
    rx.shutdown()
    assert len(frames) == 3 + 10 + 1  # close() always sends one more zero frame
