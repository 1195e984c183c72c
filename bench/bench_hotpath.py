"""The balance cores on the cycle's critical path, per call, against a baseline revision.

The three calls the composed cycle makes between the bridge's receive and its set_command:
`CopEstimator.update`, `supervisor_inputs` and `BalanceSupervisor.update` (in BALANCE), on
a standing robot whose CoP moves a little. Each call is timed alone (perf_counter_ns).
The same workload runs in child processes on this tree and on `BASELINE_REV` (the code
before the hot-path work, taken with `git archive`), alternately, so the printed ratio
compares the two in one run on the same machine load. Without git the baseline is skipped.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The revision timed as the baseline: main before the hot-path changes.
BASELINE_REV = '364ad31'
#: Calls run before timing starts.
WARMUP_CYCLES = 500
#: The stages, in cycle order.
STAGES = ('estimator', 'inputs', 'supervisor')
_DT = 0.001
_HERE = Path(__file__).resolve().parent


def _names() -> tuple:
    """(CELL_NAMES, JOINT_NAMES, PlaneParams) of the tree on sys.path.

    The baseline tree (before the ground floor) has them in balance_controller; this tree in
    biped_common. The baseline's own are used with its controller.
    """
    try:
        from balance_controller.model import PlaneParams
        from balance_controller.model.joints import CELL_NAMES, JOINT_NAMES
    except ImportError:
        from biped_common.joints import CELL_NAMES, JOINT_NAMES
        from biped_common.model import PlaneParams
    return CELL_NAMES, JOINT_NAMES, PlaneParams


def _workload(cycles: int) -> list[tuple[float, tuple, tuple, tuple]]:
    """(t, left wrench, right wrench, cells) of a standing robot, CoP x moving +/-5 mm."""
    CELL_NAMES = _names()[0]  # noqa: N806

    out = []
    for k in range(1, cycles + 1):
        t = 1000.0 + k * _DT
        cop_x = 0.005 * math.sin(2.0 * math.pi * k * _DT)
        front = 0.5 + cop_x / 0.14
        cells = tuple(5.0 * (front if '_front_' in c else 1.0 - front) for c in CELL_NAMES)
        fz = sum(cells[:4])
        wrench = (fz, 0.0, -fz * cop_x)
        out.append((t, wrench, wrench, cells))
    return out


def _child(cycles: int) -> dict[str, list[float]]:
    """Time the stages on whatever tree is on sys.path; stage -> [p50, mean] in µs."""
    import numpy as np

    from balance_controller.control_law import BalanceLaw, LawKind
    from balance_controller.cop_estimator import CopEstimator
    from balance_controller.supervisor import (
        BalanceSupervisor,
        SupervisorConfig,
        SupervisorInputs,
    )
    CELL_NAMES, JOINT_NAMES, PlaneParams = _names()  # noqa: N806
    try:  # this tree: ROS-free; a baseline tree: in the balance node (needs rclpy)
        from balance_controller.supervisor.inputs import supervisor_inputs
    except ImportError:
        try:
            from balance_controller.nodes.balance_node import supervisor_inputs
        except ImportError:  # no rclpy: build the inputs directly, the stage is not timed
            supervisor_inputs = None

    law = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=20.0, kf=90.0)
    sup = BalanceSupervisor(SupervisorConfig(law, law, PlaneParams(), PlaneParams(),
                                             hold_duration_s=0.0))
    est = CopEstimator()
    cell_names = tuple(CELL_NAMES)
    zeros = (0.0,) * len(JOINT_NAMES)
    q = (0.0, 0.0, 0.02, 0.02, 0.0, 0.0)
    work = _workload(WARMUP_CYCLES + cycles)
    times = {stage: np.empty(len(work)) for stage in STAGES}
    clock = time.perf_counter_ns
    for k, (t, left, right, cells) in enumerate(work):
        a = clock()
        cop = est.update(t, left, right)
        b = clock()
        if supervisor_inputs is None:
            inputs = SupervisorInputs(t, JOINT_NAMES, q, zeros, cop, cells, True, ())
        else:
            inputs = supervisor_inputs(t, JOINT_NAMES, q, zeros, cop, cell_names, cells, True,
                                       ())
        c = clock()
        sup.update(t, inputs)
        d = clock()
        times['estimator'][k], times['inputs'][k], times['supervisor'][k] = b - a, c - b, d - c
    if sup.state != 'balance':
        msg = f'the benchmark supervisor ended in {sup.state}: {sup.fault_reason}'
        raise RuntimeError(msg)
    stages = STAGES if supervisor_inputs is not None else ('estimator', 'supervisor')
    return {s: [float(np.percentile(times[s][WARMUP_CYCLES:], 50)) / 1000.0,
                float(times[s][WARMUP_CYCLES:].mean()) / 1000.0] for s in stages}


def _baseline_tree(into: str) -> str | None:
    """Extract BASELINE_REV's balance_controller into `into`; its path, None if not possible."""
    try:
        archive = subprocess.run(['git', '-C', str(_HERE.parent), 'archive', BASELINE_REV,
                                  'balance_controller'], capture_output=True, check=True)
        subprocess.run(['tar', '-x', '-C', into], input=archive.stdout, check=True,
                       capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return into


def _run_child(tree: str, cycles: int) -> dict[str, list[float]]:
    env = {**os.environ, 'PYTHONPATH': tree}
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--child',
                          str(cycles)], env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        tail = out.stderr.strip().splitlines()[-1:] or ['(no output)']
        msg = f'bench_hotpath: the child on {tree} failed: {tail[0]}'
        raise RuntimeError(msg)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> list[dict]:
    """Return the per-call figures (µs) of this tree, the baseline's and their ratio."""
    cycles = 3000 if quick else 20000
    rounds = 1 if quick else 2
    tree = str(_HERE.parent)
    with tempfile.TemporaryDirectory() as tmp:
        base = _baseline_tree(tmp)
        new: list[dict[str, list[float]]] = []
        old: list[dict[str, list[float]]] = []
        for _ in range(rounds):  # alternate, so both see the same machine load
            new.append(_run_child(tree, cycles))
            if base is not None:
                try:
                    old.append(_run_child(base, cycles))
                except RuntimeError as exc:  # the baseline no longer runs: no ratio
                    print(f'{exc}; no baseline figures', file=sys.stderr)
                    base = None
    rows = []
    for stage in new[0]:
        p50 = min(r[stage][0] for r in new)
        mean = min(r[stage][1] for r in new)
        rows += [{'name': f'hotpath.{stage}_p50_us', 'value': p50, 'unit': 'us'},
                 {'name': f'hotpath.{stage}_mean_us', 'value': mean, 'unit': 'us'}]
        if old and stage in old[0]:
            base_p50 = min(r[stage][0] for r in old)
            base_mean = min(r[stage][1] for r in old)
            rows += [{'name': f'hotpath.{stage}_baseline_p50_us', 'value': base_p50,
                      'unit': 'us'},
                     {'name': f'hotpath.{stage}_baseline_mean_us', 'value': base_mean,
                      'unit': 'us'},
                     {'name': f'hotpath.{stage}_p50_speedup', 'value': base_p50 / p50,
                      'unit': 'x'}]
    return rows


if __name__ == '__main__':
    if len(sys.argv) == 3 and sys.argv[1] == '--child':
        print(json.dumps(_child(int(sys.argv[2]))))
    else:
        for row in run(quick='--quick' in sys.argv):
            print(f"{row['name']:<40} {row['value']:>14.6g} {row['unit']}")
