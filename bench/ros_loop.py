"""The live 1 kHz mock graph on real rclpy (composed, distributed) against a plain sleep loop.

In one run it measures, on this machine and at the same time of day:

- `baseline_plain`: a plain Python absolute-deadline 1 kHz sleep loop (the bridge's
  `LiveLoop` with an empty step) in a thread of its own: what the VM gives any Python loop;
- `baseline`: the same loop with the cycle-thread settings config/balance_suite.yaml gives
  the suite (`realtime_priority`: SCHED_FIFO, `cpu_latency_us`: the PM QoS CPU wake-up
  latency held): the reference of the composed targets, so that they measure what ROS and
  the suite's work add, not what the settings buy (that is plain vs baseline);
- `composed`: the `balance_suite` executable with the mock on a python-can `virtual` bus
  (one process, the cycle by direct calls), every topic at 1 kHz and its bag recording; the
  simulated boards run in the cycle thread just before the bus read;
- `composed_robot_order`: the same with the boards run right after the D/A write
  (`mock_after_write`), so the read follows the sleep as on the robot;
- `distributed`: `hardware_bridge` (its cycle, with the mock on the virtual bus, in a cycle
  process of its own, recorded as the suite's is) | `cop_estimator` | `balance`, three
  executables closing the loop over the topics.

Figures per mode (`ros.<mode>.`): `period_err_p50_us` / `_p99_us` / `_max_us` (|cycle
start-to-start period - 1 ms|), `lost_cycles` (periods longer than 2 ms),
`sample_to_command_p50_us` / `_p99_us` (bus read of a sample to the D/A write of the command
computed from it; distributed: across the processes, matched by the stamps; not measured for
the baseline, which has no sample), `cpu_percent` (utime + stime of all the mode's processes
over the measured window, from /proc/<pid>/stat, in % of one core), `cycles` measured,
`commanded_fraction` (cycles that sent torque / cycles) and `loadavg_1min` (shared machine).

What the machine itself did in the same window (this VM's hypervisor preempts a virtual CPU
for ~5 ms at a time, which no code in it can avoid): `steal_ms` (the `steal` column of
/proc/stat, all CPUs, every mode) and, for the ROS modes, `sentinel_lost_cycles` /
`sentinel_period_err_p99_us`: the `baseline` loop run in a process of its own (no GIL shared)
during the mode's measured window, the lost cycles any loop had then; and
`lost_cycles_shared`, the mode's lost periods that overlap one of the sentinel's (both
loops stalled at once: the machine, not the mode).

The processes are launch/mock.launch.py's (`graph()`), each the package's console script's
entry point run under this file's `--record` (`recorded_main`): inside the process it wraps
the nodes' cycle threads (`DeadlineLoop`), `BridgeCore.set_command` and the bridge's send stage
(`Sender.send_round`: the D/A write, in `cycle` and `transmit`) to keep the raw cycle start
times and D/A sample ages, written as JSON at exit, so all modes share one definition. DDS
stays on loopback (`config/fastdds_localhost.xml`, `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`,
a private `ROS_DOMAIN_ID`). Every process is ended by its PID (SIGINT, then SIGKILL after
a timeout): nothing can hang.

Under load (`--hogs 0,2,4`): each mode is measured once per count of CPU hogs
(`python -c 'while True: pass'` processes, started by PID just before the mode's warm-up and
killed by PID right after its window: the graph starts on a machine without them). Figures
of N > 0 hogs are named `ros.<mode>.hogs<N>.<figure>`; every window has its `hogs` count,
`faults` (FAULT / ESTOP transitions its processes logged, start-up included),
`realtime_granted` / `cpu_latency_held` (1 / 0: the cycle thread's SCHED_FIFO and PM QoS
latency as the process logged them; the sentinel's beside them) and, for N >= 2, the
stress targets printed below the figures: no fault, lost cycles <= 2x the sentinel's, the
settings refused said so.

Run: `python bench/ros_loop.py [--quick] [--duration S] [--modes baseline,composed]
[--hogs 0,2,4]` (`--sentinel S FILE`: internal, the sentinel process).
"""


from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for _p in (str(REPO), str(Path(__file__).resolve().parent)):
    if _p not in sys.path:  # run as a script from a checkout, or loaded by path
        sys.path.insert(0, _p)

# The parts, re-exported: other scripts and the tests use them as `ros_loop.<name>`.
from ros_loop_figures import (  # noqa: E402, F401
    LOST_PERIOD_NS,
    PERIOD_NS,
    latency_figures,
    lost_period_causes,
    overlapping_period_us,
    period_figures,
    proc_cpu_s,
    shared_lost_cycles,
    steal_s,
    window_ns,
)
from ros_loop_graph import (  # noqa: E402, F401
    SCRIPT,
    START_TIMEOUT_S,
    STOP_TIMEOUT_S,
    Graph,
    Proc,
    console_scripts,
    dds_env,
    find_executable,
    load_launch_graph,
    mock_graph,
    param_text,
    process_command,
    script_command,
)
from ros_loop_machine import (  # noqa: E402, F401
    HOG_CODE,
    SENTINEL_RUNNING,
    STOP_LOG_TEXTS,
    Hogs,
    Sentinel,
    baseline,
    cycle_settings_logged,
    loop_starts,
    sentinel_main,
    settings_granted,
    suite_loop_settings,
)
from ros_loop_record import (  # noqa: E402, F401
    CYCLE_STARTED,
    MAX_PLAUSIBLE_AGE_NS,
    STEP_KEYS,
    install_recorders,
    recorded_child_main,
    recorded_main,
    write_stats,
)

#: Modes in the order they run.
MODES = ('baseline_plain', 'baseline', 'composed', 'composed_robot_order', 'distributed')

#: Modes measured on another mode's graph with more parameters: `composed_robot_order` is
#: the composed suite with the simulated boards run right after the D/A write, so that the
#: bus read follows the sleep as on the robot (`mock_after_write`).
GRAPH_OF: dict[str, tuple[str, dict]] = {
    'composed_robot_order': ('composed', {'mock_after_write': True}),
}
#: Seconds run before the measured window starts (first cycles, discovery settling).
WARMUP_S = 1.0


def measure_mode(mode: str, duration_s: float, log_dir: Path,
                 hogs: int = 0) -> dict[str, float]:
    """Run the mock graph of `mode` for duration_s (after start-up) and return its figures.

    With `hogs` CPU hogs (`Hogs`) from the end of the start-up (the cycle runs) to the end
    of the measured window: warm-up, sentinel and window under the same load.

    Raises:
        RuntimeError: the graph did not start its cycle, a process (or a hog) died while
            measured.
    """
    mode, extra = GRAPH_OF.get(mode, (mode, {}))
    owner = 'balance_suite' if mode == 'composed' else 'hardware_bridge'
    # composed as a lab runs it (the targets' setting): every topic at 1 kHz, the in-process bag on
    bag = {'record': 'true', 'bag_dir': str(log_dir / 'bag')} if mode == 'composed' else {}
    graph = Graph(mode, log_dir, recorded=True, extra_params=extra or None, **bag)
    with graph:
        if not graph.wait_logged(owner, CYCLE_STARTED):
            tail = graph.proc(owner).output_text()[-2000:]
            msg = f'{mode}: {owner} did not start its cycle ({graph.dead()}):\n{tail}'
            raise RuntimeError(msg)
        warmup_s = WARMUP_S if mode == 'composed' else 2 * WARMUP_S  # discovery settles
        with Hogs(hogs) as hog:
            sentinel = Sentinel(warmup_s + duration_s + 1.0, log_dir)  # returns once it runs
            try:
                time.sleep(warmup_s)
                cpu0, t0, steal0 = graph.cpu_s(), time.monotonic_ns(), steal_s()
                time.sleep(duration_s)
                cpu1, t1, steal1 = graph.cpu_s(), time.monotonic_ns(), steal_s()
                dead = graph.dead()
                hogs_running = hog.running()
            except BaseException:
                sentinel.kill()
                raise
    machine = sentinel.figures(t0, t1)
    if dead:
        msg = f'{mode}: processes ended while measured: {dead}'
        raise RuntimeError(msg)
    if hogs_running != hogs:
        msg = f'{mode}: {hogs - hogs_running} of {hogs} CPU hogs ended during the window'
        raise RuntimeError(msg)
    stats = json.loads((log_dir / f'{owner}.json').read_text())
    loops = stats['loops']
    if not loops:
        msg = f'{mode}: {owner} ran no DeadlineLoop (nothing recorded)'
        raise RuntimeError(msg)
    loop_name = max(loops, key=lambda k: len(loops[k]))
    if loop_name in stats.get('steps', {}):  # what its lost periods were
        out_causes = lost_period_causes(loops[loop_name], stats['steps'][loop_name], t0, t1)
    else:
        out_causes = {}
    starts = window_ns(loops[loop_name], t0, t1)
    dac_t = np.asarray(stats['dac_t_ns'], dtype=np.int64)
    s2c = np.asarray(stats['s2c_ns'], dtype=np.int64)[(dac_t >= t0) & (dac_t <= t1)]
    out: dict[str, float] = {'hogs': hogs, 'cycles': int(starts.size)}
    out.update(period_figures(np.diff(starts)))
    out['lost_cycles_shared'] = shared_lost_cycles(starts, sentinel.starts_ns)
    out.update(out_causes)
    out['sentinel_period_at_longest_us'] = overlapping_period_us(starts, sentinel.starts_ns)
    out.update(latency_figures(s2c))
    out['commanded_fraction'] = s2c.size / max(1, starts.size)
    if out['commanded_fraction'] < 0.99:  # the loop stopped commanding: say why, from the logs
        for p in graph.procs:
            lines = [ln for ln in p.output_text().splitlines()
                     if 'balance state' in ln or '[WARN]' in ln or '[ERROR]' in ln]
            for ln in lines[-5:]:
                print(f'ros_loop: {mode}: {p.name}: {ln}', file=sys.stderr)
    out['cpu_percent'] = 100.0 * (cpu1 - cpu0) / ((t1 - t0) * 1e-9)
    out['steal_ms'] = 1e3 * (steal1 - steal0)
    out.update(machine)
    # stops of the supervisor (start-up included: a fault in the warm-up counts too)
    stops = [ln for p in graph.procs for ln in p.output_text().splitlines()
             if any(t in ln for t in STOP_LOG_TEXTS)]
    out['faults'] = len(stops)
    for ln in stops[:5]:
        print(f'ros_loop: {mode}: {ln}', file=sys.stderr)
    granted = cycle_settings_logged(graph.proc(owner).output_text())
    out.update(settings_granted(granted))
    out['settings'] = granted or f'not found in the {owner} log'
    sentinel_settings = settings_granted(getattr(sentinel, 'granted', ''))
    out['sentinel_realtime_granted'] = sentinel_settings['realtime_granted']
    out['sentinel_cpu_latency_held'] = sentinel_settings['cpu_latency_held']
    return out


#: Units of the figures.
UNITS = {'period_err_p50_us': 'us', 'period_err_p99_us': 'us', 'period_err_max_us': 'us',
         'lost_cycles': 'cycles', 'sample_to_command_p50_us': 'us',
         'sample_to_command_p99_us': 'us', 'cpu_percent': '%', 'cycles': 'cycles',
         'commanded_fraction': '', 'steal_ms': 'ms', 'sentinel_lost_cycles': 'cycles',
         'sentinel_period_err_p99_us': 'us', 'sentinel_period_err_max_us': 'us',
         'sentinel_period_at_longest_us': 'us',
         'lost_cycles_shared': 'cycles', 'lost_in_step': 'cycles', 'lost_late_wake': 'cycles',
         'lost_step_major_fault': 'cycles', 'lost_step_blocked': 'cycles',
         'lost_step_preempted': 'cycles', 'lost_step_unseen': 'cycles', 'lost_step_gc': 'cycles',
         'gc_max_ms': 'ms', 'gc_collections': 'collections', 'lost_wake_gil': 'cycles',
         'lost_wake_preempted': 'cycles', 'lost_wake_unseen': 'cycles', 'step_p50_us': 'us',
         'step_p99_us': 'us', 'step_max_us': 'us',
         'hogs': 'processes', 'faults': 'stops',
         'realtime_granted': '', 'cpu_latency_held': '', 'memory_locked': '',
         'sentinel_realtime_granted': '',
         'sentinel_cpu_latency_held': '', 'settings': ''}


def window_name(mode: str, hogs: int) -> str:
    """The figures' prefix of a mode's window: `ros.<mode>` (no hog), `ros.<mode>.hogs<N>`."""
    return f'ros.{mode}' if hogs == 0 else f'ros.{mode}.hogs{hogs}'


def figure_row(prefix: str, key: str, value: object) -> dict:
    """One row {name, value, unit[, text]} of figure `key` (a text: value 0, the text beside)."""
    if isinstance(value, str):  # what the settings were, in words: value 0, the text beside
        return {'name': f'{prefix}.{key}', 'value': 0.0, 'unit': '', 'text': value}
    return {'name': f'{prefix}.{key}', 'value': float(value), 'unit': UNITS[key]}


def run(quick: bool, duration_s: float | None = None,
        modes: Sequence[str] = MODES, hogs: Sequence[int] = (0,)) -> list[dict]:
    """Measure each mode once per count of CPU hogs; rows {name, value, unit[, text]}.

    A mode that cannot run is reported on stderr and skipped. The ROS modes need rclpy
    (the package's `ros` extra) and the node executables; without them only the baseline
    runs (a note on stderr says why). Rows of N > 0 hogs are named `window_name(mode, N)`.
    """
    duration = duration_s if duration_s is not None else (3.0 if quick else 30.0)
    rows = []
    with tempfile.TemporaryDirectory(prefix='ros_loop_') as tmp:
        for n in hogs:
            for mode in modes:
                prefix = window_name(mode, n)
                try:
                    if mode == 'baseline':
                        figures = baseline(duration, **suite_loop_settings(), hogs=n)
                    elif mode == 'baseline_plain':
                        figures = baseline(duration, hogs=n)
                    else:
                        _check_ros(mode)
                        log_dir = Path(tmp) / f'{mode}_hogs{n}'
                        log_dir.mkdir()
                        figures = measure_mode(mode, duration, log_dir, hogs=n)
                except (RuntimeError, LookupError, ImportError, OSError) as exc:
                    print(f'ros_loop: {prefix} not measured: {exc}', file=sys.stderr)
                    continue
                rows += [figure_row(prefix, k, v) for k, v in figures.items()]
                # the machine is shared: its load says how much the figures are worth
                rows.append({'name': f'{prefix}.loadavg_1min', 'value': os.getloadavg()[0],
                             'unit': ''})
    return rows


#: Hog counts from which the stress targets apply.
STRESS_MIN_HOGS = 2
#: Lost cycles allowed under stress, in multiples of the same-window sentinel's.
STRESS_LOST_FACTOR = 2.0


def stress_targets(rows: Sequence[dict], duration_s: float) -> list[tuple[str, bool, str]]:
    """The stress targets of every ROS window with >= STRESS_MIN_HOGS hogs.

    Each: no fault in the window; lost cycles <= 2x the sentinel's in the same window; and
    whether the real-time settings were granted (the first two assume them: refused, the
    line says so, with what the process logged).

    Returns:
        (target, met, the figures compared) per window and target.
    """
    by_prefix: dict[str, dict] = {}
    for row in rows:
        prefix, key = row['name'].rsplit('.', 1)
        by_prefix.setdefault(prefix, {})[key] = row.get('text', row['value'])
    out = []
    for prefix, f in by_prefix.items():
        if f.get('hogs', 0) < STRESS_MIN_HOGS or 'sentinel_lost_cycles' not in f:
            continue
        hogs = int(f['hogs'])
        granted = f.get('realtime_granted') == 1 and f.get('cpu_latency_held') == 1
        settings = str(f.get('settings', '?'))
        word = next((w for w in ('refused', 'not requested') if w in settings),
                    'not granted')
        note = '' if granted else f'; settings {word}: {settings}'
        out.append((f'{prefix}: no fault in {duration_s:g} s beside {hogs} hogs',
                    f['faults'] == 0, f"{f['faults']:.0f} stops{note}"))
        allowed = STRESS_LOST_FACTOR * f['sentinel_lost_cycles']
        out.append((f'{prefix}: lost cycles <= {STRESS_LOST_FACTOR:g}x the sentinel\'s',
                    f['lost_cycles'] <= allowed,
                    f"{f['lost_cycles']:.0f} vs {STRESS_LOST_FACTOR:g} x "
                    f"{f['sentinel_lost_cycles']:.0f}{note}"))
        out.append((f'{prefix}: real-time settings granted', granted,
                    str(f.get('settings', '?'))))
    return out


def _check_ros(mode: str) -> None:
    """Raise ImportError / LookupError when the ROS modes cannot run here."""
    import importlib.util

    if importlib.util.find_spec('rclpy') is None:
        msg = 'rclpy is not installed (pip install -e ".[ros]")'
        raise ImportError(msg)
    for p in mock_graph(GRAPH_OF.get(mode, (mode,))[0]):
        if p['executable'] not in console_scripts():
            msg = f"setup.py installs no {p['executable']!r} executable"
            raise LookupError(msg)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the figures (or, with --record, run one recorded process: internal)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['--record']:
        return recorded_main(argv[1], argv[2], argv[3:])
    if argv[:1] == ['--record-child'] and argv[2:3] == ['--']:
        return recorded_child_main(argv[1], argv[3:])
    if argv[:1] == ['--sentinel'] and len(argv) == 3:
        return sentinel_main(float(argv[1]), argv[2])
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='3 s per mode instead of 30 s')
    parser.add_argument('--duration', type=float, default=None, help='seconds per mode')
    parser.add_argument('--modes', default=','.join(MODES), help='comma-separated modes')
    parser.add_argument('--hogs', default='0',
                        help='comma-separated counts of CPU hogs beside each mode (0,2,4)')
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    args = parser.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(',') if m.strip()]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f'unknown modes {unknown}; choose from {list(MODES)}')
    try:
        hogs = [int(h) for h in args.hogs.split(',') if h.strip()]
    except ValueError:
        parser.error(f'--hogs takes comma-separated integers, got {args.hogs!r}')
    if not hogs or min(hogs) < 0:
        parser.error(f'--hogs takes counts >= 0, got {args.hogs!r}')
    rows = run(args.quick, args.duration, modes, hogs)
    for row in rows:
        if args.json:
            print(json.dumps(row), flush=True)
        elif 'text' in row:
            print(f"{row['name']:<44} {row['text']}", flush=True)
        else:
            print(f"{row['name']:<44} {row['value']:>14.6g} {row['unit']}", flush=True)
    duration = args.duration if args.duration is not None else (3.0 if args.quick else 30.0)
    for target, met, compared in stress_targets(rows, duration):
        if args.json:
            print(json.dumps({'target': target, 'met': met, 'figures': compared}), flush=True)
        else:
            print(f"target: {target:<58} {'met' if met else 'MISSED':<7} ({compared})",
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
