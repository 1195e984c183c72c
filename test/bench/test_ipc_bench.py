"""bench/ipc.py's pieces on a few records (the benchmark's figures are not judged here)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path


def _bench():
    path = Path(__file__).resolve().parents[2] / 'bench' / 'ipc.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_ipc', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_put_cost_and_the_window_figures_are_computed():
    import numpy as np

    bench = _bench()
    fig = bench.put_cost(n=200)
    assert set(fig) == {'put_p50_us', 'put_p99_us'}
    assert 0 < fig['put_p50_us'] <= fig['put_p99_us'] and math.isfinite(fig['put_p99_us'])
    starts = np.array([10, 20, 30, 40])
    periods = np.array([0, 10_000, 30_000, 10_000])
    assert bench.window_figures(starts, periods, 15, 35, 'w') == {
        'w_cycles': 2.0, 'w_period_max_us': 30.0}
    empty = bench.window_figures(starts, periods, 50, 60, 'w')
    assert empty['w_cycles'] == 0.0 and math.isnan(empty['w_period_max_us'])
