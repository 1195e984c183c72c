"""balance_suite: the ROS face of the composed cycle, which runs in a process of its own.

The robot's `ControlCycle` (biped_balance.loop, docs/cycle.md):

    (simulated boards) -> BridgeCore.receive -> CopEstimator.update -> controller_faults
    -> BalanceSupervisor.update -> CommandHandover (set / clear, the reset protocol)
    -> BridgeCore.transmit

runs in a child process that never imports rclpy (`biped_balance.loop.process_host`
hosting `biped_balance.loop.process.SuiteCycle`, built from the `CycleSpec` of the nodes'
parameters, `suite_spec`), with the real-time settings, against absolute monotonic
deadlines. rclpy holds the GIL inside a publish that Fast DDS may block for hundreds of
ms: nothing in this process can stall the cycle any more. This process is the face: the
nodes' parameters, services, topics, the bag and /diagnostics. It reads each period's
record from the shared ring (a face that falls behind loses records, counted as
`face_records_lost`; the cycle never waits), publishes every 1 kHz topic from it as raw
CDR, and sends the requests that touch the cores (services, gains, estimator parameters)
to the cycle, which answers with the cores' own accept or refusal. A sample's command
goes out in the sample's own period (`sample_to_command`: from the bus read to the D/A
write, measured in the cycle process). See docs/processes.md.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from balance_controller.control_law.constrained import MARGIN_LABELS
from balance_controller.nodes.balance_node import (
    declare_margin_decimation,
    declare_supervisor,
    gains_callback,
    supervisor_status,
    trigger,
)
from balance_controller.nodes.cop_estimator_node import (
    declare_estimator,
    estimate_status,
    estimator_refusal,
)
from balance_controller.supervisor import PLANES
from biped_balance.lockstep.runner import package_version
from biped_balance.lockstep.scenarios import RunSpec, load_scenario
from biped_balance.loop import core_defaults, load_bridge, suite_spec
from biped_balance.loop.ipc import RecordLayout
from biped_balance.loop.process import (
    STOP_REASON,
    CycleLink,
    RecordWindow,
    suite_process_spec,
)
from biped_balance.loop.process_host import CycleProcess
from biped_balance.nodes.face import CycleFace
from biped_balance.recording import (
    BagWriter,
    stamp_ns_of,
)
from biped_common.messages import (
    TOPICS,
    DiagnosticData,
    diagnostic_array,
    json_string,
    json_text,
    rosbags_types,
    split_stamp,
)
from biped_common.messages.cdr import CycleEncoders, Float64MultiArrayEncoder
from biped_common.nodes.dds import SENSOR_QOS, create_publishers, log_dds_environment
from biped_common.nodes.executors import executor_kind, run_standalone
from biped_common.nodes.handoff import CoreGate, RateGate
from biped_common.nodes.health import BusWatch, Diagnostics, level_of, log_transition
from biped_common.nodes.parameters import accept, declare, declare_realtime, refuse, settable
from biped_common.realtime import freeze_heap
from hardware_bridge.nodes.bridge_node import (
    bridge_status,
    declare_bridge,
    raw_stamp_ns,
)
from hardware_bridge.nodes.calibration import (
    CalibrationSaver,
    calibration_values,
    declare_calibration,
    load_calibration,
    stance_request,
)
from hardware_bridge.nodes.mock_node import mock_status

#: Own joint_commands stamps remembered to tell them from an outside publisher's.
OWN_STAMPS = 8192
#: A face that reads more due records than this at once is behind (starved of CPU): it
#: publishes only the newest this many and writes every one to the bag, so the recording
#: stays whole and the face catches up before the ring overwrites records it has not read.
PUBLISH_BACKLOG_RECORDS = 50


#: The 1 kHz topics of one cycle, in the order they are published.
CYCLE_TOPICS = ('joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
                'left_foot/cop', 'right_foot/cop', 'joint_commands',
                'mock/truth/joint_states', 'mock/truth/cop', 'mock/truth/ground',
                'mock/truth/push')
#: The node that publishes each topic in the suite.
PUBLISHER_NODE = {'joint_states': 'hardware_bridge', 'left_foot/wrench': 'hardware_bridge',
                  'right_foot/wrench': 'hardware_bridge', 'load_cells': 'hardware_bridge',
                  'cop': 'cop_estimator', 'left_foot/cop': 'cop_estimator',
                  'right_foot/cop': 'cop_estimator', 'joint_commands': 'balance',
                  'balance/state': 'balance', 'balance/margin': 'balance',
                  'run_info': 'balance_suite'}


class _NotStarted:
    """The cycle's health before `start()` (run_standalone reads `loop.error`)."""

    error = None


class RecordEncoder(CycleEncoders):
    """The CDR bytes of every 1 kHz topic of one period's record (the cycle process's).

    Args:
        joint_names: the bridge's joint order.
        cell_names: the bridge's load cells.
    """

    def __init__(self, joint_names: Sequence[str], cell_names: Sequence[str]) -> None:
        super().__init__(joint_names, cell_names)

    def batch(self, recs: np.ndarray, truth: bool) -> list[tuple[int, list[tuple[str, bytes]]]]:
        """(sample stamp ns, [(topic, CDR bytes)] in `CYCLE_TOPICS` order) of each record.

        The fields are taken out of the batch column by column (one numpy call each), then
        encoded record by record.
        """
        col = {name: recs[name].tolist() for name in self.FIELDS + (self.TRUTH if truth else ())}
        out = []
        for i, stamp in enumerate(col['sample_stamp_s']):
            ns = stamp_ns_of(stamp)
            cop, lcop, rcop = col['cop_m'][i], col['left_cop_m'][i], col['right_cop_m'][i]
            data = [
                self.joint_states.encode(ns, col['joint_position_rad'][i],
                                         col['joint_velocity_radps'][i],
                                         col['joint_effort_nm'][i]),
                self.left_wrench.encode(ns, col['left_force_n'][i], col['left_torque_nm'][i]),
                self.right_wrench.encode(ns, col['right_force_n'][i], col['right_torque_nm'][i]),
                self.load_cells.encode(col['load_cells_n'][i]),
                self.base_cop.encode(ns, *cop), self.left_cop.encode(ns, *lcop),
                self.right_cop.encode(ns, *rcop),
                self.joint_commands.encode(stamp_ns_of(col['command_stamp_s'][i]), (), (),
                                 col['command_effort_nm'][i])]
            if truth:
                b = self.base_cop
                data += [self.truth_joint_states.encode(ns, col['truth_position_rad'][i],
                                               col['truth_velocity_radps'][i]),
                         b.encode(ns, *col['truth_cop_m'][i], 0.0),
                         b.encode(ns, *col['truth_ground_rad'][i], 0.0),
                         b.encode(ns, *col['truth_push_n'][i])]
            out.append((ns, list(zip(CYCLE_TOPICS, data, strict=False))))
        return out

    FIELDS = ('sample_stamp_s', 'joint_position_rad', 'joint_velocity_radps', 'joint_effort_nm',
              'left_force_n', 'left_torque_nm', 'right_force_n', 'right_torque_nm',
              'load_cells_n', 'cop_m', 'left_cop_m', 'right_cop_m', 'command_stamp_s',
              'command_effort_nm')
    TRUTH = ('truth_position_rad', 'truth_velocity_radps', 'truth_cop_m', 'truth_ground_rad',
             'truth_push_n')


class BalanceSuite(CycleFace, Node):
    """The composed suite's face: node `balance_suite` plus hardware_bridge, cop_estimator, balance.

    The cycle runs in the cycle process `start()` launches (docs/processes.md); this
    object holds the nodes, their parameters, services, publishers, the bag and
    /diagnostics. With `mock: true` the run is a lockstep scenario
    (biped_balance.lockstep.scenarios: environment, faults, gains, hold time) played in
    real time: the mock, its calibration of the bridge and the estimator's geometry are set
    up in the cycle process as the lockstep runner does.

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
                                    'private virtual bus in the cycle process', read_only=True)
        self.scenario = declare(self, 'scenario', 'pilot-slope', 'with mock: the lockstep '
                                'scenario (pilot-slope, gc-vs-nogc, frontal-slope, push, ...; '
                                'its first run)', read_only=True)
        self.scenario_file = declare(self, 'scenario_file', '', "with mock: a scenario YAML "
                                     "overriding the scenario's runs (the lockstep CLI's "
                                     "--scenario-file format; '' = none)", read_only=True)
        self.record_dir = declare(self, 'record_dir', '', "record an MCAP bag in a new "
                                  "directory under this one ('' = off)", read_only=True)
        self.mock_after_write = declare(
            self, 'mock_after_write', False, "with mock: run the simulated boards right after "
            "the D/A write (their frames wait on the bus through the sleep, read at the next "
            "cycle's start, as the real boards' are) instead of just before the read",
            read_only=True)
        self.realtime = declare_realtime(self)  # the cycle process's DeadlineLoop
        self.handoff_capacity = declare(self, 'handoff_capacity', 4096, 'records the shared '
                                        'ring from the cycle process holds (cycles the face '
                                        'may fall behind before it loses records)', '', 2,
                                        100000, read_only=True)
        self.bus_log = declare(self, 'bus_log', '', "test aid: with the mock, write the "
                               "last frames seen on the virtual bus at exit (JSON) ('' = off)",
                               read_only=True)
        self.switch_interval_us = declare(
            self, 'gil_switch_interval_us', 5000.0, "Python's thread switch interval of this "
            '(the face\'s) process (sys.setswitchinterval; the cycle runs in its own process)',
            'µs', 10.0, 5000.0, read_only=True)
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
            run_spec = load_scenario(self.scenario, self.scenario_file or None).runs[0]
        self.run_spec = run_spec
        self.mock_node = Node('mock_hardware', context=ctx) if run_spec is not None else None

        # the cycle of the parameters (defaults from the bridge file and the run)
        self.command_timeout_s = declare(
            self.bridge_node, 'composed_command_timeout_s', 0.05, 'command age limit in '
            "composed mode (0 = the bridge file's command_timeout_s): the command comes from "
            'the same cycle, so its age is that cycle\'s own scheduling gap; the D/A board '
            'watchdog guards a dead process', 's', 0.0, 1.0, read_only=True)
        bridge_params = declare_bridge(self.bridge_node)
        self.bridge_config = load_bridge(bridge_params['config_file'],
                                         bridge_params['interface'], bridge_params['channel'])
        cal = declare_calibration(self.bridge_node)
        self.calibration_file = cal['file']
        self.calibration_save_file = cal['save_file'] or cal['file']
        # (a missing or malformed file stops here, the reason naming it; nothing is written)
        loaded = load_calibration(self.calibration_file, self.bridge_config.cell_names)
        self.saver: CalibrationSaver | None = None
        self._identification_seen: dict[str, Any] = {}
        defaults = core_defaults(self.bridge_config, run_spec)
        self.cycle_spec = suite_spec(
            bridge_params, run_spec,
            supervisor=declare_supervisor(self.balance_node, defaults.plane_params,
                                          defaults.laws, defaults.options),
            estimator=declare_estimator(self.cop_node, defaults.estimator),
            command_timeout_s=self.command_timeout_s, boards_after_write=self.mock_after_write,
            calibration=loaded)
        cfg = self.bridge_config
        self.joint_names = tuple(cfg.joint_names)
        self.process_spec = suite_process_spec(
            self.cycle_spec, n_joints=len(self.joint_names), n_cells=len(cfg.cell_names),
            realtime=self.realtime, bus_log=self.bus_log if run_spec is not None else '',
            slots=self.handoff_capacity)
        self.layout = RecordLayout(self.process_spec.layout().fields)
        self.period_s = self.process_spec.period_s
        self.rate.period_s = self.period_s
        self._estimator_config = self.cycle_spec.estimator

        # the face
        from rosbags.typesys import Stores, get_typestore

        self.bag_types = rosbags_types(get_typestore(Stores.ROS2_JAZZY))
        self.encode = RecordEncoder(self.joint_names, cfg.cell_names)
        self.pubs = self._make_publishers()
        self._handles = {name: self.pubs[name].handle for name in CYCLE_TOPICS
                         if name in self.pubs}
        # balance/margin: every margin_decimation-th record, whatever publish_rate_hz
        self.margin_decimation = declare_margin_decimation(self.balance_node)
        self._margin_handle = self.pubs['balance/margin'].handle
        self._margin_encoder = Float64MultiArrayEncoder(MARGIN_LABELS)
        self._margin_seen = 0
        self.diagnostics = Diagnostics(self)
        self.bag: BagWriter | None = None
        # gains: non-finite refused here, the rest answered by the cycle's supervisor
        self.balance_node.add_on_set_parameters_callback(
            gains_callback(lambda changes: self.ask('set_gains', changes)))
        self.cop_node.add_on_set_parameters_callback(self._on_estimator_parameters)
        now = CoreGate()  # not attached: a Trigger callback asks the cycle at once
        self.bridge_node.create_service(Trigger, '~/tare', trigger(
            now, lambda: self.ask('tare'), 'tare started'))
        self.bridge_node.create_service(Trigger, '~/reset', trigger(
            now, lambda: self.ask('reset_bridge'), 'reset requested'))
        self.bridge_node.create_service(Trigger, '~/calibrate_scale', trigger(
            now, self._calibrate_scale, 'stance started: keep the robot still; the outcome '
            'is on /diagnostics (calibration_status) and in the log'))
        self.bridge_node.create_service(Trigger, '~/clear_calibration_stances', trigger(
            now, lambda: self.ask('clear_stances'), 'stances cleared'))
        self.balance_node.create_service(Trigger, '~/start', trigger(
            now, lambda: self.ask('start'), 'started'))
        self.balance_node.create_service(Trigger, '~/stop', trigger(
            now, lambda: self.ask('stop', STOP_REASON),
            'stopped: zero torque, latched until ~/reset'))
        self.balance_node.create_service(Trigger, '~/reset', trigger(
            now, lambda: self.ask('reset'), 'reset: INIT (HOLD once the inputs are valid)'))
        # Outside joint_commands are counted by a subscription made once another publisher
        # is on the graph (checked at 10 Hz): a standing one would take the suite's own
        # 1 kHz commands through the executor for nothing (5 % of a core measured here).
        self._commands_subscription: Any = None
        self._remember_own = False
        self.create_timer(0.1, self._watch_joint_commands)
        self.create_timer(1.0, self._publish_diagnostics)

        # state of the face
        self.process: CycleProcess | None = None
        self.link: CycleLink | None = None
        self.window = RecordWindow()
        self.outside_commands = 0
        self.transitions: list[tuple[float, str, str]] = []
        self.last_record: np.ndarray | None = None
        self.hello: dict[str, Any] = {}
        self.granted = ''
        self.publish_errors = 0
        self.last_publish_error = ''
        self.records_published = 0
        self.publishes_skipped_behind = 0
        self._own_stamps: collections.deque[int] = collections.deque(maxlen=OWN_STAMPS)
        self._own_set: set[int] = set()
        self._publishing = False
        self._held_events: list[tuple[str, str, float]] = []
        self._bag_queue: collections.deque[tuple[str, Any, int]] = collections.deque()
        self._shutdown_report: dict[str, Any] | None = None
        self._lost_reported = 0
        self.bus_watch = BusWatch(self.get_logger(), {})

    def _make_publishers(self) -> dict[str, Any]:
        """A publisher per topic on the node that owns it (serialised bytes are published)."""
        from biped_common.messages import ros_types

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

    @property
    def loop(self) -> Any:
        """The cycle's health for run_standalone: `.error` once the cycle ended on its own."""
        return self.link if self.link is not None else _NotStarted()

    @property
    def state(self) -> str:
        """The supervisor's state of the newest record ('' before the first)."""
        from biped_balance.loop.cycle_record import SUPERVISOR_STATES

        r = self.last_record
        return '' if r is None else SUPERVISOR_STATES[int(r['supervisor_state'])]

    @property
    def cycle_pid(self) -> int:
        """The cycle process's pid (0 before `start()`)."""
        return self.process.pid if self.process is not None else 0

    # -- life cycle -----------------------------------------------------------------------

    def start(self) -> None:
        """Start the cycle process; publish run_info, open the bag, read the records.

        Raises:
            RuntimeError: the cycle process did not start (its reason).
        """
        snap = self.start_cycle()
        info = self.run_info(snap)
        self.pubs['run_info'].publish(json_string(self.ros_types, info))
        if self.record_dir:
            self._open_bag(info)
        sys.setswitchinterval(self.switch_interval_us * 1e-6)
        freeze_heap()
        self._publishing = True
        held, self._held_events = self._held_events, []
        for event in held:
            self._on_event(*event)
        self.link.start_reader()
        labels = self.hello.get('bus_labels', [])
        self.get_logger().info(
            f'composed cycle at {1 / self.period_s:.0f} Hz ({self.granted}) in process '
            f'{self.process.pid} (no rclpy); topics at {self.rate.rate_hz:.0f} Hz; buses '
            f'{labels}'
            + (f'; mock robot in the cycle process (scenario {self.scenario or "from file"}, '
               f'boards {"after the D/A write" if self.mock_after_write else "before the read"})'
               if self.run_spec is not None else ''))

    def stop(self) -> None:
        """Stop the cycle process (its zero-torque shutdown cycles), then the face."""
        if self.process is None:
            return
        link, process = self.link, self.process
        link.stop_reader()
        code = process.stop()
        for kind, text, t_s in list(process.events):  # its last transitions, shutdown
            self._on_event(kind, text, t_s)
        process.events.clear()
        self._drain_bag_queue()
        if self.bag is not None:
            self.bag.close()
            self.get_logger().info(f'bag written: {self.bag.path}')
            self.bag = None
        self.log_shutdown(code)

    def run_info(self, snap: dict[str, Any]) -> dict[str, Any]:
        """The run description published once on run_info (and the bag's custom_data)."""
        spec = self.run_spec
        sup = snap['supervisor']
        laws = {p: {'law': str(sup['laws'][p].kind.value)}
                | {k: float(getattr(sup['laws'][p], k))
                   for k in ('kd', 'kp', 'kf', 'pd_m', 'dalpha_rad')} for p in PLANES}
        cfg = self.bridge_config
        return {
            'mode': 'composed', 'scenario_run': spec.name if spec else '',
            'description': spec.description if spec else 'robot (no mock)',
            'package_version': package_version(), 'tick_s': self.period_s,
            'laws': laws, 'hold_duration_s': sup['config'].hold_duration_s,
            'environment': spec.mock_scenario() if spec else {},
            'faults': dict(spec.faults) if spec else {},
            'model': {p: dataclasses.asdict(sup['config'].params(p)) for p in PLANES},
            'calibration': snap['calibration'],
            'identification': {
                'gravity_model': sup['config'].gravity_model,
                'hold_excitation_rad': sup['config'].hold_excitation_rad,
                'planes': sup['identification'],
                'gravity_moment_nm_used': sup['identified_gravity_moment_nm']},
            'load_cell_calibration': snap['load_cells']['record'].as_dict()
            | {'revision': snap['load_cells']['revision'], 'file': self.calibration_file,
               'save_file': self.calibration_save_file},
            'bridge': {'source': cfg.source, 'command_timeout_s': snap['command_timeout_s'],
                       # as opened: 'virtual/<private channel>' with the mock
                       'buses': list(snap['bus_labels'].values())},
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

    # -- the reader thread: records and events of the cycle process ----------------------

    def _on_records(self, records: np.ndarray) -> None:
        """A batch of records: statistics, then every due one published and bagged."""
        self.window.add(records)
        self.last_record = records[-1]
        truth = self.run_spec is not None
        handles = self._handles
        bag = self.bag
        due = self.rate.due
        starts = records['t_start_ns'].tolist()
        self._publish_margins(records)
        picked = records[[i for i, t in enumerate(starts) if due(t * 1e-9)]]
        if not picked.size:
            self._drain_bag_queue()
            return
        remember = self._remember_own
        stamps = picked['command_stamp_s'].tolist()
        # the bag's message sequence: the record's number (a step over one is a lost record)
        seqs = (picked['seq'] % 2**32).tolist()
        # Behind (a starved face): the live topics get the newest records, the bag every one.
        live_from = picked.size - PUBLISH_BACKLOG_RECORDS if bag is not None else 0
        for i, ((ns, items), cmd_stamp, seq) in enumerate(zip(self.encode.batch(picked, truth),
                                                              stamps, seqs, strict=True)):
            if i < live_from:
                bag.write_many(ns, items, seq)
                self.publishes_skipped_behind += 1
                continue
            if remember:
                self._remember(cmd_stamp)
            # rclpy's Publisher.publish(bytes) is this plus type checks; kept: the handle's
            # context, which holds off its destruction while in use
            try:
                for name, data in items:
                    h = handles[name]
                    with h:
                        h.publish_raw(data)
            except Exception as exc:  # counted on /diagnostics; the next record is tried
                self.publish_errors += 1
                self.last_publish_error = f'{type(exc).__name__}: {exc}'
            if bag is not None:
                bag.write_many(ns, items, seq)
            self.records_published += 1
        self._drain_bag_queue()

    def _publish_margins(self, records: np.ndarray) -> None:
        """balance/margin of every margin_decimation-th record (and into the bag)."""
        dec = self.margin_decimation
        seen = self._margin_seen
        self._margin_seen = seen + len(records)
        rows = range((-seen) % dec, len(records), dec)
        if not rows:
            return
        margins = records['margin']
        stamps = records['sample_stamp_s']
        seqs = records['seq']
        h = self._margin_handle
        for i in rows:
            data = self._margin_encoder.encode(margins[i].tolist())
            try:
                with h:
                    h.publish_raw(data)
            except Exception as exc:  # counted on /diagnostics, as the cycle topics'
                self.publish_errors += 1
                self.last_publish_error = f'{type(exc).__name__}: {exc}'
            if self.bag is not None:
                self.bag.write_many(stamp_ns_of(float(stamps[i])), [('balance/margin', data)],
                                    int(seqs[i]) % 2**32)

    def _drain_bag_queue(self) -> None:
        q = self._bag_queue
        while q:
            topic, msg, ns = q.popleft()
            if self.bag is not None:
                self.bag.write(topic, msg, ns)

    def _on_event(self, kind: str, text: str, _t_s: float) -> None:
        """An event of the cycle process (reader thread; start and stop: the caller's)."""
        if kind == 'transition' and not self._publishing:
            self._held_events.append((kind, text, _t_s))
        elif kind == 'transition':
            obj = json.loads(text)
            self.transitions.append((obj['t'], obj['state'], obj['reason']))
            self.pubs['balance/state'].publish(json_string(self.ros_types, obj))
            log_transition(self.get_logger(), obj['t'], obj['state'], obj['reason'])
            if self.bag is not None:
                self.bag.write('balance/state', json_string(self.bag_types, obj),
                               stamp_ns_of(time.monotonic()))
        else:
            self.host_event(kind, text)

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
        """Count joint_commands not published by this suite: they are ignored."""
        try:
            key = raw_stamp_ns(data)
        except Exception:  # a malformed message is an outside one too
            key = -1
        if key not in self._own_set:
            self.outside_commands += 1
            if self.outside_commands in (1, 10, 100, 1000) or self.outside_commands % 10000 == 0:
                self.get_logger().warning(
                    f'ignored {self.outside_commands} joint_commands from outside the process '
                    '(composed mode: only the balance core of the cycle commands torque)')

    def _on_estimator_parameters(self, params: list) -> Any:
        reason, config = estimator_refusal(self._estimator_config, params)
        if reason is None and config is not self._estimator_config:
            reason = self.ask('set_estimator_config', config)
            if reason is None:
                self._estimator_config = config
        return refuse(reason) if reason else accept()

    def _calibrate_scale(self) -> str | None:
        args, reason = stance_request(self.bridge_node)
        return self.ask('calibrate_scale', args) if args is not None else reason

    def _on_calibration(self, snap: dict[str, Any]) -> None:
        """A new calibration in the cycle: write it, publish (and bag) run_info again."""
        lc = snap['load_cells']
        ident = snap['supervisor']['identification']
        new_ident = bool(ident) and ident != self._identification_seen
        if self.saver is None or (lc['revision'] == self.saver.revision and not new_ident):
            return
        if new_ident:
            self._identification_seen = ident
            for plane, e in ident.items():
                self.get_logger().info(
                    f"identified in HOLD, {plane}: M g L {e['gravity_moment_nm']:.4g} +/- "
                    f"{e['gravity_moment_ci_nm']:.3g} N m, CoP offset "
                    f"{e['cop_offset_m'] * 1e3:.3g} mm" + (f" ({e['reason']})"
                                                          if e['reason'] else ''))
        if lc['revision'] != self.saver.revision:
            self.saver.update(lc['revision'], lc['record'])
            self.get_logger().info(
                f"load-cell calibration: {lc['status'] or lc['record'].method}")
        info = self.run_info(snap)
        self.pubs['run_info'].publish(json_string(self.ros_types, info))
        if self.bag is not None:
            self._bag_queue.append(('run_info', json_string(self.bag_types, info),
                                    stamp_ns_of(time.monotonic())))

    def _watch_buses(self, snap: dict[str, Any]) -> None:
        d = snap['bridge']
        self.bus_watch.update(d.buses_up, d.last_error)

    def _publish_diagnostics(self) -> None:
        if self.link is None:
            return
        snap = self.link.snapshot()
        now = time.monotonic()
        statuses = self._statuses(snap)
        if not isinstance(snap, str):
            self._watch_buses(snap)
            self._on_calibration(snap)
        self.diagnostics.publish(now, statuses)
        if self.bag is not None:  # the reader thread owns the bag: hand it over
            self._bag_queue.append(('/diagnostics', diagnostic_array(self.bag_types, now,
                                                                    statuses),
                                    stamp_ns_of(now)))

    def _statuses(self, snap: dict[str, Any] | str) -> list[DiagnosticData]:
        """Every status: the cycle's timing from the records, the cores' from the snapshot."""
        lost = self.process.reader.lost if self.process.reader is not None else 0
        timing = self.window.values(self.granted, lost)
        values = (*timing,
                  ('cycle_pid', self.cycle_pid),
                  ('dac_write', 'same cycle (bus read -> D/A write of its command)'),
                  ('publish_errors', self.publish_errors),
                  ('publishes_skipped_behind', self.publishes_skipped_behind),
                  ('last_publish_error', self.last_publish_error),
                  ('outside_joint_commands_ignored', self.outside_commands),
                  ('publish_rate_hz', self.rate.rate_hz),
                  ('executor', self.get_parameter('executor').value))
        ns = self.get_fully_qualified_name()
        error = self.link.error if self.link is not None else None
        faults = ((f'cycle stopped: {error}',) if error is not None
                  else (f'cycle process not answering: {snap}',) if isinstance(snap, str)
                  else ())
        warn = ('face records lost',) if lost > self._lost_reported else ()
        self._lost_reported = lost
        out = [DiagnosticData(f'{ns}: cycle', level_of(faults, warn),
                              faults[0] if faults else ('ok' if not warn else warn[0]),
                              values=values)]
        if isinstance(snap, str):
            return out
        bridge = SimpleNamespace(diagnostics=lambda: snap['bridge'], config=self.bridge_config)
        sup = snap['supervisor']
        lc = snap['load_cells']
        out += [bridge_status(f'{self.bridge_node.get_fully_qualified_name()}: bridge',
                              bridge, snap['out'], calibration_values(
                                  lc['record'], lc['revision'], lc['status'], lc['stances'],
                                  self.saver)),
                estimate_status(f'{self.cop_node.get_fully_qualified_name()}: cop', snap['est']),
                supervisor_status(f'{self.balance_node.get_fully_qualified_name()}: balance',
                                  SimpleNamespace(**sup), snap['cmd'])]
        ident = sup['identification']
        if ident:
            vals: list[tuple[str, Any]] = [('gravity_model', sup['config'].gravity_model)]
            for plane, e in ident.items():
                vals += [(f'{plane}_{k}', v) for k, v in e.items()]
            vals += [(f'{p}_gravity_moment_nm_used', g)
                     for p, g in sup['identified_gravity_moment_nm'].items()]
            unidentified = [f"{p}: {e['reason']}" for p, e in ident.items() if e['reason']]
            out.append(DiagnosticData(
                f'{self.balance_node.get_fully_qualified_name()}: identification',
                level_of((), tuple(unidentified) if sup['config'].gravity_model == 'identified'
                         else ()),
                unidentified[0] if unidentified else 'identified', values=tuple(vals)))
        if snap['mock'] is not None and self.mock_node is not None:
            m = snap['mock']
            out.append(mock_status(f'{self.mock_node.get_fully_qualified_name()}: mock',
                                   SimpleNamespace(stats=m['stats'], time_s=m['time_s'],
                                                   config=SimpleNamespace(faults=m['faults']))))
        return out


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `balance_suite` executable."""
    def make(context: Any) -> list[Node]:
        return BalanceSuite(context=context).nodes

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
