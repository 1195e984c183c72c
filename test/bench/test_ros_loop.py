"""Tests of bench/ros_loop.py's machine figures: steal from /proc/stat, the sentinel loop.

`ros_loop` is test/conftest.py's fixture (the script loaded as a module).
"""

from __future__ import annotations

import os
from pathlib import Path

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


def test_sentinel_reports_its_cycles_in_the_window(ros_loop, tmp_path: Path) -> None:
    import time

    sentinel = ros_loop.Sentinel(0.5, tmp_path)  # returns once its loop runs
    t0 = time.monotonic_ns()
    time.sleep(0.3)
    t1 = time.monotonic_ns()
    fig = sentinel.figures(t0, t1)
    assert set(fig) == {'sentinel_lost_cycles', 'sentinel_period_err_p99_us'}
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
