"""hardware_bridge executable (distributed mode): the ROS face of a cycle in a process of its own.

The bridge's 1 kHz cycle (bus read, `BridgeCore.cycle`, the D/A write; with `mock: true`
the mock robot on a private virtual bus) runs in a child process that never imports rclpy
(the cycle process host running `biped_balance.loop.bridge.BridgeCycle`): rclpy holds the
GIL inside a publish that Fast DDS may block for hundreds of ms, and a cycle thread beside
the publishers froze with it. This process is the face: node `hardware_bridge`'s
parameters, services, the joint_commands subscription and its command guard, the sensor
topics (published as raw CDR from the cycle's records), hardware_bridge/state and
/diagnostics. Commands the guard accepts are forwarded to the cycle without waiting; the
bridge checks their age there, so a face that dies or hangs leaves a stale command: zero
torque. See docs/processes.md.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from biped_balance.loop.bridge import bridge_process_spec
from biped_balance.loop.cycle_link import CycleLink, RecordWindow
from biped_balance.loop.ipc import RecordLayout
from biped_balance.loop.process_host import CycleProcess
from biped_balance.loop.spec import load_bridge
from biped_balance.nodes.face import CycleFace
from biped_common.messages import DiagnosticData, read_joint_state
from biped_common.nodes.dds import CONTROL_QOS, LATCHED_QOS, log_dds_environment, state_qos
from biped_common.nodes.handoff import RateGate
from biped_common.nodes.health import BusWatch, Diagnostics, level_of
from biped_common.nodes.parameters import declare, declare_realtime, settable
from biped_common.realtime import freeze_heap
from hardware_bridge.mock import load_mock_config
from hardware_bridge.nodes.bridge_node import (
    SWITCH_INTERVAL_US,
    BridgePublisher,
    bridge_status,
    bus_hardware_id,
    declare_bridge,
)
from hardware_bridge.nodes.calibration import (
    CalibrationSaver,
    calibration_values,
    declare_calibration,
    load_calibration,
    stance_request,
)
from hardware_bridge.nodes.command_guard import CommandGuard, normalise_node_name


class _NotStarted:
    """The cycle's health before `start()` (run_standalone reads `loop.error`)."""

    error = None


class HardwareBridgeNode(CycleFace, Node):
    """The bridge's ROS face; its 1 kHz cycle runs in the cycle process `start()` launches.

    Standalone (`hardware_bridge` executable, distributed mode). The cycle process
    (`biped_balance.loop.bridge.BridgeCycle`, no rclpy) runs the bus read, the
    bridge core, the D/A write and, with `mock: true`, the mock robot on a private virtual
    bus. This process keeps the parameters, the services, the joint_commands subscription
    and its command guard (only the commanding node's commands are forwarded; its FAULT /
    ESTOP becomes a held fault), the sensor topics published from the cycle's records,
    hardware_bridge/state and /diagnostics (docs/processes.md).

    Args:
        context: the rclpy context.
        parameter_overrides: parameters instead of the command line.
        cli_args: ROS arguments (e.g. --params-file).
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None,
                 cli_args: list[str] | None = None) -> None:
        super().__init__('hardware_bridge', context=context,
                         parameter_overrides=parameter_overrides, cli_args=cli_args)
        p = declare_bridge(self)
        self.config_file = p['config_file']
        self.interface = p['interface']
        self.channel = p['channel']
        self.command_publisher = normalise_node_name(declare(
            self, 'command_publisher', '/balance', 'fully qualified name of the one node '
            'allowed to publish joint_commands (any other publisher on the topic refuses '
            'every command; its FAULT / ESTOP on balance/state stops the torque)',
            read_only=True))
        rate_hz = declare(self, 'publish_rate_hz', 1000.0, 'rate of the sensor topics', 'Hz',
                          1.0, 1000.0)
        self.mock_enabled = declare(self, 'mock', False, 'host the mock robot on a private '
                                    'virtual bus in the cycle process', read_only=True)
        self.mock_config_file = declare(self, 'mock_config_file', 'mock_hardware.yaml',
                                        'mock parameter YAML', read_only=True)
        self.realtime = declare_realtime(self)  # the cycle process's loop
        self.switch_interval_us = declare(
            self, 'gil_switch_interval_us', SWITCH_INTERVAL_US, "Python's thread switch "
            "interval of this (the face's) process (sys.setswitchinterval, set by the "
            'executable): how long the executor thread may hold the GIL before the thread '
            'publishing the samples gets it (the cycle runs in its own process)', 'µs', 10.0,
            5000.0, read_only=True)
        timeout = declare(self, 'command_timeout_s', 0.0, "command age limit (0 = the file's "
                          'command_timeout_s); in distributed mode it covers the hop from the '
                          'balance node', 's', 0.0, 1.0, read_only=True)
        log_dds_environment(self)

        # the configuration is checked here (a bad file or override: exit 2 at start)
        self.config = load_bridge(self.config_file, self.interface, self.channel, timeout)
        if self.mock_enabled:
            load_mock_config(self.mock_config_file)
        cal = declare_calibration(self)
        self.calibration_file = cal['file']
        self.calibration_save_file = cal['save_file'] or cal['file']
        # (a missing or malformed file stops here, the reason naming it; nothing is written;
        # the cycle process uses the record read here)
        loaded = load_calibration(self.calibration_file, self.config.cell_names)
        self.saver: CalibrationSaver | None = None  # at start: the cycle's revision
        self.period_s = 1.0 / self.config.loop_rate_hz
        self.joint_names = tuple(self.config.joint_names)
        self.process_spec = bridge_process_spec(
            {'config_file': self.config_file, 'interface': self.interface,
             'channel': self.channel, 'command_timeout_s': timeout,
             'mock_config_file': self.mock_config_file if self.mock_enabled else '',
             'calibration': loaded},
            n_joints=len(self.joint_names), n_cells=len(self.config.cell_names),
            period_s=self.period_s, realtime=self.realtime)
        self.publisher = BridgePublisher(self, self.joint_names, self.config.cell_names)
        self.diagnostics = Diagnostics(self)
        self.commands_received = 0
        self.commands_blocked = 0
        self.commands_dropped = 0  # accepted, but the request pipe was full (child stuck)
        self.last_command: tuple[float, tuple[str, ...], tuple[float, ...]] | None = None
        self.publish_errors = 0
        self.last_publish_error = ''
        self.records_published = 0
        self.records_skipped = 0  # due but older than a newer one of the same batch
        self.rate = RateGate(rate_hz, self.period_s)
        self.add_on_set_parameters_callback(settable(self.rate, {'publish_rate_hz': 'rate_hz'}))
        commands = self.create_subscription(JointState, 'joint_commands', self._on_command,
                                            CONTROL_QOS)
        self.guard = CommandGuard(self, self.command_publisher,
                                  self.resolve_topic_name('joint_commands'), commands)
        self._held_pending: str | None = None  # the guard's fault not yet sent to the cycle
        self.create_subscription(String, 'balance/state', self._on_commander_state,
                                 LATCHED_QOS)
        # the latched fault, for the commanding node's supervisor (distributed mode)
        self._state_pub = self.create_publisher(String, '~/state', state_qos())
        self._state_sent: str | None = None
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(Trigger, '~/calibrate_scale', self._on_calibrate_scale)
        self.create_service(Trigger, '~/clear_calibration_stances', self._on_clear_stances)
        self.create_timer(1.0, self._publish_diagnostics)
        self.bus_watch = BusWatch(self.get_logger(), {})  # labels: the cycle's (hello)

        self.process: CycleProcess | None = None
        self.link: CycleLink | None = None
        self.window = RecordWindow()
        self.last_record: np.ndarray | None = None
        self.hello: dict[str, Any] = {}
        self.granted = ''
        self._shutdown_report: dict[str, Any] | None = None
        self._lost_reported = 0

    # -- what the face knows of the cycle (its newest record) -----------------------------

    @property
    def state_sent(self) -> str | None:
        """The latched fault last published on ~/state ('' = none; None before the first)."""
        return self._state_sent

    def _text(self, name: str) -> str:
        r = self.last_record
        return '' if r is None else RecordLayout.text(r[name])

    @property
    def latched_fault(self) -> str:
        """The bridge's latched fault of the newest record ('' = none)."""
        return self._text('latched_fault')

    @property
    def held_fault(self) -> str:
        """The commander fault the bridge holds, newest record ('' = none)."""
        return self._text('held_fault')

    @property
    def faults(self) -> str:
        """The active faults of the newest record, '; '-joined."""
        return self._text('faults')

    @property
    def loop(self) -> Any:
        """The cycle's health for run_standalone: `.error` once the cycle ended on its own."""
        return self.link if self.link is not None else _NotStarted()

    @property
    def cycle_pid(self) -> int:
        """The cycle process's pid (0 before `start()`)."""
        return self.process.pid if self.process is not None else 0

    # -- life cycle -----------------------------------------------------------------------

    def start(self) -> None:
        """Start the cycle process and the thread that publishes its records.

        Raises:
            RuntimeError: the cycle process did not start or does not answer (its reason).
        """
        self.start_cycle()
        self._send_held()
        self.link.start_reader()
        self.get_logger().info(
            f'cycle at {1 / self.period_s:.0f} Hz ({self.granted}); buses '
            f'{list(self.bus_watch.labels.values())} in process {self.process.pid} (no '
            f'rclpy){"; mock robot in the cycle process" if self.mock_enabled else ""}')

    def stop(self) -> None:
        """Stop the cycle process (its zero-torque shutdown cycles, the buses closed)."""
        if self.process is None:
            return
        link, process = self.link, self.process
        link.stop_reader()
        code = process.stop()
        for kind, text, t_s in list(process.events):  # shutdown, stopped
            self._on_event(kind, text, t_s)
        process.events.clear()
        self.log_shutdown(code)

    # -- the reader thread: records and events of the cycle process ----------------------

    def _on_records(self, records: np.ndarray) -> None:
        """A batch of records: statistics, the state topic, the newest due sample published.

        The sensor topics are the loop in distributed mode: a sample is worth most when it
        is new. After a stall of this process only the newest due record of the batch is
        published (the older ones counted in `records_skipped`): working through a backlog
        oldest first made the balance node answer samples each older than the last.
        """
        self.window.add(records)
        last = records[-1]
        self.last_record = last
        latched = RecordLayout.text(last['latched_fault'])
        if latched != self._state_sent:
            self._publish_state(float(last['sample_stamp_s']), latched,
                                RecordLayout.text(last['held_fault']))
        due = self.rate.due
        picked = [i for i, t in enumerate(records['t_start_ns'].tolist()) if due(t * 1e-9)]
        if not picked:
            return
        self.records_skipped += len(picked) - 1
        try:
            self.publisher.publish(records[picked[-1]])
            self.records_published += 1
        except Exception as exc:  # a publish on a context being shut down, a bad value
            self.publish_errors += 1
            self.last_publish_error = f'{type(exc).__name__}: {exc}'

    def _publish_state(self, t_s: float, latched: str, held: str) -> None:
        """hardware_bridge/state (latched JSON): the bridge's latched fault, on each change."""
        try:
            self._state_pub.publish(String(data=json.dumps(
                {'t': t_s, 'latched_fault': latched, 'held_fault': held})))
            self._state_sent = latched
        except Exception as exc:  # a publish on a context being shut down
            self.publish_errors += 1
            self.last_publish_error = f'{type(exc).__name__}: {exc}'

    def _on_event(self, kind: str, text: str, _t_s: float) -> None:
        """An event of the cycle process (reader thread; start and stop: the caller's)."""
        self.host_event(kind, text)

    # -- executor thread ------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        self.commands_received += 1
        if not self.guard.accept():
            self.commands_blocked = self.guard.refused
            if self.guard.refused in (1, 10, 100, 1000) or self.guard.refused % 10000 == 0:
                self.get_logger().warning(
                    f'refused {self.guard.refused} joint_commands: {self.guard.blocked_reason}')
            return
        # (while the commanding node is in FAULT / ESTOP its commands are still taken: the
        # held commander_fault zeroes the torque, and the command's age stays tracked)
        f = read_joint_state(msg)
        self.last_command = (f.stamp_s, f.name, f.effort)
        if self._held_pending is not None:
            self._send_held()
        link = self.link
        if link is not None and not link.notify('command', self.last_command):
            self.commands_dropped += 1  # the cycle is not reading: its command goes stale

    def _on_commander_state(self, msg: String) -> None:
        before = self.guard.commander_fault
        fault = self.guard.on_state(msg.data)
        if fault != before:
            self._held_pending = fault
            self._send_held()
            if fault:
                self.get_logger().error(f'{fault}: zero torque, latched')
            else:
                self.get_logger().info(f'{self.command_publisher} is {self.guard.commander_state}'
                                       ': its commands are used again')

    def _send_held(self) -> None:
        """Hand the guard's commander fault to the cycle (again later if the pipe is full)."""
        if self._held_pending is not None and self.link is not None and self.link.notify(
                'hold_fault', self._held_pending):
            self._held_pending = None

    def _on_tare(self, _request: Any, response: Any) -> Any:
        """~/tare: a tare started in the cycle, or its refusal's reason."""
        reason = self.ask('tare')
        response.success = reason is None
        response.message = 'tare started' if reason is None else reason
        return response

    def _on_reset(self, _request: Any, response: Any) -> Any:
        """~/reset: ask the bridge to clear its latched fault (applied by the next cycle)."""
        latched = self.latched_fault
        reason = self.ask('reset')
        response.success = reason is None
        response.message = reason if reason is not None else (
            f'reset requested: clears {latched!r} if no fault is active in the next cycle'
            if latched else 'no latched fault')
        return response

    def _on_calibrate_scale(self, _request: Any, response: Any) -> Any:
        """~/calibrate_scale: a still stance of the known-weight calibration, or why not.

        The mass and the stance's CoP are the node's `calibration.*` parameters; the cells'
        positions in base_footprint are the bridge file's in their soles, the soles at
        +/-`calibration.sole_y_m` (computed in the cycle, which refuses with the torque on).
        """
        args, reason = stance_request(self)
        if args is not None:
            args['sole_y_m'] = float(self.get_parameter('calibration.sole_y_m').value)
            reason = self.ask('calibrate_scale', args)
        response.success = reason is None
        response.message = reason if reason is not None else (
            'stance started: keep the robot still; the outcome is on /diagnostics '
            '(calibration_status) and in the log')
        return response

    def _on_clear_stances(self, _request: Any, response: Any) -> Any:
        """~/clear_calibration_stances: forget the stances kept for the next solve."""
        reason = self.ask('clear_stances')
        response.success = reason is None
        response.message = 'stances cleared' if reason is None else reason
        return response

    def _calibration_values(self, snap: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
        """The calibration in use (the snapshot's); a new revision is written to its file."""
        lc = snap['load_cells']
        saver = self.saver
        if saver is not None and lc['revision'] != saver.revision:
            self.get_logger().info(
                f"load-cell calibration: {lc['status'] or lc['record'].method}")
            saver.update(lc['revision'], lc['record'])
        return calibration_values(lc['record'], lc['revision'], lc['status'], lc['stances'],
                                  saver)

    def _watch_buses(self, snap: dict[str, Any]) -> None:
        d = snap['bridge']
        self.bus_watch.update(d.buses_up, d.last_error)

    def _publish_diagnostics(self) -> None:
        self.guard.vet()
        self._send_held()
        if self.link is None:
            return
        snap = self.link.snapshot()
        reader = self.process.reader if self.process is not None else None
        lost = reader.lost if reader is not None else 0
        extra = (*self.window.values(self.granted, lost),
                 ('cycle_pid', self.cycle_pid),
                 ('publish_errors', self.publish_errors),
                 ('last_publish_error', self.last_publish_error),
                 ('records_skipped', self.records_skipped),
                 ('commands_received', self.commands_received),
                 ('commands_blocked', self.commands_blocked),
                 ('commands_dropped', self.commands_dropped),
                 ('command_source_block', self.guard.blocked_reason),
                 ('command_publisher', self.command_publisher),
                 ('commander_state', self.guard.commander_state),
                 ('commander_fault', self.guard.commander_fault))
        name = f'{self.get_fully_qualified_name()}: bridge'
        error = self.link.error
        if error is not None or isinstance(snap, str):
            text = (f'cycle stopped: {error}' if error is not None
                    else f'cycle process not answering: {snap}')
            status = DiagnosticData(name=name, level=level_of((text,), ()), message=text,
                                    hardware_id=bus_hardware_id(self.config),
                                    values=tuple(extra))
        else:
            self._watch_buses(snap)
            extra = (*self._calibration_values(snap), *extra)
            status = bridge_status(name, SimpleNamespace(diagnostics=lambda: snap['bridge'],
                                                         config=self.config),
                                   snap['out'], extra)
        self.diagnostics.publish(time.monotonic(), [status])


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `hardware_bridge` executable."""
    from biped_common.nodes.executors import run_standalone

    def make(context: Any) -> HardwareBridgeNode:
        node = HardwareBridgeNode(context=context)
        sys.setswitchinterval(node.switch_interval_us * 1e-6)
        freeze_heap()
        return node

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
