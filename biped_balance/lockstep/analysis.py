"""Scenario-level figures over several runs: the gc-vs-nogc CoP ratio, who fell, who survived."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


def cop_oscillation_m(result: Any, plane: str = 'x') -> float:
    """RMS of the CoP (x or y) about its mean from the control switch to the end, m.

    NaN when the balance law never ran or no CoP was trusted then.
    """
    switch = next((t for t, s, _ in result.transitions if s == 'balance'), None)
    if switch is None:
        return math.nan
    t = result.column('t_s')
    cop = result.column(f'cop_{plane}_m')[t >= switch]
    cop = cop[np.isfinite(cop)]
    if cop.size == 0:
        return math.nan
    return float(np.sqrt(np.mean((cop - cop.mean()) ** 2)))


def fell(result: Any) -> bool:
    """The robot lost its flat contact (tipped or fell) or the supervisor faulted."""
    return bool(result.summary['contact_lost'] or result.summary['fault'])


def compare_runs(scenario: str, results: Sequence[Any]) -> dict[str, Any]:
    """The scenario's cross-run figures ({} for one-run scenarios).

    gc-vs-nogc: `cop_rms_gc_m`, `cop_rms_nogc_m` (`cop_oscillation_m` of the sagittal CoP)
    and `cop_oscillation_ratio` (no-gc / gc). Reproducibility: `fell` and `survived` (run
    names) and `slowest_survived`.
    """
    by_name = {r.spec.name: r for r in results}
    if scenario == 'gc-vs-nogc' and {'gc', 'nogc'} <= set(by_name):
        gc = cop_oscillation_m(by_name['gc'])
        nogc = cop_oscillation_m(by_name['nogc'])
        ratio = nogc / gc if gc > 0 and math.isfinite(gc) else math.nan
        return {'cop_rms_gc_m': gc, 'cop_rms_nogc_m': nogc, 'cop_oscillation_ratio': ratio,
                'nogc_fell': fell(by_name['nogc']), 'gc_fell': fell(by_name['gc'])}
    if scenario == 'reproducibility' and results:
        def flatten_s(r: Any) -> float:
            times = r.spec.ground_pitch['times_s']
            return float(times[-1] - times[-2])

        ordered = sorted(results, key=flatten_s)
        return {'fell': [r.spec.name for r in ordered if fell(r)],
                'survived': [r.spec.name for r in ordered if not fell(r)],
                'slowest_survived': not fell(ordered[-1])}
    return {}
