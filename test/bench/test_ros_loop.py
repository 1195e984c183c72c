"""Tests of bench/ros_loop.py's machine figures: steal from /proc/stat, the sentinel loop.

`ros_loop` is test/conftest.py's fixture (the script loaded as a module).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest


def test_steal_is_the_eighth_value_of_the_cpu_line(ros_loop, tmp_path: Path) -> None:
    stat = tmp_path / 'stat'
    tck = os.sysconf('SC_CLK_TCK')
    stat.write_text(f'cpu  10 0 20 30 40 0 50 {3 * tck} 0 0\ncpu0 1 0 2 3 4 0 5 999 0 0\n')
    assert ros_loop.steal_s(stat) == pytest.approx(3.0)


def test_steal_without_the_column_is_zero(ros_loop, tmp_path: Path) -> None:
    stat = tmp_path / 'stat'
    stat.write_text('cpu  10 0 20 30 40 0 50\n')  # an old kernel: no steal column
    assert ros_loop.steal_s(stat) == 0.0


def test_steal_of_a_file_without_a_cpu_line_raises(ros_loop, tmp_path: Path) -> None:
    stat = tmp_path / 'stat'
    stat.write_text('cpu0 1 0 2 3 4 0 5 6\nintr 0\n')
    with pytest.raises(ValueError, match='no aggregate cpu line'):
        ros_loop.steal_s(stat)
    with pytest.raises(OSError):
        ros_loop.steal_s(tmp_path / 'missing')


def test_steal_of_this_machine_is_a_time(ros_loop) -> None:
    if not Path('/proc/stat').is_file():
        pytest.skip('no /proc/stat (not Linux)')
    assert ros_loop.steal_s() >= 0.0


def test_period_figures_count_periods_over_two_ms_as_lost(ros_loop) -> None:
    ms = 1_000_000
    fig = ros_loop.period_figures([ms, ms + 10_000, 5 * ms, ms, 2 * ms])
    assert fig['lost_cycles'] == 1  # 5 ms; exactly 2 ms is not lost
    assert fig['period_err_max_us'] == pytest.approx(4000.0)


def test_shared_lost_cycles_count_losses_overlapping_the_other_loops(ros_loop) -> None:
    ms = 1_000_000

    def starts(gaps: list[tuple[int, int]], end_ms: int = 40) -> list[int]:
        """A cycle start every ms from 0 to end_ms but inside the (from, to) ms gaps."""
        return [k * ms for k in range(end_ms + 1)
                if not any(a < k < b for a, b in gaps)]

    # mine loses [3, 6] and [20, 23] ms; the other [4, 7] (overlaps the first), [10, 13]
    # (overlaps none) and [23, 26] (only touches the second at 23 ms: not shared)
    mine = starts([(3, 6), (20, 23)])
    other = starts([(4, 7), (10, 13), (23, 26)])
    assert ros_loop.period_figures(np.diff(mine))['lost_cycles'] == 2
    assert ros_loop.shared_lost_cycles(mine, other) == 1
    assert ros_loop.shared_lost_cycles(other, mine) == 1  # [4, 7] overlaps [3, 6]
    assert ros_loop.shared_lost_cycles(mine, starts([])) == 0
    assert ros_loop.shared_lost_cycles(mine, []) == 0
    assert ros_loop.shared_lost_cycles(starts([(0, 40)]), other) == 1  # one long loss


def test_lost_period_causes_tell_a_long_step_from_a_late_wake(ros_loop) -> None:
    ms = 1_000_000
    # starts every ms, but period 3 (3 -> 6 ms: its step ran 2.5 ms, blocked once) and
    # period 10 (10 -> 13 ms: a 0.2 ms step, then the wake-up late) and period 20 (20 -> 23:
    # a 2.8 ms step that neither faulted, blocked nor was preempted)
    starts = [k * ms for k in range(31) if not (3 < k < 6 or 10 < k < 13 or 20 < k < 23)]
    step = {3 * ms: 2_500_000, 20 * ms: 2_800_000}
    ends = [t + step.get(t, 200_000) for t in starts]
    blocked = [1 if t == 3 * ms else 0 for t in starts]
    faults = [0] * len(starts)
    preempted = [0] * len(starts)
    # the late start at 13 ms waited twice (its sleep, then the GIL); every other one once
    waits = [2 if t == 13 * ms else 1 for t in starts]
    steps = {'end_ns': ends, 'major_faults': faults, 'blocked': blocked,
             'preempted': preempted, 'wait_switches': waits,
             'wait_preempted': [0] * len(starts)}
    c = ros_loop.lost_period_causes(starts, steps, 0, 30 * ms)
    assert (c['lost_in_step'], c['lost_late_wake']) == (2, 1)
    assert (c['lost_wake_gil'], c['lost_wake_preempted'], c['lost_wake_unseen']) == (1, 0, 0)
    waits[starts.index(13 * ms)] = 1
    c = ros_loop.lost_period_causes(starts, steps, 0, 30 * ms)
    assert (c['lost_wake_gil'], c['lost_wake_unseen']) == (0, 1)
    # a recording without the wait counters judges the steps only
    del steps['wait_switches'], steps['wait_preempted']
    c = ros_loop.lost_period_causes(starts, steps, 0, 30 * ms)
    assert 'lost_wake_gil' not in c and c['lost_in_step'] == 2
    assert (c['lost_step_blocked'], c['lost_step_major_fault'], c['lost_step_preempted'],
            c['lost_step_unseen']) == (1, 0, 0, 1)
    assert c['step_max_us'] == pytest.approx(2800.0)
    # a 2 ms collection inside the 20 ms step: no longer unseen
    # (and the start-up's 30 ms collect before the window is not one of the window's)
    c = ros_loop.lost_period_causes(starts, {**steps, 'gc_ns': [
        -40 * ms, -10 * ms, 2, 21 * ms, 23 * ms, 2, 25 * ms, 25 * ms + 10_000, 0]}, 0, 30 * ms)
    assert (c['lost_step_gc'], c['lost_step_unseen']) == (1, 0)
    assert c['gc_max_ms'] == pytest.approx(2.0) and c['gc_collections'] == 2
    assert c['step_p50_us'] == pytest.approx(200.0)
    # the window judges only the periods that start in it
    later = ros_loop.lost_period_causes(starts, steps, 15 * ms, 30 * ms)
    assert (later['lost_in_step'], later['lost_late_wake']) == (1, 0)
    empty = ros_loop.lost_period_causes([], {k: [] for k in ros_loop.STEP_KEYS}, 0, 1)
    assert empty['lost_in_step'] == 0 and empty['step_max_us'] == 0.0


def test_lost_period_causes_judge_the_larger_part_and_a_start_without_sleep(ros_loop) -> None:
    ms = 1_000_000
    # period 0 -> 3 ms: step 0 ran 1.5 ms (0.5 ms past deadline 1), then the start came 1.5 ms
    # after that end with no sleep (the deadline had passed): the larger part is the start's,
    # and its one voluntary switch is a wait (no sleep to explain it): the GIL's
    starts = [0, 3 * ms, 4 * ms, 5 * ms]
    steps = {'end_ns': [int(1.5 * ms), 3 * ms + 200_000, 4 * ms + 200_000, 5 * ms + 200_000],
             'major_faults': [0] * 4, 'blocked': [0] * 4, 'preempted': [0] * 4,
             'wait_switches': [0, 1, 1, 1], 'wait_preempted': [0] * 4,
             'deadline_ns': [0, ms, 4 * ms, 5 * ms]}
    c = ros_loop.lost_period_causes(starts, steps, 0, 6 * ms)
    assert (c['lost_in_step'], c['lost_late_wake'], c['lost_wake_gil']) == (0, 1, 1)
    # the same start after a sleep (step 0 short): its one switch is the sleep's
    steps['end_ns'][0] = 200_000
    c = ros_loop.lost_period_causes(starts, steps, 0, 6 * ms)
    assert (c['lost_late_wake'], c['lost_wake_gil'], c['lost_wake_unseen']) == (1, 0, 1)
    # a period whose next start is outside the window is not judged (as period_figures)
    c = ros_loop.lost_period_causes(starts, steps, 0, 2 * ms)
    assert c['lost_in_step'] + c['lost_late_wake'] == 0


def test_overlapping_period_is_the_others_longest_at_my_longest(ros_loop) -> None:
    ms = 1_000_000
    mine = [0, ms, 2 * ms, 9 * ms, 10 * ms]  # longest: 2 -> 9 ms
    other = [0, ms, 3 * ms, 4 * ms, 8 * ms, 12 * ms]  # 1->3, 3->4, 4->8, 8->12 overlap it
    assert ros_loop.overlapping_period_us(mine, other) == pytest.approx(4000.0)
    assert ros_loop.overlapping_period_us(mine, [20 * ms, 21 * ms]) == 0.0
    assert ros_loop.overlapping_period_us([0], other) == 0.0


def test_recorded_loop_counts_a_blocked_step(ros_loop) -> None:
    """The recorder's step counters see a step that waits on a lock held by another thread."""
    import gc
    import threading

    from biped_common import realtime
    from hardware_bridge.bridge import BridgeCore
    from hardware_bridge.bridge.send import Sender

    saved = (realtime.DeadlineLoop.__init__, realtime.DeadlineLoop.start,
             BridgeCore.set_command, Sender.send_round)
    callbacks = list(gc.callbacks)
    try:
        rec = ros_loop.install_recorders()
        lock = threading.Lock()
        calls: list[int] = []

        def step(now_s: float) -> None:
            calls.append(1)
            if len(calls) == 5:
                with lock:  # held by the main thread for 20 ms: the step blocks
                    pass

        loop = realtime.DeadlineLoop(step, 0.001, name='probe')
        with lock:
            loop.start()
            while len(calls) < 5:
                time.sleep(0.001)
            time.sleep(0.02)
        while len(calls) < 10:
            time.sleep(0.001)
        loop.stop()
        gc.collect()  # timed by the recorder's callback
    finally:
        (realtime.DeadlineLoop.__init__, realtime.DeadlineLoop.start,
         BridgeCore.set_command, Sender.send_round) = saved
        gc.callbacks[:] = callbacks
    steps = rec['steps']['probe']
    n = len(rec['loops']['probe'])
    assert all(len(steps[k]) in (n, n - 1) for k in ros_loop.STEP_KEYS)
    assert steps['blocked'][4] >= 1
    assert all(w >= 1 for w in steps['wait_switches'][1:4])  # each slept
    assert steps['end_ns'][4] - rec['loops']['probe'][4] >= 15_000_000
    assert len(rec['gc_ns']) >= 3 and rec['gc_ns'][-2] >= rec['gc_ns'][-3]


def test_sentinel_reports_its_cycles_in_the_window(ros_loop, tmp_path: Path) -> None:
    import time

    sentinel = ros_loop.Sentinel(0.5, tmp_path)  # returns once its loop runs
    t0 = time.monotonic_ns()
    time.sleep(0.3)
    t1 = time.monotonic_ns()
    fig = sentinel.figures(t0, t1)
    assert set(fig) == {'sentinel_lost_cycles', 'sentinel_period_err_p99_us',
                        'sentinel_period_err_max_us'}
    assert fig['sentinel_period_err_max_us'] >= fig['sentinel_period_err_p99_us']
    assert fig['sentinel_lost_cycles'] >= 0
    assert 0.0 <= fig['sentinel_period_err_p99_us'] < 1e6
    assert sentinel.proc.returncode == 0


def test_sentinel_that_cannot_start_is_an_error(ros_loop, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ros_loop.sys, 'executable', '/bin/false')
    with pytest.raises(RuntimeError, match='sentinel loop did not start'):
        ros_loop.Sentinel(0.5, tmp_path)


def test_sentinel_that_fails_is_an_error(ros_loop, tmp_path: Path) -> None:
    sentinel = ros_loop.Sentinel(0.2, tmp_path)
    (tmp_path / 'sentinel.json').unlink(missing_ok=True)
    sentinel.out_file = tmp_path / 'elsewhere' / 'sentinel.json'  # never written
    with pytest.raises(RuntimeError, match='sentinel loop failed'):
        sentinel.figures(0, 2**62)


# --- the CPU hogs and the stress figures ----------------------------------------------------


def test_hogs_run_the_hog_code_while_the_block_runs_and_are_killed_after(ros_loop) -> None:
    with ros_loop.Hogs(2) as hogs:
        assert hogs.running() == 2
        pids = [p.pid for p in hogs.procs]
        for pid in pids:
            # right after the fork the child may not have exec'd yet (its cmdline empty or
            # the parent's): wait for the exec, however busy the machine (a bound, not a
            # speed check)
            deadline = time.monotonic() + 30.0
            while True:
                cmdline = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
                if cmdline[-2:] == [ros_loop.HOG_CODE.encode(), b''] or \
                        time.monotonic() > deadline:
                    break
                time.sleep(0.01)
            assert cmdline[-2:] == [ros_loop.HOG_CODE.encode(), b'']
    assert hogs.procs == []
    for pid in pids:  # reaped: no such process (nor a zombie left behind)
        assert not Path(f'/proc/{pid}').exists() or \
            b'while True' not in Path(f'/proc/{pid}/cmdline').read_bytes()


def test_hogs_are_killed_when_the_block_raises_and_a_negative_count_is_refused(
        ros_loop) -> None:
    with pytest.raises(ZeroDivisionError), ros_loop.Hogs(1) as hogs:
        popen = hogs.procs[0]
        1 / 0  # noqa: B018
    assert popen.poll() is not None
    with ros_loop.Hogs(0) as none:
        assert none.running() == 0
    with pytest.raises(ValueError, match='hogs must be >= 0'):
        ros_loop.Hogs(-1)


def test_settings_granted_reads_what_the_cycle_thread_was_given(ros_loop) -> None:
    from biped_common.realtime import hold_cpu_latency, lock_memory, try_realtime

    assert ros_loop.settings_granted('SCHED_FIFO 10, cpu latency <= 0 us held') == {
        'realtime_granted': 1.0, 'cpu_latency_held': 1.0, 'memory_locked': -1}
    assert ros_loop.settings_granted(
        'SCHED_FIFO 10, cpu latency <= 0 us held; main thread SCHED_FIFO 10; memory locked'
    ) == {'realtime_granted': 1.0, 'cpu_latency_held': 1.0, 'memory_locked': 1.0}
    assert ros_loop.settings_granted(f'SCHED_FIFO 10; {lock_memory(False)}')[
        'memory_locked'] == 0.0
    assert ros_loop.settings_granted('SCHED_FIFO 10; memory not locked (mlockall refused: '
                                     'x; RLIMIT_MEMLOCK 64 KiB)')['memory_locked'] == 0.0
    refused = ('SCHED_OTHER (SCHED_FIFO 10 refused: [Errno 1] Operation not permitted), '
               'cpu latency 0 us refused (/dev/cpu_dma_latency: Permission denied)')
    assert ros_loop.settings_granted(refused) == {
        'realtime_granted': 0.0, 'cpu_latency_held': 0.0, 'memory_locked': -1}
    _, latency = hold_cpu_latency(-1)
    asked_nothing = f'{try_realtime(0)}, {latency}'
    assert ros_loop.settings_granted(asked_nothing) == {
        'realtime_granted': 0.0, 'cpu_latency_held': 0.0, 'memory_locked': -1}
    assert ros_loop.settings_granted('no such line') == {
        'realtime_granted': -1, 'cpu_latency_held': -1, 'memory_locked': -1}
    log = ('[INFO] [1.0] [balance_suite]: composed cycle at 1000 Hz (' + refused +
           '); topics at 1000 Hz\n')
    assert ros_loop.cycle_settings_logged(log) == refused
    assert ros_loop.cycle_settings_logged('[INFO] started\n') == ''


def _rows(ros_loop, prefix: str, **figures) -> list[dict]:
    return [ros_loop.figure_row(prefix, k, v) for k, v in figures.items()]


def test_stress_targets_judge_the_windows_with_two_hogs_or_more(ros_loop) -> None:
    granted = 'SCHED_FIFO 10, cpu latency <= 0 us held'
    common = {'realtime_granted': 1, 'cpu_latency_held': 1, 'settings': granted}
    rows = (_rows(ros_loop, 'ros.composed', hogs=0, faults=3, lost_cycles=99,
                  sentinel_lost_cycles=0, **common)
            + _rows(ros_loop, 'ros.composed.hogs2', hogs=2, faults=0, lost_cycles=10,
                    sentinel_lost_cycles=5, **common)
            + _rows(ros_loop, 'ros.composed.hogs4', hogs=4, faults=1, lost_cycles=11,
                    sentinel_lost_cycles=5, realtime_granted=0, cpu_latency_held=1,
                    settings='SCHED_OTHER (SCHED_FIFO 10 refused: x), cpu latency <= 0 us held')
            + _rows(ros_loop, 'ros.baseline.hogs4', hogs=4, lost_cycles=50))
    got = ros_loop.stress_targets(rows, 60.0)
    assert [(t, met) for t, met, _ in got] == [
        ('ros.composed.hogs2: no fault in 60 s beside 2 hogs', True),
        ("ros.composed.hogs2: lost cycles <= 2x the sentinel's", True),
        ('ros.composed.hogs2: real-time settings granted', True),
        ('ros.composed.hogs4: no fault in 60 s beside 4 hogs', False),
        ("ros.composed.hogs4: lost cycles <= 2x the sentinel's", False),
        ('ros.composed.hogs4: real-time settings granted', False)]
    # refused: every line of that window says so
    assert all('SCHED_FIFO 10 refused' in compared for _, _, compared in got[3:])
    assert all('settings refused' in compared for _, _, compared in got[3:5])
    assert not any('refused' in compared for _, _, compared in got[:3])
    # not asked (the distributed bridge's cycle): said so, not called refused
    unasked = _rows(ros_loop, 'ros.distributed.hogs2', hogs=2, faults=0, lost_cycles=0,
                    sentinel_lost_cycles=0, realtime_granted=0, cpu_latency_held=0,
                    settings='SCHED_OTHER (not requested), cpu latency not requested')
    got = ros_loop.stress_targets(unasked, 10.0)
    assert [met for _, met, _ in got] == [True, True, False]
    assert all('settings not requested' in compared for _, _, compared in got[:2])


def test_the_baseline_beside_a_hog_is_named_and_counted(ros_loop) -> None:
    rows = {r['name']: r for r in ros_loop.run(False, 0.2, ['baseline_plain'], hogs=[0, 1])}
    assert rows['ros.baseline_plain.hogs']['value'] == 0.0
    assert rows['ros.baseline_plain.hogs1.hogs']['value'] == 1.0
    assert rows['ros.baseline_plain.hogs1.cycles']['value'] >= 2
    assert rows['ros.baseline_plain.hogs1.realtime_granted']['value'] == 0.0  # not asked
    assert 'not requested' in rows['ros.baseline_plain.hogs1.settings']['text']


@pytest.mark.parametrize('hogs', ['x', '-1', ''])
def test_bad_hog_counts_are_refused(ros_loop, hogs: str, capsys) -> None:
    with pytest.raises(SystemExit):
        ros_loop.main(['--hogs', hogs, '--modes', 'baseline_plain'])
    assert '--hogs' in capsys.readouterr().err
