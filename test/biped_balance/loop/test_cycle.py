"""ControlCycle, its spec and builder, the fault filter and the reset protocol."""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys

import pytest

from balance_controller.supervisor import (
    COMMAND_FAULT_KINDS,
    CommandHandover,
    SupervisorState,
    controller_faults,
)
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.loop import (
    BOARDS_AFTER_WRITE,
    BOARDS_NONE,
    CycleSpec,
    build_cycle,
    core_defaults,
    load_bridge,
    lockstep_spec,
    suite_spec,
    supervisor_config_of,
)

RUN = builtin_scenario('pilot-slope').runs[0]


def test_the_loop_and_its_builder_never_import_rclpy() -> None:
    code = ('import sys, biped_balance.loop as loop\n'
            'from biped_balance.lockstep.scenarios import builtin_scenario\n'
            "spec = loop.lockstep_spec(builtin_scenario('pilot-slope').runs[0])\n"
            'cycle, _ = loop.build_cycle(spec)\n'
            'cycle.open(0.0); cycle.step(0.0); cycle.close()\n'
            "print('rclpy' in sys.modules, 'rclpy' in str(list(sys.modules)))\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.split() == ['False', 'False'], out.stdout + out.stderr


def test_a_spec_is_picklable_and_builds_the_same_cycle_after_the_pipe() -> None:
    spec = lockstep_spec(RUN)
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec
    records = []
    for s in (spec, again):
        cycle, _ = build_cycle(s)
        cycle.open(0.0)
        try:
            records.append([repr(cycle.step(k * 0.001)[2:]) for k in range(50)])
        finally:
            cycle.close()
    assert records[0] == records[1]


def test_a_bad_boards_placement_is_refused_with_the_choices() -> None:
    spec = lockstep_spec(RUN)
    with pytest.raises(ValueError, match='boards must be one of'):
        dataclasses.replace(spec, boards='sometimes')
    with pytest.raises(ValueError, match='command_timeout_s'):
        dataclasses.replace(spec, command_timeout_s=-1.0)


def test_suite_spec_places_the_boards_and_the_composed_timeout() -> None:
    d = core_defaults(load_bridge(), RUN)
    params = {'config_file': 'hardware_bridge.yaml', 'interface': '', 'channel': ''}
    spec = suite_spec(params, RUN, supervisor=supervisor_config_of(d), estimator=d.estimator,
                      command_timeout_s=0.05, boards_after_write=True)
    assert spec.boards == BOARDS_AFTER_WRITE
    cycle, rig = build_cycle(spec)
    try:
        assert rig.config.command_timeout_s == 0.05 and cycle.boards_at == BOARDS_AFTER_WRITE
    finally:
        cycle.close()
    robot = suite_spec(params, None, supervisor=spec.supervisor, estimator=spec.estimator)
    assert robot.boards == BOARDS_NONE and robot.run is None
    # the lockstep runner's supervisor is the suite's at its default parameters
    assert lockstep_spec(RUN).supervisor == spec.supervisor


def test_the_boards_run_after_the_write_for_the_next_period() -> None:
    spec = dataclasses.replace(lockstep_spec(RUN), boards=BOARDS_AFTER_WRITE)
    cycle, _rig = build_cycle(spec)
    order = []
    boards, transmit = cycle.boards, cycle.bridge.transmit
    cycle.boards = lambda t: (order.append(('boards', t)), boards(t))
    cycle.bridge.transmit = lambda: (order.append(('write',)), transmit())[1]
    cycle.open(0.0)
    try:
        for k in range(3):
            cycle.step(k * 0.001)
    finally:
        cycle.close()
    assert order[:4] == [('write',), ('boards', 0.001), ('write',), ('boards', 0.002)]


@pytest.mark.parametrize(('faults', 'kept'), [
    ((), ()),
    ([], ()),
    (('command_missing: no command received',), ()),
    (('command_stale: set 6 cycles ago > timeout 5 cycles', 'board_silent: AD1'),
     ('board_silent: AD1',)),
    (('command_invalid: 5 names but 6 efforts',), ()),
    # a latch stays, whatever its reason: the bridge holds zero torque until its reset
    (('fault_latched: command_missing: no command received',),
     ('fault_latched: command_missing: no command received',)),
    (('load_cell_dead: x', 'fault_latched: load_cell_dead: x'),
     ('load_cell_dead: x', 'fault_latched: load_cell_dead: x')),
    (('command_missingness: not a command kind',), ('command_missingness: not a command kind',)),
])
def test_controller_faults_drop_only_this_cycles_command_faults(faults, kept) -> None:
    out = controller_faults(faults)
    assert out == kept
    assert type(out) is tuple
    assert {'command_missing', 'command_stale', 'command_invalid'} == COMMAND_FAULT_KINDS


class FakeBridge:
    """The four members the hand-over uses; clears its latch like the bridge's transmit."""

    def __init__(self, latched: str = '') -> None:
        self.latched_fault = latched
        self.calls: list[str] = []
        self.command: tuple | None = None
        self._reset = False

    def reset_faults(self) -> None:
        self.calls.append('reset')
        self._reset = True

    def set_command(self, stamp, names, efforts) -> None:
        self.calls.append(f'set {tuple(efforts)}')
        self.command = (stamp, tuple(names), tuple(efforts))

    def clear_command(self) -> None:
        self.calls.append('clear')
        self.command = None

    def transmit(self, fault_active: bool = False) -> None:
        if self._reset and self.command is not None and not fault_active:
            self.latched_fault = ''
        self._reset = False


def _cmd(state: str, enabled: bool):
    from types import SimpleNamespace

    return SimpleNamespace(enabled=enabled, state=SupervisorState(state), stamp_s=1.0,
                           joint_names=('a', 'b'), effort_nm=(0.5, -0.5))


def test_without_a_reset_the_command_is_set_or_withdrawn() -> None:
    h, b = CommandHandover(), FakeBridge()
    h.hand_over(b, _cmd('balance', True))
    h.hand_over(b, _cmd('fault', False))
    h.hand_over(b, _cmd('init', False))
    assert b.calls == ['set (0.5, -0.5)', 'clear', 'clear']


def test_a_reset_hands_a_zero_command_in_init_until_the_supervisor_commands() -> None:
    h, b = CommandHandover(window_cycles=5), FakeBridge('command_missing: x')
    h.begin_reset()
    for cmd in (_cmd('init', False), _cmd('init', False), _cmd('hold', True),
                _cmd('hold', True)):
        h.before_receive(b)
        h.hand_over(b, cmd)
        b.transmit()
    assert b.calls == ['reset', 'set (0.0, 0.0)', 'set (0.0, 0.0)', 'set (0.5, -0.5)',
                       'set (0.5, -0.5)']
    assert b.latched_fault == '' and not h.resetting


def test_a_reset_refused_for_the_whole_window_ends_without_a_command() -> None:
    h, b = CommandHandover(window_cycles=3), FakeBridge('load_cell_dead: x')
    h.begin_reset()
    for _ in range(5):
        h.before_receive(b)
        h.hand_over(b, _cmd('init', False))
        b.transmit(fault_active=True)  # the cause is still there: each reset refused
    assert b.calls == ['reset', 'set (0.0, 0.0)'] * 3 + ['clear', 'clear']
    assert not h.resetting and b.latched_fault


def test_a_reset_ends_when_the_supervisor_faults_again_or_on_cancel() -> None:
    h, b = CommandHandover(), FakeBridge('x: y')
    h.begin_reset()
    h.hand_over(b, _cmd('fault', False))
    assert b.calls == ['clear'] and not h.resetting
    h.begin_reset()
    h.cancel()
    h.hand_over(b, _cmd('init', False))
    assert b.calls[-1] == 'clear'
    with pytest.raises(ValueError, match='window_cycles'):
        CommandHandover(0)


def test_cycle_requests_answer_none_or_the_reason() -> None:
    cycle, _ = build_cycle(lockstep_spec(RUN))
    cycle.open(0.0)
    try:
        for k in range(10):
            cycle.step(k * 0.001)
        assert str(cycle.supervisor.state) == 'hold'
        assert cycle.reset() is not None  # nothing to reset in HOLD
        assert cycle.tare() is not None and 'tare refused' in cycle.tare()
        assert cycle.set_gains('sagittal', kd=-1.0) is not None
        assert cycle.set_gains('sagittal', kf=80.0) is None
        assert cycle.set_estimator_config(dataclasses.replace(
            cycle.estimator.config, min_foot_force_n=3.0)) is None
        assert cycle.estimator.config.min_foot_force_n == 3.0
        assert cycle.start() is not None  # already started
        cycle.stop('test', 0.01)
        rec = cycle.step(0.01)
        assert str(rec.cmd.state) == 'estop' and not rec.out.torque_enabled
        assert cycle.reset() is None and cycle.handover.resetting
    finally:
        cycle.close()


def test_an_error_in_the_controller_finishes_the_cycle_at_zero_torque() -> None:
    cycle, _ = build_cycle(lockstep_spec(RUN))
    cycle.open(0.0)
    try:
        for k in range(5):
            cycle.step(k * 0.001)

        def broken(*_a):
            raise RuntimeError('controller bug (test)')

        cycle.supervisor.update = broken
        with pytest.raises(RuntimeError, match='controller bug'):
            cycle.step(0.005)
        del cycle.supervisor.update
        rec = cycle.step(0.006)  # not left between read and write: the next cycle runs
        # the withdrawn command latched the bridge, and the supervisor sees the latch
        assert str(rec.cmd.state) == 'fault' and 'fault_latched: command_missing' in (
            rec.cmd.reason), rec.cmd.reason
    finally:
        cycle.close()


def test_a_spec_without_a_run_has_no_boards() -> None:
    d = core_defaults(load_bridge(), None)
    assert d.laws is None and d.options is None
    with pytest.raises(ValueError, match='laws of a run'):
        supervisor_config_of(d)
    spec = CycleSpec(lockstep_spec(RUN).supervisor, d.estimator, interface='virtual',
                     channel='cycle-test-robot', boards=BOARDS_NONE)
    cycle, rig = build_cycle(spec)
    try:
        assert rig.mock is None and cycle.boards is None and cycle.boards_at == BOARDS_NONE
    finally:
        cycle.close()


def test_a_stall_between_the_boards_and_the_read_is_a_late_cycle_not_a_second_sender() -> None:
    """The composed suite's cycle on a fake clock, stalled after the boards ran.

    Every 3rd cycle the read's clock is 20 periods on from the boards' time (a loaded
    machine preempting the cycle thread between the two): the boards are run up to the
    read, so the late read has the stall's frames, and no counter is rejected (before:
    the next cycle, on time, got them with their counters jumped, and four such stalls in
    16 cycles latched `counter_conflict: ... a second sender on this id?`).
    """
    now = [0.0]
    cycle, rig = build_cycle(lockstep_spec(RUN), clock=lambda: now[0])
    cycle.open(0.0)
    try:
        faults: list[str] = []
        t = 0.0
        for k in range(300):
            t += 0.001
            now[0] = t + (0.019 if k > 50 and k % 3 == 0 else 0.0)
            faults += cycle.step(t).out.faults
            t = now[0]
        rejects = rig.bridge.diagnostics().counter_rejects
    finally:
        cycle.close()
    assert not [f for f in faults if f.startswith(('counter_conflict', 'encoder_jump',
                                                   'rx_backlog'))], \
        sorted({f.split(':')[0] for f in faults})
    assert set(rejects.values()) == {0}, rejects


@pytest.mark.parametrize('missed', [2, 5, 20, 200])
def test_a_late_start_then_a_stall_before_the_read_is_a_late_cycle_not_a_second_sender(
        missed) -> None:
    """The composed suite's cycle on a fake clock: late by `missed` periods, then preempted.

    Every 10th cycle starts `missed` periods late (the boards are run up to its start) and
    its read comes 60 periods after that (the boards are run again up to the read): one
    read with two counter jumps, 62 to 262 periods in all. A late cycle's faults only
    (cycle_late, then what a falling robot gives), never a counter reject: with 255 periods
    or more the first jump used to spend the whole allowance of the late cycle.
    """
    now = [0.0]
    cycle, rig = build_cycle(lockstep_spec(RUN), clock=lambda: now[0])
    cycle.open(0.0)
    try:
        kinds: set[str] = set()
        late = 0
        t = 0.0
        for k in range(200):
            t += 0.001 * (1 + (missed if k > 50 and k % 10 == 0 else 0))
            now[0] = t + (0.060 if k > 50 and k % 10 == 0 else 0.0)
            out = cycle.step(t).out
            kinds |= {f.split(':')[0] for f in out.faults}
            late += any(f.startswith('cycle_late') for f in out.faults)
            t = now[0]
        rejects = rig.bridge.diagnostics().counter_rejects
    finally:
        cycle.close()
    assert late == 14, late  # cycles 60, 70, ..., 190
    assert not kinds & {'counter_conflict', 'encoder_jump', 'board_silent', 'frame_silent'}, kinds
    assert set(rejects.values()) == {0}, rejects
