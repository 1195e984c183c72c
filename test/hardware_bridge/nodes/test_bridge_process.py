"""The standalone bridge's two processes: a cycle without rclpy, and what it does without its face.

The `hardware_bridge` node is the ROS face; its 1 kHz cycle (`BridgeCycle`) runs in a cycle
process. Here: the cycle process never imports rclpy (its own sys.modules and mapped files,
with a face that did); and with the face as a subprocess, the cycle's own records (read
through /proc/<pid>/fd, the memory file the face maps) show what it did when the face was
stopped (SIGSTOP: no more commands, the command goes stale, zero torque latched, the cycle
runs on) and then killed (SIGKILL: the cycle stops at once with its zero-torque shutdown).
The bridge file has no counter-conflict fault (test/conftest.py: what a loaded CI machine's
stalls trigger is not what these tests judge).
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from face_process import FaceProcess

from biped_balance.loop.bridge import bridge_fields
from biped_balance.loop.ipc import RecordLayout
from biped_balance.loop.process_host import HOST_FIELDS
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import joint_state

#: Deadline of every wait, s (a loaded machine makes a test slower, never red).
DEADLINE_S = 60.0
#: The command age limit of these tests (the most the node takes): a loaded machine delays
#: a topic hop by up to seconds.
TIMEOUT = '1.0'
EFFORT = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]
LAYOUT = RecordLayout((*HOST_FIELDS, *bridge_fields(len(JOINT_NAMES), len(CELL_NAMES))))


def test_the_cycle_process_never_imports_rclpy(ros_context, ros_spinning, tolerant_bridge):
    """The face imported rclpy; its cycle process has none of it, in sys.modules or mapped."""
    from rclpy.parameter import Parameter

    from biped_balance.nodes.bridge import HardwareBridgeNode

    node = HardwareBridgeNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {
            'mock': True, 'command_publisher': '/test_probe',
            'config_file': str(tolerant_bridge)}.items()])
    with ros_spinning(ros_context, [node], 'single'):
        node.start()
        try:
            assert 'rclpy' in sys.modules
            pid = node.cycle_pid
            assert pid not in (0, os.getpid())
            assert node.hello['rclpy_imported'] is False and node.hello['pid'] == pid
            snap = node.link.snapshot(timeout_s=DEADLINE_S)
            assert isinstance(snap, dict), snap
            assert snap['rclpy_modules'] == [] and snap['pid'] == pid
            maps = Path(f'/proc/{pid}/maps').read_text()
            assert 'rclpy' not in maps and '_rclpy_pybind11' not in maps
            assert '_rclpy_pybind11' in Path(f'/proc/{os.getpid()}/maps').read_text()
            cmdline = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
            assert b'biped_balance.loop.process_host' in cmdline
            # and it is the bridge's cycle: its records come in, numbered without a gap
            deadline = time.monotonic() + DEADLINE_S
            while node.last_record is None or int(node.last_record['seq']) < 50:
                assert time.monotonic() < deadline, 'no records from the cycle process'
                time.sleep(0.05)
        finally:
            node.stop()
    assert node.shutdown_report is not None
    assert node.shutdown_report['shutdown_frames_sent'] > 0


class BridgeProcess(FaceProcess):
    """The `hardware_bridge` executable with the mock (the face); its stderr in a file."""

    def __init__(self, tmp_path: Path, bridge_file: Path) -> None:
        super().__init__(tmp_path, 'biped_balance.nodes.bridge', [
            '-p', 'mock:=true', '-p', 'publish_rate_hz:=200.0', '-p',
            'command_publisher:=/test_probe', '-p', f'command_timeout_s:={TIMEOUT}',
            '-p', f'config_file:={bridge_file}'], LAYOUT, ']: cycle at')


@pytest.fixture
def bridge_process(tmp_path, tolerant_bridge):
    b = BridgeProcess(tmp_path, tolerant_bridge)
    try:
        yield b.started(DEADLINE_S)
    finally:
        b.close()


def text_of(rec, name: str) -> str:
    return RecordLayout.text(rec[name])


def test_a_stopped_face_means_a_stale_command_zero_torque_and_a_killed_one_a_zero_torque_stop(
        bridge_process, ros_context, ros_probe_class, ros_spinning):
    """SIGSTOP of the face: stale command, zero torque; SIGKILL then: a zero-torque stop.

    While the face is stopped the cycle runs on and zeroes the torque (`command_stale`,
    latched) once no command came for `command_timeout_s`; SIGKILL of the face then: the
    cycle process stops at once with its zero-torque shutdown (exit 0, said on stderr).
    """
    from sensor_msgs.msg import JointState

    b = bridge_process
    ring = b.ring()
    probe = ros_probe_class(ros_context)
    with ros_spinning(ros_context, [probe.node], 'single'):
        pub = probe.node.create_publisher(JointState, 'joint_commands', 10)

        def commanded() -> bool:
            pub.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES, effort=EFFORT))
            recs = ring.read()
            if not recs.size:
                return False
            last = recs[-1]
            if text_of(last, 'latched_fault'):  # e.g. command_missing before the first one
                probe.trigger('/hardware_bridge/reset')
            return bool(last['torque_enabled']) and last['joint_effort_nm'][2] > 0.1

        assert probe.wait_for(commanded, DEADLINE_S, poll_s=0.005), b.text()
        b.proc.send_signal(signal.SIGSTOP)
        stopped_s = time.monotonic()
        try:
            for _ in range(100):  # the commander goes on: nothing reaches the cycle
                pub.publish(joint_state(probe.types, time.monotonic(), JOINT_NAMES,
                                        effort=EFFORT))
            got = []
            deadline = time.monotonic() + DEADLINE_S
            while True:
                time.sleep(0.05)
                got.append(ring.read())
                recs = np.concatenate(got)
                zero = np.flatnonzero(recs['torque_enabled'] == 0) if recs.size else []
                if len(zero) and recs.size - zero[0] > 200:
                    break  # zeroed, and 200 cycles after it seen
                assert time.monotonic() < deadline, 'the torque stayed on without a face'
            after = recs[zero[0]:]
            assert (after['torque_enabled'] == 0).all()  # latched: it stays off
            assert (np.diff(recs['seq']) > 0).all()  # the cycle ran on
            latched = {text_of(r, 'latched_fault') for r in after[1:]}
            assert len(latched) == 1 and latched.pop().startswith('command_stale'), latched
            print(f'\nface SIGSTOPped: zero torque {time.monotonic() - stopped_s:.2f} s '
                  f'later at the latest ({text_of(after[-1], "faults")})')
            # SIGKILL of the stopped face: the cycle stops with its zero-torque shutdown
            b.proc.send_signal(signal.SIGKILL)
            b.proc.wait(timeout=DEADLINE_S)
        finally:
            if b.proc.poll() is None:
                b.proc.send_signal(signal.SIGCONT)
        deadline = time.monotonic() + DEADLINE_S
        while b.cycle_alive():
            assert time.monotonic() < deadline, 'the cycle process outlived its face'
            time.sleep(0.1)
        ring.close()
    text = b.text()
    assert f'the face (pid {b.proc.pid}) is gone: zero-torque stop' in text, text
    sent = re.search(rf'cycle process {b.cycle_pid}: bridge shutdown sent (\d+) zero-torque '
                     'frames', text)
    assert sent is not None and int(sent.group(1)) > 0, text
    assert f'cycle process {b.cycle_pid}: stopped (face gone)' in text, text
