"""The mock graph of bench/ros_loop.py as subprocesses on loopback DDS, ended by PID.

`dds_env` (the environment keeping DDS on this machine), the console scripts of setup.py,
launch/mock.launch.py's processes as command lines (`process_command`, optionally under
bench/ros_loop.py's `--record`) and `Graph`, a mode's processes started and stopped.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout
    sys.path.insert(0, str(REPO))

#: bench/ros_loop.py: the script the recorded processes and the sentinel run.
SCRIPT = Path(__file__).resolve().with_name('ros_loop.py')
#: Seconds a ROS process may take to start its cycle (imports, DDS discovery).
START_TIMEOUT_S = 20.0
#: Seconds a process may take to end after SIGINT before it is killed.
STOP_TIMEOUT_S = 10.0

from ros_loop_figures import proc_cpu_s  # noqa: E402

from biped_balance.loop.process_host import stop_process  # noqa: E402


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


def param_text(value: object) -> str:
    """A parameter value as `ros2 run ... -p name:=value` reads it (bools and lists too)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ','.join(param_text(v) for v in value) + ']'
    return str(value)


def process_command(process: dict, extra_params: dict | None = None,
                    stats_file: Path | None = None) -> list[str]:
    """The command line of one `graph()` process (+ `extra_params` as `-p name:=value`).

    With `stats_file` the process runs under `recorded_main` (this file's `--record`).
    """
    exe = process['executable']
    run = ([sys.executable, str(SCRIPT), '--record', str(stats_file), exe]
           if stats_file is not None else script_command(exe))
    cmd = [*run, '--ros-args', *process['ros_arguments']]
    for params in [*process['parameters'], extra_params or {}]:
        if isinstance(params, dict):
            for name, value in params.items():
                cmd += ['-p', f'{name}:={param_text(value)}']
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
