"""The bridge's thresholds, each at, just below and just above its value (fake boards)."""

from __future__ import annotations

import pytest

DT = 0.001
GOOD = [0.0, 0.0, 0.2, -0.2, 0.5, 0.0]


def step(core, boards, k, efforts=GOOD, send=True):
    if send:
        boards.send()
    core.set_command(k * DT, core.joint_names, efforts)
    return core.cycle(k * DT)


def warm(core, boards, n=5):
    for k in range(n):
        out = step(core, boards, k)
    assert out.torque_enabled and out.faults == ()
    return n


@pytest.mark.parametrize('back', [4, 10, 100])
def test_counter_resync_after_exactly_three_rejects(rig, back) -> None:
    """A board whose counter restarts `back` (> 3) behind loses exactly 3 frames, then is taken."""
    core, boards = rig
    k = warm(core, boards)
    boards.counters['ADC_LOADCELLS'] -= back
    seen = []
    for i in range(6):
        boards.cells = [5000 + 100 * (i + 1)] * 8  # each frame tells which one it is
        out = step(core, boards, k + i)
        seen.append(out.load_cells.data[0])
    d = core.diagnostics()
    assert d.counter_rejects['ADC_LOADCELLS'] == 3
    # frames 1-3 rejected (the values of the last accepted frame stay), frame 4 taken
    # (after the 3rd reject the sequence follows the board), then every frame
    assert seen == pytest.approx([0.0, 0.0, 0.0, 0.4, 0.5, 0.6])
    assert 'counter_conflict' not in core.diagnostics().fault_cycles  # 3 < 4 rejects


@pytest.mark.parametrize(('gap', 'taken'), [(6, True), (7, False)])
def test_counter_gap_at_and_above_max_counter_gap(rig, gap, taken) -> None:
    core, boards = rig
    k = warm(core, boards)
    assert core.config.max_counter_gap == 6
    boards.counters['ADC_LOADCELLS'] += gap - 1  # gap - 1 frames lost
    boards.cells = [6000] * 8
    out = step(core, boards, k)
    assert (out.load_cells.data[0] == pytest.approx(1.0)) is taken
    assert ('counter_reject' in out.warning_kinds()) is not taken
    assert ('frames_lost' in out.warning_kinds()) is taken


@pytest.mark.parametrize(('spacing', 'fault'), [(5, True), (6, False)])
def test_counter_conflict_four_reject_cycles_within_sixteen(rig, spacing, fault) -> None:
    """Rejects in 4 distinct cycles: spaced 5 apart they span 16 cycles (fault), 6: 19."""
    core, boards = rig
    k = warm(core, boards)
    faults = set()
    for i in range(3 * spacing + 1):
        if i % spacing == 0:  # a stale copy of the previous frame: a repeat, rejected
            boards.send_raw('can0', boards.frame('ENC_COUNTS',
                                                 boards.counters['ENC_COUNTS'] - 1))
        out = step(core, boards, k + i)
        faults |= out.fault_kinds()
    assert core.diagnostics().counter_rejects['ENC_COUNTS'] == 4
    assert ('counter_conflict' in faults) is fault


@pytest.mark.parametrize(('step_counts', 'taken'), [(178, True), (179, True), (180, False)])
def test_encoder_step_limit_at_below_above(rig, step_counts, taken) -> None:
    core, boards = rig
    k = warm(core, boards)
    assert core.config.max_step_counts[2] == 179  # left_ankle_pitch, 20 rad/s
    boards.encoders[2] += step_counts
    out = step(core, boards, k)
    assert ('encoder_jump' in out.fault_kinds()) is not taken


def test_encoder_step_limit_grows_with_the_cycles_since_the_last_sample(rig) -> None:
    core, boards = rig
    k = warm(core, boards)
    boards.skip = {'ENC_COUNTS'}
    step(core, boards, k)
    step(core, boards, k + 1)
    boards.skip = set()
    boards.encoders[2] += 3 * 179  # 3 cycles since the last sample: 537 is plausible
    out = step(core, boards, k + 2)
    assert 'encoder_jump' not in out.fault_kinds(), out.faults
    boards.encoders[2] += 180
    assert 'encoder_jump' in step(core, boards, k + 3).fault_kinds()


@pytest.mark.parametrize(('counts', 'dead'), [(64879, False), (64880, True), (65534, True),
                                              (656, False), (655, True), (0, True)])
def test_rail_margin_at_below_above(rig, counts, dead) -> None:
    core, boards = rig
    assert core.config.load_cells.rail_margin_counts == 655
    k = warm(core, boards)
    boards.cells[4] = counts
    for i in range(core.config.load_cells.dead_cycles):
        out = step(core, boards, k + i)
    assert ('load_cell_dead' in out.fault_kinds()) is dead


@pytest.mark.parametrize(('samples', 'fault'), [(49, False), (50, True)])
def test_frozen_board_after_stuck_cycles_samples(rig, samples, fault) -> None:
    core, boards = rig
    k = warm(core, boards)
    boards.cells = [5200] * 8  # from here on every cell identical: frozen
    for i in range(samples + 1):  # the first frozen frame, then `samples` unchanged ones
        out = step(core, boards, k + i)
    assert ('load_cells_frozen' in out.fault_kinds()) is fault


@pytest.mark.parametrize(('moved', 'fault'), [(49, False), (50, True), (51, True)])
def test_frozen_encoder_partner_range_at_below_above(rig, moved, fault) -> None:
    """`encoder_frozen` iff the partner's range reaches partner_motion_counts (50).

    left_ankle_pitch frozen; its partner moves `moved` counts, then dithers +-1 for 400
    cycles (covering no more range).

    Fails on the old check (the sum of the partner's |steps| passed 50 while dithering).
    """
    core, boards = rig
    cfg = core.config
    assert cfg.encoder_partner_motion_counts == 50 and cfg.encoder_frozen_cycles == 100
    start = boards.encoders[3]
    faults = set()
    for k in range(500):
        ramp = min(k, moved)
        boards.encoders[3] = start + (ramp - k % 2 if ramp == moved else ramp)
        faults |= step(core, boards, k).fault_kinds()
    assert ('encoder_frozen' in faults) is fault


def test_frozen_encoder_partner_out_and_back_counts(rig) -> None:
    """The range, not the net displacement, of the partner counts.

    A partner that swings 50 counts out and back while the joint shows nothing trips the
    check (net displacement 0 at the end).
    """
    core, boards = rig
    start = boards.encoders[3]
    for k in range(150):
        boards.encoders[3] = start + (k if k <= 50 else max(0, 100 - k))
        out = step(core, boards, k)
    assert boards.encoders[3] == start
    assert 'encoder_frozen' in out.fault_kinds()
    assert any('left_ankle_pitch unchanged for 150 samples while right_ankle_pitch moved '
               'through a range of 50 counts' in f for f in out.faults), out.faults
    boards.encoders[2] += 1  # the joint changes: its window starts again
    out = step(core, boards, 150)
    assert 'encoder_frozen' not in out.fault_kinds()
