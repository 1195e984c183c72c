"""simulate_batch(): lanes agree with single runs, per-lane loads, memory, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from balance_controller.control_law import BalanceLaw
from balance_controller.simulation import SUMMARY_KEYS, simulate, simulate_batch
from biped_common.model import PlaneParams
from biped_common.model.loads import ramp_profile, step_profile


def _same(a, b):
    assert tuple(a) == tuple(b) == SUMMARY_KEYS
    for key in SUMMARY_KEYS:
        if a[key] is None or isinstance(a[key], bool):
            assert a[key] == b[key], key
        else:
            assert a[key] == pytest.approx(b[key], abs=1e-9, rel=1e-9), key


@pytest.mark.parametrize('handoff', [None, 0, 1], ids=['scalar', 'masks', 'mixed'])
def test_lanes_agree_with_single_runs_including_contact_switching_and_falls(handoff):
    # Lanes that lose contact are finished by the scalar stepper (default), switch in the
    # vector path with per-lane masks (0), or both (1: the first one handed off).
    params = PlaneParams()
    lanes = {
        'kf': [0.0, 0.075, 0.3, 0.075, 0.05, 0.1],
        'dalpha_rad': [0.0, -0.1, 0.0, 0.05, 0.0, 0.0],
        'body_inertia_kgm2': [0.15, 0.2, 0.15, 0.12, 0.3, 0.15],
        'foot_mass_kg': [0.12, 0.0, 0.12, 0.5, 0.12, 0.12],
    }
    slopes = [0.1, 0.1, 0.1, step_profile(0.25, 1.0), ramp_profile(0.3, 1.0, 1.5), 0.1]
    batch = simulate_batch(params, BalanceLaw(), lanes, slope=slopes, duration_s=6.0,
                           record_every=7, scalar_handoff=handoff)
    for i in range(6):
        law = BalanceLaw(kf=lanes['kf'][i], dalpha_rad=lanes['dalpha_rad'][i])
        p = PlaneParams(body_inertia_kgm2=lanes['body_inertia_kgm2'][i],
                        foot_mass_kg=lanes['foot_mass_kg'][i])
        single = simulate(p, law, slope=slopes[i], duration_s=6.0, record_every=7)
        _same(batch.summaries[i], single.summary)
        assert bool(batch.fell[i]) == single.fell
        assert np.allclose(batch.series['theta_rad'][:, i], single.theta_rad, atol=1e-9)
        assert np.allclose(batch.series['heel_n'][:, i], single.heel_n, atol=1e-6)
        assert np.array_equal(batch.series['contact'][:, i], single.contact)
        assert batch.stationary_angle_rad[i] == pytest.approx(single.stationary_angle_rad)
    assert batch.fell.tolist() == [False, False, True, True, False, False]
    assert batch.summary_arrays['final_theta'].shape == (6,)
    assert math.isnan(batch.summary_arrays['contact_lost_time'][0])


@pytest.mark.parametrize('bilateral', [True, False])
def test_batch_reports_falls_like_the_single_run(bilateral):
    # A fall while both edges push (fall limit 0.05 rad) is a contact loss in both.
    params = PlaneParams(bilateral_contact=bilateral, fall_body_angle_rad=0.05)
    lanes = {'kf': [0.075, 0.0]}
    batch = simulate_batch(params, BalanceLaw(), lanes, slope=[0.1, 0.0], duration_s=3.0)
    for i, slope in enumerate((0.1, 0.0)):
        single = simulate(params, BalanceLaw(kf=lanes['kf'][i]), slope=slope, duration_s=3.0)
        _same(batch.summaries[i], single.summary)
    fallen = batch.summaries[0]
    assert fallen['fell'] is True and fallen['fall_time'] == 0.239
    assert fallen['contact_lost'] is True and fallen['contact_lost_time'] == 0.239
    assert batch.summaries[1]['fell'] is False and batch.summaries[1]['fall_time'] is None
    assert batch.summary_arrays['fell'].tolist() == [True, False]
    assert math.isnan(batch.summary_arrays['fall_time'][1])


@pytest.mark.parametrize('handoff', [None, 0])
def test_a_diverging_lane_ends_as_diverged_like_the_single_run(handoff):
    lanes = {'theta_d_rad': [0.0, 1e300], 'kf': [0.075, 0.075]}
    batch = simulate_batch(PlaneParams(), BalanceLaw(), lanes, slope=0.1, duration_s=4.0,
                           scalar_handoff=handoff)
    single = simulate(PlaneParams(), BalanceLaw(theta_d_rad=1e300), slope=0.1, duration_s=4.0)
    bad = batch.summaries[1]
    assert bad['diverged'] is True and bad['fell'] is True and bad['settling_time'] is None
    assert bad['fall_time'] == single.summary['fall_time'] == 0.001
    assert math.isnan(bad['final_theta'])
    assert batch.diverged.tolist() == [False, True]
    assert batch.summaries[0]['diverged'] is False and batch.summaries[0]['fell'] is False
    assert batch.summaries[0]['settling_time'] is not None


def test_bilateral_cop_law_and_pushes_per_lane():
    params = PlaneParams(bilateral_contact=True, ankle_height_m=0.065)
    law = BalanceLaw(kind='gc-cop', kf=60.0)
    lanes = {'pd_m': [0.0, 0.01, -0.01], 'kd': [1.25, 1.0, 1.5]}
    push = [0.0, 3.0, -2.0]
    batch = simulate_batch(params, law, lanes, slope=0.05, push_x=push, duration_s=3.0)
    for i in range(3):
        single = simulate(params, BalanceLaw(kind='gc-cop', kf=60.0, pd_m=lanes['pd_m'][i],
                                             kd=lanes['kd'][i]),
                          slope=0.05, push_x=push[i], duration_s=3.0)
        _same(batch.summaries[i], single.summary)


def test_saturation_lanes_agree():
    lanes = {'torque_limit_nm': [0.2, 0.5], 'kf': [0.1, 0.2]}
    batch = simulate_batch(PlaneParams(), BalanceLaw(), lanes, slope=0.1, duration_s=3.0)
    for i in range(2):
        single = simulate(PlaneParams(), BalanceLaw(kf=lanes['kf'][i],
                                                    torque_limit_nm=lanes['torque_limit_nm'][i]),
                          slope=0.1, duration_s=3.0)
        _same(batch.summaries[i], single.summary)


def test_series_are_decimated_and_optional():
    none = simulate_batch(lanes={'kf': [0.05, 0.1]}, slope=0.1, duration_s=2.0)
    assert none.series == {} and none.time_s.size == 0
    some = simulate_batch(lanes={'kf': [0.05, 0.1]}, slope=0.1, duration_s=2.0,
                          record_every=50)
    assert some.time_s.shape == (41,)
    assert some.series['theta_rad'].shape == (41, 2)
    single = simulate(law=BalanceLaw(kf=0.1), slope=0.1, duration_s=2.0, record_every=50)
    assert np.allclose(some.series['theta_rad'][:, 1], single.theta_rad, atol=1e-12)
    assert np.allclose(some.series['heel_n'][:, 1], single.heel_n, atol=1e-9)


@pytest.mark.parametrize(
    ('kwargs', 'words'),
    [
        ({'lanes': {'gain': [1.0]}}, "unknown lane parameter 'gain'"),
        ({'lanes': {'kf': [0.1, 0.2], 'kd': [1.0]}}, 'different lengths'),
        ({'lanes': {'kf': [[0.1]]}}, 'must be a 1-D sequence'),
        ({'lanes': {'body_inertia_kgm2': [0.2, 0.01]}}, r'lane 1: body_inertia_kgm2 = 0.01 is '
                                                        r'below M L\^2'),
        ({'lanes': {'kf': [0.1, math.nan]}}, 'lane 1: kf must be finite'),
        ({'lanes': {'kf': []}}, 'at least one lane'),
        ({'slope': [0.1, math.nan]}, r'slope\[1\] must be finite'),
        ({'dt_s': -0.001}, r'dt_s must be in \(0, 0.1\]'),
        ({'record_every': 0}, 'record_every must be None or an int >= 1'),
        ({'scalar_handoff': -1}, 'scalar_handoff must be None or an int >= 0'),
    ],
)
def test_bad_batch_input(kwargs, words):
    with pytest.raises(ValueError, match=words):
        simulate_batch(**{'duration_s': 0.1, **kwargs})


@settings(max_examples=12, deadline=None)
@given(
    kd=st.floats(0.5, 3.0), kp=st.floats(5.0, 30.0), kf=st.floats(0.0, 0.4),
    dalpha=st.floats(-0.15, 0.1), inertia=st.floats(0.09, 0.4), foot=st.floats(0.0, 1.0),
    alpha=st.floats(-0.3, 0.3), h=st.sampled_from([0.0, 0.065]),
)
def test_random_lanes_agree_with_single_runs(kd, kp, kf, dalpha, inertia, foot, alpha, h):
    params = PlaneParams(ankle_height_m=h)
    lanes = {'kd': [kd, 1.25], 'kp': [kp, 6.0], 'kf': [kf, 0.075], 'dalpha_rad': [dalpha, 0.0],
             'body_inertia_kgm2': [inertia, 0.15], 'foot_mass_kg': [foot, 0.12]}
    batch = simulate_batch(params, BalanceLaw(), lanes, slope=[alpha, 0.1], duration_s=1.5)
    single = simulate(PlaneParams(ankle_height_m=h, body_inertia_kgm2=inertia,
                                  foot_mass_kg=foot),
                      BalanceLaw(kd=kd, kp=kp, kf=kf, dalpha_rad=dalpha), slope=alpha,
                      duration_s=1.5)
    _same(batch.summaries[0], single.summary)
