"""bench/stress.py's plan and verdicts (the stress itself is a benchmark: not run here)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope='module')
def stress():
    path = Path(__file__).resolve().parents[2] / 'bench' / 'stress.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_stress', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('duration_s', [20.0, 60.0, 600.0])
def test_the_pause_and_the_flood_fit_in_the_window(stress, duration_s):
    plan = stress.schedule(duration_s, 50, 15.0, 30.0)
    assert plan['pause_at'] + plan['pause_s'] < plan['flood_at']
    assert plan['flood_at'] + plan['flood_s'] <= duration_s - 1.0 + 1e-9
    assert plan['flood_s'] > 0 and plan['pause_s'] > 0
    assert 2.0 + 49 * plan['joiner_every'] <= duration_s - 6.0  # the last one starts in time
    if duration_s >= 60.0:
        assert plan['flood_s'] == 30.0 and plan['pause_s'] == 15.0  # both whole from 1 min


def test_targets_compare_with_the_sentinel(stress):
    base = {'faults': 0, 'falls': 0, 'sentinel_period_max_us': 5000.0,
            'sentinel_period_err_p99_us': 40.0, 'cycle_period_max_us': 5900.0,
            'cycle_period_err_p99_us': 89.0}
    assert [met for _, met, _ in stress.targets(base)] == [True, True, True, True]
    worse = dict(base, falls=1, cycle_period_max_us=6100.0, cycle_period_err_p99_us=91.0)
    assert [met for _, met, _ in stress.targets(worse)] == [True, False, False, False]
    diag_only = {k: v for k, v in base.items() if not k.startswith('cycle_')}
    diag_only['diag_period_max_us'] = 5500.0
    assert [met for _, met, _ in stress.targets(diag_only)] == [True, True, True, None]


def test_state_events_and_cycle_windows_are_read_from_the_monitor_lines(stress):
    lines = [{'t_ns': 5, 'kind': 'state', 'data': '{"t": 1.0, "state": "balance"}'},
             {'t_ns': 7, 'kind': 'state', 'data': 'not json'},
             {'t_ns': 9, 'kind': 'diag', 'name': '/balance_suite: cycle',
              'values': {'period_max_us': '1200.5'}},
             {'t_ns': 9, 'kind': 'diag', 'name': '/hardware_bridge: bridge', 'values': {}}]
    assert stress.state_events(lines) == [(5, 'balance', '')]
    assert stress.cycle_windows(lines, 0, 10) == [{'period_max_us': '1200.5'}]
    assert stress.number_of({'x': 'nan?'}, 'x') != stress.number_of({'x': 'nan?'}, 'x')  # NaN
