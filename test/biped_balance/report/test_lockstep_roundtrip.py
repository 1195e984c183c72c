"""Round trip: bags written by the lockstep runner yield the runner's own series."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from biped_balance.lockstep.columns import STATE_CODES
from biped_balance.lockstep.runner import run_spec
from biped_balance.lockstep.scenarios import RunSpec
from biped_balance.report.bagio import open_bag
from biped_balance.report.metrics import MetricOptions, run_metrics
from biped_balance.report.series import load_series, series_of_bag
from biped_common.joints import JOINT_NAMES

SPEC = RunSpec(name='roundtrip', duration_s=4.0, hold_duration_s=1.0,
               ground_pitch={'times_s': [0.0, 2.5, 2.52], 'values': [-0.06, -0.06, 0.0]})


@pytest.fixture(scope='module')
def runner_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp('lockstep') / 'roundtrip'
    result = run_spec(SPEC, bag=bag)
    return bag, result


def test_series_from_the_runner_bag_equal_the_runner_series(runner_bag):
    bag, result = runner_bag
    run = load_series(bag)
    t = result.column('t_s')
    assert not run.truncated and run.warnings == []
    np.testing.assert_allclose(run.joint_t_s, t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.cop_t_s, t, rtol=0, atol=1e-9)
    for j in JOINT_NAMES:
        np.testing.assert_array_equal(run.joint(j), result.column(f'q_{j}'), err_msg=j)
        np.testing.assert_array_equal(run.command_effort_nm[:, JOINT_NAMES.index(j)],
                                      result.column(f'cmd_{j}'), err_msg=j)
    np.testing.assert_array_equal(run.cop_x_m, result.column('cop_x_m'))
    np.testing.assert_array_equal(run.cop_y_m, result.column('cop_y_m'))
    np.testing.assert_array_equal(run.ground_pitch_rad, result.column('ground_pitch_rad'))
    assert [(round(ts, 9), s) for ts, s, _ in run.states] == \
        [(round(ts, 9), s) for ts, s, _ in result.transitions]
    # the state column of the runner = the last transition at or before each tick
    codes = np.array([STATE_CODES[s] for _, s, _ in run.states])
    idx = np.searchsorted([ts for ts, _, _ in run.states], t, side='right') - 1
    np.testing.assert_array_equal(codes[idx], result.column('state'))
    assert run.run_info == result.run_info and run.run_info_source == 'topic'


def test_metrics_of_the_runner_bag(runner_bag):
    bag, result = runner_bag
    m = run_metrics(load_series(bag), MetricOptions())
    assert m['scenario'] == 'roundtrip'
    # the outcome is the last state, with the reason after ': ' when it is FAULT / ESTOP
    assert m['outcome'].split(':')[0] == result.summary['final_state']
    assert m['control_switch_s'] == pytest.approx(1.0)
    assert m['disturbance_s'] == pytest.approx(2.5, abs=0.0015)   # the ground's first change
    # the edges are the model's foot half lengths the runner's run_info carries
    assert m['foot_edge_source'] == 'run_info/run_info'
    assert m['foot_edge_x_m'] == result.run_info['model']['sagittal']['foot_half_length_m']
    peak = np.nanmax(np.abs(result.column('cop_x_m')[result.column('t_s') >= 2.5]))
    assert abs(m['peak_cop_x_m']) == pytest.approx(peak)


def test_a_runner_bag_killed_mid_run_is_read_to_the_cut(runner_bag, tmp_path):
    """The runner's provisional metadata.yaml and flushed chunks: cut the file, read on."""
    bag, result = runner_bag
    crashed = tmp_path / 'crashed'
    shutil.copytree(bag, crashed)
    mcap = next(crashed.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    opened = open_bag(crashed)
    assert opened.truncated and any('cut short' in w for w in opened.warnings)
    run = series_of_bag(opened)
    n = run.joint_t_s.size
    assert 0 < n < result.series.shape[0]
    np.testing.assert_array_equal(run.joint('left_ankle_pitch'),
                                  result.column('q_left_ankle_pitch')[:n])
    assert math.isfinite(run.duration_s())


def test_the_runner_bag_without_its_run_info_topic_uses_the_metadata(tmp_path):
    spec = RunSpec(name='meta', duration_s=0.5, hold_duration_s=0.2,
                   rates_hz={'run_info': 0.0})        # run_info not recorded as a topic
    result = run_spec(spec, bag=tmp_path / 'meta')
    run = load_series(tmp_path / 'meta')
    assert '/run_info' not in run.topics
    assert run.run_info == result.run_info and run.run_info_source == 'metadata'
