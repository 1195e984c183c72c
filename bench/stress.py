"""The composed suite with the mock under a lab's ROS traffic: does the robot stay up?

For `--duration` seconds (default 600) the `balance_suite` executable runs with the mock
(`mock:=true`, `--scenario`, default pilot-slope: after the scenario's 20 s the mock keeps
its last ground and the suite keeps balancing) while this script:

(a) starts and stops `--joiners` (default 50) ROS processes that join the graph, spread over
    the window, each living a few seconds: a `ros2 topic echo` / `hz` equivalent on a 1 kHz
    topic, parameter list / get / describe calls to /balance and /hardware_bridge (only
    reads: no stop, reset or start service is ever called), a new publisher and subscriber
    on a topic of their own;
(b) pauses two RELIABLE subscribers of 1 kHz topics (joint_states, left_foot/wrench) with
    SIGSTOP for `--pause-s` (15 s), then SIGCONT;
(c) floods joint_commands at `--flood-hz` (10 kHz, shared by `--flood-procs` processes, 2,
    each publishing one serialised message) for `--flood-s` (30 s) (the composed
    suite ignores and counts outside commands).

It records faults and falls (balance/state transitions and the suite's log), the cycle's
periods (the cycle's own start times where the suite runs its cycle in-process, recorded
as bench/ros_loop.py does; and the suite's /diagnostics cycle windows: period max / p99,
overruns, missed deadlines), the samples the ROS face lost (/diagnostics counters named
*dropped* / *lost*) and, beside them, the machine sentinel of bench/ros_loop.py (the plain
baseline loop in a process of its own, same window). Targets printed beside the figures:
0 faults, 0 falls, no period longer than the sentinel's longest + 1 ms, period-error p99
<= the sentinel's + 50 µs.

A fall here is a stop to zero torque (FAULT or ESTOP) after the suite reached BALANCE: a
standing biped without torque falls (the mock then lies down).

DDS stays on loopback (bench/ros_loop.py's `dds_env`: the loopback profile, LOCALHOST,
`--domain-id`, default $BIPED_BALANCE_TEST_DOMAIN_ID or $ROS_DOMAIN_ID). Every process is
ended by its pid. A 10-minute run is meaningful on a quiet machine only.

Run: `python bench/stress.py [--duration S] [--joiners N] [--json]`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for _p in (str(REPO), str(REPO / 'bench')):
    if _p not in sys.path:  # run as a script from a checkout
        sys.path.insert(0, _p)

import ros_loop  # noqa: E402 (bench/ros_loop.py: the sentinel, the graph, the env)
from stress_roles import (  # noqa: E402, F401 (the roles, re-exported as before)
    role_flood,
    role_joiner,
    role_monitor,
    role_subscriber,
    ros_node,
    sensor_qos,
    stop_flag,
)

#: The 1 kHz topics the paused subscribers read (RELIABLE, as `ros2 topic echo` does).
PAUSED_TOPICS = ('joint_states', 'left_foot/wrench')
#: What the joiners do, in turn.
JOINER_KINDS = ('echo', 'hz', 'params', 'pubsub', 'bridge_params')
#: States whose entry zeroes the torque.
STOP_STATES = ('fault', 'estop')
#: Seconds a role process may take to say it is ready (rclpy import, DDS discovery).
READY_TIMEOUT_S = 60.0
#: Target margins over the sentinel.
PERIOD_MARGIN_US = 1000.0
ERROR_P99_MARGIN_US = 50.0


# --- the stress (no rclpy in this process) ------------------------------------------------


class Role:
    """One role process of this script (own session, ended by its pid)."""

    def __init__(self, name: str, args: Sequence[str], env: dict[str, str],
                 log_dir: Path) -> None:
        self.name = name
        self.err = open(log_dir / f'{name}.err', 'wb')  # noqa: SIM115 (closed in stop)
        self.popen = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), '--role', *args], env=env,
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self.err, text=True,
            start_new_session=True)
        self.report: dict = {}

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> bool:
        """Wait for its 'ready' line."""
        import select

        ready, _, _ = select.select([self.popen.stdout], [], [], timeout_s)
        return bool(ready) and self.popen.stdout.readline().strip() == 'ready'

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int | None:
        """End it by pid (SIGCONT first: a stopped process cannot handle SIGINT)."""
        p = self.popen
        if p.poll() is None:
            try:
                p.send_signal(signal.SIGCONT)
                p.send_signal(sig)
                out, _ = p.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
        else:
            out, _ = p.communicate()
        for line in (out or '').splitlines():
            if line.startswith('{'):
                with contextlib.suppress(ValueError):
                    self.report = json.loads(line)
        self.err.close()
        return p.returncode


def schedule(duration_s: float, joiners: int, pause_s: float,
             flood_s: float) -> dict[str, float]:
    """When each stress starts and how long it lasts, s, fitted into a run of duration_s.

    Returns:
        pause_at / pause_s (the face stopped), flood_at / flood_s (the topic flood),
        joiner_every / joiner_life (a node joining the graph, and how long it stays).
    """
    pause_at = max(5.0, 0.2 * duration_s)
    pause_s = min(pause_s, 0.25 * duration_s)  # a short smoke run keeps room for the flood
    flood_at = pause_at + pause_s + 2.0
    flood_s = max(0.0, min(flood_s, duration_s - 1.0 - flood_at))
    span = max(1.0, duration_s - 8.0)
    return {'pause_at': pause_at, 'pause_s': pause_s, 'flood_at': flood_at,
            'flood_s': flood_s, 'joiner_every': span / max(1, joiners),
            'joiner_life': min(6.0, max(2.0, 3.0 * span / max(1, joiners)))}


def state_events(lines: list[dict]) -> list[tuple[int, str, str]]:
    """(t_ns, state, reason) of each readable 'state' line of the probe's log."""
    out = []
    for ln in lines:
        if ln['kind'] == 'state':
            try:
                obj = json.loads(ln['data'])
            except ValueError:
                continue
            out.append((ln['t_ns'], str(obj.get('state')), str(obj.get('reason', ''))))
    return out


def cycle_windows(lines: list[dict], t0: int, t1: int) -> list[dict]:
    """The key-values of the cycle's /diagnostics lines stamped t0 <= t_ns <= t1."""
    out = []
    for ln in lines:
        if ln['kind'] == 'diag' and ln['name'].endswith(': cycle') and t0 <= ln['t_ns'] <= t1:
            out.append(ln['values'])
    return out


def number_of(values: dict, key: str) -> float:
    """values[key] as a float; NaN when it is missing or not a number."""
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return float('nan')


def run(args: argparse.Namespace) -> dict[str, float | str]:
    """The stress; its figures."""
    env = ros_loop.dds_env(args.domain_id)
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix='stress_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    print(f'stress: logs in {log_dir}, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, loopback only',
          file=sys.stderr)
    plan = schedule(args.duration, args.joiners, args.pause_s, args.flood_s)
    graph = ros_loop.Graph('composed', log_dir, env=env, recorded=True,
                           scenario=args.scenario)
    roles: list[Role] = []
    joiners: list[tuple[float, Role]] = []
    figures: dict[str, float | str] = {}
    with graph:
        if not graph.wait_logged('balance_suite', ros_loop.CYCLE_STARTED, READY_TIMEOUT_S):
            tail = graph.proc('balance_suite').output_text()[-2000:]
            msg = f'balance_suite did not start its cycle ({graph.dead()}):\n{tail}'
            raise RuntimeError(msg)
        monitor_file = log_dir / 'monitor.jsonl'
        monitor = Role('monitor', ['monitor', str(monitor_file)], env, log_dir)
        roles.append(monitor)
        paused = [Role(f'sub_{t.replace("/", "_")}', ['subscriber', t], env, log_dir)
                  for t in PAUSED_TOPICS]
        roles += paused
        for r in roles:
            if not r.wait_ready():
                msg = f'{r.name} did not start (see {log_dir}/{r.name}.err)'
                raise RuntimeError(msg)
        sentinel = ros_loop.Sentinel(args.duration + 5.0, log_dir)
        t0 = time.monotonic_ns()
        start = time.monotonic()
        floods: list[Role] = []
        paused_done = flood_done = False
        stopped = False
        k = 0
        try:
            while (now := time.monotonic() - start) < args.duration:
                if k < args.joiners and now >= 2.0 + k * plan['joiner_every']:
                    kind = JOINER_KINDS[k % len(JOINER_KINDS)]
                    joiners.append((time.monotonic() + plan['joiner_life'] + 15.0, Role(
                        f'joiner{k:02d}_{kind}', ['joiner', kind, f"{plan['joiner_life']:g}"],
                        env, log_dir)))
                    k += 1
                for deadline, j in joiners:  # a joiner ends by itself; a stuck one is ended
                    if j.popen.poll() is None and time.monotonic() > deadline:
                        j.stop()
                if not paused_done and not stopped and now >= plan['pause_at']:
                    for r in paused:
                        r.popen.send_signal(signal.SIGSTOP)
                    stopped = True
                    print(f'stress: {now:.1f} s: SIGSTOP {PAUSED_TOPICS}', file=sys.stderr)
                if stopped and now >= plan['pause_at'] + plan['pause_s']:
                    for r in paused:
                        r.popen.send_signal(signal.SIGCONT)
                    stopped, paused_done = False, True
                    print(f'stress: {now:.1f} s: SIGCONT', file=sys.stderr)
                if not floods and not flood_done and plan['flood_s'] > 0 and \
                        now >= plan['flood_at']:
                    share = args.flood_hz / args.flood_procs
                    floods = [Role(f'flood{i}', ['flood', str(share), f"{plan['flood_s']:g}"],
                                   env, log_dir) for i in range(args.flood_procs)]
                    print(f'stress: {now:.1f} s: flood joint_commands at {args.flood_hz:g} Hz '
                          f"for {plan['flood_s']:g} s", file=sys.stderr)
                    flood_done = True
                if graph.dead():
                    print(f'stress: {now:.1f} s: ended: {graph.dead()}', file=sys.stderr)
                    break
                time.sleep(0.1)
            t1 = time.monotonic_ns()
        except BaseException:
            sentinel.kill()
            raise
        finally:
            for _, j in joiners:
                j.stop()
            for f in floods:
                f.stop()
            for r in reversed(roles):
                r.stop()
        suite_dead = graph.dead()
    machine = sentinel.figures(t0, t1)
    sentinel_starts = ros_loop.window_ns(
        json.loads(sentinel.out_file.read_text())['starts_ns'], t0, t1)
    sentinel_max_us = float(np.diff(sentinel_starts).max()) * 1e-3 if sentinel_starts.size > 1 \
        else float('nan')

    lines = [json.loads(x) for x in monitor_file.read_text().splitlines() if x.strip()]
    states = state_events(lines)
    log = graph.proc('balance_suite').output_text()
    in_window = [s for s in states if t0 <= s[0] <= t1]
    reached_balance = any(s[1] == 'balance' for s in states if s[0] <= t1)
    faults = [s for s in in_window if s[1] in STOP_STATES]
    first_balance = next((s[0] for s in states if s[1] == 'balance'), None)
    falls = [s for s in faults if first_balance is not None and s[0] > first_balance]
    log_stops = sum(1 for ln in log.splitlines()
                    if 'balance state fault' in ln or 'balance state estop' in ln)
    figures['faults'] = len(faults)
    figures['falls'] = len(falls)
    figures['stop_lines_in_suite_log'] = log_stops
    figures['reached_balance'] = int(reached_balance)
    for t, state, reason in faults[:10]:
        print(f'stress: {(t - t0) * 1e-9:7.1f} s: balance state {state}: {reason}',
              file=sys.stderr)

    # the cycle's own start times (in-process cycle, recorded like bench/ros_loop.py)
    stats_file = log_dir / 'balance_suite.json'
    starts = np.zeros(0, dtype=np.int64)
    if stats_file.is_file():
        loops = json.loads(stats_file.read_text()).get('loops', {})
        if loops:
            starts = ros_loop.window_ns(max(loops.values(), key=len), t0, t1)
    if starts.size > 1:
        periods = np.diff(starts)
        fig = ros_loop.period_figures(periods)
        figures['cycle_period_max_us'] = float(periods.max()) * 1e-3
        figures['cycle_period_err_p99_us'] = fig['period_err_p99_us']
        figures['cycle_lost_cycles'] = fig['lost_cycles']
        figures['cycle_periods_over_50ms'] = int(np.count_nonzero(periods > 50_000_000))
    # what the suite says of its cycle on /diagnostics (1 s windows)
    windows = cycle_windows(lines, t0, t1)
    figures['diag_windows'] = len(windows)
    if windows:
        figures['diag_period_max_us'] = float(np.nanmax([number_of(w, 'period_max_us')
                                                         for w in windows]))
        figures['diag_period_error_p99_us_worst'] = float(np.nanmax(
            [number_of(w, 'period_error_p99_us') for w in windows]))
        for key in ('overruns', 'missed_deadlines'):
            vals = [number_of(w, key) for w in windows]
            figures[f'diag_{key}'] = float(vals[-1] - vals[0])
        last = windows[-1]
        for key in sorted(last):
            if 'dropped' in key or 'lost' in key:
                figures[f'face_{key}'] = number_of(last, key) - number_of(windows[0], key)
    figures['sentinel_period_max_us'] = sentinel_max_us
    figures['sentinel_period_err_p99_us'] = machine['sentinel_period_err_p99_us']
    figures['sentinel_lost_cycles'] = machine['sentinel_lost_cycles']
    figures['joiners_started'] = len(joiners)
    figures['joiners_ok'] = sum(1 for _, j in joiners if j.popen.returncode == 0)
    for _, j in joiners:
        if j.popen.returncode != 0:  # e.g. ended by the stress's end while still starting
            print(f'stress: {j.name} exit {j.popen.returncode}', file=sys.stderr)
    if floods:  # the rate all the flood processes reached together
        figures['flood_rate_hz'] = sum(float(f.report.get('rate_hz', 0.0)) for f in floods)
    figures['suite_alive_at_end'] = int(not suite_dead)
    figures['loadavg_1min'] = os.getloadavg()[0]
    return figures


def targets(figures: dict) -> list[tuple[str, bool | None, str]]:
    """(target, met (None: not measured), the figures compared)."""
    period = figures.get('cycle_period_max_us', figures.get('diag_period_max_us'))
    p99 = figures.get('cycle_period_err_p99_us')
    smax, sp99 = figures['sentinel_period_max_us'], figures['sentinel_period_err_p99_us']
    out = [('0 faults', figures['faults'] == 0, f"{figures['faults']}"),
           ('0 falls', figures['falls'] == 0, f"{figures['falls']}")]
    out.append(('longest period <= sentinel longest + 1 ms',
                None if period is None else bool(period <= smax + PERIOD_MARGIN_US),
                f'{period:.0f} us vs {smax:.0f} + {PERIOD_MARGIN_US:.0f} us'
                if period is not None else 'no period figures'))
    out.append(('period-error p99 <= sentinel p99 + 50 us',
                None if p99 is None else bool(p99 <= sp99 + ERROR_P99_MARGIN_US),
                f'{p99:.1f} us vs {sp99:.1f} + {ERROR_P99_MARGIN_US:.0f} us'
                if p99 is not None else 'no cycle start times (diagnostics only)'))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The stress, or (`--role`) one of its ROS processes."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['--role']:
        role, rest = argv[1], argv[2:]
        if role == 'monitor':
            return role_monitor(rest[0])
        if role == 'subscriber':
            return role_subscriber(rest[0])
        if role == 'flood':
            return role_flood(float(rest[0]), float(rest[1]))
        if role == 'joiner':
            return role_joiner(rest[0], float(rest[1]))
        print(f'unknown role {role!r}', file=sys.stderr)
        return 2
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    default_domain = os.environ.get('BIPED_BALANCE_TEST_DOMAIN_ID') or os.environ.get(
        'ROS_DOMAIN_ID')
    parser.add_argument('--duration', type=float, default=600.0, help='seconds (default 600)')
    parser.add_argument('--joiners', type=int, default=50, help='processes joining (50)')
    parser.add_argument('--pause-s', type=float, default=15.0, help='SIGSTOP length, s (15)')
    parser.add_argument('--flood-s', type=float, default=30.0, help='flood length, s (30)')
    parser.add_argument('--flood-hz', type=float, default=10000.0, help='flood rate (10000)')
    parser.add_argument('--flood-procs', type=int, default=2,
                        help='processes sharing the flood (2)')
    parser.add_argument('--scenario', default='pilot-slope', help='the mock scenario')
    parser.add_argument('--domain-id', type=int,
                        default=int(default_domain) if default_domain else None)
    parser.add_argument('--log-dir', default='', help='where the logs go (default: a temp dir)')
    parser.add_argument('--json', action='store_true', help='one JSON object per line')
    args = parser.parse_args(argv)
    if args.duration < 20:
        parser.error('--duration must be >= 20 s (the pause and the flood need room)')
    if args.flood_procs < 1 or not args.flood_hz > 0:
        parser.error(f'--flood-procs must be >= 1 and --flood-hz > 0, got {args.flood_procs} '
                     f'and {args.flood_hz}')
    figures = run(args)
    for name, value in figures.items():
        if args.json:
            print(json.dumps({'name': f'stress.{name}', 'value': value}), flush=True)
        else:
            text = f'{value:.6g}' if isinstance(value, float) else str(value)
            print(f'stress.{name:<36} {text:>14}', flush=True)
    failed = False
    for target, met, compared in targets(figures):
        word = 'not measured' if met is None else 'met' if met else 'MISSED'
        failed |= met is False
        if args.json:
            print(json.dumps({'target': target, 'met': met, 'figures': compared}), flush=True)
        else:
            print(f'target: {target:<44} {word:<13} ({compared})', flush=True)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
