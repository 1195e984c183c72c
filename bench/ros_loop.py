"""The live 1 kHz mock graph on real rclpy (composed, distributed) against a plain sleep loop.

Issue 8 §7. In one run it measures, on this machine and at the same time of day:

- `baseline`: a plain Python absolute-deadline 1 kHz sleep loop (the bridge's `LiveLoop`
  with an empty step): what the VM gives any Python loop;
- `composed`: the `balance_suite` executable with the mock on a python-can `virtual` bus
  (one process, the cycle by direct calls);
- `distributed`: `hardware_bridge` (mock in-process on the virtual bus) | `cop_estimator` |
  `balance`, three processes closing the loop over the topics.

Figures per mode (`ros.<mode>.`): `period_err_p50_us` / `_p99_us` / `_max_us` (|cycle
start-to-start period - 1 ms|), `lost_cycles` (periods longer than 2 ms),
`sample_to_command_p50_us` / `_p99_us` (bus read of a sample to the D/A write of the command
computed from it; distributed: across the processes, matched by the stamps; not measured for
the baseline, which has no sample), `cpu_percent` (utime + stime of all the mode's processes
over the measured window, from /proc/<pid>/stat, in % of one core), plus `cycles` measured.

The ROS processes are the package's console scripts (found beside `sys.executable`, then on
PATH), started with the DDS kept on loopback (`config/fastdds_localhost.xml`,
`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`, a private `ROS_DOMAIN_ID`), each with a
`stats_file` parameter: the cycle writes its raw period and latency samples there at exit.
Every process is ended by its PID (SIGINT, then SIGKILL after a timeout): nothing can hang.

Run: `python bench/ros_loop.py [--quick] [--duration S] [--modes baseline,composed]`.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

from hardware_bridge.bridge import LiveLoop  # noqa: E402

#: The loop period, ns.
PERIOD_NS = 1_000_000
#: A start-to-start period longer than this loses at least one cycle.
LOST_PERIOD_NS = 2_000_000
#: Modes in the order they run.
MODES = ('baseline', 'composed', 'distributed')
#: Seconds a ROS process may take to start its cycle (imports, DDS discovery).
START_TIMEOUT_S = 20.0
#: Seconds a process may take to end after SIGINT before it is killed.
STOP_TIMEOUT_S = 10.0
#: Seconds run before the measured window starts (first cycles, discovery settling).
WARMUP_S = 1.0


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


def baseline(duration_s: float) -> dict[str, float]:
    """The plain Python 1 kHz absolute-deadline sleep loop (LiveLoop, empty step)."""
    starts: list[int] = []
    n = max(2, round(duration_s * 1e9 / PERIOD_NS))
    loop = LiveLoop(lambda now_s: starts.append(time.perf_counter_ns()), PERIOD_NS * 1e-9)
    cpu0, wall0 = proc_cpu_s(os.getpid()), time.perf_counter()
    loop.run(n_cycles=n)
    cpu1, wall1 = proc_cpu_s(os.getpid()), time.perf_counter()
    out: dict[str, float] = {'cycles': loop.cycles}
    out.update(period_figures(np.diff(np.asarray(starts, dtype=np.int64))))
    out['cpu_percent'] = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
    return out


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


@dataclass
class Proc:
    """One started process of a graph, its command, log files and stats file."""

    name: str
    cmd: list[str]
    stats_file: Path
    log_dir: Path
    popen: subprocess.Popen | None = None
    rc: int | None = None
    _files: list = field(default_factory=list)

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
        if p is not None and p.poll() is None:
            try:
                p.send_signal(sig)
                p.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5.0)
        if p is not None:
            self.rc = p.returncode
        for f in self._files:
            f.close()
        self._files = []
        return self.rc

    def stderr_text(self) -> str:
        """What it wrote on stderr so far."""
        path = self.log_dir / f'{self.name}.err'
        return path.read_text(errors='replace') if path.exists() else ''
