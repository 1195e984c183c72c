"""Lockstep runner speed on pilot-slope: realtime factor (bag included), cost per stage per tick."""

from __future__ import annotations

import gc
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from biped_balance.lockstep.columns import STAGES
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario


def _run(duration_s: float, bag: Path | None, **kwargs) -> tuple[float, dict[str, float]]:
    """One pilot-slope run: (simulated s per wall s, us per tick per stage)."""
    spec = replace(builtin_scenario('pilot-slope').runs[0], duration_s=duration_s)
    runner = LockstepRunner(spec, bag, **kwargs)
    gc.collect()
    t0 = time.perf_counter()
    result = runner.run()
    wall = time.perf_counter() - t0
    return duration_s / wall, dict(result.summary['stage_us_per_tick'])


def run(quick: bool) -> list[dict]:
    """Return the lockstep figures (printed by bench/run.py, never asserted).

    `lockstep.realtime_factor`: best of 3 pilot-slope runs (20 s; quick 3 s) with the bag,
    the stage timings on, python-can virtual buses (the runner's LockstepVirtualBus);
    `lockstep.<stage>_us_per_tick` from the best run; `lockstep.realtime_factor_stock_can`:
    the same with python-can's stock `virtual` interface; `..._no_bag`: without a bag.
    """
    duration = 3.0 if quick else 20.0
    tmp = Path(tempfile.mkdtemp(prefix='bench_lockstep_'))
    try:
        best = (0.0, {})
        for i in range(1 if quick else 3):
            rtf, stages = _run(duration, tmp / f'bag{i}')
            best = max(best, (rtf, stages), key=lambda b: b[0])
        stock, _ = _run(duration, tmp / 'stock', fast_can=False)
        no_bag, _ = _run(duration, None)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    rtf, stages = best
    rows = [{'name': 'lockstep.realtime_factor', 'value': rtf, 'unit': 'sim_s/wall_s'}]
    rows += [{'name': f'lockstep.{s}_us_per_tick', 'value': stages[s], 'unit': 'us'}
             for s in STAGES]
    rows += [
        {'name': 'lockstep.tick_us', 'value': 1e3 / rtf, 'unit': 'us'},
        {'name': 'lockstep.realtime_factor_stock_can', 'value': stock, 'unit': 'sim_s/wall_s'},
        {'name': 'lockstep.realtime_factor_no_bag', 'value': no_bag, 'unit': 'sim_s/wall_s'},
    ]
    return rows


if __name__ == '__main__':
    import sys

    for row in run(quick='--quick' in sys.argv):
        print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
