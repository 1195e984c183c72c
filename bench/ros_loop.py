"""The live 1 kHz mock graph on real rclpy (composed, distributed) against a plain sleep loop.

Issue 8 §7. In one run it measures, on this machine and at the same time of day:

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
during the mode's measured window, the lost cycles any loop had then.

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
import contextlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

from biped_balance.loop.process_host import stop_process  # noqa: E402
from hardware_bridge.bridge import LiveLoop  # noqa: E402

#: The loop period, ns.
PERIOD_NS = 1_000_000
#: A start-to-start period longer than this loses at least one cycle.
LOST_PERIOD_NS = 2_000_000
#: Modes in the order they run.
MODES = ('baseline_plain', 'baseline', 'composed', 'composed_robot_order', 'distributed')

#: Modes measured on another mode's graph with more parameters: `composed_robot_order` is
#: the composed suite with the simulated boards run right after the D/A write, so that the
#: bus read follows the sleep as on the robot (`mock_after_write`).
GRAPH_OF: dict[str, tuple[str, dict]] = {
    'composed_robot_order': ('composed', {'mock_after_write': True}),
}
#: Seconds a ROS process may take to start its cycle (imports, DDS discovery).
START_TIMEOUT_S = 20.0
#: Seconds a process may take to end after SIGINT before it is killed.
STOP_TIMEOUT_S = 10.0
#: Seconds run before the measured window starts (first cycles, discovery settling).
WARMUP_S = 1.0
#: A D/A write whose command stamp is older than this is not a CLOCK_MONOTONIC latency.
MAX_PLAUSIBLE_AGE_NS = 3600 * 10**9


def period_figures(periods_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Period-error and lost-cycle figures of a series of start-to-start periods.

    Args:
        periods_ns: cycle start-to-start periods, ns.

    Returns:
        `period_err_p50_us`, `period_err_p99_us`, `period_err_max_us` (|period - 1 ms|) and
        `lost_cycles` (periods > 2 ms); zeros for an empty series.
    """
    p = np.asarray(periods_ns, dtype=np.int64)
    if p.size == 0:
        return {'period_err_p50_us': 0.0, 'period_err_p99_us': 0.0, 'period_err_max_us': 0.0,
                'lost_cycles': 0}
    err_us = np.abs(p - PERIOD_NS) * 1e-3
    return {
        'period_err_p50_us': float(np.percentile(err_us, 50)),
        'period_err_p99_us': float(np.percentile(err_us, 99)),
        'period_err_max_us': float(err_us.max()),
        'lost_cycles': int(np.count_nonzero(p > LOST_PERIOD_NS)),
    }


def latency_figures(latency_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Sample-to-command p50 / p99 in µs (zeros for an empty series)."""
    a = np.asarray(latency_ns, dtype=np.float64) * 1e-3
    if a.size == 0:
        return {'sample_to_command_p50_us': 0.0, 'sample_to_command_p99_us': 0.0}
    return {'sample_to_command_p50_us': float(np.percentile(a, 50)),
            'sample_to_command_p99_us': float(np.percentile(a, 99))}


def proc_cpu_s(pid: int) -> float:
    """CPU time (utime + stime, all threads) of a live process, s, from /proc/<pid>/stat.

    Raises:
        OSError: no such process (or no /proc).
    """
    text = Path(f'/proc/{pid}/stat').read_text()
    # comm (field 2) may hold spaces and parentheses: split after its closing one
    rest = text[text.rindex(')') + 2:].split()
    utime, stime = int(rest[11]), int(rest[12])  # fields 14 and 15 of proc(5)
    return (utime + stime) / os.sysconf('SC_CLK_TCK')


def suite_loop_settings() -> dict[str, int]:
    """The cycle-thread settings config/balance_suite.yaml gives balance_suite.

    Returns:
        {'realtime_priority': SCHED_FIFO priority, 'cpu_latency_us': PM QoS latency}
        (0 / -1, nothing asked, for a key the file does not set).
    """
    import yaml

    data = yaml.safe_load((REPO / 'config' / 'balance_suite.yaml').read_text()) or {}
    params = next((v.get('ros__parameters', {}) for k, v in data.items()
                   if str(k).rsplit('/', 1)[-1] == 'balance_suite'), {})
    return {'realtime_priority': int(params.get('realtime_priority', 0)),
            'cpu_latency_us': int(params.get('cpu_latency_us', -1))}


def steal_s(stat_path: str | Path = '/proc/stat') -> float:
    """CPU time the hypervisor gave to others while this machine's CPUs wanted to run, s.

    The `steal` column (the 8th value) of the aggregate `cpu` line of proc(5)'s /proc/stat,
    summed over the CPUs; 0.0 where the line has no such column (bare metal reports 0 too).
    A virtual CPU taken away stops every thread on it: a cycle thread's wake-up, or the
    thread holding the GIL that the cycle thread waits for.

    Raises:
        OSError: the file cannot be read.
        ValueError: it has no aggregate `cpu` line.
    """
    for line in Path(stat_path).read_text().splitlines():
        fields = line.split()
        if fields and fields[0] == 'cpu':
            ticks = int(fields[8]) if len(fields) > 8 else 0
            return ticks / os.sysconf('SC_CLK_TCK')
    msg = f'{stat_path}: no aggregate cpu line'
    raise ValueError(msg)


#: What a CPU hog runs: one core's worth of pure Python, forever.
HOG_CODE = 'while True: pass'
#: Stop transitions of the supervisor as the nodes log them (`log_transition`).
STOP_LOG_TEXTS = ('balance state fault', 'balance state estop')


class Hogs:
    """`n` CPU hogs (`python -c 'while True: pass'`) while the `with` block runs.

    Each is a process of its own (own session, nothing inherited on stdin/stdout), ended by
    its PID (SIGKILL) when the block ends, however it ends.

    Args:
        n: how many (0: none, a no-op).

    Raises:
        ValueError: n < 0.
    """

    def __init__(self, n: int) -> None:
        if n < 0:
            msg = f'hogs must be >= 0, got {n}'
            raise ValueError(msg)
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Hogs:
        try:
            for _ in range(self.n):
                self.procs.append(subprocess.Popen(
                    [sys.executable, '-c', HOG_CODE], stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    start_new_session=True))
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def running(self) -> int:
        """How many are still running."""
        return sum(1 for p in self.procs if p.poll() is None)

    def stop(self) -> None:
        """Kill each by its PID and reap it."""
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=STOP_TIMEOUT_S)
        self.procs = []


def settings_granted(text: str) -> dict[str, float]:
    """The real-time settings a cycle thread's `granted` text (or a log holding it) says.

    `try_realtime` writes `SCHED_FIFO <p>` (granted), `SCHED_OTHER (not requested)` or
    `SCHED_OTHER (SCHED_FIFO <p> refused: ...)`; `hold_cpu_latency` writes `cpu latency
    <= <n> us held`, `... refused (...)` or `cpu latency not requested`.

    Returns:
        {'realtime_granted': 1 / 0, 'cpu_latency_held': 1 / 0}; -1 for a setting the text
        does not mention.
    """
    sched = re.search(r'SCHED_OTHER \([^)]*\)|SCHED_FIFO \d+', text)
    latency = re.search(r'cpu latency (<= \d+ us held|\d+ us refused|not requested)', text)
    return {'realtime_granted': -1 if sched is None else
            float(sched.group(0).startswith('SCHED_FIFO')),
            'cpu_latency_held': -1 if latency is None else
            float(latency.group(1).endswith('held'))}


def cycle_settings_logged(log_text: str) -> str:
    """The granted text a node logged with its cycle ('cycle at 1000 Hz (<granted>); ...').

    Returns:
        the text, or '' when the log has no such line.
    """
    m = re.search(r'cycle at \d+ Hz \((.*?)\); ', log_text)
    return m.group(1) if m else ''


def loop_starts(duration_s: float, realtime_priority: int = 0,
                cpu_latency_us: int = -1, on_start: Callable[[], object] | None = None) -> dict:
    """Run the plain 1 kHz sleep loop (LiveLoop, empty step) in a thread of its own.

    The thread has the settings given (SCHED_FIFO priority, CPU wake-up latency held;
    `biped_common.realtime`), as the suite's cycle thread has.

    Returns:
        {'starts_ns': CLOCK_MONOTONIC cycle starts, 'granted': what the kernel gave,
        'cpu_percent': this process over the loop, 'steal_ms': the machine's steal then}.
        `on_start` is called in the loop's thread just before the first cycle.
    """
    from biped_common.realtime import hold_cpu_latency, try_realtime

    starts: list[int] = []
    n = max(2, round(duration_s * 1e9 / PERIOD_NS))
    loop = LiveLoop(lambda now_s: starts.append(time.monotonic_ns()), PERIOD_NS * 1e-9)
    box: dict = {'starts_ns': starts}

    def run() -> None:
        fd, latency = hold_cpu_latency(cpu_latency_us)
        try:
            box['granted'] = f'{try_realtime(realtime_priority)}, {latency}'
            if on_start is not None:
                on_start()
            cpu0, wall0, steal0 = proc_cpu_s(os.getpid()), time.perf_counter(), steal_s()
            loop.run(n_cycles=n)
            cpu1, wall1, steal1 = proc_cpu_s(os.getpid()), time.perf_counter(), steal_s()
            box['cpu_percent'] = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
            box['steal_ms'] = 1e3 * (steal1 - steal0)
        finally:
            if fd is not None:
                os.close(fd)

    thread = threading.Thread(target=run, name='baseline')
    thread.start()
    thread.join()
    return box


def baseline(duration_s: float, realtime_priority: int = 0,
             cpu_latency_us: int = -1, hogs: int = 0) -> dict[str, float]:
    """The plain Python 1 kHz absolute-deadline sleep loop's figures (`loop_starts`).

    With `hogs` CPU hogs (`Hogs`) running while it loops.
    """
    with Hogs(hogs) as hog:
        box = loop_starts(duration_s, realtime_priority, cpu_latency_us)
        if hog.running() != hogs:
            msg = f'{hogs - hog.running()} of {hogs} CPU hogs ended during the window'
            raise RuntimeError(msg)
    print(f"ros_loop: baseline loop thread: {box.get('granted')}", file=sys.stderr)
    out: dict[str, float] = {'hogs': hogs, 'cycles': len(box['starts_ns'])}
    out.update(period_figures(np.diff(np.asarray(box['starts_ns'], dtype=np.int64))))
    out['cpu_percent'] = box['cpu_percent']
    out['steal_ms'] = box['steal_ms']
    out.update(settings_granted(box.get('granted', '')))
    out['settings'] = box.get('granted', '')
    return out


def sentinel_main(duration_s: float, out_file: str) -> int:
    """The sentinel process: the `baseline` loop for duration_s; its starts as JSON."""
    def running() -> None:
        print(SENTINEL_RUNNING, flush=True)

    box = loop_starts(duration_s, **suite_loop_settings(), on_start=running)
    Path(out_file).write_text(json.dumps({'starts_ns': box['starts_ns'],
                                          'granted': box.get('granted', '')}))
    return 0


#: The line the sentinel process prints on stdout when its loop starts.
SENTINEL_RUNNING = 'sentinel running'


class Sentinel:
    """The `baseline` loop in a process of its own while a mode is measured.

    It shares no GIL with the measured processes: the cycles it loses in the window are
    the machine's (a hypervisor's preemption, another process), not the suite's.

    Args:
        duration_s: how long its loop runs (longer than the window it watches); the
            constructor returns once the loop runs.
        log_dir: where its starts file goes.

    Raises:
        RuntimeError: its loop did not start within START_TIMEOUT_S.
    """

    def __init__(self, duration_s: float, log_dir: Path) -> None:
        self.out_file = log_dir / 'sentinel.json'
        self.duration_s = duration_s
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), '--sentinel', str(duration_s),
             str(self.out_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        ready, _, _ = select.select([self.proc.stdout], [], [], START_TIMEOUT_S)
        line = self.proc.stdout.readline().decode().strip() if ready else ''  # type: ignore[union-attr]
        if line != SENTINEL_RUNNING:
            self.kill()
            msg = f'the sentinel loop did not start: {line!r}'
            raise RuntimeError(msg)

    def figures(self, lo_ns: int, hi_ns: int) -> dict[str, float]:
        """Wait for the sentinel's end; its lost cycles and period-error p99 in the window.

        Raises:
            RuntimeError: it failed or did not end in time.
        """
        try:
            _, err = self.proc.communicate(timeout=self.duration_s + STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
            msg = 'the sentinel loop did not end in time'
            raise RuntimeError(msg) from None
        if self.proc.returncode != 0 or not self.out_file.is_file():
            msg = f'the sentinel loop failed ({self.proc.returncode}): {err.decode()[-500:]}'
            raise RuntimeError(msg)
        data = json.loads(self.out_file.read_text())
        starts = _window(data['starts_ns'], lo_ns, hi_ns)
        fig = period_figures(np.diff(starts))
        #: what its loop thread was granted (the suite's settings, asked the same way)
        self.granted = str(data.get('granted', ''))
        return {'sentinel_lost_cycles': fig['lost_cycles'],
                'sentinel_period_err_p99_us': fig['period_err_p99_us']}

    def kill(self) -> None:
        """End it now (a failed measurement)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


# --- the ROS graph as subprocesses -----------------------------------------------------------


def dds_env(domain_id: int | None = None, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a ROS process kept on this machine.

    `FASTRTPS_DEFAULT_PROFILES_FILE` (and its FASTDDS_ twin) = the package's loopback
    profile, `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, `ROS_DOMAIN_ID` = `domain_id` (else
    the one already set, else 60 + pid % 40), no static peers.

    Raises:
        FileNotFoundError: the package's profile is missing.
    """
    env = dict(os.environ if base is None else base)
    profile = REPO / 'config' / 'fastdds_localhost.xml'
    if not profile.is_file():
        msg = f'the loopback DDS profile {profile} is missing: DDS would leave the machine'
        raise FileNotFoundError(msg)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    env['FASTDDS_DEFAULT_PROFILES_FILE'] = str(profile)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    else:
        env.setdefault('ROS_DOMAIN_ID', str(60 + os.getpid() % 40))
    env['PYTHONUNBUFFERED'] = '1'
    # the repository first, as `PYTHONPATH=$PWD` in a worktree
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(REPO), env.get('PYTHONPATH', '')) if p)
    return env


def find_executable(name: str) -> str | None:
    """A console script of this package: beside `sys.executable` first, then on PATH."""
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which(name)


class Proc:
    """One process of a graph: its command, log files and stats file.

    Args:
        name: label (log file names).
        cmd: the command line.
        log_dir: where `<name>.out` / `<name>.err` go.
    """

    def __init__(self, name: str, cmd: list[str], log_dir: Path) -> None:
        self.name = name
        self.cmd = cmd
        self.log_dir = log_dir
        self.popen: subprocess.Popen | None = None
        self.rc: int | None = None
        self._files: list = []

    def start(self, env: dict[str, str]) -> None:
        """Start it (own process group, stdout/stderr to files in log_dir)."""
        out = open(self.log_dir / f'{self.name}.out', 'wb')  # noqa: SIM115 (closed in stop)
        err = open(self.log_dir / f'{self.name}.err', 'wb')  # noqa: SIM115
        self._files = [out, err]
        self.popen = subprocess.Popen(self.cmd, env=env, stdout=out, stderr=err,
                                      stdin=subprocess.DEVNULL, start_new_session=True)

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        """Send `sig` by PID, wait up to timeout_s, then SIGKILL; return the exit code."""
        p = self.popen
        if p is not None:
            self.rc = stop_process(p, sig, timeout_s)
        for f in self._files:
            f.close()
        self._files = []
        return self.rc

    def stderr_text(self) -> str:
        """What it wrote on stderr so far."""
        path = self.log_dir / f'{self.name}.err'
        return path.read_text(errors='replace') if path.exists() else ''

    def output_text(self) -> str:
        """What it wrote on stdout and stderr so far."""
        path = self.log_dir / f'{self.name}.out'
        out = path.read_text(errors='replace') if path.exists() else ''
        return out + self.stderr_text()


def console_scripts() -> dict[str, str]:
    """setup.py's console_scripts: executable name -> 'module:function'."""
    import ast

    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    entries = ast.literal_eval(value)
                    return {e.split('=')[0].strip(): e.split('=')[1].strip() for e in entries}
    return {}


def script_command(name: str) -> list[str]:
    """The command running console script `name` of this checkout.

    The installed script when it is beside `sys.executable` (a venv with the package
    installed; PYTHONPATH from `dds_env` puts this checkout first), else this interpreter
    running the entry point named in setup.py.

    Raises:
        LookupError: setup.py has no such console script.
    """
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return [str(beside)]
    target = console_scripts().get(name)
    if target is None:
        msg = f'setup.py installs no console script {name!r}'
        raise LookupError(msg)
    module, func = target.split(':')
    return [sys.executable, '-c', f'import sys; from {module} import {func}; sys.exit({func}())']


def load_launch_graph():
    """launch/mock.launch.py as a module (its `graph` and `ARGUMENTS`, no launch import)."""
    import importlib.util

    path = REPO / 'launch' / 'mock.launch.py'
    spec = importlib.util.spec_from_file_location('biped_balance_mock_launch', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mock_graph(mode: str, params_dir: Path | None = None, **launch_args: str) -> list[dict]:
    """The processes of the mock graph, as `ros2 launch biped_balance mock.launch.py` runs them.

    Args:
        mode: 'composed' or 'distributed'.
        params_dir: where the namespaced YAML copies go (default: a new temporary directory).
        launch_args: more mock.launch.py arguments.
    """
    module = load_launch_graph()
    args = {name: default for name, (default, _, _) in module.ARGUMENTS.items()}
    args.update(mode=mode, **launch_args)
    processes = module.graph(args, REPO / 'config')
    ns = args['namespace']
    if ns:  # what PushROSNamespace and the launch's YAML re-keying do
        out = Path(tempfile.mkdtemp(prefix='params_', dir=params_dir))
        for p in processes:
            p['ros_arguments'] += ['-r', f"__ns:={ns if ns.startswith('/') else '/' + ns}"]
            p['parameters'] = [module.any_namespace(x, out) if isinstance(x, Path) else x
                               for x in p['parameters']]
    return processes


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return str(value)


def process_command(process: dict, extra_params: dict | None = None,
                    stats_file: Path | None = None) -> list[str]:
    """The command line of one `graph()` process (+ `extra_params` as `-p name:=value`).

    With `stats_file` the process runs under `recorded_main` (this file's `--record`).
    """
    exe = process['executable']
    run = ([sys.executable, str(Path(__file__).resolve()), '--record', str(stats_file), exe]
           if stats_file is not None else script_command(exe))
    cmd = [*run, '--ros-args', *process['ros_arguments']]
    for params in [*process['parameters'], extra_params or {}]:
        if isinstance(params, dict):
            for name, value in params.items():
                cmd += ['-p', f'{name}:={_param_text(value)}']
        else:
            cmd += ['--params-file', str(params)]
    return cmd



class Graph:
    """The mock graph of one mode as subprocesses, started and ended by PID.

    Args:
        mode: 'composed' or 'distributed'.
        log_dir: where each process's stdout / stderr go.
        env: the environment (default `dds_env()`).
        extra_params: `-p` parameters given to every process.
        recorded: run each process under `recorded_main` (stats in log_dir/<name>.json).
        launch_args: more mock.launch.py arguments (scenario=..., namespace=...).
    """

    def __init__(self, mode: str, log_dir: Path, env: dict[str, str] | None = None,
                 extra_params: dict | None = None, recorded: bool = False,
                 **launch_args: str) -> None:
        self.mode = mode
        self.env = dds_env() if env is None else env
        self.log_dir = log_dir
        self.procs = []
        for p in mock_graph(mode, log_dir, **launch_args):
            stats = log_dir / f"{p['executable']}.json" if recorded else None
            self.procs.append(Proc(p['executable'], process_command(p, extra_params, stats),
                                   log_dir))

    def __enter__(self) -> Graph:
        try:
            for p in self.procs:
                p.start(self.env)
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def proc(self, name: str) -> Proc:
        """The process running executable `name`."""
        return next(p for p in self.procs if p.name == name)

    @property
    def pids(self) -> list[int]:
        """PIDs of the processes still running."""
        return [p.popen.pid for p in self.procs if p.popen is not None and p.popen.poll() is None]

    def dead(self) -> list[str]:
        """'name (exit code)' of every process that has ended."""
        return [f'{p.name} (exit {p.popen.returncode})' for p in self.procs
                if p.popen is not None and p.popen.poll() is not None]

    def wait_logged(self, name: str, text: str, timeout_s: float = START_TIMEOUT_S) -> bool:
        """Wait until process `name` has written `text` (stdout or stderr) or ended."""
        p = self.proc(name)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in p.output_text():
                return True
            if p.popen is None or p.popen.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    def cpu_s(self) -> float:
        """CPU time of the running processes, s."""
        total = 0.0
        for pid in self.pids:
            with contextlib.suppress(OSError):  # ended between the two reads
                total += proc_cpu_s(pid)
        return total

    def stop(self, sig: int = signal.SIGINT) -> dict[str, int | None]:
        """Signal every process by PID (reverse order: the bridge last), then reap them."""
        codes = {}
        for p in reversed(self.procs):
            codes[p.name] = p.stop(sig)
        return codes


# --- in the measured processes: record the cycle and the D/A writes -------------------------

#: The marker a recorded process prints on stderr when a cycle thread starts.
CYCLE_STARTED = 'ros_loop: cycle started'


def install_recorders() -> dict:
    """Record, in this process, every cycle start and every D/A write's sample age.

    Wraps the step of each `biped_common.realtime.DeadlineLoop` (the nodes'
    1 kHz cycle threads) to store its start time (the time the loop hands the step, ns,
    CLOCK_MONOTONIC), and `BridgeCore.set_command` / `Sender.send_round` to store, after every
    round of D/A frames sent with the torque enabled, now - the stamp of the command's
    sample: bus read of the sample (its stamp is the monotonic time of that read) to the
    D/A write (the return of the last frame's send; the bridge's bookkeeping after it is
    not in it), across processes when the command came over DDS.

    Returns:
        {'loops': {loop name: array of start ns}, 'dac_t_ns': array of D/A write times ns,
        's2c_ns': array (same length), 'bad_stamps': [ages outside 0..1 h: another clock]}.
    """
    from array import array

    from biped_common import realtime  # the class the nodes' cycle threads run
    from hardware_bridge.bridge import BridgeCore
    from hardware_bridge.bridge.send import Sender

    rec: dict = {'loops': {}, 'dac_t_ns': array('q'), 's2c_ns': array('q'), 'bad_stamps': [0]}
    loop_init = realtime.DeadlineLoop.__init__
    loop_start = realtime.DeadlineLoop.start

    def init(self, step, *args, **kwargs) -> None:
        starts = array('q')
        name = kwargs.get('name', 'cycle')
        while name in rec['loops']:
            name += "'"
        rec['loops'][name] = starts

        def timed(now_s: float, _step=step, _append=starts.append):
            _append(round(now_s * 1e9))
            return _step(now_s)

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


def _write_stats(stats_file: str, rec: dict) -> None:
    Path(stats_file).write_text(json.dumps({
        'loops': {k: list(v) for k, v in rec['loops'].items()},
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
        self.python = [sys.executable, str(Path(__file__).resolve()), '--record-child',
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
                while name in rec['loops']:
                    name += "'"
                rec['loops'][name] = starts
            rec['dac_t_ns'].extend(data['dac_t_ns'])
            rec['s2c_ns'].extend(data['s2c_ns'])
            rec['bad_stamps'][0] += data['bad_stamps']
        _write_stats(stats_file, rec)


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
        _write_stats(stats_file, rec)
    return 0


# --- the benchmark --------------------------------------------------------------------------


def _window(values: Sequence[int], lo_ns: int, hi_ns: int) -> np.ndarray:
    a = np.asarray(values, dtype=np.int64)
    return a[(a >= lo_ns) & (a <= hi_ns)]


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
    # composed as issue 8 sets its targets: every topic at 1 kHz and the in-process bag on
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
    starts = _window(max(loops.values(), key=len), t0, t1)
    dac_t = np.asarray(stats['dac_t_ns'], dtype=np.int64)
    s2c = np.asarray(stats['s2c_ns'], dtype=np.int64)[(dac_t >= t0) & (dac_t <= t1)]
    out: dict[str, float] = {'hogs': hogs, 'cycles': int(starts.size)}
    out.update(period_figures(np.diff(starts)))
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
         'sentinel_period_err_p99_us': 'us', 'hogs': 'processes', 'faults': 'stops',
         'realtime_granted': '', 'cpu_latency_held': '', 'sentinel_realtime_granted': '',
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
