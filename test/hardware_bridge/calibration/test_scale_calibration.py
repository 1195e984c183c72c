"""Known-weight scale calibration: the solver, the file, and the cycle on a mis-calibrated mock."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from biped_balance.lockstep.scenarios import RunSpec
from biped_balance.loop import build_cycle, lockstep_spec
from biped_common.joints import CELL_NAMES
from hardware_bridge.calibration.calfile import (
    CalibrationFileError,
    LoadCellCalibrationRecord,
    read_calibration_file,
    write_calibration_file,
)
from hardware_bridge.calibration.scale import (
    GRAVITY_MPS2,
    ScaleCalibrationError,
    Stance,
    solve_scale,
)

# a 2 x 4 grid like the robot's: rows at x = -/+0.07, columns at y = -0.115 ... 0.115
POSITIONS = tuple((x, y) for y in (0.115, 0.035, -0.035, -0.115) for x in (-0.07, 0.07))
TRUE_GAINS = tuple(1e-3 * (1.1 if i % 3 else 0.9) for i in range(8))
OFFSETS = tuple(5000.0 + 10 * i for i in range(8))


def planar_counts(mass_kg: float, cop: tuple[float, float]) -> tuple[float, ...]:
    """Counts of cells of TRUE_GAINS under the planar (equal-stiffness) load of a CoP."""
    import numpy as np

    pos = np.asarray(POSITIONS)
    c = pos.mean(axis=0)
    d = pos - c
    # f = A + B x + C y with sum f = W, sum f x = W cop_x, sum f y = W cop_y
    m = np.array([[8, d[:, 0].sum(), d[:, 1].sum()],
                  [d[:, 0].sum(), (d[:, 0] ** 2).sum(), (d[:, 0] * d[:, 1]).sum()],
                  [d[:, 1].sum(), (d[:, 0] * d[:, 1]).sum(), (d[:, 1] ** 2).sum()]])
    w = mass_kg * GRAVITY_MPS2
    a, b, cc = np.linalg.solve(m, [w, w * (cop[0] - c[0]), w * (cop[1] - c[1])])
    f = a + b * d[:, 0] + cc * d[:, 1]
    return tuple(float(o + fi / g) for o, fi, g in zip(OFFSETS, f, TRUE_GAINS, strict=True))


def test_one_stance_with_a_known_cop_identifies_every_gain() -> None:
    st = Stance(planar_counts(4.12, (0.01, -0.02)), 4.12, (0.01, -0.02))
    sol = solve_scale([st], (1e-3,) * 8, OFFSETS, POSITIONS)
    assert sol.rank == sol.unknowns == 11
    for got, want in zip(sol.newtons_per_count, TRUE_GAINS, strict=True):
        assert got == pytest.approx(want, rel=1e-9)


def test_one_stance_without_its_cop_leaves_two_combinations_free_and_is_refused() -> None:
    st = Stance(planar_counts(4.12, (0.0, 0.0)), 4.12, None)
    with pytest.raises(ScaleCalibrationError, match=r'rank 9 of 11, 2 combination\(s\) free'):
        solve_scale([st], (1e-3,) * 8, OFFSETS, POSITIONS)


def test_stances_at_several_unknown_cops_identify_the_gains() -> None:
    stances = [Stance(planar_counts(4.12, cop), 4.12, None)
               for cop in ((0.0, 0.0), (0.02, 0.03), (-0.015, -0.04))]
    sol = solve_scale(stances, (1e-3,) * 8, OFFSETS, POSITIONS)
    assert sol.rank == sol.unknowns
    for got, want in zip(sol.newtons_per_count, TRUE_GAINS, strict=True):
        assert got == pytest.approx(want, rel=1e-6)


def test_a_wrong_mass_moving_a_gain_beyond_the_bound_is_refused() -> None:
    st = Stance(planar_counts(4.12, (0.0, 0.0)), 12.0, (0.0, 0.0))
    with pytest.raises(ScaleCalibrationError, match='nothing applied'):
        solve_scale([st], (1e-3,) * 8, OFFSETS, POSITIONS)
    with pytest.raises(ValueError, match='mass_kg'):
        Stance((0.0,) * 8, 0.0)


def test_the_file_round_trips_and_is_written_atomically(tmp_path: Path) -> None:
    rec = LoadCellCalibrationRecord(CELL_NAMES, TRUE_GAINS, OFFSETS, '2026-12-24T00:00:00+00:00',
                                    'scale', {'mass_kg': 4.12, 'rank': 11})
    path = write_calibration_file(tmp_path / 'cal' / 'cells.yaml', rec)
    assert not [p for p in path.parent.iterdir() if p.name != 'cells.yaml']  # no tmp left
    back = read_calibration_file(path, CELL_NAMES)
    assert back == rec
    # another cell order: reordered to the bridge's
    order = tuple(reversed(CELL_NAMES))
    again = read_calibration_file(path, order)
    assert again.newtons_per_count == tuple(reversed(TRUE_GAINS))


def test_a_failed_write_leaves_the_old_file_whole(tmp_path: Path, monkeypatch) -> None:
    rec = LoadCellCalibrationRecord(CELL_NAMES, TRUE_GAINS, OFFSETS)
    path = write_calibration_file(tmp_path / 'cells.yaml', rec)
    before = path.read_text()

    def boom(*_a: object) -> None:
        raise OSError('disk full')

    monkeypatch.setattr(os, 'replace', boom)
    other = dataclasses.replace(rec, method='scale')
    with pytest.raises(OSError, match='disk full'):
        write_calibration_file(path, other)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ['cells.yaml']


@pytest.mark.parametrize(('text', 'match'), [
    (None, 'does not exist'),
    ('[1, 2', 'cannot be read'),
    ('- a\n- b\n', 'expected a mapping'),
    ('format: other\n', 'format must be'),
])
def test_a_missing_or_malformed_file_is_a_clear_error(tmp_path: Path, text: str | None,
                                                     match: str) -> None:
    path = tmp_path / 'cells.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(CalibrationFileError, match=match):
        read_calibration_file(path, CELL_NAMES)
    if text is not None:
        assert path.read_text() == text  # nothing lost


def test_bad_values_and_other_cells_are_named(tmp_path: Path) -> None:
    rec = LoadCellCalibrationRecord(CELL_NAMES, TRUE_GAINS, OFFSETS)
    path = write_calibration_file(tmp_path / 'cells.yaml', rec)
    text = path.read_text()
    path.write_text(text.replace(str(TRUE_GAINS[0]), '-1.0', 1))
    with pytest.raises(CalibrationFileError, match=r'newtons_per_count\[0\] = -1.0'):
        read_calibration_file(path, CELL_NAMES)
    write_calibration_file(path, rec)
    with pytest.raises(CalibrationFileError, match='are not the bridge'):
        read_calibration_file(path, (*CELL_NAMES[:7], 'left_front_middle'))


# -- the cycle on the mock whose cells' true gains differ by +/-10 % from the bridge's --------

STILL = RunSpec(name='calibrate', duration_s=12.0,
                ground_pitch={'times_s': [0.0, 5.0, 6.0], 'values': [0.0, 0.0, -0.11]},
                push_y={'times_s': [0.0, 7.0, 7.5], 'values': [0.0, 0.0, 3.0]})


def miscalibrated_cycle(factors: dict[str, float]):
    """The cycle (auto_start off: torque off in INIT) and the mock's cells off by `factors`."""
    spec = lockstep_spec(STILL)
    spec = dataclasses.replace(spec, supervisor=dataclasses.replace(spec.supervisor,
                                                                    auto_start=False))
    cycle, rig = build_cycle(spec)
    g = rig.bridge.newtons_per_count
    true = list(rig.mock.adc.gains_counts_per_n)
    for j, c in enumerate(rig.config.cell_names):
        true[CELL_NAMES.index(c)] = factors[c] / g[j]  # the bridge reads f * factor
    rig.mock.adc.gains_counts_per_n = tuple(true)
    return cycle, rig


def run_and_measure(cycle, rig, calibrate: bool) -> tuple[float, str]:
    """Calibrate in INIT (if asked), start, balance the slope and push; max |CoP - truth|."""
    mock = rig.mock
    pos = mock.physics.cell_positions_m
    worst = 0.0
    cycle.open(0.0)
    try:
        for k in range(9000):
            if calibrate and k == 300:
                assert cycle.calibrate_scale(mock.config.robot.total_mass_kg, (0.0, 0.0),
                                             500) is None
            if k == 1500:
                assert cycle.start() is None
            rec = cycle.step(k * 0.001)
            if k > 1500 and rec.est.valid:
                f = mock.physics.cell_forces_n
                total = sum(f)
                tx = sum(a * p[0] for a, p in zip(f, pos, strict=True)) / total
                ty = sum(a * p[1] for a, p in zip(f, pos, strict=True)) / total
                worst = max(worst, abs(rec.est.cop_x_in_base_m - tx),
                            abs(rec.est.cop_y_in_base_m - ty))
        assert str(rec.cmd.state) == 'balance'
    finally:
        cycle.close()
    return worst, rig.bridge.scale_status


@pytest.mark.parametrize('pattern', ['front_rear', 'alternate'])
def test_the_calibrated_cop_is_within_1_mm_of_the_truth_on_a_10_percent_mock(
        pattern: str) -> None:
    if pattern == 'front_rear':
        factors = {c: 1.1 if '_front_' in c else 0.9 for c in CELL_NAMES}
    else:
        factors = {c: 1.1 if i % 2 else 0.9 for i, c in enumerate(CELL_NAMES)}
    before, _ = run_and_measure(*miscalibrated_cycle(factors), calibrate=False)
    cycle, rig = miscalibrated_cycle(factors)
    after, status = run_and_measure(cycle, rig, calibrate=True)
    assert status.startswith('applied'), status
    assert after < 1e-3, (before, after)
    if pattern == 'front_rear':
        assert before > 5e-3  # the uncalibrated CoP is millimetres off
    rec = rig.bridge.calibration_record
    assert rec.method == 'scale' and rec.details['rank'] == 11 and rec.date_utc
    for j, c in enumerate(rig.config.cell_names):  # the gains found are the true ones
        true = 1.0 / rig.mock.adc.gains_counts_per_n[CELL_NAMES.index(c)]
        assert rig.bridge.newtons_per_count[j] == pytest.approx(true, rel=2e-3)


def test_the_scale_calibration_is_refused_while_the_torque_is_on() -> None:
    cycle, rig = miscalibrated_cycle(dict.fromkeys(CELL_NAMES, 1.0))
    cycle.open(0.0)
    try:
        assert cycle.start() is None
        for k in range(100):
            rec = cycle.step(k * 0.001)
        assert rec.out.torque_enabled
        reason = cycle.calibrate_scale(4.12, (0.0, 0.0))
        assert reason is not None and 'torque is enabled' in reason
        record = LoadCellCalibrationRecord(tuple(rig.config.cell_names),
                                           rig.bridge.newtons_per_count,
                                           rig.bridge.offset_counts)
        assert 'torque is enabled' in (cycle.set_calibration(record) or '')
    finally:
        cycle.close()


def test_a_stance_without_its_cop_is_kept_and_the_reason_given() -> None:
    cycle, rig = miscalibrated_cycle(dict.fromkeys(CELL_NAMES, 1.0))
    cycle.open(0.0)
    try:
        for k in range(800):
            if k == 100:
                assert cycle.calibrate_scale(4.12, None, 200) is None
            cycle.step(k * 0.001)
        assert 'not identifiable' in rig.bridge.scale_status
        assert rig.bridge.scale_stances == 1 and rig.bridge.calibration_revision == 0
        bad = cycle.calibrate_scale(40.0, (0.0, 0.0))
        assert bad is not None and 'not the weight of 40 kg' in bad
    finally:
        cycle.close()


def test_the_scale_warnings_are_fault_values_of_their_kinds() -> None:
    """A stance kept unsolved, then one solved, then one aborted: each warning's kind."""
    from biped_common.faults import Fault, FaultKind

    cycle, rig = miscalibrated_cycle(dict.fromkeys(CELL_NAMES, 1.0))
    found: list[str] = []
    cycle.open(0.0)
    try:
        for k in range(1500):
            if k == 100:  # no CoP: kept, not identified
                assert cycle.calibrate_scale(4.12, None, 200) is None
            if k == 500:  # with its CoP: solved from both stances
                assert cycle.calibrate_scale(4.12, (0.0, 0.0), 200) is None
            if k == 900:
                assert cycle.calibrate_scale(4.12, (0.0, 0.0), 400) is None
            if k == 1000:  # the robot is lifted off its cells: the stance stops
                rig.mock.adc.gains_counts_per_n = (0.0,) * len(CELL_NAMES)
            found.extend(w for w in cycle.step(k * 0.001).out.warnings
                         if w.startswith('scale_'))
    finally:
        cycle.close()
    kinds = [w.kind for w in found if isinstance(w, Fault)]
    assert len(kinds) == len(found), found
    assert kinds[:2] == [FaultKind.SCALE_CALIBRATION_FAILED, FaultKind.SCALE_CALIBRATION_DONE]
    assert kinds[2:] == [FaultKind.SCALE_STANCE_ABORTED], found
    assert 'not the weight of 4.12 kg' in found[2].detail
