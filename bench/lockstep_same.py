"""Same numbers, fewer calls: this tree's lockstep runs against a baseline tree's, hashed.

Each tree runs in a child process (`PYTHONPATH` = its tree): 5 s of pilot-slope, of
pilot-slope with mock faults and the operator's resets, of push and of frontal-slope, each
with a bag, and hashes the series rows, the supervisor's transitions and every bag topic's
messages (topic, log time, CDR bytes; `/run_info` with the tree's path replaced, since it
names the configuration files). With the stage timing on (the default) `/diagnostics`
carries wall-clock timings and differs from run to run: it is compared only without.
`--counts` adds the load-independent cost of a tick in BALANCE: Python calls
(`sys.setprofile`) and bytecodes (`sys.settrace` opcode events). Printed, never asserted.

    git worktree add --detach /tmp/base main
    .venv/bin/python bench/lockstep_same.py --baseline /tmp/base --counts
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

_CHILD = r'''
import dataclasses, hashlib, json, os, shutil, sys, tempfile
from pathlib import Path
import numpy as np
from rosbags.rosbag2 import Reader
import biped_balance
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario

FAULTS = {
    'cell': {'kind': 'dead_cell', 'target': 'left_front_left', 'start_s': 1.0, 'end_s': 1.01},
    'board': {'kind': 'silent_board', 'target': 'counter', 'start_s': 2.0, 'end_s': 2.01},
    'lost': {'kind': 'drop_frame', 'target': 'DAC_COMMAND', 'start_s': 3.0, 'count': 1},
    'dlc': {'kind': 'corrupt_frame', 'target': 'ENC_COUNTS', 'start_s': 3.5, 'count': 1,
            'mode': 'wrong_dlc'},
    'stuck': {'kind': 'stuck_cell', 'target': 'left_rear_left', 'start_s': 4.0},
}
TREE = str(Path(biped_balance.__file__).resolve().parents[1]).encode()


def hashed(name, timing):
    scenario = name if name in ('push', 'frontal-slope') else 'pilot-slope'
    spec = dataclasses.replace(builtin_scenario(scenario).runs[0], duration_s=5.0)
    if name == 'faults':
        spec = dataclasses.replace(spec, faults=FAULTS)
    tmp = Path(tempfile.mkdtemp(prefix='lockstep_same_'))
    try:
        r = LockstepRunner(spec, tmp / 'bag', stage_timing=timing)
        resets = 0
        with r:
            for _ in range(r.n_ticks):
                if (name == 'faults' and str(r.supervisor.state) == 'fault' and resets < 4
                        and r.k % 200 == 0):
                    r.reset_faults()
                    resets += 1
                r.step()
        topics = {}
        with Reader(tmp / 'bag') as reader:
            for conn, stamp, raw in reader.messages():
                raw = bytes(raw)
                if conn.topic == '/run_info':
                    raw = raw[8:].replace(TREE, b'TREE')  # the JSON text, the tree's path out
                topics.setdefault(conn.topic, hashlib.sha256()).update(
                    conn.topic.encode() + str(stamp).encode() + raw)
        return {'run': name, 'timing': timing,
                'series': hashlib.sha256(np.array(r.rows, dtype=float).tobytes()).hexdigest()[:16],
                'transitions': hashlib.sha256(repr(r.supervisor.transitions).encode()
                                              ).hexdigest()[:16],
                'states': len(r.supervisor.transitions),
                'topics': {k: v.hexdigest()[:16] for k, v in sorted(topics.items())}}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def counted(timing):
    spec = dataclasses.replace(builtin_scenario('pilot-slope').runs[0], duration_s=20.0)
    tmp = Path(tempfile.mkdtemp(prefix='lockstep_same_'))
    try:
        r = LockstepRunner(spec, tmp / 'bag', stage_timing=timing)
        with r:
            for _ in range(2500):  # into BALANCE (the law from 2 s)
                r.step()
            n = {'calls': 0, 'ops': 0}

            def profile(frame, event, arg):
                if event == 'call':
                    n['calls'] += 1

            def local(frame, event, arg):
                if event == 'opcode':
                    n['ops'] += 1
                return local

            def trace(frame, event, arg):
                frame.f_trace_opcodes = True
                return local

            ticks = 200
            sys.setprofile(profile)
            for _ in range(ticks):
                r.step()
            sys.setprofile(None)
            sys.settrace(trace)
            for _ in range(ticks):
                r.step()
            sys.settrace(None)
        return {'timing': timing, 'calls_per_tick': n['calls'] / ticks,
                'bytecodes_per_tick': n['ops'] / ticks}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


out = {'runs': [hashed(name, timing) for name in ('pilot-slope', 'faults')
                for timing in (False, True)]
       + [hashed(name, False) for name in ('push', 'frontal-slope')]}
if sys.argv[1] == '1':
    out['counts'] = [counted(True), counted(False)]
print(json.dumps(out))
'''


def _child(tree: Path, counts: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, '-c', _CHILD, '1' if counts else '0'], env=env,
                         capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run both trees, print every run's comparison (and the counts); 1 if any differs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', required=True, type=Path, help='the baseline tree')
    parser.add_argument('--tree', type=Path, default=Path(__file__).resolve().parents[1],
                        help='the tree compared (default: this one)')
    parser.add_argument('--counts', action='store_true',
                        help='also the calls and bytecodes per tick of each tree')
    args = parser.parse_args(argv)
    base = _child(args.baseline.resolve(), args.counts)
    tree = _child(args.tree.resolve(), args.counts)
    same = True
    for b, t in zip(base['runs'], tree['runs'], strict=True):
        label = f"{b['run']:<14} {'timing' if b['timing'] else 'no timing':<10}"
        differ = [k for k in ('series', 'transitions', 'states') if b[k] != t[k]]
        topics = [k for k in b['topics'] if b['topics'][k] != t['topics'].get(k)]
        if b['timing'] and topics == ['/diagnostics']:
            topics = []  # its stage timings are wall-clock: compared without timing
        if set(b['topics']) != set(t['topics']):
            topics.append('(topic set)')
        same = same and not differ and not topics
        print(f"{label} series {t['series']} transitions {t['transitions']} "
              f"{len(t['topics'])} topics: "
              + ('identical' if not differ and not topics else f'DIFFER {differ + topics}'))
    for label, r in (('baseline', base), ('tree', tree)):
        for c in r.get('counts', []):
            print(f"{label:<9} timing {'on ' if c['timing'] else 'off'}: "
                  f"{c['calls_per_tick']:.1f} Python calls, {c['bytecodes_per_tick']:.0f} "
                  'bytecodes per tick')
    print('same numbers' if same else 'DIFFERENT')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
