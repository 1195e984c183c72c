"""The bridge's faults are values: kinds, sources, subjects and latches from a real cycle.

The bridge and the mock back to back (`b2b`): the decisions that read faults (the controller's
filter, the tare refusal, the per-kind counts) are checked on what the bridge produced.
"""

from __future__ import annotations

import pickle

import pytest

from balance_controller.supervisor import controller_faults
from biped_common.faults import Fault, FaultKind, FaultSource
from hardware_bridge.mock import FaultSpec

START = 0.2  # the mock's fault starts at cycle 200


def test_start_up_faults_are_values_of_the_bridge(b2b) -> None:
    rig = b2b()
    out = rig.core.cycle(0.0)  # before the boards sent anything, without a command
    kinds = [f.kind for f in out.faults]
    assert kinds == [FaultKind.SENSORS_NOT_READY, FaultKind.COMMAND_MISSING], out.faults
    assert all(type(f) is Fault and f.source is FaultSource.BRIDGE for f in out.faults)
    assert out.faults[1] == 'command_missing: no command received'
    # sensors_not_ready names the frames it waits for
    assert out.faults[0].subjects == ('ADC_LOADCELLS', 'ENC_COUNTS')
    assert controller_faults(out.faults) == (out.faults[0],)
    d = rig.core.diagnostics()
    assert d.fault_cycles == {'sensors_not_ready': 1, 'command_missing': 1}
    assert d.active_faults == out.faults
    assert pickle.loads(pickle.dumps(d)).active_faults[1].kind is FaultKind.COMMAND_MISSING


def test_latch_is_a_value_and_the_tare_reads_subjects(b2b) -> None:
    """An ADC board silent for 20 ms: its fault names the board; its latch does not block a tare."""
    rig = b2b(faults=[FaultSpec('silent_board', 'adc', START, START + 0.02)])
    k = rig.run_until(lambda out: 'board_silent' in out.fault_kinds(), 400)
    assert k is not None
    silent = next(f for f in rig.out.faults if f.kind is FaultKind.BOARD_SILENT)
    assert silent.subjects == ('ADC_BOARD',) and not silent.latched
    # torque off (faulted cycle) and a fault of the load cells' board active: refused
    with pytest.raises(RuntimeError, match=r'a load-cell fault is active \(board_silent: '):
        rig.core.start_tare(unloaded_confirmed=True)
    for _ in range(100):  # the board speaks again: only the latch is left
        out = rig.step()
    assert out.fault_kinds() == {'fault_latched'}
    (latch,) = out.faults
    assert latch.latched and latch.kind is FaultKind.BOARD_SILENT
    assert latch.subjects == ('ADC_BOARD',)
    assert latch == f'fault_latched: {rig.core.latched_fault}'
    assert rig.core.latched_fault.kind is FaultKind.BOARD_SILENT
    assert not rig.core.latched_fault.latched
    # the controller keeps a latch whatever its kind
    assert controller_faults(out.faults) == (latch,)
    assert rig.core.diagnostics().fault_cycles['fault_latched'] >= 99
    # a latch is not an active fault of the cells: the tare may run (the feet confirmed free)
    rig.core.start_tare(unloaded_confirmed=True)
    assert rig.core.tare_active


def test_a_load_cell_kind_refuses_the_tare(b2b) -> None:
    rig = b2b(faults=[FaultSpec('dead_cell', 'right_front_left', START, level='zero')])
    assert rig.run_until(lambda out: 'load_cell_dead' in out.fault_kinds(), 400) is not None
    with pytest.raises(RuntimeError, match=r'a load-cell fault is active \(load_cell_dead: '):
        rig.core.start_tare(unloaded_confirmed=True)


def test_held_fault_text_becomes_a_value(b2b) -> None:
    rig = b2b()
    rig.run_until(lambda out: out.torque_enabled, 50)
    rig.core.hold_fault('operator_hold: bench test')
    held = rig.core.held_fault
    assert type(held) is Fault and held.kind is FaultKind.OTHER
    assert held.label == 'operator_hold' and held.source is FaultSource.HELD
    out = rig.step()
    assert 'operator_hold: bench test' in out.faults and not out.torque_enabled
    assert 'operator_hold' in out.fault_kinds()
    assert rig.core.latched_fault == 'operator_hold: bench test'
    guard = Fault(FaultKind.COMMANDER_FAULT, '/balance reports ESTOP', source=FaultSource.GUARD)
    rig.core.hold_fault(guard)
    assert rig.core.held_fault is guard
    rig.core.hold_fault('')
    assert rig.core.held_fault == ''


def test_the_distributed_nodes_exchange_faults_as_text_and_read_values_back() -> None:
    """The guard's commander_fault and the balance node's bridge fault: values, same text."""
    from balance_controller.nodes.balance_node import bridge_fault
    from hardware_bridge.nodes.command_guard import CommandGuard

    guard = CommandGuard(None, 'balance', '/joint_commands', None)
    fault = guard.on_state('{"t": 1.0, "state": "fault", "reason": "fall: CoP at the edge"}')
    assert fault == 'commander_fault: /balance reports FAULT (fall: CoP at the edge)'
    assert fault.kind is FaultKind.COMMANDER_FAULT and fault.source is FaultSource.GUARD
    assert guard.on_state('{"t": 2.0, "state": "init", "reason": ""}') == ''
    # what hardware_bridge/state carries (the latched reason's text) comes back as the latch
    latch = bridge_fault({'t': 3.0, 'latched_fault': str(fault), 'held_fault': ''})
    assert latch == f'fault_latched: {fault}'
    assert latch.latched and latch.kind is FaultKind.COMMANDER_FAULT
    assert latch.source is FaultSource.BRIDGE
    assert bridge_fault({'latched_fault': ''}) == '' and bridge_fault([]) == ''
    assert controller_faults((latch,)) == (latch,)
