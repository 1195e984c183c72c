"""mock.launch.py run for real (launch + launch_ros + rclpy), both modes, ended with SIGINT.

Skipped without launch_ros (no PyPI wheel); run where it is installed (docs/ros-launch.md).
The launch runs in a subprocess exactly as `ros2 launch` runs a file (LaunchService +
IncludeLaunchDescription), against a throw-away ament prefix holding this checkout.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('launch_ros', reason='launch_ros not installed (no PyPI wheel)')

pytestmark = pytest.mark.ros

#: What `ros2 launch FILE ARGS` does (ros2launch.api.launch_a_launch_file), minus the CLI.
RUNNER = """
import sys
import launch
from launch.launch_description_sources import AnyLaunchDescriptionSource
args = [tuple(a.split(':=', 1)) for a in sys.argv[2:]]
service = launch.LaunchService(argv=sys.argv[2:], noninteractive=True)
service.include_launch_description(launch.LaunchDescription([
    launch.actions.IncludeLaunchDescription(AnyLaunchDescriptionSource(sys.argv[1]),
                                            launch_arguments=args)]))
sys.exit(service.run())
"""
UP_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0
NAMESPACE = 'launch_test'


def _loop_types() -> dict[str, type]:
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState

    return {'joint_states': JointState, 'cop': PointStamped, 'joint_commands': JointState}


def _observe(ros_context, topics: dict[str, type]):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node('launch_test_observer', namespace='/' + NAMESPACE, context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    counts = dict.fromkeys(topics, 0)

    def counter(name):
        def count(_msg) -> None:
            counts[name] += 1
        return count

    for name, msg_type in topics.items():
        node.create_subscription(msg_type, name, counter(name), 10)
    return node, executor, counts


@pytest.mark.parametrize(('mode', 'processes'), [
    ('composed', ['balance_suite']),
    ('distributed', ['hardware_bridge', 'cop_estimator', 'balance']),
])
def test_mock_launch_runs_the_graph_and_ends_cleanly_on_sigint(
        ament_prefix, ros_context, tmp_path, mode, processes) -> None:
    launch_file = ament_prefix / 'share' / 'biped_balance' / 'launch' / 'mock.launch.py'
    out = tmp_path / 'launch.out'
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / 'log'), PYTHONUNBUFFERED='1')
    node, executor, counts = _observe(ros_context, _loop_types())
    with out.open('wb') as f:
        proc = subprocess.Popen(
            [sys.executable, '-c', RUNNER, str(launch_file), f'mode:={mode}',
             f'namespace:={NAMESPACE}'], env=env, stdout=f, stderr=subprocess.STDOUT,
            start_new_session=True)
        try:
            deadline = time.monotonic() + UP_TIMEOUT_S
            while time.monotonic() < deadline and min(counts.values()) < 100:
                assert proc.poll() is None, out.read_text()[-3000:]
                executor.spin_once(timeout_sec=0.05)
            assert min(counts.values()) >= 100, f'{counts}\n{out.read_text()[-3000:]}'
            proc.send_signal(signal.SIGINT)  # Ctrl-C on `ros2 launch`
            rc = proc.wait(timeout=STOP_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
            executor.shutdown()
            node.destroy_node()
    text = out.read_text(errors='replace')
    assert rc == 0, text[-3000:]
    assert 'Traceback' not in text, text[-3000:]
    assert f'mode {mode}, processes {" | ".join(processes)}' in text
    assert text.count('process has finished cleanly') == len(processes), text[-3000:]


def _child_pid(parent: int, executable: str) -> int | None:
    """The pid of the launch's child process running `executable` (its console script)."""
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as f:
                ppid = int(f.read().rsplit(')', 1)[1].split()[1])
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                argv = f.read().split(b'\0')
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and any(a.endswith(b'/' + executable.encode()) for a in argv[:2]):
            return int(entry)
    return None


def test_a_process_killed_with_sigkill_fails_the_launch(ament_prefix, ros_context,
                                                       tmp_path) -> None:
    """SIGKILL of the balance process: the launch shuts the rest down and exits 1, not 0."""
    launch_file = ament_prefix / 'share' / 'biped_balance' / 'launch' / 'mock.launch.py'
    out = tmp_path / 'launch.out'
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path / 'log'), PYTHONUNBUFFERED='1')
    node, executor, counts = _observe(ros_context, _loop_types())
    with out.open('wb') as f:
        proc = subprocess.Popen(
            [sys.executable, '-c', RUNNER, str(launch_file), 'mode:=distributed',
             f'namespace:={NAMESPACE}'], env=env, stdout=f, stderr=subprocess.STDOUT,
            start_new_session=True)
        try:
            deadline = time.monotonic() + UP_TIMEOUT_S
            while time.monotonic() < deadline and min(counts.values()) < 100:
                assert proc.poll() is None, out.read_text()[-3000:]
                executor.spin_once(timeout_sec=0.05)
            assert min(counts.values()) >= 100, f'{counts}\n{out.read_text()[-3000:]}'
            pid = _child_pid(proc.pid, 'balance')
            assert pid is not None, out.read_text()[-3000:]
            os.kill(pid, signal.SIGKILL)
            rc = proc.wait(timeout=STOP_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
            executor.shutdown()
            node.destroy_node()
    text = out.read_text(errors='replace')
    assert rc == 1, text[-3000:]
    assert f'balance (pid {pid}) died with signal 9 while the graph ran' in text, text[-3000:]
    # the other two were shut down by the launch (SIGINT), not left running
    assert text.count('process has finished cleanly') == 2, text[-3000:]
