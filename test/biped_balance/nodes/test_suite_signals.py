"""SIGINT / SIGTERM on the balance_suite executable: exit 0, no traceback, zero torque last.

The suite runs as a subprocess with the mock on its private virtual bus. A virtual bus
exists only inside that process, so the bus is observed from inside it as candump would:
`bus_log` opens one more bus on the same virtual channel (a listener that every sender's
frames reach, in order) and writes the last frames it saw to a JSON file after the shutdown;
the test reads the file.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def run_suite(tmp_path: Path, params: list[str], signum: int = signal.SIGINT,
              run_s: float = 0.0) -> tuple[int, str, str]:
    """Start the suite executable, wait for its cycle, run run_s, send signum.

    Returns:
        (exit code, stderr when the cycle had started, the whole stderr).
    """
    env = dict(os.environ, PYTHONPATH=f'{REPO}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    cmd = [sys.executable, '-m', 'biped_balance.nodes.suite', '--ros-args', *params]
    err_path = tmp_path / 'stderr.txt'
    with err_path.open('w') as err:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err)
        try:
            deadline = time.monotonic() + 60.0
            while 'composed cycle at' not in err_path.read_text():
                assert proc.poll() is None, err_path.read_text()
                assert time.monotonic() < deadline, 'the suite did not start'
                time.sleep(0.1)
            at_start = err_path.read_text()
            time.sleep(run_s)
            proc.send_signal(signum)
            code = proc.wait(timeout=30.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return code, at_start, err_path.read_text()


def run_and_signal(tmp_path: Path, signum: int) -> tuple[int, str, dict]:
    log = tmp_path / 'bus.json'
    code, _, stderr = run_suite(tmp_path, [
        '-p', 'mock:=true', '-p', 'scenario:=pilot-slope', '-p', 'publish_rate_hz:=100.0',
        '-p', f'bus_log:={log}', '-p', 'composed_command_timeout_s:=0.5',
        '-p', 'max_clock_step_s:=0.5'], signum, run_s=3.0)  # INIT -> HOLD: torque on
    return code, stderr, json.loads(log.read_text())


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_exits_zero_without_traceback_zero_torque_frames_last(tmp_path, signum):
    code, stderr, bus = run_and_signal(tmp_path, signum)
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'Error' not in stderr, stderr
    assert bus['torque_frames_seen'] > 0, 'torque was commanded before the signal'
    dac = [f for f in bus['frames'] if f['name'] == 'DAC_COMMAND']
    assert len(dac) >= 10, bus['frames'][-5:]
    last_frames = bus['frames'][-10:]
    assert all(f['name'] == 'DAC_COMMAND' for f in last_frames), 'zero frames are the last'
    for f in last_frames:
        codes = {k: v for k, v in f['signals'].items() if k not in ('DAC_STATUS', 'DAC_COUNTER')}
        assert all(v == 0 for v in codes.values()), f
        assert f['signals']['DAC_STATUS'] == 0, 'outputs disabled'
    assert 'shutdown sent 10 zero-torque frames' in stderr
    assert 'balance state hold at ' in stderr  # the supervisor's transitions are logged


def test_a_bus_that_cannot_be_opened_is_logged_at_start_not_only_at_exit(tmp_path):
    """On the robot PC without can0 the suite says so at once (it keeps retrying)."""
    code, text, stderr = run_suite(tmp_path, [
        '--params-file', str(REPO / 'config' / 'balance.yaml'), '-p', 'interface:=socketcan',
        '-p', 'channel:=nosuchcan7', '-p', 'cpu_latency_us:=-1'])
    assert 'bus socketcan/nosuchcan7 is down (' in text and 'open failed' in text, text
    assert text.index('is down') < text.index('composed cycle at')
    assert code == 0 and 'Traceback' not in stderr


def test_a_parameter_of_the_wrong_type_is_one_error_line_and_exit_2():
    env = dict(os.environ, PYTHONPATH=f'{REPO}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    cmd = [sys.executable, '-m', 'biped_balance.nodes.suite', '--ros-args',
           '-p', 'mock:=true', '-p', 'gil_switch_interval_us:=500']  # an integer for a double
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60.0,
                          check=False)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr, proc.stderr
    assert "error: Trying to set parameter 'gil_switch_interval_us' to '500'" in proc.stderr


def test_an_unknown_scenario_is_one_error_line_naming_the_closest_and_exit_2():
    """Bad input exits 2, as the biped-balance command's does."""
    env = dict(os.environ, PYTHONPATH=f'{REPO}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    cmd = [sys.executable, '-m', 'biped_balance.nodes.suite', '--ros-args',
           '-p', 'mock:=true', '-p', 'scenario:=pilot-slop']
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60.0,
                          check=False)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr, proc.stderr
    assert "error: unknown scenario 'pilot-slop'" in proc.stderr, proc.stderr
    assert 'pilot-slope' in proc.stderr
