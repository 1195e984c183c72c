"""balance_suite: bridge, estimator, balance (and mock) in one process, one real-time cycle.

One thread steps the robot's `ControlCycle` (biped_balance.loop, docs/cycle.md) against
absolute monotonic deadlines:

    (simulated boards) -> BridgeCore.receive -> CopEstimator.update -> controller_faults
    -> BalanceSupervisor.update -> CommandHandover (set / clear, the reset protocol)
    -> BridgeCore.transmit

built by `build_cycle` from the `CycleSpec` of the nodes' parameters (`suite_spec`). A
sample's command goes out in the sample's own period (`sample_to_command` is measured from
the bus read to the D/A write). The nodes' topics,
parameters, services and /diagnostics are served off the critical path: the cycle hands
plain data to a bounded queue (a full queue drops and counts) drained by a publisher
thread; an executor spins in a third thread;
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
from std_srvs.srv import Trigger

from balance_controller.messages import (
    TOPICS,
    DiagnosticData,
    diagnostic_array,
    json_string,
    json_text,
    rosbags_types,
    split_stamp,
)
from balance_controller.nodes.balance_node import (
    declare_supervisor,
    gains_callback,
    supervisor_status,
    trigger,
)
from balance_controller.nodes.common import (
    SENSOR_QOS,
    BusWatch,
    CoreGate,
    DeadlineLoop,
    Diagnostics,
    Drainer,
    HandOff,
    RateGate,
    WindowStats,
    accept,
    create_publishers,
    declare,
    declare_realtime,
    executor_kind,
    freeze_heap,
    level_of,
    log_dds_environment,
    log_transition,
    loop_values,
    refuse,
    run_standalone,
    settable,
)
from balance_controller.nodes.cop_estimator_node import (
    declare_estimator,
    estimate_status,
    estimator_refusal,
)
from balance_controller.supervisor import PLANES
from biped_balance.lockstep.runner import _Messages, package_version
from biped_balance.lockstep.scenarios import RunSpec, builtin_scenario
from biped_balance.loop import CycleRecord, build_cycle, core_defaults, load_bridge, suite_spec
from biped_balance.recording import BagWriter, stamp_ns_of
from hardware_bridge.codec.frames import FrameCodec
from hardware_bridge.nodes.bridge_node import (
    bridge_status,
    declare_bridge,
    raw_stamp_ns,
    shutdown_cycles,
    stopped_line,
    watch_buses,
)
from hardware_bridge.nodes.mock_node import mock_status

#: Own joint_commands stamps remembered to tell them from an outside publisher's.
OWN_STAMPS = 8192


#: The 1 kHz topics of one cycle, in the order `_Messages` encodes them.
CYCLE_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
                'left_foot/cop', 'right_foot/cop', 'joint_commands',
                'mock/truth/joint_states', 'mock/truth/cop', 'mock/truth/ground',
                'mock/truth/push')
#: The node that publishes each topic in the suite.
PUBLISHER_NODE = {'joint_states': 'hardware_bridge', 'left_foot/wrench': 'hardware_bridge',
                  'right_foot/wrench': 'hardware_bridge', 'load_cells': 'hardware_bridge',
                  'cop': 'cop_estimator', 'left_foot/cop': 'cop_estimator',
                  'right_foot/cop': 'cop_estimator', 'joint_commands': 'balance',
                  'balance/state': 'balance', 'run_info': 'balance_suite'}


class FrameSniffer:
    """A third bus on each virtual channel of a rig, like candump: the last frames on it.

    Args:
        channels: the python-can virtual channels.
        codec: decodes the frames (its own counters).
        code_signals: the D/A code signals (a frame with one non-zero commands torque).
        keep: frames kept.
    """

    def __init__(self, channels: Sequence[str], codec: FrameCodec, code_signals: Sequence[str],
                 keep: int = 64) -> None:
        self.buses = [can.Bus(interface='virtual', channel=c, fd=True) for c in channels]
        self.frames: collections.deque[can.Message] = collections.deque(maxlen=keep)
        self.codec = codec
        self.code_signals = frozenset(code_signals)
        self.torque_frames = 0  # D/A command frames with a non-zero code seen

    def drain(self) -> None:
        """Move what the buses received into `frames` (the latest kept)."""
        for b in self.buses:
            while (m := b.recv(timeout=0.0)) is not None:
                self.frames.append(m)
                d = self.codec.decode(m)
                if d is not None and any(d.signals.get(k) for k in self.code_signals):
                    self.torque_frames += 1

    def close(self) -> None:
        """Shut the buses down."""
        for b in self.buses:
            b.shutdown()


class BalanceSuite(Node):
    """The composed suite: node `balance_suite` plus hardware_bridge, cop_estimator, balance.

    With `mock: true` the run is a lockstep scenario (biped_balance.lockstep.scenarios:
    environment, faults, gains, hold time) played in real time: the mock, its calibration
    of the bridge and the estimator's geometry are set up as the lockstep runner does.

    Args:
        context: the rclpy context.
        parameter_overrides: parameters of the `balance_suite` node (tests).
        run_spec: the lockstep run to simulate instead of the `scenario` parameter (tests:
            fault injection); implies the mock.
        node_overrides: parameter overrides per hosted node name ('balance', ...).
    """

    def __init__(self, *, context: Any = None, parameter_overrides: list | None = None,
                 run_spec: RunSpec | None = None,
                 node_overrides: dict[str, list] | None = None) -> None:
        super().__init__('balance_suite', context=context,
                         parameter_overrides=parameter_overrides)
        node_overrides = node_overrides or {}
        rate_hz = declare(self, 'publish_rate_hz', 1000.0, 'rate of every 1 kHz topic '
                          '(decimated cycles)', 'Hz', 1.0, 1000.0)
        self.mock_enabled = declare(self, 'mock', False, 'simulate: the mock robot on a '
                                    'private virtual bus in this process', read_only=True)
        self.scenario = declare(self, 'scenario', 'pilot-slope', 'with mock: the lockstep '
                                'scenario (pilot-slope, gc-vs-nogc, frontal-slope, push, ...; '
                                'its first run)', read_only=True)
        self.record_dir = declare(self, 'record_dir', '', "record an MCAP bag in a new "
                                  "directory under this one ('' = off)", read_only=True)
        self.mock_after_write = declare(
            self, 'mock_after_write', False, "with mock: run the simulated boards right after "
            "the D/A write (their frames wait on the bus through the sleep, read at the next "
            "cycle's start, as the real boards' are) instead of just before the read",
            read_only=True)
        self.realtime = declare_realtime(self)  # the cycle loop's keywords
        self.handoff_capacity = declare(self, 'handoff_capacity', 256, 'hand-off queue '
                                        'length (cycles)', '', 1, 100000, read_only=True)
        self.bus_log = declare(self, 'bus_log', '', "test aid: with the mock, write the "
                               "last frames seen on the virtual bus at exit (JSON) ('' = off)",
                               read_only=True)
        self.switch_interval_us = declare(
            self, 'gil_switch_interval_us', 5000.0, "Python's thread switch interval "
            '(sys.setswitchinterval): how long another thread may hold the GIL before the '
            'cycle thread gets it (Python default 5000)', 'µs', 10.0, 5000.0, read_only=True)
        executor_kind(self)
        self.rate = RateGate(rate_hz, 0.001)  # the period once the layout is loaded
        self.add_on_set_parameters_callback(settable(self.rate, {'publish_rate_hz': 'rate_hz'}))
        log_dds_environment(self)

        ctx = context
        self.bridge_node = Node('hardware_bridge', context=ctx,
                                parameter_overrides=node_overrides.get('hardware_bridge'))
        self.cop_node = Node('cop_estimator', context=ctx,
                             parameter_overrides=node_overrides.get('cop_estimator'))
        self.balance_node = Node('balance', context=ctx,
                                 parameter_overrides=node_overrides.get('balance'))
        if run_spec is None and self.mock_enabled:
            run_spec = builtin_scenario(self.scenario).runs[0]
        self.run_spec = run_spec
        self.mock_node = Node('mock_hardware', context=ctx) if run_spec is not None else None

        # cores: the cycle of the parameters (defaults from the bridge file and the run)
        self.command_timeout_s = declare(
            self.bridge_node, 'composed_command_timeout_s', 0.05, 'command age limit in '
            "composed mode (0 = the bridge file's command_timeout_s): the command comes from "
            'this thread, so its age is the thread\'s own scheduling gap; the D/A board '
            'watchdog guards a dead process', 's', 0.0, 1.0, read_only=True)
        bridge_params = declare_bridge(self.bridge_node)
        defaults = core_defaults(load_bridge(bridge_params['config_file'], bridge_params[
            'interface'], bridge_params['channel']), run_spec)
        self.cycle_spec = suite_spec(
            bridge_params, run_spec,
            supervisor=declare_supervisor(self.balance_node, defaults.plane_params,
                                          defaults.laws, defaults.options),
            estimator=declare_estimator(self.cop_node, defaults.estimator),
            command_timeout_s=self.command_timeout_s, boards_after_write=self.mock_after_write)
        self.cycle, self.rig = build_cycle(self.cycle_spec, clock=time.monotonic)
        self.cycle.after_write = self._written
        self.period_s = self.cycle.period_s

        # adapters
        self.gate = CoreGate()
        self.handoff = HandOff(self.handoff_capacity)
        from rosbags.typesys import Stores, get_typestore

        self.bag_types = rosbags_types(get_typestore(Stores.ROS2_JAZZY))
        self.encode = _Messages(True, self.bag_types, self.bridge.joint_names,
                                self.rig.config.cell_names)
        self.pubs = self._make_publishers()
        self._handles = {name: self.pubs[name].handle for name in CYCLE_TOPICS
                         if name in self.pubs}
        self.diagnostics = Diagnostics(self)
        self.bag: BagWriter | None = None
        self.balance_node.add_on_set_parameters_callback(
            gains_callback(self.gate, lambda: self.supervisor))
        self.cop_node.add_on_set_parameters_callback(self._on_estimator_parameters)
        cycle = self.cycle
        self.bridge_node.create_service(Trigger, '~/tare', trigger(
            self.gate, cycle.tare, 'tare started'))
        self.bridge_node.create_service(Trigger, '~/reset', trigger(
            self.gate, cycle.reset_bridge, 'reset requested'))
        self.balance_node.create_service(Trigger, '~/start', trigger(
            self.gate, cycle.start, 'started'))
        self.balance_node.create_service(Trigger, '~/stop', trigger(
            self.gate, self._stop, 'stopped: zero torque, latched until ~/reset'))
        self.balance_node.create_service(Trigger, '~/reset', trigger(
            self.gate, cycle.reset, 'reset: INIT (HOLD once the inputs are valid)'))
        # Outside joint_commands are counted by a subscription made once another publisher
        # is on the graph (checked at 10 Hz): a standing one would take the suite's own
        # 1 kHz commands through the executor for nothing (5 % of a core measured here).
        self._commands_subscription: Any = None
        self._remember_own = False
        self.create_timer(0.1, self._watch_joint_commands)
        self.create_timer(1.0, self._publish_diagnostics)

        # cycle state
        self.latency = WindowStats()
        self.outside_commands = 0
        self._own_stamps: collections.deque[int] = collections.deque(maxlen=OWN_STAMPS)
        self._own_set: set[int] = set()
        self.rate.period_s = self.period_s
        self._out: Any = None
        self._cmd: Any = None
        self._est: Any = None
        self._published_transitions = 0
        self._cell_positions = (self.rig.mock.physics.cell_positions_m
                                if self.rig.mock is not None else ())
        layout = self.rig.config.layout
        self.sniffer = (FrameSniffer([self.rig.channel_of(b) for b in layout.buses],
                                     FrameCodec(layout.codec.database,
                                                layout.codec.message_names),
                                     self.rig.config.dac_signals)
                        if self.bus_log and self.rig.mock is not None else None)
        self.loop = DeadlineLoop(self._cycle, self.period_s, name='suite-cycle',
                                 **self.realtime,
                                 before=lambda: self.cycle.open(time.monotonic()),
                                 after=self._shutdown)
        self.drainer = Drainer(self.handoff, self._publish, name='suite-publish')
        self.bus_watch = BusWatch(self.get_logger(), self.rig.bus_labels())

    @property
    def bridge(self) -> Any:
        """The cycle's BridgeCore."""
        return self.cycle.bridge

    @property
    def supervisor(self) -> Any:
        """The cycle's BalanceSupervisor."""
        return self.cycle.supervisor

    @property
    def estimator(self) -> Any:
        """The cycle's CopEstimator."""
        return self.cycle.estimator

    def _make_publishers(self) -> dict[str, Any]:
        """A publisher per topic on the node that owns it (serialised bytes are published)."""
        from balance_controller.messages import ros_types

        self.ros_types = ros_types()
        nodes = {'hardware_bridge': self.bridge_node, 'cop_estimator': self.cop_node,
                 'balance': self.balance_node, 'balance_suite': self,
                 'mock_hardware': self.mock_node}
        owner = dict(PUBLISHER_NODE)
        if self.mock_node is not None:
            owner.update(dict.fromkeys(CYCLE_TOPICS[8:], 'mock_hardware'))
        pubs: dict[str, Any] = {}
        for node_name in set(owner.values()):
            pubs.update(create_publishers(nodes[node_name], [
                t for t, n in owner.items() if n == node_name]))
        return pubs

    @property
    def nodes(self) -> list[Node]:
        """Every node of the suite (this one first)."""
        return [n for n in (self, self.bridge_node, self.cop_node, self.balance_node,
                            self.mock_node) if n is not None]

    # -- life cycle -----------------------------------------------------------------------

    def start(self) -> None:
        """Publish run_info, start the publisher and the cycle threads."""
        info = self.run_info()
        self.pubs['run_info'].publish(json_string(self.ros_types, info))
        if self.record_dir:
            self._open_bag(info)
        sys.setswitchinterval(self.switch_interval_us * 1e-6)
        freeze_heap()
        self.gate.attached = True
        self.drainer.start()
        self.loop.start()
        watch_buses(self.gate, self.bridge, self.bus_watch)
        self.get_logger().info(
            f'composed cycle at {1 / self.period_s:.0f} Hz ({self.loop.granted}); topics at '
            f'{self.rate.rate_hz:.0f} Hz; buses '
            f'{[self.rig.bus_label(b) for b in self.rig.config.layout.buses]}'
            + (f'; mock robot in-process (scenario {self.scenario or "from file"}, boards '
               f'{"after the D/A write" if self.mock_after_write else "before the read"})'
               if self.rig.mock else ''))

    def stop(self) -> None:
        """Stop the cycle (the bridge's zero-torque shutdown cycles), publisher, buses."""
        self.loop.stop()
        self.gate.attached = False
        self.drainer.stop()
        if self.bag is not None:
            self._publish_transitions()
            self.bag.close()
            self.get_logger().info(f'bag written: {self.bag.path}')
        self.cycle.close()
        if self.sniffer is not None:
            self.sniffer.drain()
            self._write_bus_log()
            self.sniffer.close()
        self.get_logger().info(stopped_line(self.loop, self.bridge))

    def run_info(self) -> dict[str, Any]:
        """The run description published once on run_info (and the bag's custom_data)."""
        spec = self.run_spec
        laws = {p: {'law': str(self.supervisor.laws[p].kind.value)}
                | {k: float(getattr(self.supervisor.laws[p], k))
                   for k in ('kd', 'kp', 'kf', 'pd_m', 'dalpha_rad')} for p in PLANES}
        cfg = self.rig.config
        return {
            'mode': 'composed', 'scenario_run': spec.name if spec else '',
            'description': spec.description if spec else 'robot (no mock)',
            'package_version': package_version(), 'tick_s': self.period_s,
            'laws': laws, 'hold_duration_s': self.supervisor.config.hold_duration_s,
            'environment': spec.mock_scenario() if spec else {},
            'faults': dict(spec.faults) if spec else {},
            'model': {p: dataclasses.asdict(self.supervisor.config.params(p)) for p in PLANES},
            'calibration': {
                'joint_names': list(cfg.joint_names),
                'encoder_zero_offset_rad': [e.zero_offset_rad for e in cfg.encoders],
                'cell_names': list(cfg.cell_names),
                'cell_offset_counts': list(cfg.load_cells.offset_counts),
                'cell_newtons_per_count': list(cfg.load_cells.newtons_per_count)},
            'bridge': {'source': cfg.source, 'command_timeout_s': cfg.command_timeout_s,
                       'buses': [f'{b.interface}/{b.channel}' for b in cfg.layout.buses]},
            'publish_rate_hz': self.rate.rate_hz,
        }

    def _open_bag(self, info: dict[str, Any]) -> None:
        stamp = time.strftime('%Y%m%d-%H%M%S', time.gmtime())
        name = f'{self.run_spec.name if self.run_spec else "robot"}-{stamp}'
        self.bag = BagWriter(Path(self.record_dir) / name,
                             custom_data={'biped_balance.run_info': json_text(info)})
        self.bag.open()
        for spec in TOPICS:
            if spec.name in self.pubs or spec.name == '/diagnostics':
                self.bag.add_topic(spec.name)
        self.bag.write('run_info', json_string(self.bag_types, info),
                       stamp_ns_of(time.monotonic()))

    # -- the cycle thread -----------------------------------------------------------------

    def _cycle(self, now_s: float) -> None:
        self.gate.run_pending()  # the requests that touch the cores, between two periods
        self.cycle.step(now_s)  # -> _written after its D/A write

    def _written(self, rec: CycleRecord) -> None:
        """After the cycle's D/A write: latency, and the sample to the publisher thread."""
        self.latency.add((time.monotonic() - rec.read_s) * 1e6)
        self._out, self._est, self._cmd = rec.out, rec.est, rec.cmd
        if self.rate.due(rec.now_s):
            self.handoff.put((rec.out, rec.est, rec.cmd, self._truth(rec.now_s)))

    def _truth(self, now_s: float) -> tuple | None:
        """The mock's truth of this cycle as plain values (messages built off the cycle)."""
        mock = self.rig.mock
        if mock is None:
            return None
        ph = mock.physics
        sc = mock.scenario
        t = mock.time_s
        return (ph.joint_angles_rad(), ph.joint_velocities_radps(), tuple(ph.cell_forces_n),
                (sc.ground_roll(t), sc.ground_pitch(t)),
                (sc.push_x(t), sc.push_y(t), sc.push_z(t)))

    def _shutdown(self) -> None:
        shutdown_cycles(self.bridge, self.period_s)

    def _stop(self) -> None:
        self.cycle.stop('estop requested (~/stop)', time.monotonic())

    # -- publisher thread -----------------------------------------------------------------

    def _publish(self, item: tuple) -> None:
        """Serialise one cycle once (CDR bytes), publish every topic, append to the bag."""
        if item[0] == 'diagnostics':
            self.bag.write('/diagnostics', item[2], item[1])
            return
        out, est, cmd, truth = item
        ns = stamp_ns_of(out.stamp_s)
        enc = self.encode
        items = [*zip(CYCLE_TOPICS, (*enc.bridge(ns, out), *enc.cop(ns, est),
                                     enc.command(stamp_ns_of(cmd.stamp_s), cmd.effort_nm)),
                      strict=False)]
        if truth is not None:
            q, v, forces, ground, push = truth
            total = sum(forces)
            pos = self._cell_positions
            cop = ((sum(f * p[0] for f, p in zip(forces, pos, strict=True)) / total,
                    sum(f * p[1] for f, p in zip(forces, pos, strict=True)) / total)
                   if total > 1e-6 else (math.nan, math.nan))
            items += zip(CYCLE_TOPICS[8:], enc.truth(ns, q, v, cop, ground, push),
                         strict=True)
        if self._remember_own:
            self._remember(cmd.stamp_s)
        # rclpy's Publisher.publish(bytes) is this plus type checks; kept: the handle's
        # context, which holds off its destruction while in use
        handles = self._handles
        for name, data in items:
            h = handles[name]
            with h:
                h.publish_raw(data)
        if self.bag is not None:
            self.bag.write_many(ns, items)
        self._publish_transitions()

    def _publish_transitions(self) -> None:
        tr = self.supervisor.transitions
        while self._published_transitions < len(tr):
            t, state, reason = tr[self._published_transitions]
            obj = {'t': t, 'state': str(state), 'reason': reason}
            self.pubs['balance/state'].publish(json_string(self.ros_types, obj))
            log_transition(self.get_logger(), t, state, reason)
            if self.bag is not None:
                self.bag.write('balance/state', json_string(self.bag_types, obj),
                               stamp_ns_of(time.monotonic()))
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

    def _watch_joint_commands(self) -> None:
        """Subscribe to joint_commands once a publisher other than the suite's appears."""
        if self._commands_subscription is not None:
            return
        topic = self.pubs['joint_commands'].topic_name  # resolved and remapped
        if self.bridge_node.count_publishers(topic) > 1:
            self._remember_own = True  # before: every own message it receives is known
            self._commands_subscription = self.bridge_node.create_subscription(
                JointState, topic, self._on_joint_commands, SENSOR_QOS, raw=True)
            self.get_logger().info(f'another publisher on {topic}: its messages are '
                                   'ignored and counted (composed mode)')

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

    def _on_estimator_parameters(self, params: list) -> Any:
        def apply() -> str | None:
            reason, config = estimator_refusal(self.estimator.config, params)
            if reason is None:
                reason = self.cycle.set_estimator_config(config)
            return reason

        reason = self.gate.call(apply)
        return refuse(reason) if reason else accept()

    def _publish_diagnostics(self) -> None:
        # The rings of the cycle's statistics are read here (lock-free readers: numpy
        # percentiles, ~0.1 ms each); only the cores' snapshots run in the cycle thread.
        # Between the steps the GIL is offered (sleep(0): 50-100 µs of wall time, the timer
        # slack, no CPU): a cycle thread waking meanwhile starts at once instead of waiting
        # for this thread's switch interval (5 ms). Not in the 1 kHz publisher: there the
        # gap would push its work towards the next deadline.
        timing = self._timing_values()
        time.sleep(0)
        try:
            statuses = self.gate.call(lambda: self._statuses(timing))
        except TimeoutError as exc:
            statuses = [DiagnosticData(f'{self.get_fully_qualified_name()}: cycle', 2,
                                       f'cycle thread not answering: {exc}')]
        watch_buses(self.gate, self.bridge, self.bus_watch)
        if self.sniffer is not None:
            self.sniffer.drain()
        now = time.monotonic()
        time.sleep(0)
        self.diagnostics.publish(now, statuses)
        time.sleep(0)
        if self.bag is not None:  # the publisher thread owns the bag: hand it over
            msg = diagnostic_array(self.bag_types, now, statuses)
            self.handoff.put(('diagnostics', stamp_ns_of(now), msg))

    def _timing_values(self) -> tuple[tuple[str, Any], ...]:
        """The cycle's timing over the last window (any thread: the rings are lock-free)."""
        _, lat_mean, lat_p99, lat_max = self.latency.summary()
        time.sleep(0)  # offer the GIL to the cycle thread (see _publish_diagnostics)
        return (*loop_values(self.loop), ('sample_to_command_mean_us', lat_mean),
                ('sample_to_command_p99_us', lat_p99), ('sample_to_command_max_us', lat_max))

    def _statuses(self, timing: tuple[tuple[str, Any], ...]) -> list[DiagnosticData]:
        """Every status (runs in the cycle thread: the cores are not shared)."""
        values = (*timing,
                  ('dac_write', 'same cycle (bus read -> D/A write of its command)'),
                  ('handoff_dropped', self.handoff.dropped),
                  ('handoff_queued', len(self.handoff)),
                  ('publish_errors', self.drainer.errors),
                  ('last_publish_error', self.drainer.last_error),
                  ('outside_joint_commands_ignored', self.outside_commands),
                  ('publish_rate_hz', self.rate.rate_hz),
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
        rows = []
        for m in self.sniffer.frames:
            decoded = self.sniffer.codec.decode(m)
            name, signals = ((decoded.name, dict(decoded.signals)) if decoded is not None
                             else ('?', {}))
            rows.append({'t': m.timestamp, 'id': m.arbitration_id, 'name': name,
                         'data': m.data.hex(), 'signals': signals})
        Path(self.bus_log).write_text(json.dumps(
            {'frames': rows, 'torque_frames_seen': self.sniffer.torque_frames}, indent=1))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `balance_suite` executable."""
    def make(context: Any) -> list[Node]:
        return BalanceSuite(context=context).nodes

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())

