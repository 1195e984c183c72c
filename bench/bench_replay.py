"""Replay speed: `biped-balance replay` of a lockstep pilot-slope bag (read, cycle, compare).

The bag (the pilot slope, every topic at its rate) is written by the lockstep runner into a
temporary directory before the clock starts. Figures: `replay.samples_per_s` (complete
samples through `ControlCycle` per wall second, reading the bag included) and
`replay.realtime_factor` (recorded seconds per wall second). Quick mode: a 2 s run instead
of 20 s (the figures keep their names, the stderr line says so). Printed, never asserted.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

from biped_balance.lab.replay import replay_bag
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario


def run(quick: bool) -> list[dict]:
    """Return the replay figures (quick: a 2 s bag)."""
    duration = 2.0 if quick else 20.0
    spec = dataclasses.replace(builtin_scenario('pilot-slope').runs[0], duration_s=duration)
    with tempfile.TemporaryDirectory(prefix='bench_replay_') as tmp:
        bag = Path(tmp) / 'bag'
        LockstepRunner(spec, bag, stage_timing=False).run()
        start = time.perf_counter()
        result = replay_bag(bag)
        wall = time.perf_counter() - start
    print(f'bench_replay: {duration:g} s pilot-slope bag, {result.samples} samples, '
          f'identical {result.identical}; {wall:.2f} s', file=sys.stderr)
    return [
        {'name': 'replay.samples_per_s', 'value': result.samples / wall, 'unit': 'samples/s'},
        {'name': 'replay.realtime_factor', 'value': duration / wall, 'unit': 'x'},
    ]
