"""Scenarios: built-ins, YAML overrides (unknown keys refused), gc-vs-nogc, Fig. 14, speeds."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from balance_controller.analysis import Load, analyze_law
from balance_controller.control_law import BalanceLaw
from balance_controller.supervisor import DEFAULT_PLANT_DAMPING_NMS_PER_RAD
from biped_balance.lockstep.analysis import compare_runs
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import (
    SCENARIOS,
    SEC33_DEMO_GAINS,
    SEC43_GAINS,
    builtin_scenario,
    load_scenario,
    scenario_from_mapping,
)
from biped_balance.loop.spec import mock_plane_params


@pytest.mark.parametrize('name', list(SCENARIOS))
def test_builtins_build(name) -> None:
    scenario = builtin_scenario(name)
    assert scenario.runs and len({r.name for r in scenario.runs}) == len(scenario.runs)
    for run in scenario.runs:
        run.mock_scenario()
        assert run.disturbance_time_s() is not None


def test_pilot_slope_is_the_paper_experiment() -> None:
    (run,) = builtin_scenario('pilot-slope').runs
    assert (run.sagittal.law, run.sagittal.kd, run.sagittal.kp, run.sagittal.kf) == (
        'gc-cop', 0.001, 20.0, 90.0)
    assert run.ground_pitch == {'times_s': [0.0, 10.0, 11.0], 'values': [-0.11, -0.11, 0.0]}
    assert run.hold_duration_s == 2.0 and run.duration_s == 20.0
    assert run.disturbance_time_s() == 10.0


def test_yaml_overrides(tmp_path) -> None:
    path = tmp_path / 's.yaml'
    path.write_text('scenario: gc-vs-nogc\nduration_s: 12\nsagittal: {kp: 7.5}\n'
                    'runs:\n  sec43-5deg-nogc: {seed: 3, rates_hz: {joint_states: 100}}\n')
    scenario = load_scenario(None, path)
    gc, nogc = scenario.runs[2:4]
    assert gc.duration_s == nogc.duration_s == 12.0
    assert gc.sagittal.kp == nogc.sagittal.kp == 7.5
    assert gc.sagittal.law == 'gc' and nogc.sagittal.law == 'no-gc'  # the rest kept
    assert (gc.seed, nogc.seed) == (0, 3)
    assert nogc.rates_hz == {'joint_states': 100}


@pytest.mark.parametrize(('data', 'match'), [
    ({'duraton_s': 3}, "unknown key 'duraton_s' \\(did you mean 'duration_s'\\?\\)"),
    ({'sagittal': {'kpp': 1}}, "sagittal: unknown key 'kpp' \\(did you mean 'kp'\\?\\)"),
    ({'runs': {'pilot': {}}}, "no run 'pilot' in pilot-slope \\(did you mean 'pilot-slope'"),
    ({'rates_hz': {'joint_state': 10}}, "unknown topic 'joint_state' \\(did you mean "
                                        "'joint_states'"),
    ({'sagittal': {'kd': -1}}, 'kd must be >= 0'),
    ({'sagittal': {'law': 'pid'}}, "unknown law 'pid'"),
    ({'duration_s': 0}, 'duration_s'),
    ({'ground_pitch': {'times_s': [0], 'value': [0]}},
     "unknown key 'value' \\(did you mean 'values'"),
])
def test_bad_overrides_refused(data, match) -> None:
    with pytest.raises(ValueError, match=match):
        scenario = scenario_from_mapping(data, 'pilot-slope', 'f.yaml')
        for run in scenario.runs:
            run.mock_scenario()


def test_unknown_scenario_names_the_closest() -> None:
    with pytest.raises(ValueError, match="did you mean 'pilot-slope'"):
        builtin_scenario('pilot_slope')
    with pytest.raises(ValueError, match='no scenario named'):
        scenario_from_mapping({}, None, 'f.yaml')


def test_bad_mock_value_refused_at_run_setup() -> None:
    run = replace(builtin_scenario('push').runs[0], ground_pitch=5.0)
    with pytest.raises(ValueError, match='ground_pitch'):
        LockstepRunner(run)


def _loop(law: str, gains: tuple[float, float, float], slope_deg: float = 5.0):
    """The analysis of a law on the mock robot's sagittal plane, with the drives' damping."""
    spec = builtin_scenario('pilot-slope').runs[0]
    params = mock_plane_params(spec)['sagittal']
    flat = replace(params, ankle_height_m=0.0)          # the paper's linearisation
    kd, kp, kf = gains
    law_ = BalanceLaw(kind=law, kd=kd + DEFAULT_PLANT_DAMPING_NMS_PER_RAD, kp=kp, kf=kf)
    return analyze_law(flat, law_, Load(ground_tilt_rad=math.radians(slope_deg)))


def test_gc_vs_nogc_runs_the_papers_sec43_first_then_the_sec33_demonstration() -> None:
    runs = builtin_scenario('gc-vs-nogc').runs
    assert [r.name for r in runs] == [
        'sec43-6.3deg-gc', 'sec43-6.3deg-nogc', 'sec43-5deg-gc', 'sec43-5deg-nogc',
        'sec33-effect-gc', 'sec33-effect-nogc']
    for run, (deg, law) in zip(runs[:4], [(6.3, 'gc'), (6.3, 'no-gc'), (5.0, 'gc'),
                                          (5.0, 'no-gc')], strict=True):
        assert (run.sagittal.law, run.sagittal.kd, run.sagittal.kp, run.sagittal.kf) == (
            law, *SEC43_GAINS)
        assert run.ground_pitch['values'][0] == pytest.approx(-math.radians(deg))
    for run in runs[4:]:
        assert (run.sagittal.kd, run.sagittal.kp, run.sagittal.kf) == SEC33_DEMO_GAINS
        assert "Sec. 3.3 effect, gains chosen near law (1)'s limit" in run.description


def test_sec43_gains_the_analysis_predicts_little_difference_and_the_mock_shows_none() -> None:
    """At the paper's Sec. 4.3 gains the two laws' loops are nearly the same.

    The paper's Sec. 5 analysis on the mock's plane (with the drives' 0.3 N·m·s/rad):
    critical K_f 0.288 with law (1), 0.298 with law (2), both above 0.18; the gain margins
    0.20 and 0.22; the closed-loop poles within 15 %. K_p = 28.2 dwarfs M g L = 5.3 N·m, so
    taking the compensation out changes p1' of (27) by 19 % and |H(j w0)| by 3.7 %. So both
    runs keep balance on the 6.3 degree slope (where the paper's robot fell without the
    compensation: not reproduced) and their CoP oscillations differ by far less than the
    2x of the Sec. 3.3 demonstration: asserted within 25 %.
    """
    gc, nogc = _loop('gc', SEC43_GAINS, 6.3), _loop('no-gc', SEC43_GAINS, 6.3)
    assert 0.18 < nogc.kf_critical < gc.kf_critical < 1.05 * nogc.kf_critical
    assert gc.gain_margin > 0.0 and nogc.gain_margin > 0.0
    scenario = builtin_scenario('gc-vs-nogc')
    runs = [replace(r, duration_s=14.0) for r in scenario.runs[:2]]   # 6.3 deg, both laws
    results = [LockstepRunner(run, stage_timing=False).run() for run in runs]
    pair = compare_runs(scenario.name, results)['sec43-6.3deg']
    print(f"Sec. 4.3 gains, 6.3 deg: CoP RMS {pair['cop_rms_gc_m'] * 1e3:.2f} mm with, "
          f"{pair['cop_rms_nogc_m'] * 1e3:.2f} mm without: ratio "
          f"{pair['cop_oscillation_ratio']:.2f}")
    assert not pair['gc_fell'] and not pair['nogc_fell']
    assert 0.8 < pair['cop_oscillation_ratio'] < 1.25


def test_sec33_demonstration_law_1_rings_where_law_2_settles() -> None:
    """Gains chosen near law (1)'s limit: the analysis predicts a near-undamped swing.

    With K_d 1.25 (+ 0.3 drives), K_p 6 ~ M g L, K_f 0.11: law (1)'s critical K_f is 0.123
    (the gain at 89 % of it), its oscillatory poles -0.03 +- 2.45j rad/s; law (2)'s critical
    K_f is 0.58 and its poles -3.2 +- 0.8j, -7.7. The linear loops predict a CoP RMS ratio
    of about sqrt(3.2 / 0.03) ~ 10 for one kick; the mock's Coulomb friction (0.03 N·m per
    ankle) damps the small swing further, so the bound asserted is 2: the compensation
    clearly matters, and neither run falls (both loops are stable).
    """
    gc, nogc = _loop('gc', SEC33_DEMO_GAINS), _loop('no-gc', SEC33_DEMO_GAINS)
    assert SEC33_DEMO_GAINS[2] < nogc.kf_critical < 1.2 * SEC33_DEMO_GAINS[2]
    assert gc.kf_critical > 5.0 * SEC33_DEMO_GAINS[2]
    decay = {name: -max(re for re, _ in r.eigenvalues) for name, r in (('gc', gc),
                                                                        ('nogc', nogc))}
    assert decay['gc'] > 50.0 * decay['nogc']
    scenario = builtin_scenario('gc-vs-nogc')
    results = [LockstepRunner(run, stage_timing=False).run() for run in scenario.runs[4:]]
    pair = compare_runs(scenario.name, results)['sec33-effect']
    print(f"Sec. 3.3 demonstration: CoP RMS {pair['cop_rms_gc_m'] * 1e3:.2f} mm with, "
          f"{pair['cop_rms_nogc_m'] * 1e3:.2f} mm without: ratio "
          f"{pair['cop_oscillation_ratio']:.2f}")
    assert pair['cop_oscillation_ratio'] > 2.0
    assert not pair['gc_fell'] and not pair['nogc_fell']


def test_reproducibility_is_fig14_five_fast_flattenings_with_law_1() -> None:
    runs = builtin_scenario('reproducibility').runs
    assert len(runs) == 5
    for run in runs:
        assert (run.sagittal.law, run.sagittal.kd, run.sagittal.kp, run.sagittal.kf) == (
            'no-gc', *SEC43_GAINS)
        times, values = run.ground_pitch['times_s'], run.ground_pitch['values']
        assert values == [pytest.approx(-math.radians(9.0))] * 2 + [0.0]
        assert times[1] > 9.5 and times[2] - times[1] < 0.5    # after 9.5 s, fast
    assert len({r.seed for r in runs}) == 5


def test_fig14_five_runs_survive_exceed_the_threshold_and_converge() -> None:
    """The paper's Fig. 14: five fast flattenings that the robot survived, realigned.

    What the paper states and the assertions: each run keeps balance; each CoP passes the
    0.05 m alignment threshold (all five are aligned); "each CoP trajectory successfully
    converges to zero" (the mean back within 5 mm at the end). The band's excursion past
    the paper's +-0.06 m is printed, not asserted (the paper's band exceeded it; the mock's
    is a result).
    """
    scenario = builtin_scenario('reproducibility')
    runs = [replace(r, duration_s=15.0) for r in scenario.runs]
    results = [LockstepRunner(run, stage_timing=False).run() for run in runs]
    c = compare_runs(scenario.name, results)
    print(f"Fig. 14: fell {c['fell']}, aligned {c['aligned']}, mean peak "
          f"{c['mean_peak_cop_x_m'] * 1e3:.1f} mm, band max {c['band_max_abs_cop_x_m'] * 1e3:.1f}"
          f" mm, past 0.06 m for {c['band_beyond_paper_limit_s']:.3f} s")
    assert c['fell'] == []
    assert c['aligned'] == [r.name for r in runs] and c['excluded'] == []
    assert abs(c['mean_final_cop_x_m']) < 0.005


def test_flatten_speed_fast_falls_slow_survives() -> None:
    """The fastest and slowest flattenings (11 s / 14 s: the outcome is clear by then).

    The paper: "depending on the slope-flattening speed, the robot sometimes fell over: it
    never did at an intentional slow change".
    """
    scenario = builtin_scenario('flatten-speed')
    runs = [replace(scenario.runs[0], duration_s=11.0), replace(scenario.runs[-1],
                                                               duration_s=14.0)]
    results = [LockstepRunner(run, stage_timing=False).run() for run in runs]
    c = compare_runs(scenario.name, results)
    print(f"flatten-speed (9 degrees): fell {c['fell']}, survived {c['survived']}")
    assert c['slowest_survived']
    assert c['survived'] == [runs[-1].name]
    assert c['fell'] == [runs[0].name], 'the fastest (0.02 s) flattening drops the robot'
