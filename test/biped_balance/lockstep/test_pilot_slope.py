"""The paper's Sec. 4.2 pilot experiment through the lockstep runner, and its bag read back.

One 20 s pilot-slope run (module fixture, with a bag) serves every test here.
"""

from __future__ import annotations

import json
import math
import random
import shutil
from collections import defaultdict

import numpy as np
import pytest

from biped_balance.lockstep.columns import COL
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import PILOT_SLOPE_RAD, builtin_scenario
from biped_balance.recording import bag_summary, iter_mcap_messages, read_messages, recover_bag
from biped_common.messages import (
    TOPIC_BY_NAME,
    read_float64_multi_array,
    read_joint_state,
    read_point,
    read_vector3,
    read_wrench,
)
from biped_common.model.dynamics import stationary_angle_rad

SPEC = builtin_scenario('pilot-slope').runs[0]
DISTURBANCE_S = 10.0


@pytest.fixture(scope='module')
def pilot(tmp_path_factory):
    bag = tmp_path_factory.mktemp('pilot') / 'pilot-slope'
    runner = LockstepRunner(SPEC, bag)
    result = runner.run()
    return runner, result


def _between(result, name, t0, t1):
    t = result.column('t_s')
    return result.column(name)[(t >= t0) & (t < t1)]


def test_cop_back_within_5_mm_within_5_s_and_stays(pilot) -> None:
    _, result = pilot
    t = result.column('t_s')
    cop = result.column('cop_x_m')
    after = t >= DISTURBANCE_S
    outside = np.flatnonzero(after & ~(np.abs(cop) <= 0.005))
    back_s = t[outside[-1] + 1] - DISTURBANCE_S
    print(f'pilot-slope: CoP back within +-5 mm {back_s:.2f} s after the slope change, '
          f'peak {1e3 * np.nanmax(np.abs(cop[after])):.1f} mm')
    assert back_s <= 5.0
    assert np.all(np.abs(_between(result, 'cop_x_m', DISTURBANCE_S + 5.0, 21.0)) <= 0.005)
    # and before the change, on the slope, the law had centred it too
    assert np.all(np.abs(_between(result, 'cop_x_m', 8.0, DISTURBANCE_S)) <= 0.005)


def test_ankle_displacement_matches_the_stationary_posture(pilot) -> None:
    runner, result = pilot
    params = runner.mock.physics.plane_params['sagittal']
    expected = (stationary_angle_rad(params, -PILOT_SLOPE_RAD)
                - stationary_angle_rad(params, 0.0))
    on_slope = _between(result, 'q_left_ankle_pitch', 9.5, 10.0).mean()
    flat = _between(result, 'q_left_ankle_pitch', 19.5, 20.0).mean()
    measured = on_slope - flat
    print(f'pilot-slope: ankle displacement {measured:.4f} rad, model {expected:.4f} rad '
          f'(ankle height {params.ankle_height_m} m; paper: 0.161 measured, 0.156 expected)')
    assert measured == pytest.approx(expected, rel=0.10)
    # joint position = the paper's ankle angle: the bridge reads the true angle
    assert on_slope == pytest.approx(_between(result, 'true_ankle_pitch_rad', 9.5, 10.0).mean(),
                                     abs=2e-4)


def test_no_contact_lost_no_fault(pilot) -> None:
    _, result = pilot
    assert not result.summary['contact_lost']
    assert result.summary['fault'] is None
    assert [(t, s) for t, s, _ in result.transitions] == [(0.0, 'init'), (0.0, 'hold'),
                                                          (2.0, 'balance')]


def test_torque_near_zero_at_rest(pilot) -> None:
    _, result = pilot
    tau = _between(result, 'sagittal_torque_nm', 19.0, 20.0)
    print(f'pilot-slope: mean |tau| over the last second {np.abs(tau).mean() * 1e3:.2f} mN m')
    assert np.abs(tau).mean() < 0.01   # N m (the peak after the change is ~1 N m)


def test_summary_numbers(pilot) -> None:
    _, result = pilot
    s = result.summary
    assert abs(s['final_cop_x']) < 0.002 and abs(s['final_cop_y']) < 0.002
    assert s['final_ankle_pitch'] == pytest.approx(result.column('q_left_ankle_pitch')[-1])
    assert 0.005 < s['max_abs_cop_x'] < 0.06
    assert set(s['stage_us_per_tick']) == {'mock', 'can', 'bridge', 'conversion', 'estimator',
                                           'balance', 'bag'}
    assert all(v > 0 for v in s['stage_us_per_tick'].values())
    json.dumps(s, allow_nan=False)


@pytest.fixture(scope='module')
def bag_messages(pilot):
    runner, _ = pilot
    by_topic = defaultdict(list)
    for topic, ns, msg in read_messages(runner.bag_path):
        by_topic[topic].append((ns, msg))
    return by_topic


def test_every_topic_at_its_rate(pilot, bag_messages) -> None:
    runner, result = pilot
    n = result.series.shape[0]
    for name, spec in TOPIC_BY_NAME.items():
        topic = name if name.startswith('/') else '/' + name
        got = len(bag_messages[topic])
        if spec.rate_hz == 1000.0:
            assert got == n, topic
        elif name == '/diagnostics':
            assert got == round(SPEC.duration_s), topic       # 1 Hz, at t = 0, 1, ... 19 s
        elif name == 'balance/state':
            assert got == len(result.transitions), topic
        elif name == 'balance/margin':
            assert got == n // 10, topic                        # 100 Hz, every 10th tick
        else:
            assert got == 1, topic
    info = bag_summary(runner.bag_path)
    assert info['message_count'] == sum(len(v) for v in bag_messages.values())
    run_info = json.loads(info['custom_data']['biped_balance.run_info'])
    assert run_info['laws']['sagittal'] == {'law': 'gc-cop', 'kd': 0.001, 'kp': 20.0,
                                            'kf': 90.0, 'equation': 20}
    assert json.loads(bag_messages['/run_info'][0][1].data) == run_info
    assert run_info['calibration']['encoder_zero_offset_rad'][2] == pytest.approx(0.1576,
                                                                                  abs=1e-4)


def test_stamps_monotonic(bag_messages) -> None:
    for topic, msgs in bag_messages.items():
        stamps = [ns for ns, _ in msgs]
        assert stamps == sorted(stamps), topic
        if topic != '/balance/state':  # INIT and HOLD are both at t = 0
            assert len(set(stamps)) == len(stamps), topic
        if hasattr(msgs[0][1], 'header'):
            header = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs]
            assert header == stamps, topic


def test_bag_series_equal_the_runner_series(pilot, bag_messages) -> None:
    _, result = pilot
    s = result.series
    js = [read_joint_state(m) for _, m in bag_messages['/joint_states']]
    assert np.array_equal([j.position for j in js],
                          s[:, [COL[f'q_{n}'] for n in js[0].name]])
    assert np.array_equal([j.velocity for j in js], s[:, [COL[f'v_{n}'] for n in js[0].name]])
    assert np.array_equal([j.effort for j in js],
                          s[:, [COL[f'applied_{n}'] for n in js[0].name]])
    cmd = [read_joint_state(m) for _, m in bag_messages['/joint_commands']]
    assert np.array_equal([c.effort for c in cmd], s[:, [COL[f'cmd_{n}'] for n in cmd[0].name]])
    cop = np.array([read_point(m)[2] for _, m in bag_messages['/cop']])
    np.testing.assert_array_equal(cop[:, 0], s[:, COL['cop_x_m']])
    np.testing.assert_array_equal(cop[:, 1], s[:, COL['cop_y_m']])
    truth = np.array([read_point(m)[2] for _, m in bag_messages['/mock/truth/cop']])
    np.testing.assert_array_equal(truth[:, 0], s[:, COL['true_cop_x_m']])
    ground = np.array([read_vector3(m)[2] for _, m in bag_messages['/mock/truth/ground']])
    np.testing.assert_array_equal(ground[:, 1], s[:, COL['ground_pitch_rad']])
    fz = [read_wrench(m)[2][2] + read_wrench(r)[2][2] for (_, m), (_, r) in
          zip(bag_messages['/left_foot/wrench'], bag_messages['/right_foot/wrench'],
              strict=True)]
    np.testing.assert_allclose(fz, s[:, COL['total_force_n']], rtol=1e-12)
    labels, cells = read_float64_multi_array(bag_messages['/load_cells'][5][1])
    assert labels[0] == 'left_front_left' and len(cells) == 8
    states = [json.loads(m.data) for _, m in bag_messages['/balance/state']]
    assert [(d['t'], d['state'], d['reason']) for d in states] == [
        (t, str(st), r) for t, st, r in result.transitions]


def test_diagnostics_content(bag_messages) -> None:
    _, diag = bag_messages['/diagnostics'][5]
    names = [s.name for s in diag.status]
    assert names == ['biped_balance: hardware_bridge', 'biped_balance: balance',
                     'biped_balance: lockstep']
    values = {kv.key: kv.value for kv in diag.status[1].values}
    assert values['state'] == 'balance'
    lock = {kv.key: kv.value for kv in diag.status[2].values}
    assert float(lock['mock_us_per_tick']) > 0


@pytest.fixture(scope='module')
def records(pilot):
    runner, _ = pilot
    mcap = next(runner.bag_path.glob('*.mcap'))
    return mcap, [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(mcap)]


@pytest.mark.parametrize('seed', range(2))
def test_truncated_bag_keeps_the_messages_before_the_cut(pilot, records, tmp_path, seed) -> None:
    runner, _ = pilot
    mcap, full = records
    data = mcap.read_bytes()
    cut = random.Random(seed).randrange(len(data) // 10, len(data) // 2)
    bag = tmp_path / 'cut'
    bag.mkdir()
    shutil.copy(runner.bag_path / 'metadata.yaml', bag)
    (bag / mcap.name).write_bytes(data[:cut])
    got = [(m.topic, m.log_time_ns, m.data) for m in iter_mcap_messages(bag / mcap.name)]
    assert got == full[:len(got)]
    assert len(got) >= 0.9 * len(full) * cut / len(data) - 2000   # lost: < one chunk
    out, n = recover_bag(bag)
    assert n == len(got) and bag_summary(out)['message_count'] == n
    print(f'cut at byte {cut} of {len(data)}: {n} of {len(full)} messages recovered')


def test_realtime_factor_reported(pilot) -> None:
    _, result = pilot
    rtf = result.summary['realtime_factor']
    print(f'pilot-slope realtime factor (bag included, machine shared): {rtf:.2f}')
    assert rtf is not None and math.isfinite(rtf)
