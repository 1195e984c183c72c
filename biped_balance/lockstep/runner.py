"""The lockstep runner: the ControlCycle in simulated time, with the mock, a bag and a series."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from operator import mul
from pathlib import Path
from typing import Any, Final

import can
import numpy as np

from balance_controller.control_law.constrained import margin_values
from biped_balance.lockstep.canbus import TimedBus, open_virtual_bus
from biped_balance.lockstep.columns import COL as COL  # re-exported (older callers)
from biped_balance.lockstep.columns import COLUMNS, STATE_CODES
from biped_balance.lockstep.messages import TICK_TOPICS, TickMessages, lockstep_diagnostics
from biped_balance.lockstep.run_info import DT_S, run_info, topic_every
from biped_balance.lockstep.run_info import package_version as package_version  # re-exported
from biped_balance.lockstep.scenarios import RunSpec
from biped_balance.lockstep.summary import RunResult, summarize
from biped_balance.loop import ControlCycle, build_cycle, lockstep_spec
from biped_balance.loop import law_of as law_of  # re-exported (the suite, older callers)
from biped_balance.recording import (
    BagWriter,
)
from biped_balance.recording.record_block import RecordBlock
from biped_common.joints import CELL_NAMES
from biped_common.messages import json_string, json_text, rosbags_types

_DT_NS: Final[int] = 1_000_000


class LockstepRunner:
    """One run of the closed loop over the real CAN path, in simulated time.

    The loop is the robot's `ControlCycle` (biped_balance.loop), built from the run by
    `lockstep_spec` and stepped at t = k ms: the mock reads the D/A frames of the previous
    tick, advances its physics and sends its sensor frames on python-can `virtual` buses
    (channels private to this runner); the bridge core reads and calibrates them; the CoP
    estimator and the supervisor compute this sample's command, handed to the bridge (the
    one fault filter and reset protocol of the cycle), whose D/A frames go out in the same
    tick. Then the runner records the tick: the mock's ground truth, the series row and
    the bag messages. No wall clock in the loop: the same run gives the same series.

    Calibration (a lab calibrates at a known state): the bridge's encoder zero offsets are
    the mock's initial joint angles (the known pose the robot is set up in), so joint
    position = the paper's ankle angle; load-cell offsets and gains are the mock's true
    ones (a tare of the unloaded feet and a known-weight calibration).

    Args:
        spec: the run.
        bag: the bag directory to write (None: no bag).
        fast_cdr: bag messages through the fast CDR encoders (False: the builders).
        fast_can: `LockstepVirtualBus` (python-can's virtual bus, cheaper copy and
            receive) rather than python-can's stock `virtual` interface (same frames).
        stage_timing: time the stages (perf_counter; never used by the loop's logic).
        bridge_config: the bridge's parameter file (default hardware_bridge.yaml).
        scenario: the scenario the run belongs to (run_info; default the run's name).

    Attributes:
        cycle: the ControlCycle the runner drives.
        cycle_spec: its spec (`lockstep_spec` of the run).
    """

    def __init__(self, spec: RunSpec, bag: str | Path | None = None, *, fast_cdr: bool = True,
                 stage_timing: bool = True, fast_can: bool = True,
                 bridge_config: str = 'hardware_bridge.yaml', scenario: str = '') -> None:
        self.spec = spec
        self.scenario = scenario or spec.name
        self._fast_can = fast_can
        self.mock_config = spec.mock_config()
        self._timing = stage_timing
        # without timing a C-level 0 (`int()`), not a Python function: no call in the tick
        self._clock = time.perf_counter_ns if stage_timing else int
        # bus time, the mock's buses (opened while building) then the bridge's (at open)
        self._mock_can = [0]
        self._bridge_can = [0]
        self._bus_acc = self._mock_can
        self.cycle_spec = lockstep_spec(spec, bridge_config, fast_can=fast_can)
        self.cycle: ControlCycle
        self.cycle, rig = build_cycle(
            self.cycle_spec, open_virtual=self._open_virtual,
            stage_clock=time.perf_counter_ns if stage_timing else None)
        self._bus_acc = self._bridge_can
        self.rig = rig
        assert rig.mock is not None
        self.mock = rig.mock
        self.bridge_config = rig.config
        self.bridge = self.cycle.bridge
        self.supervisor_config = self.cycle_spec.supervisor
        self.joint_names = self.bridge.joint_names
        self.n_ticks = round(spec.duration_s / DT_S)
        self.k = 0
        self.rows: list[tuple[float, ...]] = []
        self._own_ns = dict.fromkeys(('conversion', 'bag'), 0)
        self.bag_path = None if bag is None else Path(bag)
        self.bag: BagWriter | None = None
        self._types = rosbags_types()
        self._msgs = TickMessages(fast_cdr, self._types, self.joint_names, CELL_NAMES)
        self._every = topic_every(spec)
        self._all_every_tick = all(self._every[name] == 1 for name in TICK_TOPICS)
        self._block: RecordBlock | None = None
        self._transitions_recorded = 0
        self._cell_x = tuple(p[0] for p in self.mock.physics.cell_positions_m)
        self._cell_y = tuple(p[1] for p in self.mock.physics.cell_positions_m)
        self.run_info = run_info(spec, self.scenario, self.supervisor_config,
                                 self.bridge_config, self.mock, self.mock_config, self._every)
        self._wall_start = 0.0
        self._closed = False

    @property
    def supervisor(self) -> Any:
        """The cycle's BalanceSupervisor."""
        return self.cycle.supervisor

    @property
    def estimator(self) -> Any:
        """The cycle's CopEstimator."""
        return self.cycle.estimator

    @property
    def stage_ns(self) -> dict[str, int]:
        """Time spent per stage so far, ns (`STAGES`; zeros without stage timing).

        The cycle's stages split by the bus time: 'mock' is the simulated boards without
        their bus calls, 'can' every recv/send, 'bridge' the bridge core without its bus.
        """
        c = self.cycle.stage_ns
        mock_can, bridge_can = self._mock_can[0], self._bridge_can[0]
        return {'mock': c['boards'] - mock_can, 'can': mock_can + bridge_can,
                'bridge': c['bridge'] - bridge_can, 'conversion': self._own_ns['conversion'],
                'estimator': c['estimator'], 'balance': c['balance'],
                'bag': self._own_ns['bag']}

    # -- set-up ---------------------------------------------------------------------------

    def _open_virtual(self, channel: str, fd: bool) -> can.BusABC:
        bus = open_virtual_bus(channel, fd=fd, fast=self._fast_can)
        return TimedBus(bus, self._bus_acc) if self._timing else bus

    # -- lifecycle ------------------------------------------------------------------------

    def open(self) -> None:
        """Open the bridge's buses (the mock's are open) and the bag (run_info at t = 0).

        Nothing is left open when it fails (FileExistsError: the bag exists).
        """
        try:
            self.cycle.open(0.0)
            if self.bag_path is not None:
                self.bag = BagWriter(self.bag_path, custom_data={
                    'biped_balance.run_info': json_text(self.run_info)})
                self.bag.open()
                for name, every in self._every.items():
                    if every:
                        self.bag.add_topic(name)
                if self._every['run_info']:
                    self.bag.write('run_info', json_string(self._types, self.run_info), 0)
                if self._all_every_tick and self._msgs.fast:
                    # the tick's records in one struct call (the same bytes: `_record`)
                    self._block = self.bag.record_block(self._msgs.block_layouts())
        except BaseException:
            self.close()
            raise
        self._wall_start = time.perf_counter()

    def close(self) -> None:
        """Close the bag (summary, index, metadata.yaml) and the cycle's buses (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.bag is not None and self.bag.is_open:
                self.bag.close()
        finally:
            self.cycle.close()

    def __enter__(self) -> LockstepRunner:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset_faults(self) -> str | None:
        """The operator's explicit reset (`ControlCycle.reset`): the supervisor, the latch.

        The supervisor goes back to INIT (or refuses: the reason is returned); the cycle's
        reset protocol then clears the bridge's latch (see docs/cycle.md).
        """
        return self.cycle.reset()

    def stop(self, reason: str = 'estop requested') -> None:
        """The operator's e-stop (`ControlCycle.stop`) at this tick's time: ESTOP, zero torque."""
        self.cycle.stop(reason, self.k * DT_S)

    # -- the tick -------------------------------------------------------------------------

    def step(self) -> Any:
        """Run one tick (one ControlCycle period, then the record); return the command."""
        k = self.k
        t = k * DT_S
        ns = k * _DT_NS
        clock = self._clock
        mock = self.mock
        rec = self.cycle.step(t)
        out, est, cmd = rec.out, rec.est, rec.cmd
        js = out.joint_state
        c6 = clock()
        # 5. the mock's ground truth (series and bag)
        ph = mock.physics
        q_true = ph.joint_angles_rad()
        forces = ph.cell_forces_n
        total = sum(forces)
        if total > 1e-6:
            tcop = (sum(map(mul, forces, self._cell_x)) / total,
                    sum(map(mul, forces, self._cell_y)) / total)
        else:
            tcop = (math.nan, math.nan)
        scene = mock.scenario_values(t)  # (pitch, roll, push x, y, z)
        ground = (scene[1], scene[0])
        push = scene[2:]
        planes = ph.planes
        flat = planes['sagittal'].contact == 0 and planes['frontal'].contact == 0
        # 6. bag messages and bag
        c7 = clock()
        conv = bag_ns = 0
        if self.bag is not None:
            conv, bag_ns = self._record(k, ns, out, est, cmd,
                                        (q_true, ph.joint_velocities_radps(), tcop, ground,
                                         push))
        if self._timing:
            st = self._own_ns
            st['conversion'] += conv + (c7 - c6)
            st['bag'] += bag_ns
        # 7. series
        valid = est.valid
        self.rows.append((
            t, *js.position, *js.velocity,
            est.cop_x_in_base_m if valid else math.nan,
            est.cop_y_in_base_m if valid else math.nan,
            1.0 if valid else 0.0, est.total_force_z_n,
            *cmd.effort_nm, *js.effort,
            cmd.sagittal_torque_nm, cmd.frontal_torque_nm, STATE_CODES[cmd.state],
            q_true[2], q_true[0], tcop[0], tcop[1], ground[1], ground[0], push[0], push[1],
            1.0 if flat else 0.0, 1.0 if out.torque_enabled else 0.0,
            *margin_values(*self.cycle.supervisor.margin),
        ))
        self.k = k + 1
        return cmd

    def _record(self, k: int, ns: int, out: Any, est: Any, cmd: Any,
                truth: tuple[Any, ...]) -> tuple[int, int]:
        """Write this tick's bag messages; return (conversion ns, bag ns)."""
        clock = self._clock
        every = self._every
        bag = self.bag
        assert bag is not None
        msgs = self._msgs
        seq = k % 2**32  # the tick: the bag's message sequence (a step over one: lost)
        block = self._block
        if block is not None:
            c0 = clock()
            data = msgs.pack_block(block.pack, ns, seq, out, est, round(cmd.stamp_s * 1e9),
                                   cmd.effort_nm, *truth)
            c1 = clock()
            bag.write_block(ns, block, data)
            return self._record_rare(k, ns, seq, out, cmd, c0, c1)
        c0 = clock()
        js, lw, rw, cells = msgs.bridge(ns, out)
        cop, lcop, rcop = msgs.cop(ns, est)
        command = msgs.command(round(cmd.stamp_s * 1e9), cmd.effort_nm)
        tjs, tcop, tground, tpush = msgs.truth(ns, *truth)
        c1 = clock()
        items = (('joint_states', js), ('left_foot/wrench', lw), ('right_foot/wrench', rw),
                 ('load_cells', cells), ('cop', cop), ('left_foot/cop', lcop),
                 ('right_foot/cop', rcop), ('joint_commands', command),
                 ('mock/truth/joint_states', tjs), ('mock/truth/cop', tcop),
                 ('mock/truth/ground', tground), ('mock/truth/push', tpush))
        if self._all_every_tick:
            bag.write_many(ns, items, seq)
        else:
            bag.write_many(ns, [(name, m) for name, m in items
                                if every[name] and k % every[name] == 0], seq)
        return self._record_rare(k, ns, seq, out, cmd, c0, c1)

    def _record_rare(self, k: int, ns: int, seq: int, out: Any, cmd: Any, c0: int,
                     c1: int) -> tuple[int, int]:
        """The messages not written every tick (state, margin, diagnostics); the times."""
        bag = self.bag
        assert bag is not None
        every = self._every
        msgs = self._msgs
        clock = self._clock
        supervisor = self.cycle.supervisor
        transitions = supervisor.transitions
        if len(transitions) > self._transitions_recorded and every['balance/state']:
            for t, state, reason in transitions[self._transitions_recorded:]:
                bag.write('balance/state', json_string(self._types, {
                    't': t, 'state': str(state), 'reason': reason}), ns)
            self._transitions_recorded = len(transitions)
        e = every['balance/margin']
        if e and k % e == 0:
            bag.write('balance/margin', msgs.margin(margin_values(*supervisor.margin)),
                      ns, seq)
        e = every['/diagnostics']
        if e and k % e == 0:
            bag.write('/diagnostics', lockstep_diagnostics(
                self._types, k * DT_S, out, cmd, self.bridge.diagnostics(), self.supervisor,
                self.k, self.stage_ns if self._timing else None), ns)
        return c1 - c0, clock() - c1

    # -- the run --------------------------------------------------------------------------

    def run(self, progress: Callable[[int], None] | None = None) -> RunResult:
        """Open, run every tick, close; Ctrl-C closes the bag and re-raises.

        Args:
            progress: called with the number of ticks done every 100 ticks.

        Raises:
            KeyboardInterrupt: after closing the bag (`self.result` holds what ran).
        """
        interrupted = False
        try:
            self.open()
            step = self.step
            for k in range(self.n_ticks):
                step()
                if progress is not None and k % 100 == 99:
                    progress(100)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            self.close()
            self.result = self._result(interrupted)
        return self.result

    def _result(self, interrupted: bool) -> RunResult:
        series = (np.array(self.rows, dtype=float) if self.rows
                  else np.zeros((0, len(COLUMNS))))
        wall = time.perf_counter() - self._wall_start
        summary = summarize(self.spec, series, self.supervisor.transitions, self.stage_ns,
                            self.k, wall if self._timing else math.nan)
        summary['bag'] = None if self.bag_path is None else str(self.bag_path)
        summary['interrupted'] = interrupted
        return RunResult(self.spec, series, list(self.supervisor.transitions), summary,
                         self.bag_path, self.run_info, interrupted)


def run_spec(spec: RunSpec, bag: str | Path | None = None, **kwargs: Any) -> RunResult:
    """Run one RunSpec (see LockstepRunner for the keyword arguments)."""
    return LockstepRunner(spec, bag, **kwargs).run()

