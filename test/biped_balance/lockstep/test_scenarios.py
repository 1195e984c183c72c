"""Scenarios: built-ins, YAML overrides (unknown keys refused), gc-vs-nogc, reproducibility."""

from __future__ import annotations

from dataclasses import replace

import pytest

from biped_balance.lockstep.analysis import compare_runs
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import (
    SCENARIOS,
    builtin_scenario,
    load_scenario,
    scenario_from_mapping,
)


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
                    'runs:\n  nogc: {seed: 3, rates_hz: {joint_states: 100}}\n')
    scenario = load_scenario(None, path)
    gc, nogc = scenario.runs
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


def test_gc_vs_nogc_oscillation_clearly_larger_without_compensation() -> None:
    scenario = builtin_scenario('gc-vs-nogc')
    results = [LockstepRunner(run, stage_timing=False).run() for run in scenario.runs]
    c = compare_runs(scenario.name, results)
    print(f"gc-vs-nogc: CoP RMS {c['cop_rms_gc_m'] * 1e3:.2f} mm with compensation, "
          f"{c['cop_rms_nogc_m'] * 1e3:.2f} mm without: ratio {c['cop_oscillation_ratio']:.2f}")
    assert c['cop_oscillation_ratio'] > 2.0   # 2.8 measured
    assert not c['gc_fell']


def test_reproducibility_slowest_survives() -> None:
    """The fastest and slowest flattenings (14 s each: the outcome is clear 4 s after)."""
    scenario = builtin_scenario('reproducibility')
    runs = [replace(r, duration_s=14.0) for r in (scenario.runs[0], scenario.runs[-1])]
    results = [LockstepRunner(run, stage_timing=False).run() for run in runs]
    c = compare_runs(scenario.name, results)
    print(f"reproducibility (9 degrees): fell {c['fell']}, survived {c['survived']}")
    assert c['slowest_survived']
    assert c['survived'] == [runs[-1].name]
    assert c['fell'] == [runs[0].name], 'the fastest (0.02 s) flattening drops the robot'
