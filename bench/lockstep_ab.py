"""Same-window A/B of the lockstep runner: this tree against a baseline tree, runs alternated.

On a shared machine the wall-clock realtime factor moves up to 2x within a minute; what
two trees cost is only comparable in one window, alternating. Each run is a child process
(`PYTHONPATH` = its tree) doing one pilot-slope run with the bag and the stage timings (as
`bench_lockstep.py`), printing its realtime factor, wall and CPU (process_time) time per
tick and the stages. The CPU time per tick moves less with other jobs than the wall time
(it leaves out the time the process waited for a core). Figures are printed, never asserted.

    git worktree add /tmp/base main
    .venv/bin/python bench/lockstep_ab.py --baseline /tmp/base --runs 5 --duration 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = r'''
import gc, json, shutil, sys, tempfile, time
from dataclasses import replace
from pathlib import Path
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario
duration = float(sys.argv[1])
spec = replace(builtin_scenario('pilot-slope').runs[0], duration_s=duration)
tmp = Path(tempfile.mkdtemp(prefix='lockstep_ab_'))
try:
    runner = LockstepRunner(spec, tmp / 'bag')
    gc.collect()
    c0 = time.process_time()
    t0 = time.perf_counter()
    result = runner.run()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
finally:
    shutil.rmtree(tmp, ignore_errors=True)
print(json.dumps({'realtime_factor': duration / wall, 'tick_us': wall / duration * 1e3,
                  'cpu_tick_us': cpu / duration * 1e3,
                  'stages_us': result.summary['stage_us_per_tick']}))
'''


def _run(tree: Path, duration_s: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, '-c', _CHILD, str(duration_s)], env=env,
                         capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _line(label: str, r: dict) -> str:
    stages = ' '.join(f'{k} {v:.1f}' for k, v in r['stages_us'].items())
    return (f"{label:<9} realtime {r['realtime_factor']:.2f}x  tick {r['tick_us']:.0f} us  "
            f"cpu/tick {r['cpu_tick_us']:.0f} us  | {stages}")


def main(argv: list[str] | None = None) -> int:
    """Alternate baseline and this tree; print each run, then the medians and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', required=True, type=Path, help='the baseline tree')
    parser.add_argument('--tree', type=Path, default=Path(__file__).resolve().parents[1],
                        help='the tree measured (default: this one)')
    parser.add_argument('--runs', type=int, default=3, help='runs of each tree')
    parser.add_argument('--duration', type=float, default=3.0, help='simulated s per run')
    args = parser.parse_args(argv)
    if args.runs < 1 or args.duration <= 0.0:
        msg = f'--runs must be >= 1 and --duration > 0, got {args.runs}, {args.duration}'
        parser.error(msg)
    results: dict[str, list[dict]] = {'baseline': [], 'tree': []}
    for _ in range(args.runs):
        for label, tree in (('baseline', args.baseline), ('tree', args.tree)):
            r = _run(tree.resolve(), args.duration)
            results[label].append(r)
            print(_line(label, r), flush=True)
    med = {k: {f: statistics.median(r[f] for r in v)
               for f in ('realtime_factor', 'tick_us', 'cpu_tick_us')}
           for k, v in results.items()}
    for label, m in med.items():
        print(f"median {label:<9} realtime {m['realtime_factor']:.2f}x  tick "
              f"{m['tick_us']:.0f} us  cpu/tick {m['cpu_tick_us']:.0f} us")
    b, t = med['baseline'], med['tree']
    print(f"tree / baseline: realtime x{t['realtime_factor'] / b['realtime_factor']:.3f}, "
          f"cpu per tick x{t['cpu_tick_us'] / b['cpu_tick_us']:.3f}; load "
          f"{os.getloadavg()[0]:.1f}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
