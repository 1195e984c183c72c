"""Per-run metrics and events, by hand on small arrays and on synthetic bags."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from biped_balance.report.metrics import (
    MetricOptions,
    contact_losses,
    control_switch_s,
    disturbance_s,
    peak_excursion,
    run_metrics,
    settling_time_s,
    time_beyond_s,
)
from biped_balance.report.series import load_series
from biped_common.messages import TOPICS


def test_settling_time_by_hand():
    t = np.arange(10.0)
    x = np.array([0, 0.01, 0.02, 0.008, 0.004, -0.006, 0.003, 0.001, 0, 0])
    assert settling_time_s(t, x, 1.0, 0.005) == 5.0     # last outside: t = 5 -> in at 6
    assert settling_time_s(t, x, 6.0, 0.005) == 0.0     # never leaves the band after 6
    assert settling_time_s(t, np.append(x[:-1], 0.02), 1.0, 0.005) is None  # out at the end
    x_nan = x.copy()
    x_nan[7] = math.nan                                 # untrusted CoP counts as outside
    assert settling_time_s(t, x_nan, 1.0, 0.005) == 7.0
    assert settling_time_s(t, x, 20.0, 0.005) is None


def test_peak_beyond_edge_and_contact_by_hand():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    x = np.array([0.07, 0.0, -0.08, math.nan])
    assert peak_excursion(t, x, 0.0) == (-0.08, 2.0)
    assert peak_excursion(t, x, 3.0) is None
    # durations 1, 2, 2 (gap to the next), median 2 for the last; |x| > 0.06 at 0 and 2
    assert time_beyond_s(t, x, 0.06) == 3.0
    # a CoP clipped onto the edge (the estimator's support polygon) counts as beyond it
    assert time_beyond_s(t, np.array([0.06, 0.0599, -0.06, 0.0]), 0.06) == 3.0
    fz = np.array([0, 5, 5, 1, 1, 5, 0, 5], dtype=float)
    assert contact_losses(np.arange(8.0), fz, 2.0) == (2, 3.0)   # not counted before first contact
    assert contact_losses(np.arange(3.0), np.zeros(3), 2.0) == (0, 3.0)


def test_control_switch_is_the_first_hold_to_balance():
    states = [(0.0, 'init', ''), (0.1, 'hold', ''), (2.0, 'balance', ''), (5.0, 'fault', 'x'),
              (6.0, 'init', ''), (6.1, 'hold', ''), (8.0, 'balance', '')]
    assert control_switch_s(states) == 2.0
    assert control_switch_s([(0.0, 'balance', '')]) is None
    assert control_switch_s([]) is None


def test_disturbance_sources(make_bag, mcap_bag, short_run):
    run = load_series(mcap_bag)
    assert disturbance_s(run) == (3.0, 'mock/truth/ground')
    assert disturbance_s(run, 2.5) == (2.5, 'option')
    no_truth = [t.name for t in TOPICS if not t.name.startswith('mock/')]
    run = load_series(make_bag('no_truth', topics=no_truth))
    assert disturbance_s(run) == (3.0, 'run_info')
    plain = load_series(make_bag('plain', topics=no_truth, run_info_topic=False,
                                 run_info_metadata=False))
    assert disturbance_s(plain) == (None, 'unknown')
    m = run_metrics(plain, MetricOptions())
    assert m['settling_time_x_s'] is None and m['ankle_pitch_displacement_rad'] is None
    assert m['peak_window'] == 'after the control switch'


def test_run_metrics_of_a_synthetic_run(make_bag, short_run):
    run_def = dataclasses.replace(short_run, cop_peak_m=0.07,
                                  contact_losses=(('left', 4.0, 4.5),))
    m = run_metrics(load_series(make_bag('m', run_def)), MetricOptions())
    t = run_def.times_s()
    x = run_def.cop_x_m(t)
    out = np.flatnonzero(np.abs(x) > 0.005)
    assert m['settling_time_x_s'] == pytest.approx(t[out[-1] + 1] - 3.0)
    assert m['settling_time_y_s'] == 0.0
    assert m['peak_cop_x_m'] == pytest.approx(0.07) and m['peak_cop_x_t_s'] == pytest.approx(3.3)
    assert m['time_beyond_edge_x_s'] == pytest.approx(np.count_nonzero(x > 0.06) * 0.005)
    assert m['exceeded_foot_edge'] is True
    pitch = run_def.ankle_pitch_rad(t)
    want = pitch[t >= t[-1] - 0.5].mean() - pitch[(t >= 2.5) & (t < 3.0)].mean()
    assert m['ankle_pitch_displacement_rad'] == pytest.approx(want)
    assert m['contact_losses_left'] == 1 and m['contact_losses_right'] == 0
    assert m['time_without_contact_left_s'] == pytest.approx(0.5)
    assert m['control_switch_s'] == 1.0 and m['disturbance_s'] == 3.0
    assert m['outcome'] == 'balance' and m['foot_edge_source'] == 'default/default'


def test_foot_edges_from_the_run_description_and_options(make_bag, short_run):
    info = {'model': {'sagittal': {'foot_half_length_m': 0.08}}, 'foot_edge_y_m': 0.1}
    run = load_series(make_bag('edges', dataclasses.replace(short_run, extra_run_info=info)))
    m = run_metrics(run, MetricOptions())
    assert (m['foot_edge_x_m'], m['foot_edge_y_m'], m['foot_edge_source']) == (
        0.08, 0.1, 'run_info/run_info')
    m = run_metrics(run, MetricOptions(foot_edge_x_m=0.05))
    assert m['foot_edge_x_m'] == 0.05 and m['foot_edge_source'] == 'option/run_info'


def test_fault_outcome(make_bag, short_run):
    run = load_series(make_bag('fault', dataclasses.replace(short_run, fault_s=4.0)))
    assert run_metrics(run, MetricOptions())['outcome'] == 'fault: fall: cop at the edge'


def test_outcome_from_diagnostics_without_balance_state(make_bag, short_run):
    topics = [t.name for t in TOPICS if t.name != 'balance/state']
    run = load_series(make_bag('nostate', dataclasses.replace(short_run, fault_s=4.5),
                               topics=topics))
    m = run_metrics(run, MetricOptions())
    assert m['outcome'] == 'fault (from /diagnostics)' and m['control_switch_s'] is None
