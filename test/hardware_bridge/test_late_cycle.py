"""A late PC cycle is named `cycle_late`, never a second sender, an encoder jump or a stale board.

The bridge and the mock back to back (conftest.BackToBack), a fake clock: the PC's cycle
comes `missed` periods late while the boards go on sending every period. How the frames of
those periods reach the bridge is one of three policies:

- `queued`: every frame waits on the bus (a deep receive queue);
- `suite`: the composed suite's policy (`Rig.mock_cycle`): at most 10 periods are caught
  up, the periods before them are lost on the bus (the counters show the gap);
- `newest`: only each board's newest frame is left.

Survivable (a warning `cycle_late`, the torque stays on): a gap up to the command timeout
(5 ms: up to 4 missed periods). Beyond it a fault `cycle_late` naming the gap, first in the
cycle's faults, zero torque. Never `counter_conflict`, `encoder_jump`, `board_silent`,
`frame_silent` for a late cycle, however often it happens.
"""

from __future__ import annotations

import pytest

from hardware_bridge.codec import FrameCodec

DT = 0.001

MISNAMED = {'counter_conflict', 'encoder_jump', 'board_silent', 'frame_silent', 'command_stale',
            'foreign_command', 'dac_ack_mismatch'}
#: The composed suite's catch-up bound (hardware_bridge.nodes.rig.Rig.mock_cycle).
CATCH_UP = 10


def warm_up(rig, n: int = 50):
    for _ in range(n):
        out = rig.step()
    assert out.torque_enabled and out.faults == (), out.faults
    return out


def boards_run(rig, missed: int, policy: str) -> None:
    """The boards send the `missed` periods the PC's cycle did not run, by `policy`."""
    mock = rig.mock
    t_last = rig.start_s + (rig.k - 1) * DT
    if policy == 'queued':
        caught = missed
    elif policy == 'suite':
        caught = min(missed, CATCH_UP)
    else:
        caught = 0
    lost = missed - caught
    if lost:
        mock.skip(t_last + lost * DT, lost)
    for i in range(lost + 1, missed + 1):
        mock.cycle(t_last + i * DT)
    rig.k += missed


def split_cycle(rig):
    """One split cycle (the suite's): the mock's frame of now, receive, command, transmit."""
    t = rig.start_s + rig.k * DT
    rig.mock.cycle(t)
    rig.out = rig.core.receive(t)
    rig.core.set_command(t, rig.core.joint_names, rig.command(t))
    out = rig.core.transmit()
    rig.out = out
    rig.k += 1
    return out


def late_cycle(rig, missed: int, policy: str):
    boards_run(rig, missed, policy)
    return split_cycle(rig)


@pytest.mark.parametrize('policy', ['queued', 'suite', 'newest'])
@pytest.mark.parametrize('missed', [2, 4])
def test_a_short_late_cycle_is_a_warning_and_the_torque_stays_on(b2b, missed, policy) -> None:
    rig = b2b('fd')
    warm_up(rig)
    for _ in range(30):  # a late cycle every third cycle: the worst a loaded PC did
        out = late_cycle(rig, missed, policy)
        assert out.faults == (), out.faults
        assert out.torque_enabled
        late = [w for w in out.warnings if w.startswith('cycle_late')]
        assert late == [f'cycle_late: {missed} period(s) missed ({missed + 1:.1f} ms since the '
                        'previous cycle)'], out.warnings
        for _ in range(2):
            out = split_cycle(rig)
            assert out.faults == () and out.torque_enabled, out.faults
    d = rig.core.diagnostics()
    assert d.warning_counts['cycle_late'] == 30
    assert d.latched_fault == ''
    assert sum(d.counter_rejects.values()) == 0


@pytest.mark.parametrize('policy', ['queued', 'suite', 'newest'])
@pytest.mark.parametrize('missed', [5, 20, 200])
def test_a_long_late_cycle_is_a_cycle_late_fault_never_a_second_sender(b2b, missed,
                                                                        policy) -> None:
    rig = b2b('fd')
    warm_up(rig)
    seen: set[str] = set()
    for i in range(12):  # repeated: 4 rejects in 16 cycles was the counter_conflict
        out = late_cycle(rig, missed, policy)
        seen |= out.fault_kinds()
        assert not out.torque_enabled
        assert out.joint_state.effort == (0.0,) * 6
        assert out.faults[0] == (
            f'cycle_late: {missed + 1:.1f} ms since the previous cycle ({missed} periods '
            'missed) > command timeout 5.0 ms: the D/A outputs were held that long'
        ), out.faults
        if i == 0:
            assert rig.core.latched_fault == out.faults[0]
        for _ in range(2):
            out = split_cycle(rig)
            seen |= out.fault_kinds()
            assert not out.torque_enabled  # latched
    assert not seen & MISNAMED, seen
    assert 'cycle_late' in seen
    truth = rig.mock.truth()
    assert not truth.outputs_enabled and set(truth.dac_output_codes.values()) == {0}


@pytest.mark.parametrize('missed', [20, 200])
def test_repeated_late_cycles_are_not_a_second_sender(b2b, missed) -> None:
    """The loaded-PC misdiagnosis: late cycles every few cycles were `counter_conflict`.

    The suite's policy (the periods before the last 10 lost on the bus) makes the first
    frame of each message jump its counter; before the fix each jump was a counter reject,
    and 4 of them in 16 cycles the fault `counter_conflict ... a second sender on this id?`.
    """
    rig = b2b('fd')
    warm_up(rig)
    kinds = []
    for _ in range(8):
        kinds.append(late_cycle(rig, missed, 'suite').fault_kinds())
        for _ in range(2):
            kinds.append(split_cycle(rig).fault_kinds())
    assert not [k for k in kinds if 'counter_conflict' in k], kinds
    assert sum(rig.core.diagnostics().counter_rejects.values()) == 0


@pytest.mark.parametrize('missed', [5, 20, 200])
def test_after_a_long_late_cycle_the_reset_restores_the_torque(b2b, missed) -> None:
    """The late cycle's fault is active in that cycle only: a reset clears its latch."""
    rig = b2b('fd')
    warm_up(rig)
    late_cycle(rig, missed, 'suite')
    for _ in range(20):  # a backlog (queued 200 periods) would be read meanwhile
        out = split_cycle(rig)
    assert out.faults == (f'fault_latched: {rig.core.latched_fault}',), out.faults
    rig.core.reset_faults()
    out = split_cycle(rig)
    assert out.faults == () and out.torque_enabled, out.faults


def test_a_real_second_sender_is_still_caught_while_cycles_run_late(b2b) -> None:
    """Short late cycles (warnings) do not hide a forger: counter_conflict as documented."""
    rig = b2b('fd')
    codec = FrameCodec(rig.config.layout.codec.database)
    evil = rig.intruder()
    warm_up(rig)

    def forge():
        newest = None
        while (m := evil.recv(0.0)) is not None:
            if m.arbitration_id == 0x110:
                newest = m
        d = codec.decode(newest)
        sig = dict(d.signals)
        sig['ENC_COUNTER'] = (sig['ENC_COUNTER'] + 1) % 256
        sig['ENC_L_ANKLE_PITCH'] = (sig['ENC_L_ANKLE_PITCH'] + 100) % 65536
        evil.send(codec.encode('ENC_COUNTS', sig))

    first = None
    for i in range(40):
        if i % 2:
            boards_run(rig, 2, 'queued')
        t = rig.start_s + rig.k * DT
        rig.mock.cycle(t)
        forge()
        out = rig.core.receive(t)
        rig.core.set_command(t, rig.core.joint_names, rig.command(t))
        out = rig.core.transmit()
        rig.k += 1
        if 'counter_conflict' in out.fault_kinds():
            first = i
            break
    # the first forged frame is taken, each later one makes the board's frame a repeat: the
    # fault at the 4th reject (counter_conflict_rejects), as with no late cycle
    assert first == 4, first
    assert not out.torque_enabled


@pytest.mark.parametrize('missed', [2, 5, 20, 200])
@pytest.mark.parametrize('read_stall', [3, 60, 300])
def test_a_late_cycle_stalled_again_before_its_read_is_not_a_second_sender(b2b, missed,
                                                                           read_stall) -> None:
    """Two jumps of the counters in one late cycle, the sum beyond a counter's wrap or not.

    The composed suite's cycle runs the boards up to its start (`missed` periods late: the
    periods before the last 10 lost on the bus), then is preempted before its read, and the
    boards are run again up to the read (`read_stall` periods more, lost the same way): the
    read finds a counter jump, the caught-up frames, a second jump, the newest frame. With
    `missed + read_stall` of 255 or more the first jump (counted modulo 256) used to spend
    the whole allowance, and the second jump was a counter reject of every message.
    """
    rig = b2b('fd')
    warm_up(rig)
    seen: set[str] = set()
    for _ in range(5):  # four rejects in 16 cycles would be counter_conflict
        boards_run(rig, missed, 'suite')
        out = late_cycle(rig, read_stall, 'suite')
        seen |= out.fault_kinds()
        total = missed + read_stall
        late = f'cycle_late: {total + 1:.1f} ms since the previous cycle ({total} periods'
        assert out.faults[0].startswith(late), out.faults
        assert not out.torque_enabled and out.joint_state.effort == (0.0,) * 6
        for _ in range(3):
            out = split_cycle(rig)
            seen |= out.fault_kinds()
        rig.core.reset_faults()
        out = split_cycle(rig)
        assert out.faults == () and out.torque_enabled, out.faults
    d = rig.core.diagnostics()
    assert sum(d.counter_rejects.values()) == 0, d.counter_rejects
    assert not seen & MISNAMED, seen
