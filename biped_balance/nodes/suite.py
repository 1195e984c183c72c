"""balance_suite: bridge, estimator, balance (and mock) in one process, one real-time cycle.

One thread runs the 1 ms cycle by direct calls against absolute monotonic deadlines:

    (mock.cycle) -> BridgeCore.cycle -> CopEstimator.update -> BalanceSupervisor.update
    -> BridgeCore.set_command / clear_command

`BridgeCore.cycle` reads the bus and then writes the D/A frames of the command stored by
the previous cycle: the D/A write of a sample's command happens at the start of the next
cycle (one period after the sample; `sample_to_command` is measured from the bus read to
the command being stored). The nodes' topics, parameters, services and /diagnostics are
served off the critical path: the cycle hands plain data to a bounded queue (a full queue
drops and counts) drained by a publisher thread; an executor spins in a third thread;
service and parameter calls that touch a core run in the cycle thread at the start of a
cycle (CoreGate), so every core stays single-threaded.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from balance_controller.cop_estimator import CopEstimator
from balance_controller.messages import DiagnosticData, json_string, split_stamp
from balance_controller.model import PlaneParams
from balance_controller.nodes.balance_node import (
    SupervisorPublisher,
    declare_supervisor,
    gains_callback,
    supervisor_inputs,
    supervisor_status,
    trigger,
)
from balance_controller.nodes.common import (
    LATCHED_QOS,
    SENSOR_QOS,
    CoreGate,
    DeadlineLoop,
    Diagnostics,
    Drainer,
    HandOff,
    WindowStats,
    accept,
    declare,
    executor_kind,
    finite_refusal,
    level_of,
    log_dds_environment,
    loop_values,
    refuse,
    run_standalone,
)
from balance_controller.nodes.cop_estimator_node import (
    CopPublisher,
    declare_estimator,
    estimate_status,
    estimator_refusal,
)
from balance_controller.supervisor import PLANES, BalanceSupervisor
from hardware_bridge.codec.frames import FrameCodec
from hardware_bridge.mock import MockConfig, load_mock_config
from hardware_bridge.nodes.bridge_node import (
    BridgePublisher,
    bridge_config,
    bridge_status,
    declare_bridge,
    raw_stamp_ns,
    shutdown_cycles,
    tare,
    upstream_faults,
)
from hardware_bridge.nodes.mock_node import TruthPublisher, mock_status
from hardware_bridge.nodes.rig import Rig

#: Seconds during which a ~/reset keeps asking the bridge to clear its latched fault.
BRIDGE_RESET_WINDOW_S = 2.0
#: Own joint_commands stamps remembered to tell them from an outside publisher's.
OWN_STAMPS = 8192


def mock_config_for(name: str, scenario: str) -> MockConfig:
    """The mock configuration of a file and an optional named scenario.

    Raises:
        ConfigError / MockConfigError: a bad file; ValueError: an unknown scenario.
    """
    config = load_mock_config(name)
    if scenario:
        from biped_balance.nodes.scenarios import scenario_mock_config

        config = scenario_mock_config(config, scenario)
    return config


class FrameSniffer:
    """A third bus on each virtual channel of a rig, like candump: the last frames on it.

    Args:
        channels: the python-can virtual channels.
        keep: frames kept.
    """

    def __init__(self, channels: Sequence[str], keep: int = 64) -> None:
        self.buses = [can.Bus(interface='virtual', channel=c, fd=True) for c in channels]
        self.frames: collections.deque[can.Message] = collections.deque(maxlen=keep)

    def drain(self) -> None:
        """Move what the buses received into `frames` (the latest kept)."""
        for b in self.buses:
            while (m := b.recv(timeout=0.0)) is not None:
                self.frames.append(m)

    def close(self) -> None:
        """Shut the buses down."""
        for b in self.buses:
            b.shutdown()


class BalanceSuite(Node):
    """The composed suite: node `balance_suite` plus hardware_bridge, cop_estimator, balance.

    Args:
        context: the rclpy context.
        parameter_overrides: parameters of the `balance_suite` node (tests).
        mock_config: a mock configuration to use instead of the `mock_config_file` /
            `scenario` parameters (tests: fault injection).
        node_overrides: parameter overrides per hosted node name ('balance', ...).
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None,
                 mock_config: MockConfig | None = None,
                 node_overrides: dict[str, list] | None = None) -> None:
        super().__init__('balance_suite', context=context,
                         parameter_overrides=parameter_overrides)
        node_overrides = node_overrides or {}
        self.publish_rate_hz = declare(self, 'publish_rate_hz', 1000.0,
                                       'rate of every 1 kHz topic (decimated cycles)', 'Hz',
                                       1.0, 1000.0)
        self.mock_enabled = declare(self, 'mock', False, 'simulate: the mock robot on a '
                                    'private virtual bus in this process', read_only=True)
        self.mock_config_file = declare(self, 'mock_config_file', 'mock_hardware.yaml',
                                        'mock parameter YAML', read_only=True)
        self.scenario = declare(self, 'scenario', '', "named mock scenario ('' = the mock "
                                "file's), e.g. pilot-slope", read_only=True)
        self.record_dir = declare(self, 'record_dir', '', "write an MCAP bag here ('' = "
                                  'off)', read_only=True)
        self.realtime_priority = declare(self, 'realtime_priority', 0, 'SCHED_FIFO priority '
                                         'of the cycle thread (0 = none)', '', 0, 99,
                                         read_only=True)
        self.handoff_capacity = declare(self, 'handoff_capacity', 256, 'hand-off queue '
                                        'length (cycles)', '', 1, 100000, read_only=True)
        self.bus_log = declare(self, 'bus_log', '', "test aid: with the mock, write the "
                               "last frames seen on the virtual bus at exit (JSON) ('' = off)",
                               read_only=True)
        self.switch_interval_us = declare(
            self, 'gil_switch_interval_us', 100.0, "Python's thread switch interval "
            '(sys.setswitchinterval): how long another thread may hold the GIL before the '
            'cycle thread gets it (Python default 5000)', 'µs', 10.0, 5000.0, read_only=True)
        executor_kind(self)
        self.add_on_set_parameters_callback(self._on_parameters)
        log_dds_environment(self)

        ctx = context
        self.bridge_node = Node('hardware_bridge', context=ctx,
                                parameter_overrides=node_overrides.get('hardware_bridge'))
        self.cop_node = Node('cop_estimator', context=ctx,
                             parameter_overrides=node_overrides.get('cop_estimator'))
        self.balance_node = Node('balance', context=ctx,
                                 parameter_overrides=node_overrides.get('balance'))
        self.mock_node = (Node('mock_hardware', context=ctx)
                          if self.mock_enabled or mock_config is not None else None)

        # cores
        if mock_config is None and self.mock_enabled:
            mock_config = mock_config_for(self.mock_config_file, self.scenario)
        self.command_timeout_s = declare(
            self.bridge_node, 'composed_command_timeout_s', 0.05, 'command age limit in '
            "composed mode (0 = the bridge file's command_timeout_s): the command comes from "
            'this thread, so its age is the thread\'s own scheduling gap; the D/A board '
            'watchdog guards a dead process', 's', 0.0, 1.0, read_only=True)
        config = bridge_config(declare_bridge(self.bridge_node))
        if self.command_timeout_s > 0:
            config = dataclasses.replace(config, command_timeout_s=self.command_timeout_s)
        self.rig = Rig(config, mock_config)
        self.bridge = self.rig.bridge
        self.period_s = 1.0 / self.rig.config.loop_rate_hz
        plane_params = (self.rig.mock.physics.plane_params if self.rig.mock is not None
                        else {p: PlaneParams() for p in PLANES})
        self.supervisor = BalanceSupervisor(declare_supervisor(self.balance_node,
                                                               plane_params))
        self.estimator = CopEstimator(declare_estimator(self.cop_node))

        # adapters
        self.gate = CoreGate()
        self.handoff = HandOff(self.handoff_capacity)
        self.bridge_pub = BridgePublisher(self.bridge_node)
        self.cop_pub = CopPublisher(self.cop_node)
        self.sup_pub = SupervisorPublisher(self.balance_node)
        self.truth_pub = TruthPublisher(self.mock_node) if self.mock_node else None
        self.diagnostics = Diagnostics(self)
        self.run_info_pub = self.create_publisher(String, 'run_info', LATCHED_QOS)
        self.balance_node.add_on_set_parameters_callback(
            gains_callback(self.gate, lambda: self.supervisor))
        self.cop_node.add_on_set_parameters_callback(self._on_estimator_parameters)
        self.bridge_node.create_service(Trigger, '~/tare', lambda _q, r: tare(
            self.gate, self.bridge, r))
        self.bridge_node.create_service(Trigger, '~/reset', trigger(
            self.gate, self._reset_bridge, 'reset requested'))
        self.balance_node.create_service(Trigger, '~/start', trigger(
            self.gate, lambda: self.supervisor.start(), 'started'))
        self.balance_node.create_service(Trigger, '~/stop', trigger(
            self.gate, self._stop, 'stopped: zero torque, latched until ~/reset'))
        self.balance_node.create_service(Trigger, '~/reset', trigger(
            self.gate, self._reset, 'reset: INIT (HOLD once the inputs are valid)'))
        self.bridge_node.create_subscription(JointState, 'joint_commands',
                                             self._on_joint_commands, SENSOR_QOS, raw=True)
        self.create_timer(1.0, self._publish_diagnostics)

        # cycle state
        self.latency = WindowStats()
        self.outside_commands = 0
        self._own_stamps: collections.deque[int] = collections.deque(maxlen=OWN_STAMPS)
        self._own_set: set[int] = set()
        self._next_publish_s = -math.inf
        self._bridge_reset_until = -math.inf
        self._out: Any = None
        self._cmd: Any = None
        self._est: Any = None
        self._published_transitions = 0
        self.sniffer = (FrameSniffer([self.rig.channel_of(b) for b in
                                      self.rig.config.layout.buses])
                        if self.bus_log and self.rig.mock is not None else None)
        self.loop = DeadlineLoop(self._cycle, self.period_s, name='suite-cycle',
                                 realtime_priority=self.realtime_priority,
                                 before=lambda: self.bridge.open(time.monotonic()),
                                 after=self._shutdown)
        self.drainer = Drainer(self.handoff, self._publish, name='suite-publish')

    @property
    def nodes(self) -> list[Node]:
        """Every node of the suite (this one first)."""
        return [n for n in (self, self.bridge_node, self.cop_node, self.balance_node,
                            self.mock_node) if n is not None]

    # -- life cycle -----------------------------------------------------------------------

    def start(self) -> None:
        """Publish run_info, start the publisher and the cycle threads."""
        self.run_info_pub.publish(json_string(self.sup_pub.types, self.run_info()))
        sys.setswitchinterval(self.switch_interval_us * 1e-6)
        self.gate.attached = True
        self.drainer.start()
        self.loop.start()
        self.get_logger().info(
            f'composed cycle at {1 / self.period_s:.0f} Hz ({self.loop.granted}); topics at '
            f'{self.publish_rate_hz:.0f} Hz; buses '
            f'{[f"{b.interface}/{b.channel}" for b in self.rig.config.layout.buses]}'
            + (f'; mock robot in-process (scenario {self.scenario or "from file"})'
               if self.rig.mock else ''))

    def stop(self) -> None:
        """Stop the cycle (the bridge's zero-torque shutdown cycles), publisher, buses."""
        self.loop.stop()
        self.gate.attached = False
        self.drainer.stop()
        self.rig.close()
        if self.sniffer is not None:
            self.sniffer.drain()
            self._write_bus_log()
            self.sniffer.close()
        d = self.bridge.diagnostics()
        self.get_logger().info(
            f'stopped: {self.loop.cycles} cycles, {self.loop.overruns} overruns; shutdown '
            f'sent {d.shutdown_frames_sent} zero-torque frames'
            + (f' ({d.shutdown_error})' if d.shutdown_error else ''))

    def run_info(self) -> dict[str, Any]:
        """The run description published once on run_info."""
        from importlib.metadata import PackageNotFoundError, version

        try:
            package_version = version('biped_balance')
        except PackageNotFoundError:
            package_version = 'unknown'
        laws = {p: {k: float(getattr(self.supervisor.laws[p], k))
                    for k in ('kd', 'kp', 'kf', 'pd_m', 'dalpha_rad')}
                | {'kind': str(self.supervisor.laws[p].kind.value)} for p in PLANES}
        return {'mode': 'composed', 'scenario': self.scenario, 'mock': self.rig.mock is not None,
                'gains': laws, 'loop_rate_hz': 1 / self.period_s,
                'publish_rate_hz': self.publish_rate_hz, 'version': package_version,
                'bridge_config': self.rig.config.source,
                'zero_offset_rad': [e.zero_offset_rad for e in self.rig.config.encoders]}

    # -- the cycle thread -----------------------------------------------------------------

    def _cycle(self, now_s: float) -> None:
        self.gate.run_pending()
        bridge = self.bridge
        resetting = now_s < self._bridge_reset_until
        if resetting and bridge.latched_fault:
            bridge.reset_faults()
        self.rig.mock_cycle(now_s)
        out = bridge.cycle(now_s)
        lw, rw = out.left_wrench, out.right_wrench
        est = self.estimator.update(out.stamp_s, (lw.force[2], lw.torque[0], lw.torque[1]),
                                    (rw.force[2], rw.torque[0], rw.torque[1]))
        js = out.joint_state
        cmd = self.supervisor.update(now_s, supervisor_inputs(
            out.stamp_s, js.name, js.position, js.velocity, est,
            self.rig.config.cell_names, out.load_cells.data, out.sensors_valid,
            upstream_faults(out.faults)))
        if cmd.enabled:
            bridge.set_command(cmd.stamp_s, cmd.joint_names, cmd.effort_nm)
        elif resetting:  # a valid zero command lets the bridge clear its latch
            bridge.set_command(cmd.stamp_s, cmd.joint_names, [0.0] * len(cmd.joint_names))
        else:
            bridge.clear_command()
        self.latency.add((time.monotonic() - now_s) * 1e6)
        self._out, self._est, self._cmd = out, est, cmd
        if now_s >= self._next_publish_s:
            self._next_publish_s = max(self._next_publish_s + 1.0 / self.publish_rate_hz,
                                       now_s - self.period_s)
            truth = self.rig.mock.truth() if self.rig.mock is not None else None
            self.handoff.put((out, est, cmd, truth))

    def _shutdown(self) -> None:
        shutdown_cycles(self.bridge, self.period_s)

    def _stop(self) -> None:
        self.supervisor.stop('estop requested (~/stop)', time.monotonic())
        self.bridge.clear_command()  # this very cycle's D/A frames already carry zero

    def _reset(self) -> str | None:
        reason = self.supervisor.reset()
        if reason is None:
            self._reset_bridge()
        return reason

    def _reset_bridge(self) -> None:
        self._bridge_reset_until = time.monotonic() + BRIDGE_RESET_WINDOW_S

    # -- publisher thread -----------------------------------------------------------------

    def _publish(self, item: tuple) -> None:
        out, est, cmd, truth = item
        self.bridge_pub.publish(out)
        self.cop_pub.publish(est)
        self._remember(cmd.stamp_s)
        self.sup_pub.publish_command(cmd)
        if truth is not None and self.truth_pub is not None:
            self.truth_pub.publish(out.stamp_s, truth)
        self._publish_transitions()

    def _publish_transitions(self) -> None:
        tr = self.supervisor.transitions
        while self._published_transitions < len(tr):
            self.sup_pub.publish_transition(*tr[self._published_transitions])
            self._published_transitions += 1

    def _remember(self, stamp_s: float) -> None:
        sec, nanosec = split_stamp(stamp_s)
        key = sec * 1_000_000_000 + nanosec
        own = self._own_stamps
        if len(own) == own.maxlen:
            self._own_set.discard(own[0])
        own.append(key)
        self._own_set.add(key)

    # -- executor thread ------------------------------------------------------------------

    def _on_joint_commands(self, data: bytes) -> None:
        """Count joint_commands not published by this suite: they are ignored (DESIGN §6)."""
        try:
            key = raw_stamp_ns(data)
        except Exception:  # a malformed message is an outside one too
            key = -1
        if key not in self._own_set:
            self.outside_commands += 1
            if self.outside_commands in (1, 10, 100, 1000) or self.outside_commands % 10000 == 0:
                self.get_logger().warning(
                    f'ignored {self.outside_commands} joint_commands from outside the process '
                    '(composed mode: only the in-process balance core commands torque)')

    def _on_parameters(self, params: list) -> Any:
        reason = finite_refusal(params)
        if reason:
            return refuse(reason)
        for p in params:
            if p.name == 'publish_rate_hz':
                self.publish_rate_hz = float(p.value)
        return accept()

    def _on_estimator_parameters(self, params: list) -> Any:
        def apply() -> str | None:
            reason, config = estimator_refusal(self.estimator.config, params)
            if reason is None and config is not self.estimator.config:
                self.estimator = CopEstimator(config)
            return reason

        reason = self.gate.call(apply)
        return refuse(reason) if reason else accept()

    def _publish_diagnostics(self) -> None:
        self._publish_transitions()
        try:
            statuses = self.gate.call(self._statuses)
        except TimeoutError as exc:
            statuses = [DiagnosticData(f'{self.get_fully_qualified_name()}: cycle', 2,
                                       f'cycle thread not answering: {exc}')]
        if self.sniffer is not None:
            self.sniffer.drain()
        self.diagnostics.publish(time.monotonic(), statuses)

    def _statuses(self) -> list[DiagnosticData]:
        """Every status (runs in the cycle thread: the cores are not shared)."""
        _, lat_mean, lat_p99, lat_max = self.latency.summary()
        values = (*loop_values(self.loop), ('sample_to_command_mean_us', lat_mean),
                  ('sample_to_command_p99_us', lat_p99), ('sample_to_command_max_us', lat_max),
                  ('dac_write', 'next cycle (one period after the sample)'),
                  ('handoff_dropped', self.handoff.dropped),
                  ('handoff_queued', len(self.handoff)),
                  ('publish_errors', self.drainer.errors),
                  ('last_publish_error', self.drainer.last_error),
                  ('outside_joint_commands_ignored', self.outside_commands),
                  ('publish_rate_hz', self.publish_rate_hz),
                  ('executor', self.get_parameter('executor').value))
        faults = () if self.loop.error is None else (f'cycle stopped: {self.loop.error}',)
        warn = ('hand-off drops',) if self.handoff.dropped else ()
        ns = self.get_fully_qualified_name()
        out = [DiagnosticData(f'{ns}: cycle', level_of(faults, warn),
                              faults[0] if faults else ('ok' if not warn else warn[0]),
                              values=values),
               bridge_status(f'{self.bridge_node.get_fully_qualified_name()}: bridge',
                             self.bridge, self._out),
               estimate_status(f'{self.cop_node.get_fully_qualified_name()}: cop', self._est),
               supervisor_status(f'{self.balance_node.get_fully_qualified_name()}: balance',
                                 self.supervisor, self._cmd)]
        if self.rig.mock is not None:
            out.append(mock_status(f'{self.mock_node.get_fully_qualified_name()}: mock',
                                   self.rig.mock))
        return out

    def _write_bus_log(self) -> None:
        layout = self.rig.config.layout
        codec = FrameCodec(layout.codec.database, layout.codec.message_names)  # own counters
        rows = []
        for m in self.sniffer.frames:
            decoded = codec.decode(m)
            name, signals = ((decoded.name, dict(decoded.signals)) if decoded is not None
                             else ('?', {}))
            rows.append({'t': m.timestamp, 'id': m.arbitration_id, 'name': name,
                         'data': m.data.hex(), 'signals': signals})
        Path(self.bus_log).write_text(json.dumps(rows, indent=1))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `balance_suite` executable."""
    def make(context: Any) -> list[Node]:
        return BalanceSuite(context=context).nodes

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())

