"""Judge balance/margin's tip warning in lockstep: lead times before falls, false alarms.

1. **Sweep**: sudden sagittal slope steps and pushes around each law's limit (both signs;
   the runs of bench/bench_loop.py). For every run that falls (the supervisor's FAULT), the
   lead time is the FAULT's time minus the first warning's at or after the disturbance's
   start (0 when no warning came before the FAULT); the target is >= 100 ms for every fall.
2. **Normal balancing**: the pilot-slope and push scenarios in a loop (seeds 0, 1, ...) for
   `--normal-s` simulated seconds; every cycle with a warning is a false alarm.

Prints a summary (`--json`: one JSON object). Simulated time runs faster than real time on
a quiet machine; the loaded machine it was written on ran it slower.

    python bench/margin_judge.py --normal-s 3600          # the full judgement
    python bench/margin_judge.py --normal-s 60 --quick    # a short one
    python bench/margin_judge.py --no-sweep --laws paper --first-seed 39 --normal-s 600
    python bench/margin_judge.py --no-sweep --laws constrained_no_ground --normal-s 300

`--laws` takes the names of bench_loop's `LAW_OPTIONS` (paper, constrained: as shipped, its
ground and push observers on; constrained_no_ground: the ground observer off;
constrained_no_push: the push observer off).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_loop import LAW_OPTIONS, START_S, Trial, survives

STEPS_RAD = (0.05, 0.075, 0.1, 0.125, 0.15, 0.2, 0.3, 0.35, 0.4, 0.45, 0.5)
PUSHES_N = (4.0, 6.0, 8.0, 10.0, 12.0, 16.0)


def _warn_columns(series: np.ndarray) -> np.ndarray:
    from biped_balance.lockstep.runner import COL

    return ((series[:, COL['margin_sagittal.warning']] > 0.5)
            | (series[:, COL['margin_frontal.warning']] > 0.5))


def judge_trial(trial: Trial) -> dict:
    """One sweep run: survived, the FAULT's time and reason, the warning's lead, s."""
    ok, result = survives(trial, keep=True)
    from biped_balance.lockstep.runner import COL

    series = result.series
    t = series[:, COL['t_s']]
    warn = _warn_columns(series) & (t >= START_S)
    fault_t = next((tt for tt, state, _ in result.transitions if str(state) == 'fault'),
                   math.nan)
    first = float(t[warn][0]) if warn.any() else math.nan
    if ok or not math.isfinite(fault_t):
        lead = math.nan
    elif math.isfinite(first) and first <= fault_t:
        lead = fault_t - first
    else:
        lead = 0.0
    return {'law': trial.law, 'kind': trial.kind, 'size': trial.size, 'survived': ok,
            'fault_s': fault_t, 'reason': result.summary['fault'], 'first_warning_s': first,
            'lead_s': lead, 'warning_cycles': int(warn.sum())}


def normal_run(args: tuple[str, int, str]) -> dict:
    """One normal-balancing run: (scenario, seed, law) -> warning cycles, duration."""
    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import builtin_scenario

    scenario, seed, law = args
    spec = replace(builtin_scenario(scenario).runs[0], seed=seed, **LAW_OPTIONS[law])
    result = LockstepRunner(spec, stage_timing=False).run()
    warn = _warn_columns(result.series)
    return {'scenario': scenario, 'seed': seed, 'law': law, 'duration_s': spec.duration_s,
            'warning_cycles': int(warn.sum()), 'fault': result.summary['fault']}


def main(argv: list[str] | None = None) -> int:
    """Run the sweep and the normal balancing; print the judgement."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--normal-s', type=float, default=3600.0,
                        help='simulated seconds of normal balancing per law (default 3600)')
    parser.add_argument('--laws', default='paper,constrained')
    parser.add_argument('--quick', action='store_true', help='half the sweep (one sign)')
    parser.add_argument('--negative', action='store_true',
                        help='the other half: toe-up steps and backward pushes only')
    parser.add_argument('--no-sweep', action='store_true')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--first-seed', type=int, default=0,
                        help='the normal runs start at this seed (runs are deterministic: '
                             'continue an earlier run where it stopped)')
    args = parser.parse_args(argv)
    laws = [s for s in args.laws.split(',') if s]
    signs = (-1.0,) if args.negative else (1.0,) if args.quick else (1.0, -1.0)
    trials = [] if args.no_sweep else [
        Trial(law, kind, sign * size) for law in laws
        for kind, sizes in (('step', STEPS_RAD), ('push', PUSHES_N))
        for size in sizes for sign in signs]
    normal = []
    for law in laws:
        total, seed = 0.0, args.first_seed
        while total < args.normal_s:
            for scenario, duration in (('pilot-slope', 20.0), ('push', 15.0)):
                if total < args.normal_s:
                    normal.append((scenario, seed, law))
                    total += duration
            seed += 1
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        sweep = list(pool.map(judge_trial, trials))
        runs = []
        for r in pool.map(normal_run, normal):  # in order, each as it is done
            runs.append(r)
            if not args.json:
                print(f"normal {r['law']:<12} {r['scenario']:<12} seed {r['seed']:<3} "
                      f"{r['duration_s']:5.1f} s  warning cycles {r['warning_cycles']}  "
                      f"fault {r['fault']}", flush=True)
    wall = time.perf_counter() - t0
    falls = [r for r in sweep if not r['survived']]
    leads = [r['lead_s'] for r in falls]
    out = {
        'sweep_runs': len(sweep), 'falls': len(falls),
        'falls_warned_100ms': sum(1 for v in leads if v >= 0.1),
        'min_lead_s': min(leads) if leads else math.nan,
        'median_lead_s': float(np.median(leads)) if leads else math.nan,
        'survived_with_warning': sum(1 for r in sweep if r['survived'] and r['warning_cycles']),
        'normal_runs': len(runs),
        'normal_simulated_s': {law: sum(r['duration_s'] for r in runs if r['law'] == law)
                               for law in laws},
        'normal_warning_cycles': {law: sum(r['warning_cycles'] for r in runs
                                           if r['law'] == law) for law in laws},
        'normal_faults': sum(1 for r in runs if r['fault']),
        'wall_s': wall,
        'sweep': sweep,
    }
    if args.json:
        print(json.dumps(out))
    else:
        for r in sweep:
            print(f"{r['law']:<12} {r['kind']:<5} {r['size']:+8.3f} "
                  f"{'survived' if r['survived'] else 'FELL':<9} "
                  f"fault {r['fault_s']:8.3f} s  first warning {r['first_warning_s']:8.3f} s  "
                  f"lead {r['lead_s'] * 1e3:7.1f} ms  ({r['reason'] or ''})")
        for k, v in out.items():
            if k != 'sweep':
                print(f'{k}: {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
