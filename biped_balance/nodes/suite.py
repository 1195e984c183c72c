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
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.node import Node
from std_srvs.srv import Trigger

from balance_controller.control_law.constrained import MARGIN_LABELS
from balance_controller.nodes.balance_node import (
    declare_margin_decimation,
    declare_supervisor,
    gains_callback,
    trigger,
)
from balance_controller.nodes.cop_estimator_node import (
    declare_estimator,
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
from biped_balance.nodes.suite_diagnostics import SuiteDiagnostics
from biped_balance.nodes.suite_publishing import PUBLISH_BACKLOG_RECORDS, SuitePublishing
from biped_balance.nodes.suite_records import CYCLE_TOPICS, PUBLISHER_NODE, RecordEncoder
from biped_balance.recording import (
    BagWriter,
)
from biped_common.messages import (
    json_string,
    rosbags_types,
)
from biped_common.messages.cdr import Float64MultiArrayEncoder
from biped_common.nodes.dds import log_dds_environment
from biped_common.nodes.executors import executor_kind, run_standalone
from biped_common.nodes.handoff import CoreGate, RateGate
from biped_common.nodes.health import BusWatch, Diagnostics
from biped_common.nodes.parameters import accept, declare, declare_realtime, refuse, settable
from biped_common.realtime import freeze_heap
from hardware_bridge.nodes.bridge_node import (
    declare_bridge,
)
from hardware_bridge.nodes.calibration import (
    CalibrationSaver,
    declare_calibration,
    load_calibration,
    stance_request,
)

#: The suite and what its parts hold (the records' topics and their encoder in
#: `suite_records`, the publishing in `suite_publishing`, /diagnostics in `suite_diagnostics`).
__all__ = ['CYCLE_TOPICS', 'OWN_STAMPS', 'PUBLISHER_NODE', 'PUBLISH_BACKLOG_RECORDS',
           'BalanceSuite', 'RecordEncoder', 'main']

#: Own joint_commands stamps remembered to tell them from an outside publisher's.
OWN_STAMPS = 8192


class _NotStarted:
    """The cycle's health before `start()` (run_standalone reads `loop.error`)."""

    error = None


class BalanceSuite(SuitePublishing, SuiteDiagnostics, CycleFace, Node):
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

    # -- the reader thread: records and events of the cycle process ----------------------

    # -- executor thread ------------------------------------------------------------------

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


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the `balance_suite` executable."""
    def make(context: Any) -> list[Node]:
        return BalanceSuite(context=context).nodes

    return run_standalone(make, sys.argv if args is None else args)


if __name__ == '__main__':
    sys.exit(main())
