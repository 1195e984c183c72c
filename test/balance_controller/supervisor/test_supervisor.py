"""The balance supervisor: states, bumpless switch, faults and their bounds, gains, dt, limits.

Inputs are synthetic: a robot standing on both feet (cells -> the CoP estimator).
"""

from __future__ import annotations

import dataclasses
import math
import random
import re
from collections import deque

import pytest

from balance_controller.control_law import BalanceController, BalanceLaw, LawKind
from balance_controller.cop_estimator import CopEstimator
from balance_controller.supervisor import (
    BalanceSupervisor,
    SupervisorConfig,
    SupervisorInputs,
)
from balance_controller.supervisor.checks import low_edge
from balance_controller.supervisor.core import SUPPORT_EDGES
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.model import PlaneParams

DT = 0.001
#: Stable with the default plant damping on the default PlaneParams (checked by a test).
TEST_LAW = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=20.0, kf=90.0)
ESTIMATOR = CopEstimator()
#: |x| of the default cells in the sole frame (CopEstimatorConfig defaults), m.
CELL_X_M = 0.07


def make_config(**overrides) -> SupervisorConfig:
    fields = {'sagittal_law': TEST_LAW, 'frontal_law': TEST_LAW,
              'sagittal_params': PlaneParams(), 'frontal_params': PlaneParams()}
    fields.update(overrides)
    return SupervisorConfig(**fields)


def standing_cells(cop_x_m: float = 0.0, total_n: float = 40.0) -> tuple[float, ...]:
    """Cell forces of both feet flat with the whole CoP at (cop_x_m, 0)."""
    front = 0.5 + cop_x_m / (2.0 * CELL_X_M)
    return tuple(total_n * (front if '_front_' in c else 1.0 - front) / 4.0 for c in CELL_NAMES)


def make_inputs(stamp_s: float, *, q=None, w=None, cells=None, names=JOINT_NAMES,
                sensors_valid: bool = True, upstream_faults=(), cop=None) -> SupervisorInputs:
    cells = standing_cells() if cells is None else tuple(cells)
    if cop is None:
        cop = ESTIMATOR.update_from_cells(stamp_s, cells)
    return SupervisorInputs(
        stamp_s=stamp_s, joint_names=tuple(names),
        position_rad=tuple([0.0] * 6 if q is None else q),
        velocity_radps=tuple([0.0] * 6 if w is None else w),
        cop=cop, cell_forces_n=cells, sensors_valid=sensors_valid,
        upstream_faults=tuple(upstream_faults))


def run(sup: BalanceSupervisor, t0: float, t1: float, **kw):
    """Update once per ms from t0 (inclusive) to t1 (exclusive); return the commands."""
    out = []
    k0, k1 = round(t0 / DT), round(t1 / DT)
    for k in range(k0, k1):
        t = k * DT
        out.append(sup.update(t, make_inputs(t, **kw)))
    return out


def in_balance(**overrides) -> BalanceSupervisor:
    """A supervisor brought to BALANCE on standing inputs (hold 0.01 s)."""
    sup = BalanceSupervisor(make_config(**{'hold_duration_s': 0.01, **overrides}))
    run(sup, DT, 0.02)
    assert sup.state == 'balance'
    return sup

def zero_and_disabled(cmd) -> bool:
    return not cmd.enabled and all(e == 0.0 for e in cmd.effort_nm)


# -- configuration ---------------------------------------------------------------------

def test_test_law_is_stable_and_the_config_keeps_documented_defaults():
    cfg = make_config()
    assert cfg.hold_duration_s == 2.0
    assert cfg.torque_limit_nm == (2.5, 2.5, 1.2, 1.2, 4.0, 4.0)
    assert cfg.auto_start and cfg.bumpless and cfg.unstable_gains == 'refuse'
    assert cfg.stability_refusal('sagittal', TEST_LAW) is None


@pytest.mark.parametrize(('field', 'value'), [
    ('hold_duration_s', -1.0), ('hold_kp_nm_per_rad', math.nan), ('max_dt_s', 0.0),
    ('max_input_age_s', -0.1), ('stale_cycles', 0), ('edge_cycles', 1.5),
    ('torque_limit_nm', (1.0,) * 5), ('torque_limit_nm', (1.0, 1.0, 1.0, 1.0, 1.0, 0.0)),
    ('integral_limit', -1.0), ('unstable_gains', 'ignore'), ('auto_start', 1),
    ('fall_angle_limit_rad', math.inf), ('sagittal_law', 'gc-cop'), ('frontal_params', None),
])
def test_config_refuses_bad_fields_naming_them(field, value):
    with pytest.raises(ValueError, match=field):
        make_config(**{field: value})


def test_negative_gain_is_refused_at_construction_even_with_warn():
    law = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=-1.0, kf=90.0)
    with pytest.raises(ValueError, match='kp must be finite and >= 0'):
        make_config(sagittal_law=law, unstable_gains='warn')


def test_unstable_gains_refused_at_construction_with_the_critical_kf():
    # The paper's K_d = 0.001 without the drives' damping: p2 = Kd l - Kf I < 0.
    from balance_controller.supervisor import PAPER_PILOT_LAW
    with pytest.raises(ValueError, match=r'sagittal_law refused: .*Routh-Hurwitz: p2 = Kd l '
                                         r'- Kf I = .*critical K_f = 0\.2082'):
        make_config(sagittal_law=PAPER_PILOT_LAW, plant_damping_nms_per_rad=0.0)


def test_warn_policy_accepts_unstable_gains_and_keeps_the_reason():
    from balance_controller.supervisor import PAPER_PILOT_LAW
    sup = BalanceSupervisor(make_config(frontal_law=PAPER_PILOT_LAW,
                                        plant_damping_nms_per_rad=0.0, unstable_gains='warn',
                                        sagittal_law=TEST_LAW))
    assert set(sup.gain_warnings) == {'frontal'}
    assert 'critical K_f' in sup.gain_warnings['frontal']


def test_joint_names_must_be_the_six_joints():
    with pytest.raises(ValueError, match='permutation'):
        BalanceSupervisor(make_config(), joint_names=JOINT_NAMES[:5])
    with pytest.raises(ValueError, match='SupervisorConfig'):
        BalanceSupervisor({'sagittal_law': TEST_LAW})


# -- state sequence --------------------------------------------------------------------

def test_init_hold_balance_with_times():
    sup = BalanceSupervisor(make_config())
    cmds = run(sup, DT, 2.5)
    assert [(round(t, 6), s) for t, s, _ in sup.transitions] == [
        (0.001, 'init'), (0.001, 'hold'), (2.001, 'balance')]
    assert all(c.state == 'hold' and c.enabled for c in cmds[:2000])
    assert all(c.state == 'balance' and c.enabled for c in cmds[2000:])
    assert sup.fault_reason == ''


def test_without_auto_start_init_waits_for_start():
    sup = BalanceSupervisor(make_config(auto_start=False, hold_duration_s=0.005))
    cmds = run(sup, DT, 0.01)
    assert sup.state == 'init' and all(zero_and_disabled(c) for c in cmds)
    assert cmds[-1].reason == 'waiting: start() not called'
    assert sup.start() is None
    run(sup, 0.01, 0.02)
    assert [s for _, s, _ in sup.transitions] == ['init', 'hold', 'balance']
    assert sup.start() == 'already started (state balance)'


def test_reset_disarms_without_auto_start():
    """start, stop, reset: INIT waits for a new start() (20 cycles at zero torque)."""
    sup = BalanceSupervisor(make_config(auto_start=False, hold_duration_s=0.005))
    assert sup.start() is None
    run(sup, DT, 0.02)
    assert sup.state == 'balance'
    sup.stop('test stop')
    assert sup.state == 'estop'
    assert sup.reset() is None and sup.state == 'init'
    cmds = run(sup, 0.02, 0.04)
    assert len(cmds) == 20
    assert sup.state == 'init' and all(zero_and_disabled(c) for c in cmds)
    assert {c.reason for c in cmds} == {'waiting: start() not called'}


def test_init_waits_while_the_inputs_are_not_valid_and_starts_when_they_are():
    sup = BalanceSupervisor(make_config())
    cmds = run(sup, DT, 0.005, upstream_faults=('board_silent: AD1',))
    assert sup.state == 'init' and all(zero_and_disabled(c) for c in cmds)
    assert cmds[-1].reason == 'waiting: upstream: board_silent: AD1'
    cmds = run(sup, 0.005, 0.01, cells=[0.0] * 8)
    assert sup.state == 'init' and cmds[-1].reason.startswith('waiting: low_force')
    run(sup, 0.01, 0.011)
    assert sup.state == 'hold'


def test_hold_holds_the_posture_captured_at_its_start():
    q0 = [0.01, 0.02, 0.15, 0.16, 0.05, -0.03]
    sup = BalanceSupervisor(make_config())
    first = sup.update(DT, make_inputs(DT, q=q0))
    assert first.state == 'hold' and first.effort_nm == (0.0,) * 6
    moved = [q + 0.01 for q in q0]
    cmd = sup.update(2 * DT, make_inputs(2 * DT, q=moved))
    cfg = sup.config
    assert cmd.effort_nm[:4] == pytest.approx([-cfg.hold_kp_nm_per_rad * 0.01] * 4)
    assert cmd.effort_nm[4:] == pytest.approx([-cfg.hip_kp_nm_per_rad * 0.01] * 2)
    assert cmd.sagittal_torque_nm == pytest.approx(2 * -cfg.hold_kp_nm_per_rad * 0.01)
    assert cmd.frontal_torque_nm == pytest.approx(-2 * -cfg.hold_kp_nm_per_rad * 0.01)


def test_hips_are_held_on_the_initial_posture_in_balance():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.002))
    q0 = [0.0, 0.0, 0.0, 0.0, 0.1, -0.2]
    run(sup, DT, 0.005, q=q0)
    assert sup.state == 'balance'
    cmd = sup.update(0.005, make_inputs(0.005, q=[0, 0, 0, 0, 0.12, -0.2],
                                        w=[0, 0, 0, 0, 0.0, 0.5]))
    kp, kd = sup.config.hip_kp_nm_per_rad, sup.config.hip_kd_nms_per_rad
    assert cmd.effort_nm[4] == pytest.approx(-kp * 0.02)
    assert cmd.effort_nm[5] == pytest.approx(-kd * 0.5)


# -- bumpless switch -------------------------------------------------------------------

def _torque_jump_at_switch(bumpless: bool) -> tuple[float, float]:
    """The robot leans 0.12 rad forward, its ankles turning at 0.5 rad/s: plane torque jump."""
    sup = BalanceSupervisor(make_config(hold_duration_s=0.05, bumpless=bumpless))
    jumps = []
    prev = None
    for k in range(1, 80):
        t = k * DT
        lean = 0.12
        q = [0.02, 0.02, lean, lean, 0.0, 0.0]
        w = [0.0, 0.0, 0.5, 0.5, 0.0, 0.0]
        cmd = sup.update(t, make_inputs(t, q=q, w=w, cells=standing_cells(0.004)))
        if prev is not None and prev.state == 'hold' and cmd.state == 'balance':
            jumps = [abs(cmd.sagittal_torque_nm - prev.sagittal_torque_nm),
                     abs(cmd.frontal_torque_nm - prev.frontal_torque_nm)]
        prev = cmd
    assert jumps, 'no switch seen'
    return jumps[0], jumps[1]


def test_bumpless_switch_keeps_the_plane_torque_continuous():
    smooth = _torque_jump_at_switch(bumpless=True)
    rough = _torque_jump_at_switch(bumpless=False)
    assert smooth[0] < 1e-9 and smooth[1] < 1e-9
    assert rough[0] > 1.0 and rough[0] > 100 * smooth[0]
    assert rough[1] > 0.3


def test_bumpless_theta_d_is_chosen_at_the_switch_and_the_law_then_runs_from_it():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.002))
    q = [0.0, 0.0, 0.15, 0.15, 0.0, 0.0]
    run(sup, DT, 0.004, q=q)
    assert sup.state == 'balance'
    g = PlaneParams().gravity_moment_nm
    # Hold torque 0 at the switch: Kp (theta_d - theta) = G sin(theta) (integral 0).
    assert sup.theta_d_rad('sagittal') == pytest.approx(0.15 + g * math.sin(0.15) / 20.0)
    assert sup.theta_d_rad('frontal') == pytest.approx(0.0)
    assert sup.laws['sagittal'].theta_d_rad == 0.0


# -- ESTOP and reset -------------------------------------------------------------------

def test_estop_is_latched_with_zero_torque_until_reset():
    sup = in_balance()
    sup.stop('operator pressed stop', now_s=0.02)
    assert sup.state == 'estop' and sup.fault_reason == 'operator pressed stop'
    cmds = run(sup, 0.02, 0.05)
    assert all(zero_and_disabled(c) and c.state == 'estop' for c in cmds)
    assert cmds[-1].reason == 'operator pressed stop'
    assert sup.start().startswith('cannot start in estop')
    assert sup.reset() is None
    assert sup.state == 'init' and sup.fault_reason == ''
    run(sup, 0.05, 0.07)
    assert sup.state == 'balance'
    assert [s for _, s, _ in sup.transitions] == [
        'init', 'hold', 'balance', 'estop', 'init', 'hold', 'balance']


def test_reset_is_refused_while_standing_and_a_persisting_cause_keeps_init_waiting():
    sup = in_balance()
    assert sup.reset() == 'nothing to reset: state is balance (use stop() to stop)'
    run(sup, 0.02, 0.021, upstream_faults=('dac_timeout: D/A board silent',))
    assert sup.state == 'fault'
    assert sup.reset() is None
    cmds = run(sup, 0.021, 0.03, upstream_faults=('dac_timeout: D/A board silent',))
    assert sup.state == 'init' and all(zero_and_disabled(c) for c in cmds)
    assert cmds[-1].reason == 'waiting: upstream: dac_timeout: D/A board silent'
    run(sup, 0.03, 0.031)
    assert sup.state == 'hold'


def test_reset_clears_the_integral_and_restores_the_laws_theta_d():
    sup = in_balance()
    run(sup, 0.02, 0.1, cells=standing_cells(0.01))
    assert sup.integral('sagittal') != 0.0
    sup.stop()
    sup.reset()
    assert sup.integral('sagittal') == 0.0 and sup.theta_d_rad('sagittal') == 0.0


# -- faults ----------------------------------------------------------------------------

def _fault_after(sup, t0: float, n: int, **kw):
    """Run n cycles with the fault injected; return the index of the first FAULT (or None)."""
    cmds = run(sup, t0, t0 + n * DT, **kw)
    for i, c in enumerate(cmds):
        if c.state == 'fault':
            assert zero_and_disabled(c)
            assert all(zero_and_disabled(x) for x in cmds[i:])
            return i + 1, c.reason
    return None, cmds[-1].reason


@pytest.mark.parametrize(('kw', 'cycles', 'reason'), [
    ({'q': [0.0, 0.0, 0.6, 0.6, 0.0, 0.0]}, 1,
     'fall: left_ankle_pitch angle 0.6 rad beyond the limit 0.5 rad'),
    ({'q': [-0.55, 0.0, 0.0, 0.0, 0.0, 0.0]}, 1, 'fall: left_ankle_roll angle'),
    ({'q': [0.0, 0.0, math.nan, 0.0, 0.0, 0.0]}, 1, 'non_finite: position_rad[2] = nan'),
    ({'w': [0.0, math.inf, 0.0, 0.0, 0.0, 0.0]}, 1, 'non_finite: velocity_radps[1] = inf'),
    ({'cells': (5.0,) * 7 + (math.nan,)}, 1, 'non_finite: cell_forces_n[7] = nan'),
    ({'cells': (5.0,) * 7}, 1, 'bad_input: expected 6 positions, 6 velocities and 8 cell'),
    ({'q': [0.0] * 5}, 1, 'bad_input: expected 6 positions'),
    ({'q': [0.0, 0.0, 'x', 0.0, 0.0, 0.0]}, 1, "bad_input: position_rad[2] is not a number"),
    ({'names': ('a', 'b', 'c', 'd', 'e', 'f')}, 1, 'bad_input: joint names'),
    ({'upstream_faults': ('board_silent: encoder board 2 unheard for 6 cycles',)}, 1,
     'upstream: board_silent: encoder board 2 unheard for 6 cycles'),
    ({'sensors_valid': False}, 1, 'upstream: sensors_valid is False'),
    ({'cells': standing_cells(0.068)}, 10, 'fall: CoP at the support polygon edge for 10 cycles'),
    ({'cells': standing_cells(-0.07 + 0.0005)}, 10, 'fall: CoP at the support polygon edge'),
    ({'cells': [0.0] * 8}, 50, 'low_force: CoP invalid for 50 cycles'),
])
def test_each_fault_gives_zero_effort_within_its_bound(kw, cycles, reason):
    sup = in_balance()
    n, got = _fault_after(sup, 0.02, cycles + 5, **kw)
    assert n == cycles, (n, got)
    assert got.startswith(reason), got
    assert sup.fault_reason == got and sup.transitions[-1][1:] == ('fault', got)


def test_heel_at_zero_while_the_toe_carries_the_weight_faults_after_edge_zero_cycles():
    # Heel cells ~0, toe cells loaded: a CoP inside the margin band is still not at_edge
    # when the edge warning is set to 0, so only the heel-at-zero check can trip.
    from balance_controller.cop_estimator import CopEstimatorConfig
    est = CopEstimator(CopEstimatorConfig(edge_warning_m=0.0))
    cells = tuple(0.1 if '_rear_' in c else 10.0 for c in CELL_NAMES)
    sup = in_balance()
    cmds = []
    for k in range(20, 40):
        t = k * DT
        cmds.append(sup.update(t, make_inputs(t, cells=cells,
                                              cop=est.update_from_cells(t, cells))))
    first = next(i for i, c in enumerate(cmds) if c.state == 'fault') + 1
    assert first == sup.config.edge_zero_cycles
    assert cmds[first - 1].reason.startswith('fall: heel force 0.4 N at zero (< 0.5 N) for 10')


def test_left_edge_at_zero_faults():
    from balance_controller.cop_estimator import CopEstimatorConfig
    est = CopEstimator(CopEstimatorConfig(edge_warning_m=0.0))
    cells = tuple(0.0 if c.startswith('left_') and c.endswith('_left') else 6.0
                  for c in CELL_NAMES)
    sup = in_balance(edge_zero_cycles=3)
    reasons = [sup.update(t, make_inputs(t, cells=cells, cop=est.update_from_cells(t, cells)))
               .reason for t in (0.02, 0.021, 0.022)]
    assert reasons[:2] == ['', ''] and reasons[2].startswith('fall: left edge force 0 N at zero')


def test_stale_stamp_not_advancing_faults_after_stale_cycles():
    sup = in_balance()
    stamp = 0.019
    cmds = [sup.update(0.02 + k * DT, make_inputs(stamp)) for k in range(10)]
    states = [c.state for c in cmds]
    # 0.019 s was the last fresh sample (in_balance ran to it): its 5th repeat -> FAULT.
    assert states[:4] == ['balance'] * 4 and states[4] == 'fault'
    assert cmds[4].reason.startswith('stale: input stamp has not advanced for 5 cycles')
    assert all(c.dt_s == 0.0 for c in cmds[:4])


def test_old_stamp_faults_at_once():
    sup = in_balance()
    cmd = sup.update(0.1, make_inputs(0.05))
    assert cmd.state == 'fault' and cmd.reason.startswith('stale: input stamp 0.050000 s is 50')


def test_update_never_raises_on_garbage():
    sup = in_balance()
    cmd = sup.update(0.02, None)
    assert cmd.state == 'fault' and cmd.reason.startswith('bad_input: inputs must be')
    sup.reset()
    cmd = sup.update(0.03, make_inputs(0.03, cop='not an estimate'))
    assert cmd.state == 'init' and cmd.reason.startswith('waiting: internal: AttributeError')
    assert sup.update(math.nan, make_inputs(0.03)).reason.startswith('waiting: non_finite: now_s')


def test_invalid_cop_in_balance_holds_the_integral_then_faults():
    sup = in_balance()
    run(sup, 0.02, 0.05, cells=standing_cells(0.01))
    z = sup.integral('sagittal')
    assert z < 0.0
    cmds = run(sup, 0.05, 0.05 + 49 * DT, cells=[0.1] * 8)
    assert all(c.state == 'balance' and c.enabled for c in cmds)
    assert all(c.sagittal_integral == z for c in cmds)
    assert sup.update(0.099, make_inputs(0.099, cells=[0.1] * 8)).state == 'fault'


def test_faults_also_apply_in_hold():
    sup = BalanceSupervisor(make_config())
    run(sup, DT, 0.01)
    assert sup.state == 'hold'
    n, reason = _fault_after(sup, 0.01, 3, q=[0.0, 0.0, 0.7, 0.7, 0.0, 0.0])
    assert n == 1 and reason.startswith('fall:')


def test_fault_is_latched_after_the_cause_goes():
    sup = in_balance()
    run(sup, 0.02, 0.021, sensors_valid=False)
    cmds = run(sup, 0.021, 0.05)
    assert all(zero_and_disabled(c) and c.state == 'fault' for c in cmds)
    assert cmds[-1].reason == 'upstream: sensors_valid is False'


# -- gains -----------------------------------------------------------------------------

def _kf_critical(params: PlaneParams, law: BalanceLaw, damping: float) -> float:
    from balance_controller.analysis import Load, analyze_law
    return analyze_law(params, dataclasses.replace(law, kd=law.kd + damping), Load()).kf_critical


@pytest.mark.parametrize(('gains', 'reason'), [
    ({'kf': math.nan}, 'sagittal: kf must be finite'),
    ({'kd': math.inf}, 'sagittal: kd must be finite'),
    ({'kp': -1.0}, 'sagittal: kp must be finite and >= 0, got -1.0'),
    ({'kq': 1.0}, 'sagittal: unknown law field(s) kq'),
    ({'kind': 'pid'}, "sagittal: unknown law kind 'pid'"),
])
def test_set_gains_refuses_bad_values_and_changes_nothing(gains, reason):
    sup = in_balance()
    before = (sup.laws['sagittal'], sup.theta_d_rad('sagittal'), sup.integral('sagittal'))
    got = sup.set_gains('sagittal', **gains)
    assert got is not None and got.startswith(reason), got
    assert (sup.laws['sagittal'], sup.theta_d_rad('sagittal'),
            sup.integral('sagittal')) == before


def test_set_gains_refuses_kf_above_the_critical_value_and_applies_a_stable_one():
    sup = in_balance()
    crit = _kf_critical(PlaneParams(), TEST_LAW, sup.config.plant_damping_nms_per_rad)
    assert 100.0 < crit < 1000.0
    got = sup.set_gains('sagittal', kf=1.1 * crit)
    assert got is not None and 'Routh-Hurwitz' in got and f'critical K_f = {crit:.4g}' in got
    assert sup.laws['sagittal'].kf == 90.0
    assert sup.set_gains('sagittal', kf=0.9 * crit) is None
    assert sup.laws['sagittal'].kf == pytest.approx(0.9 * crit)
    assert sup.set_gains('plane', kf=1.0).startswith('unknown plane')


def _torque_step_on_set_gains(bumpless: bool, **gains) -> float:
    sup = in_balance(bumpless=bumpless)
    lean = [0, 0, 0.01, 0.01, 0, 0]
    cmds = run(sup, 0.02, 0.06, q=lean, cells=standing_cells(0.005))
    assert abs(cmds[-1].sagittal_torque_nm) < 0.5 * 2.4, 'not saturated'
    assert sup.set_gains('sagittal', **gains) is None
    after = sup.update(0.06, make_inputs(0.06, q=lean, cells=standing_cells(0.005)))
    return abs(after.sagittal_torque_nm - cmds[-1].sagittal_torque_nm)


def test_set_gains_in_balance_is_bumpless():
    # One cycle of integration (5 mm for 1 ms times K_f = 90: 4.5e-4 N m) is all that
    # changes with the bumpless rule; without it K_p's step times the lean shows.
    assert _torque_step_on_set_gains(True, kp=30.0, kd=0.8) < 1e-3
    assert _torque_step_on_set_gains(False, kp=30.0, kd=0.8) > 0.09


def test_set_gains_with_warn_policy_records_the_warning():
    sup = in_balance(unstable_gains='warn')
    crit = _kf_critical(PlaneParams(), TEST_LAW, sup.config.plant_damping_nms_per_rad)
    assert sup.set_gains('frontal', kf=2.0 * crit) is None
    assert 'critical K_f' in sup.gain_warnings['frontal']
    assert sup.set_gains('frontal', kf=90.0) is None
    assert sup.gain_warnings == {}


# -- dt, limits, orders ----------------------------------------------------------------

def test_integral_uses_the_measured_dt_from_the_stamps():
    sup = in_balance()
    cop = 0.01
    z0 = sup.integral('sagittal')
    # Samples 3 ms apart: the integral grows by e * 0.003 each (e = P_d - P_CoP).
    for k in range(1, 5):
        t = 0.019 + 0.003 * k
        cmd = sup.update(t, make_inputs(t, cells=standing_cells(cop)))
        assert cmd.dt_s == pytest.approx(0.003)
    assert sup.integral('sagittal') == pytest.approx(z0 - 4 * 0.003 * cop)


def test_too_long_or_non_positive_dt_does_not_advance_the_integral():
    sup = in_balance(max_dt_s=0.005, max_input_age_s=1.0)
    cells = standing_cells(0.01)
    sup.update(0.02, make_inputs(0.02, cells=cells))
    z = sup.integral('sagittal')
    cmd = sup.update(0.03, make_inputs(0.03, cells=cells))     # dt = 10 ms > 5 ms
    assert cmd.dt_s == pytest.approx(0.01) and sup.integral('sagittal') == z
    assert cmd.state == 'balance' and cmd.enabled
    cmd = sup.update(0.031, make_inputs(0.025, cells=cells))   # backwards
    assert cmd.dt_s < 0.0 and sup.integral('sagittal') == z
    sup.update(0.032, make_inputs(0.032, cells=cells))
    assert sup.integral('sagittal') == pytest.approx(z - 0.002 * 0.01)


def test_per_joint_torque_limits_hold_in_hold_and_balance():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.003))
    sup.update(DT, make_inputs(DT))
    cmd = sup.update(2 * DT, make_inputs(2 * DT, q=[0.4, 0.4, 0.4, 0.4, 0.45, 0.45]))
    assert cmd.effort_nm == pytest.approx((-2.5, -2.5, -1.2, -1.2, -4.0, -4.0))
    cmds = run(sup, 0.003, 0.01, q=[0.45] * 6, w=[-3.0] * 6)
    assert cmds[-1].state == 'balance'
    for c in cmds:
        assert all(abs(e) <= lim + 1e-12 for e, lim in zip(c.effort_nm, (2.5, 2.5, 1.2, 1.2,
                                                                        4.0, 4.0), strict=True))


def test_torque_split_equally_over_the_ankles_with_the_joint_signs():
    sup = in_balance()
    cmd = sup.update(0.02, make_inputs(0.02, q=[0.05, 0.05, 0.1, 0.1, 0, 0],
                                       cells=standing_cells(0.003)))
    e = dict(zip(cmd.joint_names, cmd.effort_nm, strict=True))
    assert e['left_ankle_pitch'] == e['right_ankle_pitch'] == pytest.approx(
        0.5 * cmd.sagittal_torque_nm)
    assert e['left_ankle_roll'] == e['right_ankle_roll'] == pytest.approx(
        -0.5 * cmd.frontal_torque_nm)
    assert cmd.sagittal_theta_rad == pytest.approx(0.1)
    assert cmd.frontal_theta_rad == pytest.approx(-0.05)


def test_input_and_output_joint_orders_are_mapped_by_name():
    order = tuple(reversed(JOINT_NAMES))
    sup = BalanceSupervisor(make_config(hold_duration_s=1.0), joint_names=order)
    q = dict(zip(JOINT_NAMES, [0.0, 0.0, 0.1, 0.1, 0.2, 0.0], strict=True))
    sup.update(DT, make_inputs(DT, q=[q[n] for n in JOINT_NAMES]))
    shuffled = ('leg_swing', 'left_ankle_pitch', 'right_ankle_roll', 'lateral_sway',
                'left_ankle_roll', 'right_ankle_pitch')
    moved = {**q, 'leg_swing': 0.21}
    cmd = sup.update(2 * DT, make_inputs(2 * DT, names=shuffled, q=[moved[n] for n in shuffled]))
    assert cmd.state == 'hold' and cmd.joint_names == order
    e = dict(zip(order, cmd.effort_nm, strict=True))
    assert e['leg_swing'] == pytest.approx(-sup.config.hip_kp_nm_per_rad * 0.01)
    assert e['left_ankle_pitch'] == 0.0


def test_force_form_law_runs_from_the_equivalent_edge_forces():
    law = BalanceLaw(kind=LawKind.GC, kd=0.5, kp=20.0, kf=0.2)
    sup = in_balance(sagittal_law=law, frontal_law=law)
    run(sup, 0.02, 0.03, cells=standing_cells(0.006))
    # F_H - F_T = -T P / l = -40 * 0.006 / 0.06 = -4 N for 10 ms.
    assert sup.integral('sagittal') == pytest.approx(-4.0 * 0.010, rel=1e-6)


def test_a_change_of_law_kind_restarts_the_integral_and_stays_bumpless():
    sup = in_balance()
    lean = [0, 0, 0.01, 0.01, 0, 0]
    cmds = run(sup, 0.02, 0.06, q=lean, cells=standing_cells(0.005))
    assert sup.integral('sagittal') == pytest.approx(-0.005 * 0.04)
    assert sup.set_gains('sagittal', kind='gc', kf=0.2) is None
    assert sup.integral('sagittal') == 0.0
    after = sup.update(0.06, make_inputs(0.06, q=lean, cells=standing_cells(0.005)))
    # One cycle of the force-form integral (0.2 * 3.3 N * 1 ms) against K_f z = 0.018 N m.
    assert after.sagittal_torque_nm == pytest.approx(cmds[-1].sagittal_torque_nm, abs=1e-3)
    assert _torque_step_on_set_gains(False, kind='gc', kf=0.2) > 0.015


# -- found by the adversarial review ----------------------------------------------------

def test_gains_too_fast_for_the_1khz_loop_are_refused_though_routh_stable():
    sup = in_balance()
    cfg = sup.config
    law = dataclasses.replace(TEST_LAW, kp=1e5)
    # the continuous-time test alone passes: only the sampling bound refuses it
    from balance_controller.supervisor.gains import stability_refusal
    assert stability_refusal('sagittal', law, cfg.sagittal_params,
                             damping_nms_per_rad=cfg.plant_damping_nms_per_rad) is None
    reason = sup.set_gains('sagittal', kp=1e5)
    assert reason is not None and 'too fast for the 1000 Hz loop' in reason
    assert sup.laws['sagittal'].kp == TEST_LAW.kp
    assert sup.set_gains('sagittal', kd=1000.0) is not None     # K_d dt / I = 6.7


@pytest.mark.parametrize(('gains', 'reason'), [
    ({'theta_d_rad': 5.0}, '|theta_d_rad| must be <= fall_angle_limit_rad'),
    ({'dalpha_rad': 3.0}, '|dalpha_rad| must be <= fall_angle_limit_rad'),
    ({'pd_m': 3.0}, '|pd_m| must be < the foot half length'),
    ({'gravity_moment_nm': 1e6}, 'gravity_moment_nm must be <='),
    ({'kp': True}, 'kp must be a real number'),
])
def test_setpoints_the_robot_cannot_stand_on_are_refused(gains, reason):
    sup = in_balance(bumpless=False)
    assert reason in (sup.set_gains('sagittal', **gains) or '')
    with pytest.raises(ValueError, match=re.escape(reason)):
        make_config(sagittal_law=dataclasses.replace(TEST_LAW, **gains))


def test_rocking_heel_to_toe_in_short_bursts_faults_within_the_window():
    sup = in_balance()
    heel_up = tuple(0.0 if '_rear_' in c else 10.0 for c in CELL_NAMES)
    standing = standing_cells()
    t = 0.02
    cfg = sup.config
    for k in range(cfg.edge_zero_window_cycles):
        burst = k % 10 < cfg.edge_zero_cycles - 2      # never edge_zero_cycles in a row
        cmd = sup.update(t, make_inputs(t, cells=heel_up if burst else standing))
        t += DT
        if cmd.state == 'fault':
            break
    assert cmd.state == 'fault' and 'rocking' in cmd.reason
    assert k < 4 * cfg.edge_zero_window_max // 3, k


def test_each_ankle_is_continuous_at_the_switch_not_only_the_plane_torque():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.01))
    sup.update(DT, make_inputs(DT))                        # posture captured at 0
    q = [0.0, 0.0, 0.05, -0.05, 0.0, 0.0]                 # the ankles pulled apart
    cmds = run(sup, 2 * DT, 0.02, q=q)
    switch = next(i for i, c in enumerate(cmds) if c.state == 'balance')
    before, after = cmds[switch - 1].effort_nm, cmds[switch].effort_nm
    assert abs(before[2] - before[3]) > 0.5               # HOLD pulls them back together
    assert after == pytest.approx(before, abs=1e-9)


def test_unequal_ankle_limits_of_a_plane_are_refused():
    with pytest.raises(ValueError, match='must be equal'):
        make_config(torque_limit_nm=(2.5, 2.5, 1.2, 0.6, 4.0, 4.0))


def test_a_joint_name_list_reordered_in_place_is_mapped_again():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.0))
    names = list(JOINT_NAMES)
    q = [0.0] * 6
    sup.update(DT, make_inputs(DT, names=names))
    names.reverse()                                       # same list object, new order
    q[0] = 0.3                                            # the first name is now lateral_sway
    inputs = dataclasses.replace(make_inputs(2 * DT, q=q), joint_names=names)
    cmd = sup.update(2 * DT, inputs)
    hip = JOINT_NAMES.index('lateral_sway')
    assert cmd.effort_nm[hip] < 0.0 and cmd.effort_nm[JOINT_NAMES.index('left_ankle_roll')] == 0


@pytest.mark.parametrize(('now_s', 'stamp_s', 'reason'), [
    (1e6, 1e6, 'clock: now_s jumped'),
    (0.001, 0.001, 'clock: now_s went backwards'),
    (0.006, 0.5, 'ahead of now'),
])
def test_a_clock_that_jumps_or_runs_back_or_a_future_stamp_faults(now_s, stamp_s, reason):
    sup = BalanceSupervisor(make_config())
    run(sup, DT, 0.006)
    assert sup.state == 'hold'
    cmd = sup.update(now_s, make_inputs(stamp_s))
    assert cmd.state == 'fault' and reason in cmd.reason and zero_and_disabled(cmd)


def test_stop_in_fault_keeps_the_fault_cause_and_a_second_stop_keeps_the_first():
    sup = in_balance()
    sup.update(0.02, make_inputs(0.02, q=[0.0, 0.0, 0.9, 0.9, 0.0, 0.0]))
    cause = sup.fault_reason
    assert cause.startswith('fall:')
    sup.stop(None)
    assert sup.state == 'estop' and sup.fault_reason == f'estop requested (after fault: {cause})'
    sup.stop('again')
    assert 'again' not in sup.fault_reason


def test_stop_before_any_update_logs_init_first():
    sup = BalanceSupervisor(make_config())
    sup.stop('operator', now_s=0.0)
    assert [s for _, s, _ in sup.transitions] == ['init', 'estop']


@pytest.mark.parametrize('kw', [{'sensors_valid': 'False'}, {'upstream_faults': 'bridge: x'}])
def test_mistyped_validity_flags_fault_instead_of_passing(kw):
    sup = in_balance()
    inputs = dataclasses.replace(make_inputs(0.02), **kw)
    cmd = sup.update(0.02, inputs)
    assert cmd.state == 'fault' and cmd.reason.startswith('bad_input') and zero_and_disabled(cmd)


# -- the per-cycle shortcuts against the plain loops they stand in for -------------------


def test_edges_are_the_heel_toe_and_outer_side_cells():
    names = {label: {CELL_NAMES[i] for i in idx} for label, idx in SUPPORT_EDGES}
    assert names['heel'] == {c for c in CELL_NAMES if '_rear_' in c}
    assert names['toe'] == {c for c in CELL_NAMES if '_front_' in c}
    assert names['left edge'] == {'left_front_left', 'left_rear_left'}
    assert names['right edge'] == {'right_front_right', 'right_rear_right'}


def _rocking_reference(lows: list[bool], window_cycles: int, window_max: int,
                       zero_cycles: int) -> tuple[int, str] | None:
    """The first cycle a deque(maxlen) window faults at, and the kind, or None."""
    window: deque[int] = deque(maxlen=window_cycles)
    run_length = 0
    for k, low in enumerate(lows):
        window.append(1 if low else 0)
        if low:
            run_length += 1
            if run_length >= zero_cycles:
                return k, 'at zero'
            if sum(window) >= window_max:
                return k, f'rocking: an edge force at zero (< 0.5 N) in {sum(window)} of the '\
                          f'last {window_cycles} cycles'
        else:
            run_length = 0
    return None


@pytest.mark.parametrize('seed', range(8))
def test_rocking_window_faults_when_a_deque_window_would(seed):
    rng = random.Random(seed)
    window_cycles, window_max, zero_cycles = rng.choice([(20, 4, 3), (50, 6, 4), (7, 3, 5)])
    sup = BalanceSupervisor(make_config(hold_duration_s=0.01, edge_zero_force_n=0.5,
                                        edge_zero_window_cycles=window_cycles,
                                        edge_zero_window_max=window_max,
                                        edge_zero_cycles=zero_cycles))
    run(sup, DT, 0.02)
    assert sup.state == 'balance'
    side_up = tuple(0.2 if c in ('left_front_left', 'left_rear_left') else 10.0
                    for c in CELL_NAMES)
    lows = [rng.random() < 0.15 for _ in range(400)]
    expected = _rocking_reference(lows, window_cycles, window_max, zero_cycles)
    t = 0.02
    fault_at = None
    for k, low in enumerate(lows):
        cmd = sup.update(t, make_inputs(t, cells=side_up if low else standing_cells()))
        t += DT
        if cmd.state == 'fault':
            fault_at = k
            break
    if expected is None:
        assert fault_at is None, cmd.reason
    else:
        assert fault_at == expected[0]
        assert expected[1] in cmd.reason
        assert 'left edge force 0.4 N' in cmd.reason


def test_a_low_edge_reason_is_the_loops_including_signed_zeros():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.01, edge_zero_cycles=1))
    run(sup, DT, 0.02)
    cells = list(standing_cells())
    for c in ('left_front_left', 'left_rear_left'):
        cells[CELL_NAMES.index(c)] = -0.0
    cmd = sup.update(0.02, make_inputs(0.02, cells=cells))
    assert cmd.state == 'fault'
    # the unrolled sums decide, the label loop words it
    assert low_edge(cells, sup.config.edge_zero_force_n) in cmd.reason
    assert 'left edge force 0 N' in cmd.reason


def test_the_controllers_clamps_are_min_and_max():
    law = BalanceLaw(kind=LawKind.GC_COP, kd=0.5, kp=20.0, kf=90.0, integral_limit=0.002)
    ctrl = BalanceController(law, cop_limits_m=(-0.05, 0.07))
    rng = random.Random(2)
    integral = 0.0
    for _ in range(2000):
        cop = rng.choice([-0.05, 0.07, -0.0, 0.0, rng.uniform(-0.2, 0.2)])
        ctrl.update(0.01, 0.0, 0.0, cop_m=cop)
        clipped = min(0.07, max(-0.05, cop))
        assert ctrl.cop_clipped == (clipped != cop)
        assert repr(ctrl.last_error) == repr(law.pd_m - clipped)
        integral = max(-0.002, min(0.002, integral + (law.pd_m - clipped) * 0.01))
        assert repr(ctrl.integral) == repr(integral)


def test_fast_paths_keep_the_supervisor_reason_for_a_fallen_ankle():
    sup = BalanceSupervisor(make_config(hold_duration_s=0.01))
    run(sup, DT, 0.02)
    limit = sup.config.fall_angle_limit_rad
    cmd = sup.update(0.02, make_inputs(0.02, q=[0.0, 0.0, 0.0, -1.01 * limit, 0.0, 0.0]))
    assert cmd.reason.startswith('fall: right_ankle_pitch angle')
    assert TEST_LAW.kind is LawKind.GC_COP


@pytest.mark.parametrize(('field', 'value'), [('constrained_damping_ratio', -0.1),
                                              ('constrained_damping_ratio', 10.5),
                                              ('constrained_damping_ratio', math.nan),
                                              ('constrained_damping_deadband_radps', -1.0),
                                              ('constrained_damping_deadband_radps', 11.0),
                                              ('constrained_damping_deadband_radps', 'x')])
def test_constrained_damping_is_validated(field, value):
    with pytest.raises(ValueError, match=field):
        make_config(**{field: value})


def test_the_constrained_law_runs_with_the_damping_the_ratio_asks_for():
    from balance_controller.control_law.constrained import damping_gain_nms_per_rad

    params = PlaneParams()
    target = damping_gain_nms_per_rad(params, TEST_LAW.kp, 2.0)
    assert target > TEST_LAW.kd
    paper = BalanceSupervisor(make_config())
    constrained = BalanceSupervisor(make_config(control_law='constrained'))
    undamped = BalanceSupervisor(make_config(control_law='constrained',
                                             constrained_damping_ratio=0.0))
    stiff = dataclasses.replace(TEST_LAW, kd=2.0 * target)
    own = BalanceSupervisor(make_config(control_law='constrained', sagittal_law=stiff))
    for plane in ('sagittal', 'frontal'):
        assert paper._ctrl[plane].law.kd == TEST_LAW.kd
        assert constrained._ctrl[plane].law.kd == pytest.approx(target)
        assert undamped._ctrl[plane].law.kd == TEST_LAW.kd
    assert own._ctrl['sagittal'].law.kd == 2.0 * target  # a larger own K_d is kept
    # a gain change keeps the damping
    assert constrained.set_gains('sagittal', kp=30.0) is None
    assert constrained._ctrl['sagittal'].law.kd == pytest.approx(
        damping_gain_nms_per_rad(params, 30.0, 2.0))


def test_the_added_damping_has_its_dead_band_with_and_without_a_trusted_cop():
    from balance_controller.supervisor.layout import (
        LEFT_PITCH,
        RIGHT_PITCH,
        SIGN_SAGITTAL,
    )

    def sagittal_torque(cells=None, rate=0.1, **overrides):
        sup = in_balance(control_law='constrained', **overrides)
        w = [0.0] * 6
        w[LEFT_PITCH] = w[RIGHT_PITCH] = SIGN_SAGITTAL * rate  # the plane's rate: `rate`
        before = sup.update(0.02, make_inputs(0.02))
        cmd = sup.update(0.021, make_inputs(0.021, w=w, cells=cells))
        return cmd.sagittal_torque_nm - before.sagittal_torque_nm

    low = [0.1] * 8  # the CoP untrusted this cycle: the integral held, the law's torque
    for cells in (None, low):
        inside = sagittal_torque(cells)                  # 0.1 rad/s: inside the 0.2 band
        plain = sagittal_torque(cells, constrained_damping_ratio=0.0)
        full = sagittal_torque(cells, constrained_damping_deadband_radps=0.0)
        # inside the band only the law's own K_d acts; without a band all of K_d does
        assert inside == pytest.approx(plain, abs=1e-9)
        assert full < inside - 0.1


# -- the constrained law's push observer --------------------------------------------------

@pytest.mark.parametrize('value', ['x', 'ON', 1, None, True])
def test_push_observer_is_validated(value):
    with pytest.raises(ValueError, match='push_observer'):
        make_config(push_observer=value)


@pytest.mark.parametrize('value', [-1.0, 401.0, math.nan, math.inf, 'x', None, True])
def test_push_cell_bandwidth_is_validated(value):
    with pytest.raises(ValueError, match='push_cell_bandwidth_radps'):
        make_config(push_cell_bandwidth_radps=value)


def test_push_cell_bandwidth_reaches_the_observers():
    sup = BalanceSupervisor(make_config(control_law='constrained',
                                        push_cell_bandwidth_radps=150.0))
    assert {o.cell_bandwidth_radps for o in sup.push.values()} == {150.0}


def test_the_push_observer_runs_only_with_the_constrained_law_and_its_ground_observer():
    assert make_config().push_observer == 'on'  # the constrained law's default
    assert BalanceSupervisor(make_config(push_observer='on')).push == {}
    assert BalanceSupervisor(make_config(control_law='constrained',
                                         push_observer='off')).push == {}
    # without the ground observer a slope step would look like a blow: not run
    assert BalanceSupervisor(make_config(control_law='constrained',
                                         ground_observer='off')).push == {}
    sup = BalanceSupervisor(make_config(control_law='constrained'))
    assert set(sup.push) == {'sagittal', 'frontal'}


def test_with_the_push_observer_a_sudden_push_is_met_sooner():
    from balance_controller.supervisor.layout import LEFT_PITCH, RIGHT_PITCH, SIGN_SAGITTAL

    def push_torques(observer):
        # the body (and the ankle: flat ground) accelerating toe-ward at 15 rad/s², what a
        # 10 N push on the mock's body does, for 40 cycles, after 0.1 s of standing (the
        # observer's settling after the start of BALANCE)
        sup = in_balance(control_law='constrained', push_observer=observer)
        run(sup, 0.02, 0.12)
        torques = []
        for k in range(1, 41):
            t = 0.12 + k * DT
            q = [0.0] * 6
            w = [0.0] * 6
            q[LEFT_PITCH] = q[RIGHT_PITCH] = SIGN_SAGITTAL * 0.5 * 15.0 * (k * DT) ** 2
            w[LEFT_PITCH] = w[RIGHT_PITCH] = SIGN_SAGITTAL * 15.0 * k * DT
            torques.append(sup.update(t, make_inputs(t, q=q, w=w)).sagittal_torque_nm)
        return sup, torques

    on, with_observer = push_torques('on')
    off, without = push_torques('off')
    observer = on.push['sagittal']
    # the moment the model does not explain: about I x 15 rad/s² = 1.5 N·m (the law's own
    # torque is part of the model), opposed by the feed-forward
    assert observer.moment_nm > 0.5
    assert observer.feedforward_nm < -0.2
    # more torque against the push, never less, and 1 N·m of it sooner
    assert all(a <= b + 1e-12 for a, b in zip(with_observer, without, strict=True))
    reach_on = next(k for k, tau in enumerate(with_observer) if tau < -1.0)
    reach_off = next(k for k, tau in enumerate(without) if tau < -1.0)
    assert reach_on < reach_off
    # the same torque before the observer's feed-forward starts (its dead band)
    first = next(k for k, (a, b) in enumerate(zip(with_observer, without, strict=True)) if a != b)
    assert first > 10
    assert off.push == {}


# -- the constrained law's ground observer ------------------------------------------------

@pytest.mark.parametrize('value', ['x', 'ON', 1, None, True])
def test_ground_observer_is_validated(value):
    with pytest.raises(ValueError, match='ground_observer'):
        make_config(ground_observer=value)


def test_the_ground_observer_runs_only_with_the_constrained_law():
    assert make_config().ground_observer == 'on'  # the constrained law's default
    assert BalanceSupervisor(make_config(ground_observer='on')).ground == {}
    assert BalanceSupervisor(make_config(control_law='constrained',
                                         ground_observer='off')).ground == {}
    sup = BalanceSupervisor(make_config(control_law='constrained'))
    assert set(sup.ground) == {'sagittal', 'frontal'}


def test_with_the_ground_observer_the_law_acts_on_the_body_in_space():
    from balance_controller.supervisor.layout import LEFT_PITCH, RIGHT_PITCH, SIGN_SAGITTAL

    def ramp_torques(observer):
        # the ankle moving at -3 rad/s from one cycle to the next (the ground tipping the
        # foot toe down under a body that stays where it was): 20 cycles of it
        sup = in_balance(control_law='constrained', ground_observer=observer)
        torques = []
        for k in range(1, 21):
            t = 0.02 + k * DT
            q = [0.0] * 6
            w = [0.0] * 6
            q[LEFT_PITCH] = q[RIGHT_PITCH] = SIGN_SAGITTAL * -3.0 * k * DT
            w[LEFT_PITCH] = w[RIGHT_PITCH] = SIGN_SAGITTAL * -3.0
            torques.append(sup.update(t, make_inputs(t, q=q, w=w)).sagittal_torque_nm)
        return sup, torques

    on, with_observer = ramp_torques('on')
    off, without = ramp_torques('off')
    observer = on.ground['sagittal']
    assert observer.steps == 1 and observer.moving
    assert observer.ground_angle_rad == pytest.approx(0.06, abs=0.003)
    # without it the PD and the damping answer the ankle's move as a lean of the body
    assert max(abs(t) for t in without) > 0.5
    # with it the body has hardly moved in space (the turning joint's friction pushes it,
    # 0.96 N·m at 3 rad/s, for 20 ms): the law answers that, 0.1 against 2.4 N·m
    assert max(abs(t) for t in with_observer) < 0.1 * max(abs(t) for t in without)
    assert off.ground == {}
