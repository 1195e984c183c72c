"""The suite's two processes: the cycle keeps balancing when its ROS face dies or hangs.

The suite executable runs as a subprocess with the mock. Its cycle process is found by the
pid it logs; its record ring is read here through /proc/<pid>/fd (the same memory file
the face maps), so what the cycle did while the face was killed or stopped is seen from
the cycle's own records. The bridge file is the shipped config/hardware_bridge.yaml.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from face_process import REPO, FaceProcess

from biped_balance.loop.cycle_record import SUPERVISOR_STATES
from biped_balance.loop.ipc import RecordLayout, RingReader
from biped_balance.loop.process import suite_fields
from biped_balance.loop.process_host import HOST_FIELDS

RUNNING = {SUPERVISOR_STATES.index('hold'), SUPERVISOR_STATES.index('balance')}
BALANCE = SUPERVISOR_STATES.index('balance')
FAULT = SUPERVISOR_STATES.index('fault')
#: starts tried for a suite that reaches BALANCE (`wait_balance`)
STARTS = 3
#: generous stall allowances of a loaded 2-core CI machine (see test_suite.py)
STALL = ['-p', 'composed_command_timeout_s:=0.5', '-p', 'max_clock_step_s:=0.5']


class Suite(FaceProcess):
    """The suite executable with the mock; its stderr in a file."""

    def __init__(self, tmp_path: Path, params: list[str], bus_log: bool) -> None:
        self.bus_log = tmp_path / 'bus.json'
        ros_args = ['-p', 'mock:=true', '-p', 'publish_rate_hz:=100.0', *STALL, '-p',
                    f'config_file:={REPO / "config" / "hardware_bridge.yaml"}', *params]
        if bus_log:
            ros_args += ['-p', f'bus_log:={self.bus_log}']
        super().__init__(tmp_path, 'biped_balance.nodes.suite', ros_args,
                         RecordLayout((*HOST_FIELDS, *suite_fields(6, 8, True))),
                         'composed cycle at')


@pytest.fixture
def suite_process(tmp_path):
    made: list[Suite] = []

    def start(*params: str, bus_log: bool = False) -> Suite:
        d = tmp_path / f'suite{len(made)}'
        d.mkdir()
        s = Suite(d, list(params), bus_log)
        made.append(s)
        return s.started()

    def balancing(*params: str, bus_log: bool = False) -> tuple[Suite, RingReader]:
        """A suite whose cycle reached BALANCE, and its ring (see `wait_balance`)."""
        for _ in range(STARTS):
            s = start(*params, bus_log=bus_log)
            ring = s.ring()
            if wait_balance(s, ring):
                return s, ring
            ring.close()
            s.close()
        pytest.fail(f'the mock robot fell before BALANCE in {STARTS} starts:\n{s.text()}')

    start.balancing = balancing
    yield start
    for s in made:
        s.close()


def records_for(ring: RingReader, seconds: float):
    """The records the cycle wrote over `seconds` (read every 0.1 s: none lost here)."""
    import numpy as np

    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.1)
        out.append(ring.read())
    return np.concatenate(out)


def assert_balancing(recs) -> None:
    assert recs.size > 100, recs.size
    assert (recs['seq'][1:] > recs['seq'][:-1]).all()
    states = set(recs['supervisor_state'].tolist())
    assert states <= RUNNING, states
    assert (recs['torque_enabled'] == 1).all() and (recs['fault_count'] == 0).all()
    assert abs(recs['truth_position_rad'][-1]).max() < 0.5  # the mock robot stands


def wait_balance(s: Suite, ring: RingReader, timeout_s: float = 60.0) -> bool:
    """Wait for BALANCE (True); False if the cycle faulted first, its torque zero since.

    A cycle starved before BALANCE (a loaded machine: no CPU for the cycle process for
    hundreds of ms while the mock robot goes on) lets the robot fall: the supervisor's
    fault, then zero torque in every later record (judged here); the caller may start again.
    """
    deadline = time.monotonic() + timeout_s
    state = -1
    faulted = None
    while time.monotonic() < deadline:
        recs = ring.read()
        if recs.size:
            states = recs['supervisor_state']
            if faulted is None and (states == FAULT).any():
                first = int(np.argmax(states == FAULT))
                faulted = recs[first:]
            elif faulted is not None:
                faulted = np.concatenate([faulted, recs])
            state = int(states[-1])
            if faulted is None and state == BALANCE:
                return True
            if faulted is not None and faulted.size > 200:
                assert (faulted['supervisor_state'] == FAULT).all(), 'FAULT is latched'
                assert (faulted['torque_enabled'][1:] == 0).all(), 'no torque after a fault'
                assert (faulted['joint_effort_nm'][1:] == 0.0).all()
                return False
        time.sleep(0.1)
    pytest.fail(f'the cycle did not reach BALANCE (state {state}):\n{s.text()}')


def test_sigkill_of_the_face_the_cycle_keeps_balancing_then_stops_with_zero_torque_on_sigterm(
        suite_process):
    s, ring = suite_process.balancing(bus_log=True)
    s.proc.send_signal(signal.SIGKILL)
    s.proc.wait(timeout=10.0)
    s.wait_text('is gone: the cycle keeps running', 10.0)  # it says so, with how to stop it
    assert f'SIGINT or SIGTERM to pid {s.cycle_pid}' in s.text()
    recs = records_for(ring, 3.0)
    assert_balancing(recs)
    assert recs['face_lost'][-1] == 1
    assert int(recs['supervisor_state'][-1]) == BALANCE
    os.kill(s.cycle_pid, signal.SIGTERM)
    deadline = time.monotonic() + 30.0
    while s.cycle_alive():
        assert time.monotonic() < deadline, 'the cycle process did not stop on SIGTERM'
        time.sleep(0.1)
    assert 'stopped (SIGTERM) after' in s.text() and 'zero-torque shutdown done' in s.text()
    bus = json.loads(s.bus_log.read_text())
    last = bus['frames'][-10:]
    assert all(f['name'] == 'DAC_COMMAND' for f in last), 'zero frames are the last'
    for f in last:
        codes = {k: v for k, v in f['signals'].items() if k not in ('DAC_STATUS', 'DAC_COUNTER')}
        assert all(v == 0 for v in codes.values()) and f['signals']['DAC_STATUS'] == 0, f
    ring.close()


def test_sigstop_of_the_face_no_fault_the_robot_stays_up_lost_records_counted(
        suite_process, ros_context, ros_probe_class, ros_spinning):
    # a ring of 256 ms: a 3 s stop laps it
    s, ring = suite_process.balancing('-p', 'handoff_capacity:=256')
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [probe.node]):
        t0 = time.monotonic()
        assert probe.wait_for(lambda: probe.diagnostics('balance_suite: cycle', t0), 30.0)
        s.proc.send_signal(signal.SIGSTOP)
        try:
            recs = records_for(ring, 3.0)  # the cycle's records while its face is stopped
        finally:
            s.proc.send_signal(signal.SIGCONT)
        assert_balancing(recs)
        assert recs['face_lost'][-1] == 0  # stopped is not gone
        t1 = time.monotonic()

        def lost() -> int:
            d = probe.diagnostics('balance_suite: cycle', t1)
            return int(d[-1]['face_records_lost']) if d else 0

        assert probe.wait_for(lambda: lost() > 0, 30.0), probe.diagnostics(
            'balance_suite: cycle', t1)
        assert probe.wait_for(lambda: probe.diagnostics('/balance: balance', t1), 10.0)
        assert probe.diagnostics('/balance: balance', t1)[-1]['state'] == 'balance'
        states = [json.loads(m.data)['state'] for m in probe.since('balance/state', 0.0)]
        assert states and 'fault' not in states and 'estop' not in states, states
        assert_balancing(records_for(ring, 1.0))
        ring.close()
    s.proc.send_signal(signal.SIGINT)
    assert s.proc.wait(timeout=30.0) == 0, s.text()
    assert 'shutdown sent 10 zero-torque frames' in s.text()
    assert 'balance state fault' not in s.text() and 'Traceback' not in s.text()


def test_a_cycle_process_that_dies_ends_the_suite_with_exit_1_and_the_reason(suite_process):
    s = suite_process()
    os.kill(s.cycle_pid, signal.SIGKILL)
    assert s.proc.wait(timeout=30.0) == 1, s.text()
    text = s.text()
    assert 'error: cycle stopped: RuntimeError: the cycle process ended (exit -9)' in text, text
    assert 'without its shutdown report' in text  # no zero-torque report: said, not invented
    assert 'Traceback' not in text


def test_ctrl_c_reaches_both_processes_exit_0_zero_torque_frames_last(suite_process):
    """A terminal's Ctrl-C: SIGINT to the process group, face and cycle process both get it."""
    s, ring = suite_process.balancing(bus_log=True)
    ring.close()
    os.killpg(s.proc.pid, signal.SIGINT)
    assert s.proc.wait(timeout=30.0) == 0, s.text()
    text = s.text()
    assert 'stopped (SIGINT) after' in text and 'shutdown sent 10 zero-torque frames' in text
    assert 'Traceback' not in text and 'error:' not in text, text
    last = json.loads(s.bus_log.read_text())['frames'][-10:]
    assert all(f['name'] == 'DAC_COMMAND' and f['signals']['DAC_STATUS'] == 0 for f in last)
