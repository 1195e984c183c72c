"""Inside the measured processes of bench/ros_loop.py: record the cycle and the D/A writes.

bench/ros_loop.py's `--record STATS EXE ARGS` runs a console script under `recorded_main`
and `--record-child STATS -- -m MODULE ARGS` a cycle process under `recorded_child_main`:
every cycle start and every D/A write's sample age, written as JSON at exit.
"""

from __future__ import annotations

import gc
import json
import resource
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

from ros_loop_graph import SCRIPT, console_scripts  # noqa: E402

#: A D/A write whose command stamp is older than this is not a CLOCK_MONOTONIC latency.
MAX_PLAUSIBLE_AGE_NS = 3600 * 10**9

#: The marker a recorded process prints on stderr when a cycle thread starts.
CYCLE_STARTED = 'ros_loop: cycle started'


#: Per step of a recorded loop: its end (CLOCK_MONOTONIC ns) and, inside the step, the loop
#: thread's major page faults, voluntary context switches (it blocked: a lock such as the
#: GIL, I/O) and involuntary ones (the kernel preempted it), from getrusage(RUSAGE_THREAD);
#: then the voluntary and involuntary switches between the previous step's end and this
#: step's start (its wait: one voluntary switch for the sleep, more if it then waited for the
#: GIL); and the deadline the step was started for (CLOCK_MONOTONIC ns).
STEP_KEYS = ('end_ns', 'major_faults', 'blocked', 'preempted', 'wait_switches',
             'wait_preempted', 'deadline_ns')

_usage = resource.getrusage
_THREAD = resource.RUSAGE_THREAD


def install_recorders() -> dict:
    """Record, in this process, every cycle start and every D/A write's sample age.

    Wraps the step of each `biped_common.realtime.DeadlineLoop` (the nodes'
    1 kHz cycle threads) to store its start time (the time the loop hands the step, ns,
    CLOCK_MONOTONIC), and `BridgeCore.set_command` / `Sender.send_round` to store, after every
    round of D/A frames sent with the torque enabled, now - the stamp of the command's
    sample: bus read of the sample (its stamp is the monotonic time of that read) to the
    D/A write (the return of the last frame's send; the bridge's bookkeeping after it is
    not in it), across processes when the command came over DDS.

    Each step is also timed and its thread's page faults and context switches counted
    (`STEP_KEYS`), to tell what a lost period was: two getrusage calls a cycle (~2 µs); and
    every garbage collection of the process is timed (`gc.callbacks`: a collection holds the
    GIL, and in the cycle thread it is a long step no counter sees).

    Returns:
        {'loops': {loop name: array of start ns}, 'steps': {loop name: {STEP_KEYS: arrays,
        one value per start}}, 'gc_ns': (start, end, generation) triples flat (written into
        each loop's steps as `gc_ns`: `write_stats`),
        'dac_t_ns': array of D/A write times ns,
        's2c_ns': array (same length), 'bad_stamps': [ages outside 0..1 h: another clock]}.
    """
    from array import array

    from biped_common import realtime  # the class the nodes' cycle threads run
    from hardware_bridge.bridge import BridgeCore
    from hardware_bridge.bridge.send import Sender

    rec: dict = {'loops': {}, 'steps': {}, 'dac_t_ns': array('q'), 's2c_ns': array('q'),
                 'bad_stamps': [0], 'gc_ns': array('q')}
    gc_start: list[int] = [0]

    def on_gc(phase: str, info: dict, _clock=time.monotonic_ns, _out=rec['gc_ns']) -> None:
        if phase == 'start':
            gc_start[0] = _clock()
        else:  # (start, end, generation) of every collection in this process
            _out.extend((gc_start[0], _clock(), info.get('generation', -1)))

    gc.callbacks.append(on_gc)
    loop_init = realtime.DeadlineLoop.__init__
    loop_start = realtime.DeadlineLoop.start

    def init(self, step, *args, **kwargs) -> None:
        starts = array('q')
        name = kwargs.get('name', 'cycle')
        while name in rec['loops']:
            name += "'"
        rec['loops'][name] = starts

        steps = {k: array('q') for k in STEP_KEYS}
        rec['steps'][name] = steps
        ends, faults, blocks, preempts, waits, wait_preempts, deadlines = (
            steps[k].append for k in STEP_KEYS)
        last: list = [None]  # the counters at the end of the previous step

        def timed(now_s: float, _step=step, _append=starts.append, _loop=self):
            _append(round(now_s * 1e9))
            deadlines(_loop.deadline_ns)  # set before the step is called
            before = _usage(_THREAD)
            prev = last[0] or before
            waits(before.ru_nvcsw - prev.ru_nvcsw)
            wait_preempts(before.ru_nivcsw - prev.ru_nivcsw)
            try:
                return _step(now_s)
            finally:
                after = last[0] = _usage(_THREAD)
                ends(time.monotonic_ns())
                faults(after.ru_majflt - before.ru_majflt)
                blocks(after.ru_nvcsw - before.ru_nvcsw)
                preempts(after.ru_nivcsw - before.ru_nivcsw)

        loop_init(self, timed, *args, **kwargs)

    def start(self):
        out = loop_start(self)
        print(f'{CYCLE_STARTED}: {self._thread.name}', file=sys.stderr, flush=True)
        return out

    set_command = BridgeCore.set_command
    send_round = Sender.send_round  # the D/A frames of cycle() and transmit()
    last_stamp: list[float | None] = [None]  # the last command's (one bridge per process)

    def recording_set_command(self, stamp_s, names, efforts_nm):
        last_stamp[0] = stamp_s
        return set_command(self, stamp_s, names, efforts_nm)

    def recording_send_round(self, codes, *, enabled, now_s):
        errors = send_round(self, codes, enabled=enabled, now_s=now_s)
        stamp = last_stamp[0]
        if enabled and not errors and stamp is not None:
            t_ns = time.monotonic_ns()
            age_ns = t_ns - round(stamp * 1e9)
            # A stamp of another clock (wall time: ~1.7e9 s) is negative or hours old; a
            # loaded machine can make a true CLOCK_MONOTONIC age exceed a second.
            if 0 <= age_ns < MAX_PLAUSIBLE_AGE_NS:
                rec['dac_t_ns'].append(t_ns)
                rec['s2c_ns'].append(age_ns)
            else:  # not on CLOCK_MONOTONIC: not a latency
                rec['bad_stamps'][0] += 1
        return errors

    realtime.DeadlineLoop.__init__ = init
    realtime.DeadlineLoop.start = start
    BridgeCore.set_command = recording_set_command
    Sender.send_round = recording_send_round
    return rec


def write_stats(stats_file: str, rec: dict) -> None:
    """Write a recorded process's cycle starts and sample ages as JSON to `stats_file`."""
    gc_ns = list(rec.get('gc_ns', ()))
    steps = {k: {key: list(a) for key, a in v.items()} for k, v in rec['steps'].items()}
    for v in steps.values():  # a loop's steps carry its own process's collections
        v.setdefault('gc_ns', gc_ns)
    Path(stats_file).write_text(json.dumps({
        'loops': {k: list(v) for k, v in rec['loops'].items()},
        'steps': steps,
        'dac_t_ns': list(rec['dac_t_ns']), 's2c_ns': list(rec['s2c_ns']),
        'bad_stamps': rec['bad_stamps'][0]}))


def recorded_main(stats_file: str, executable: str, args: list[str]) -> int:
    """Run console script `executable` with `args`, recording; write stats_file at exit.

    A cycle process it starts (`CycleProcess`: the composed suite's) runs recorded too
    (`--record-child`); its figures are merged into stats_file at exit.
    """
    import importlib

    from biped_balance.loop.process_host import CycleProcess

    rec = install_recorders()
    child_file = f'{stats_file}.child'
    cp_init = CycleProcess.__init__

    def recorded_child(self, *a, **kw) -> None:
        cp_init(self, *a, **kw)
        self.python = [sys.executable, str(SCRIPT), '--record-child',
                       child_file, '--']

    CycleProcess.__init__ = recorded_child
    module, func = console_scripts()[executable].split(':')
    sys.argv = [executable, *args]
    try:
        return getattr(importlib.import_module(module), func)()
    finally:
        child = Path(child_file)
        if child.is_file():
            data = json.loads(child.read_text())
            for name, starts in data['loops'].items():
                steps = data.get('steps', {}).get(name)
                while name in rec['loops']:
                    name += "'"
                rec['loops'][name] = starts
                if steps is not None:
                    rec['steps'][name] = steps
            rec['dac_t_ns'].extend(data['dac_t_ns'])
            rec['s2c_ns'].extend(data['s2c_ns'])
            rec['bad_stamps'][0] += data['bad_stamps']
        write_stats(stats_file, rec)


def recorded_child_main(stats_file: str, args: list[str]) -> int:
    """Run `-m module args` (a cycle process) recording, as `recorded_main` does."""
    import runpy

    if args[:1] != ['-m'] or len(args) < 2:
        print(f'--record-child needs -m module ..., got {args}', file=sys.stderr)
        return 2
    rec = install_recorders()
    sys.argv = [args[1], *args[2:]]
    try:
        runpy.run_module(args[1], run_name='__main__', alter_sys=True)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    finally:
        write_stats(stats_file, rec)
    return 0
