"""`biped-balance run`: JSON summary, bag and plots, bad input refused before the work, Ctrl-C."""

from __future__ import annotations

import json

import pytest

from biped_balance.cli import main
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.recording import STATE_KEY, bag_summary

SUMMARY_KEYS = {'final_cop_x', 'final_cop_y', 'final_ankle_pitch', 'final_ankle_roll',
                'max_abs_cop_x', 'max_abs_cop_y', 'contact_lost', 'fault', 'states',
                'stage_us_per_tick', 'realtime_factor'}


def test_json_bag_and_plot(tmp_path, capsys) -> None:
    bag = tmp_path / 'bag'
    plots = tmp_path / 'plots'
    rc = main(['run', '--scenario', 'pilot-slope', '--duration', '2.5', '--bag', str(bag),
               '--plot', str(plots), '--json'])
    out = capsys.readouterr().out
    assert rc == 0
    summary = json.loads(out)
    assert set(summary) >= SUMMARY_KEYS
    assert summary['fault'] is None and summary['contact_lost'] is False
    assert [s['state'] for s in summary['states']] == ['init', 'hold', 'balance']
    assert set(summary['stage_us_per_tick']) == {'mock', 'can', 'bridge', 'conversion',
                                                 'estimator', 'balance', 'bag'}
    assert summary['non_finite'] == {}
    assert bag_summary(bag)['topics']['/joint_states'][1] == 2500
    png = (plots / 'pilot-slope.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20_000


def test_text_output_and_multi_run_bags(tmp_path, capsys) -> None:
    bag = tmp_path / 'bags'
    rc = main(['run', '--scenario', 'gc-vs-nogc', '--duration', '0.3', '--bag', str(bag)])
    out = capsys.readouterr().out
    assert rc == 0
    assert '[sec43-6.3deg-gc]' in out and '[sec33-effect-nogc]' in out
    assert 'sec43-5deg:' in out and 'cop_oscillation_ratio' in out
    assert {p.name for p in bag.iterdir()} == {
        'sec43-6.3deg-gc', 'sec43-6.3deg-nogc', 'sec43-5deg-gc', 'sec43-5deg-nogc',
        'sec33-effect-gc', 'sec33-effect-nogc'}
    run_info = json.loads(bag_summary(bag / 'sec43-5deg-nogc')['custom_data'][
        'biped_balance.run_info'])
    assert (run_info['scenario'], run_info['run']) == ('gc-vs-nogc', 'sec43-5deg-nogc')
    assert run_info['laws']['sagittal']['law'] == 'no-gc'


def test_null_for_non_finite(capsys) -> None:
    """A run too short for the law to start: max_abs_cop_* are null, and the notes say why."""
    assert main(['run', '--scenario', 'push', '--duration', '0.05', '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['max_abs_cop_x'] is None
    assert any('never ran' in n for n in summary['notes'])


@pytest.mark.parametrize(('args', 'match'), [
    (['--scenario', 'pilot'], "--scenario: unknown scenario 'pilot' (did you mean "
                              "'pilot-slope'?)"),
    ([], '--scenario: give a scenario name'),
    (['--scenario', 'push', '--duration', '0'], '--duration: 0 is outside the stated range'),
    (['--scenario', 'push', '--duration', 'nan'], '--duration:'),
    (['--scenario', 'push', '--bag', ''], '--bag: empty path'),
    (['--scenario', 'push', '--plot', ''], '--plot: empty path'),
    (['--scenario-file', './missing.yaml'], '--scenario-file:'),
])
def test_bad_input_exit_2(args, match, capsys) -> None:
    assert main(['run', *args]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count('\n') == 1


def test_existing_bag_refused_before_the_work(tmp_path, capsys, monkeypatch) -> None:
    (tmp_path / 'bag').mkdir()
    ran = []
    monkeypatch.setattr(LockstepRunner, 'run', lambda self, *a: ran.append(1))
    assert main(['run', '--scenario', 'push', '--bag', str(tmp_path / 'bag')]) == 2
    assert 'exists already' in capsys.readouterr().err
    assert not ran


def test_scenario_file_errors_name_the_key(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'x.yaml').write_text('scenario: push\nsagittal: {kf: 1}\nholddur: 1\n')
    assert main(['run', '--scenario-file', './x.yaml']) == 2
    err = capsys.readouterr().err
    assert "--scenario-file:" in err and "unknown key 'holddur'" in err


def test_bare_scenario_file_name_is_read_from_the_current_directory(tmp_path, capsys,
                                                                   monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'short.yaml').write_text('scenario: push\nduration_s: 0.2\n')
    assert main(['run', '--scenario-file', 'short.yaml', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['duration_s'] == pytest.approx(0.2)


def test_ctrl_c_closes_the_bag_and_exits_130(tmp_path, capsys, monkeypatch) -> None:
    step = LockstepRunner.step

    def interrupted(self):
        if self.k == 700:
            raise KeyboardInterrupt
        return step(self)

    monkeypatch.setattr(LockstepRunner, 'step', interrupted)
    bag = tmp_path / 'bag'
    assert main(['run', '--scenario', 'pilot-slope', '--bag', str(bag)]) == 130
    err = capsys.readouterr().err.strip()
    assert err == (f'biped-balance: interrupted after 0.7 of 20 s of run pilot-slope; '
                   f'bag {bag} closed')
    info = bag_summary(bag)
    assert info['custom_data'][STATE_KEY] == 'closed'
    assert info['topics']['/joint_states'][1] == 700


def test_unstable_gains_exit_2(tmp_path, capsys) -> None:
    path = tmp_path / 'unstable.yaml'
    path.write_text('scenario: pilot-slope\nsagittal: {kf: 400}\n')
    assert main(['run', '--scenario-file', str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('biped-balance: error: --scenario-file: run pilot-slope: '
                          'sagittal_law refused: sagittal: gains make the linearised loop '
                          'unstable')
