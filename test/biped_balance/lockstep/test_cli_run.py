"""`biped-balance run`: JSON summary, bag and plots, bad input refused before the work, Ctrl-C."""

from __future__ import annotations

import json

import pytest

from biped_balance.cli import main
from biped_balance.lockstep.runner import LockstepRunner
from biped_balance.lockstep.scenarios import builtin_scenario
from biped_balance.recording import STATE_KEY, bag_summary

SUMMARY_KEYS = {'final_cop_x', 'final_cop_y', 'final_ankle_pitch', 'final_ankle_roll',
                'max_abs_cop_x', 'max_abs_cop_y', 'contact_lost', 'fault', 'states',
                'stage_us_per_tick', 'realtime_factor'}


def test_json_bag_and_plot(tmp_path, capsys) -> None:
    # the README's pattern: the bag and the plot in one directory, both named after the run
    out_dir = tmp_path / 'out' / 'pilot-slope'
    bag = out_dir / 'pilot-slope'
    plots = out_dir
    rc = main(['run', '--scenario', 'pilot-slope', '--duration', '2.5', '--bag', str(out_dir),
               '--plot', str(out_dir), '--json'])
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
    assert sorted(p.name for p in out_dir.iterdir()) == ['pilot-slope', 'pilot-slope.png']
    # run never overwrites: the same command again is refused before the work
    assert main(['run', '--scenario', 'pilot-slope', '--bag', str(out_dir), '--plot',
                 str(out_dir)]) == 2
    assert 'exists already' in capsys.readouterr().err


@pytest.mark.parametrize('scenario', ['pilot-slope', 'gc-vs-nogc', 'reproducibility',
                                      'frontal-slope', 'push'])
def test_the_readme_pattern_works_for_every_scenario(scenario, tmp_path, capsys,
                                                     monkeypatch) -> None:
    """`--bag out/X --plot out/X`: bags out/X/<run>/, plots out/X/<run>.png."""
    from biped_balance.lockstep.scenarios import builtin_scenario

    monkeypatch.chdir(tmp_path)
    target = f'out/{scenario}'
    assert main(['run', '--scenario', scenario, '--duration', '0.05', '--bag', target,
                 '--plot', target]) == 0
    out = capsys.readouterr().out
    runs = [r.name for r in builtin_scenario(scenario).runs]
    assert sorted(p.name for p in (tmp_path / target).iterdir()) == sorted(
        [*runs, *(f'{r}.png' for r in runs)])
    assert f'bags: {target}/{runs[0]}' in out and f'plots: {target}/{runs[0]}.png' in out


def test_run_plot_in_mm_with_the_push_drawn_and_labelled(tmp_path, monkeypatch) -> None:
    import matplotlib.figure

    figures = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, *args, **kwargs):
        figures.append(fig)
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', savefig)
    assert main(['run', '--scenario', 'push', '--duration', '5.3', '--plot',
                 str(tmp_path)]) == 0
    fig = figures[-1]
    by_label = {ax.get_ylabel(): ax for ax in fig.axes}
    assert '(b) CoP [mm]' in by_label
    angle = by_label['(a) ankle angle [rad]']
    lo, hi = angle.get_ylim()
    assert hi - lo >= 0.02                       # still joints: not one encoder count tall
    labels = [t.get_text() for t in angle.get_legend().get_texts()]
    assert 'push' in labels and 'disturbance starts' not in labels
    slope = by_label['(c) slope [rad]']
    legend = [t.get_text() for t in slope.get_legend().get_texts()]
    assert {'ground pitch (slope)', 'push x'} <= set(legend)
    push_axis = next(ax for ax in fig.axes if ax.get_ylabel().startswith('push'))
    push_x = next(ln for ln in push_axis.get_lines() if ln.get_label() == 'push x')
    assert max(push_x.get_ydata()) == pytest.approx(2.4, abs=0.1)   # 4 N ramped 5-5.5 s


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


def test_existing_bag_or_plot_refused_before_the_work(tmp_path, capsys, monkeypatch) -> None:
    (tmp_path / 'out' / 'push').mkdir(parents=True)
    (tmp_path / 'plots').mkdir()
    old_plot = tmp_path / 'plots' / f"{builtin_scenario('gc-vs-nogc').runs[-1].name}.png"
    old_plot.write_bytes(b'old')
    ran = []
    monkeypatch.setattr(LockstepRunner, 'run', lambda self, *a: ran.append(1))
    assert main(['run', '--scenario', 'push', '--bag', str(tmp_path / 'out')]) == 2
    assert 'exists already' in capsys.readouterr().err
    assert main(['run', '--scenario', 'gc-vs-nogc', '--plot', str(tmp_path / 'plots')]) == 2
    assert f'--plot: {old_plot} exists already' in capsys.readouterr().err
    assert not ran and old_plot.read_bytes() == b'old'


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
    bag = tmp_path / 'out' / 'pilot-slope'
    assert main(['run', '--scenario', 'pilot-slope', '--bag', str(tmp_path / 'out')]) == 130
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
