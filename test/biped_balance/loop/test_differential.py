"""The lockstep runner and the suite's cycle: the same scenario, bit-identical.

20 s of pilot-slope with injected faults (a dead load cell, a silent encoder board, D/A
send errors, an e-stop), each followed by the operator's reset, through

- the lockstep runner (`LockstepRunner.step`, `reset_faults`, `stop`), and
- the composed suite's cycle as the suite builds it: `suite_spec` of the values its
  parameters take by default (`core_defaults`, `supervisor_config_of`, the composed
  command timeout), `build_cycle`, stepped in simulated time (no clock: the read is
  stamped at the tick), its requests called as its services call them
  (`ControlCycle.reset`, `stop`),

gives the same commands, states, reasons, bridge faults and sensor data at every tick.
A driver that filtered the bridge faults or reset the latch differently would part.
"""

from __future__ import annotations

import dataclasses

import can
import pytest

from biped_balance.lockstep import runner as runner_module
from biped_balance.lockstep.canbus import open_virtual_bus
from biped_balance.lockstep.runner import DT_S, LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.loop import (
    build_cycle,
    core_defaults,
    load_bridge,
    suite_spec,
    supervisor_config_of,
)

FAULTS = {
    'cell': {'kind': 'dead_cell', 'target': 'left_front_left', 'start_s': 3.0, 'end_s': 3.01},
    'board': {'kind': 'silent_board', 'target': 'counter', 'start_s': 7.0, 'end_s': 7.01},
}
#: D/A send errors (the bridge's bus raises on send), s.
SEND_ERROR_S = (11.0, 11.002)
ESTOP_S = 15.0
#: The operator's resets, s: each once its fault has ended, soon enough that the robot,
#: at zero torque meanwhile, has not fallen.
RESET_S = (3.03, 7.03, 11.03, 15.03)
DURATION_S = 20.0
#: Composed mode's default command age limit (the suite's `composed_command_timeout_s`).
COMPOSED_COMMAND_TIMEOUT_S = 0.05


class FlakyBus:
    """A python-can bus whose send raises while `fail[0]` is set (the bridge's buses only)."""

    def __init__(self, bus: can.BusABC, fail: list[bool]) -> None:
        self._bus = bus
        self._fail = fail

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self._bus.recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._fail[0]:
            msg_ = 'injected D/A send error'
            raise can.CanOperationError(msg_)
        self._bus.send(msg, timeout)

    def shutdown(self) -> None:
        self._bus.shutdown()


class Opener:
    """Opens the virtual buses: the mock's as they are, the bridge's flaky (after `arm`)."""

    def __init__(self) -> None:
        self.fail = [False]
        self.bridge_side = False

    def __call__(self, channel: str, *, fd: bool, fast: bool = True, **kw: object
                 ) -> can.BusABC:
        bus = open_virtual_bus(channel, fd=fd, fast=fast, **kw)
        return FlakyBus(bus, self.fail) if self.bridge_side else bus


def _row(rec) -> str:
    """One tick as exact text (repr round-trips floats; NaN compares equal as text)."""
    out, est, cmd = rec.out, rec.est, rec.cmd
    js = out.joint_state
    return repr((rec.read_s, cmd.effort_nm, cmd.enabled, str(cmd.state), cmd.reason,
                 cmd.sagittal_integral, cmd.frontal_integral, out.faults, out.warnings,
                 out.torque_enabled, js.position, js.velocity, js.effort,
                 out.load_cells.data, est.valid, est.cop_x_in_base_m, est.cop_y_in_base_m))


def _schedule(k: int) -> tuple[bool, bool, bool]:
    """(send error now, e-stop now, reset now) at tick k."""
    t = k * DT_S
    return (SEND_ERROR_S[0] <= t < SEND_ERROR_S[1], k == round(ESTOP_S / DT_S),
            any(k == round(r / DT_S) for r in RESET_S))


def _spec():
    return dataclasses.replace(builtin_scenario('pilot-slope').runs[0], faults=FAULTS,
                               duration_s=DURATION_S)


def run_lockstep(monkeypatch) -> tuple[list[str], list, list]:
    opener = Opener()
    monkeypatch.setattr(runner_module, 'open_virtual_bus', opener)
    runner = LockstepRunner(_spec(), stage_timing=False)
    opener.bridge_side = True  # the bridge's buses are opened by open()
    rows, refusals = [], []
    runner.open()
    try:
        for k in range(runner.n_ticks):
            send_error, estop, reset = _schedule(k)
            if estop:
                refusals.append(runner.stop('e-stop (test)'))
            if reset:
                refusals.append((runner.bridge.latched_fault, runner.reset_faults()))
            opener.fail[0] = send_error
            runner.step()
            rows.append(_row(runner.cycle.last))
    finally:
        runner.close()
    return rows, list(runner.supervisor.transitions), refusals


def run_suite_cycle() -> tuple[list[str], list, list]:
    run = _spec()
    bridge_params = {'config_file': 'hardware_bridge.yaml', 'interface': '', 'channel': ''}
    defaults = core_defaults(load_bridge(bridge_params['config_file']), run)
    spec = suite_spec(bridge_params, run, supervisor=supervisor_config_of(defaults),
                      estimator=defaults.estimator,
                      command_timeout_s=COMPOSED_COMMAND_TIMEOUT_S)
    opener = Opener()
    cycle, _rig = build_cycle(spec, clock=None,
                              open_virtual=lambda channel, fd: opener(channel, fd=fd))
    opener.bridge_side = True
    rows, refusals = [], []
    cycle.open(0.0)
    try:
        for k in range(round(DURATION_S / DT_S)):
            send_error, estop, reset = _schedule(k)
            if estop:  # the suite's ~/stop (its stamp is the request's time)
                refusals.append(cycle.stop('e-stop (test)', k * DT_S))
            if reset:  # the suite's /balance/reset
                refusals.append((cycle.bridge.latched_fault, cycle.reset()))
            opener.fail[0] = send_error
            rows.append(_row(cycle.step(k * DT_S)))
    finally:
        cycle.close()
    return rows, list(cycle.supervisor.transitions), refusals


@pytest.fixture(scope='module')
def both():
    with pytest.MonkeyPatch.context() as mp:
        lockstep = run_lockstep(mp)
    return lockstep, run_suite_cycle()


def test_the_scenario_faults_resets_and_recovers_each_time(both):
    (rows, transitions, refusals), _ = both
    states = [(round(t, 3), str(s), r) for t, s, r in transitions]
    faults = [(t, r) for t, s, r in states if s in ('fault', 'estop')]
    assert len(faults) == 4, states
    assert 'load_cell_dead' in faults[0][1] and 3.0 <= faults[0][0] < 3.01
    assert 'board_silent' in faults[1][1] and 7.0 <= faults[1][0] < 7.01
    assert 'bus_error' in faults[2][1] and SEND_ERROR_S[0] <= faults[2][0] < SEND_ERROR_S[1]
    assert faults[3] == (ESTOP_S, 'e-stop (test)')
    assert refusals[3] is None  # the e-stop (between the third and fourth resets)
    resets = [*refusals[:3], refusals[4]]
    assert [reason for _, reason in resets] == [None] * 4, resets
    # every reset found the bridge latched: the first three by their fault, the e-stop's
    # by its withdrawn command; the reset protocol cleared each latch
    latched = [lat for lat, _ in resets]
    assert 'load_cell_dead' in latched[0] and 'board_silent' in latched[1]
    assert 'bus_error' in latched[2] and 'command_missing' in latched[3], latched
    # after each reset (stamped at the last update, one tick before): INIT, then HOLD
    # within a few ticks (the latch cleared), BALANCE 2 s later
    for r in RESET_S:
        after = [(t, s) for t, s, _ in states if t >= round(r - DT_S, 3)]
        assert after[0] == (round(r - DT_S, 3), 'init'), (r, after[:3])
        assert after[1][1] == 'hold' and after[1][0] <= r + 0.005, (r, after[:3])
        assert after[2][1] == 'balance', (r, after[:3])
        assert 2.0 <= after[2][0] - after[1][0] <= 2.0 + 1.5 * DT_S, (r, after[:3])
    assert states[-1][1] == 'balance'
    assert rows[-1] != rows[-2]  # still moving: the rows carry the live data


def test_lockstep_and_the_suites_cycle_are_bit_identical(both):
    (rows_l, tr_l, ref_l), (rows_s, tr_s, ref_s) = both
    assert len(rows_l) == len(rows_s) == round(DURATION_S / DT_S)
    first = next((k for k, (a, b) in enumerate(zip(rows_l, rows_s, strict=True)) if a != b),
                 None)
    assert first is None, (f'the drivers part at tick {first}:\n lockstep {rows_l[first]}\n'
                           f' suite    {rows_s[first]}')
    assert repr(tr_l) == repr(tr_s)
    assert ref_l == ref_s
