"""Balance supervisor update time: one `update` of a standing robot in HOLD and in BALANCE.

The inputs (CoP estimate included) are built before the timed section; each `update` is
timed alone with perf_counter_ns, over a CoP that moves a little so the law integrates.
"""

from __future__ import annotations

import math
import time

import numpy as np

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.cop_estimator import CopEstimator
from balance_controller.supervisor import BalanceSupervisor, SupervisorConfig, SupervisorInputs
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.model import PlaneParams

#: Updates run before timing starts (first calls, caches).
WARMUP_CYCLES = 200
_DT = 0.001


def _inputs(cycles: int) -> list[tuple[float, SupervisorInputs]]:
    est = CopEstimator()
    out = []
    for k in range(1, cycles + 1):
        t = k * _DT
        cop_x = 0.005 * math.sin(2.0 * math.pi * t)
        front = 0.5 + cop_x / 0.14
        cells = tuple(10.0 * (front if '_front_' in c else 1.0 - front) for c in CELL_NAMES)
        lean = 0.1 + 0.01 * math.sin(2.0 * math.pi * t)
        out.append((t, SupervisorInputs(
            stamp_s=t, joint_names=JOINT_NAMES,
            position_rad=(0.01, 0.01, lean, lean, 0.0, 0.0),
            velocity_radps=(0.0, 0.0, 0.02, 0.02, 0.0, 0.0),
            cop=est.update_from_cells(t, cells), cell_forces_n=cells, sensors_valid=True)))
    return out


def _measure(state: str, cycles: int) -> np.ndarray:
    law = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=20.0, kf=90.0)
    hold = 1e6 if state == 'hold' else 0.0
    sup = BalanceSupervisor(SupervisorConfig(law, law, PlaneParams(), PlaneParams(),
                                             hold_duration_s=hold))
    samples = _inputs(WARMUP_CYCLES + cycles)
    times = np.empty(cycles)
    clock = time.perf_counter_ns
    update = sup.update
    for k, (t, inputs) in enumerate(samples):
        t0 = clock()
        update(t, inputs)
        t1 = clock()
        if k >= WARMUP_CYCLES:
            times[k - WARMUP_CYCLES] = t1 - t0
    if sup.state != state:
        msg = f'the benchmark supervisor ended in {sup.state}, not {state}: {sup.fault_reason}'
        raise RuntimeError(msg)
    return times / 1000.0


def run(quick: bool = False) -> list[dict]:
    """Return the supervisor update figures (µs)."""
    cycles = 2000 if quick else 20000
    rows = []
    for state in ('balance', 'hold'):
        us = _measure(state, cycles)
        rows += [
            {'name': f'supervisor.{state}_update_p50_us', 'value': float(np.percentile(us, 50)),
             'unit': 'us'},
            {'name': f'supervisor.{state}_update_p99_us', 'value': float(np.percentile(us, 99)),
             'unit': 'us'},
            {'name': f'supervisor.{state}_update_mean_us', 'value': float(us.mean()),
             'unit': 'us'},
        ]
    return rows


if __name__ == '__main__':
    for row in run(quick=False):
        print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
