"""Fig. 14 realignment and the 95 % band, checked against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_balance.report.align import (
    AlignInput,
    align,
    align_by_outcome,
    mean_band,
    outcome_group,
    resample,
)

#: Student's t quantile t_{0.975, 2} (two-sided 95 %, 3 runs), from a table.
T_0975_DF2 = 4.302652729911275
SLOPES = (1.0, 2.0, 4.0)
STARTS = (3.0, 3.5, 4.25)


def _runs() -> list[AlignInput]:
    t = np.arange(41) * 0.25                       # 0 .. 10 s, exact in binary
    runs = []
    for k, (a, s) in enumerate(zip(SLOPES, STARTS, strict=True)):
        pitch = 0.3 * k + a * t                     # a different offset per run
        cop_x = np.where(t >= s + 1.0, 0.06, 0.0)   # |CoP| > 0.05 first at s + 1
        runs.append(AlignInput(f'r{k}', t, pitch, 0.5 * pitch, t, cop_x, np.zeros_like(t)))
    return runs


def test_band_of_three_runs_by_hand():
    values = np.array([[1.0, 2.0], [2.0, 2.0], [4.0, math.nan]])
    mean, low, high, n = mean_band(values)
    # column 0: mean 7/3, s^2 = ((4/3)^2 + (1/3)^2 + (5/3)^2) / 2 = 7/3
    half = T_0975_DF2 * math.sqrt(7.0 / 3.0) / math.sqrt(3.0)
    assert mean[0] == pytest.approx(7.0 / 3.0)
    assert low[0] == pytest.approx(7.0 / 3.0 - half) and high[0] == pytest.approx(7 / 3 + half)
    # column 1: two finite values, equal: zero band (t_{0.975,1} * 0)
    assert n.tolist() == [3, 2] and mean[1] == 2.0 and low[1] == high[1] == 2.0
    one = mean_band(np.array([[1.0], [math.nan]]))
    assert one[0][0] == 1.0 and math.isnan(one[1][0]) and math.isnan(one[2][0])


def test_time_alignment_bases_the_angles_at_the_chosen_time():
    aligned = align(_runs(), 'time', ref_s=2.0, step_s=0.25)
    assert aligned.names == ['r0', 'r1', 'r2'] and aligned.origins_s == [2.0, 2.0, 2.0]
    np.testing.assert_allclose(aligned.tau_s, np.arange(-8, 33) * 0.25)
    tau = aligned.tau_s
    pitch = aligned.runs['ankle_pitch_rad']
    for k, a in enumerate(SLOPES):                 # offset 0.3 k removed: a * (t - 2)
        np.testing.assert_allclose(pitch[k], a * tau, atol=1e-12)
    i = int(np.flatnonzero(tau == 1.0)[0])         # at tau = 1: values 1, 2, 4
    half = T_0975_DF2 * math.sqrt(7.0 / 3.0) / math.sqrt(3.0)
    assert aligned.mean['ankle_pitch_rad'][i] == pytest.approx(7.0 / 3.0)
    assert aligned.high['ankle_pitch_rad'][i] == pytest.approx(7.0 / 3.0 + half)
    np.testing.assert_array_equal(aligned.runs['cop_x_m'][0], np.where(tau >= 2.0, 0.06, 0.0))


def test_threshold_alignment_on_the_first_cop_beyond_the_threshold():
    aligned = align(_runs(), 'threshold', ref_s=2.0, step_s=0.25, threshold_m=0.05)
    assert aligned.origins_s == [4.0, 4.5, 5.25]
    tau = aligned.tau_s
    assert tau[0] == -4.0 and tau[-1] == 4.75       # the span every run covers
    for k in range(3):
        np.testing.assert_array_equal(aligned.runs['cop_x_m'][k], np.where(tau >= 0, 0.06, 0))
    i = int(np.flatnonzero(tau == 0.0)[0])          # a (origin - 2): 2, 5, 13
    vals = np.array([2.0, 5.0, 13.0])
    half = T_0975_DF2 * vals.std(ddof=1) / math.sqrt(3.0)
    assert aligned.mean['ankle_pitch_rad'][i] == pytest.approx(20.0 / 3.0)
    assert aligned.low['ankle_pitch_rad'][i] == pytest.approx(20.0 / 3.0 - half)
    assert aligned.count['cop_x_m'][i] == 3
    # the CoP band is zero where all runs agree, and the mean CoP steps at tau = 0
    assert aligned.high['cop_x_m'][i] == aligned.low['cop_x_m'][i] == 0.06


def test_runs_that_cannot_be_aligned_are_left_out_and_named():
    runs = _runs()
    never = AlignInput('flat', runs[0].joint_t_s, runs[0].ankle_pitch_rad,
                       runs[0].ankle_roll_rad, runs[0].cop_t_s, np.zeros(41), np.zeros(41))
    short = AlignInput('short', runs[0].joint_t_s[:4], runs[0].ankle_pitch_rad[:4],
                       runs[0].ankle_roll_rad[:4], runs[0].cop_t_s[:4], np.zeros(4),
                       np.zeros(4))
    aligned = align([*runs, never, short], 'threshold', 2.0, 0.25, threshold_m=0.05)
    assert aligned.names == ['r0', 'r1', 'r2']
    reasons = dict(aligned.excluded)
    assert 'never exceeds 0.05 m' in reasons['flat'] and 'does not cover' in reasons['short']
    with pytest.raises(ValueError, match='threshold_m'):
        align(runs, 'threshold', 2.0, 0.25)
    with pytest.raises(ValueError, match='mode'):
        align(runs, 'peak', 2.0, 0.25)


def test_resample_is_nan_outside_and_next_to_nan():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    v = np.array([0.0, 10.0, math.nan, 30.0])
    out = resample(t, v, np.array([-0.5, 0.5, 1.0, 1.5, 3.0, 3.5]))
    assert out[1] == 5.0 and out[2] == 10.0 and out[4] == 30.0
    assert math.isnan(out[0]) and math.isnan(out[3]) and math.isnan(out[5])


@pytest.mark.parametrize(('outcome', 'group'), [
    ('balance', 'survived'), ('hold', 'survived'), ('balance (cut short)', 'survived'),
    ('fault: fall: CoP at the support polygon edge', 'fell'), ('estop: operator', 'fell'),
    ('fault: stale input (from /diagnostics)', 'fell'), ('unknown (no balance/state)', 'unknown'),
    (None, 'unknown'), ('', 'unknown'),
])
def test_outcome_group(outcome, group):
    assert outcome_group(outcome) == group


def test_runs_that_fell_are_never_averaged_with_runs_that_survived():
    """Two survivors near 0 and a fall at 1: the survivors' mean stays theirs, never 1/3."""
    t = np.arange(41) * 0.25
    flat = np.zeros_like(t)
    runs = [AlignInput('ok0', t, flat, flat, t, flat + 0.01, flat),
            AlignInput('down', t, flat + 1.0, flat, t, flat + 0.07, flat),
            AlignInput('ok1', t, flat, flat, t, flat + 0.03, flat)]
    groups = align_by_outcome(runs, ['balance', 'fault: fall', 'balance'], 'time', 2.0, 0.25)
    assert list(groups) == ['survived', 'fell']
    ok = groups['survived']
    assert ok.names == ['ok0', 'ok1']
    assert np.allclose(ok.mean['cop_x_m'], 0.02)          # (0.01 + 0.03) / 2, not 0.11 / 3
    assert ok.excluded == [('down', 'fell or faulted: not averaged with the runs that kept '
                                    'balance')]
    down = groups['fell']
    assert down.names == ['down'] and np.allclose(down.mean['cop_x_m'], 0.07)
    assert np.all(np.isnan(down.low['cop_x_m']))           # one run: no band
    assert {name for name, _ in down.excluded} == {'ok0', 'ok1'}
    with pytest.raises(ValueError, match='one per run'):
        align_by_outcome(runs, ['balance'], 'time', 2.0, 0.25)
