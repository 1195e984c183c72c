"""Tests of the `biped-balance` command line, in-process and through the console script."""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from biped_balance.cli import main

SUMMARY_KEYS = {
    'final_theta', 'final_tau', 'final_fh_minus_ft', 'min_fh', 'min_ft', 'contact_lost',
    'contact_lost_time', 'settling_time', 'fell', 'fall_time', 'diverged',
}
ANALYZE_KEYS = {
    'theta_eq', 'tau_f_eq', 'p3', 'p2', 'p1', 'p0', 'routh_stable', 'omega_0',
    'abs_h_omega_0', 'gain_margin', 'kf_critical',
}


def _json(capsys, argv, non_finite=None):
    """Run argv, parse its JSON; check its `non_finite` field (default {}) and drop it."""
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert 'NaN' not in out and 'Infinity' not in out  # strict JSON
    data = json.loads(out)
    assert data.pop('non_finite') == ({} if non_finite is None else non_finite)
    return data


def test_simulate_defaults_reproduce_fig4(capsys):
    data = _json(capsys, ['simulate', '--json'])
    assert set(data) == SUMMARY_KEYS
    assert data['final_theta'] == pytest.approx(-0.1, abs=1e-4)
    assert abs(data['final_tau']) < 1e-3
    assert abs(data['final_fh_minus_ft']) < 1e-2
    assert data['contact_lost'] is False
    assert data['contact_lost_time'] is None
    assert 1.0 < data['settling_time'] < 10.0
    assert data['min_fh'] > 0.0


def test_simulate_text_output_and_options(capsys):
    argv = ['simulate', '--law', 'gc', '--alpha', '0.25', '--onset', '1', '--duration', '3']
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    table = dict(line.split(None, 1) for line in lines)
    assert set(table) == SUMMARY_KEYS
    # Fig. 7: a 0.25 rad step at t = 1 s lifts the heel shortly after.
    assert table['contact_lost'] == 'true'
    assert 1.0 < float(table['contact_lost_time']) < 1.5


def test_simulate_prints_the_fall_after_the_issue_keys(capsys):
    # K_f = 0.3 is unstable (Fig. 4): the toe lifts, the foot rocks, the robot falls.
    assert main(['simulate', '--Kf', '0.3', '--duration', '6']) == 0
    lines = capsys.readouterr().out.splitlines()
    keys = [line.split()[0] for line in lines]
    assert keys == ['final_theta', 'final_tau', 'final_fh_minus_ft', 'min_fh', 'min_ft',
                    'contact_lost', 'contact_lost_time', 'settling_time', 'fell', 'fall_time',
                    'diverged']
    table = dict(line.split(None, 1) for line in lines)
    assert table['fell'] == 'true' and table['contact_lost'] == 'true'
    assert float(table['contact_lost_time']) < float(table['fall_time'])
    assert table['settling_time'] == 'none'


def test_simulate_reports_a_diverged_run_never_settled(capsys):
    # In range (K_f <= 1e4) but far too stiff for a 1 ms step: the state blows up.
    assert main(['simulate', '--Kf', '1e4', '--duration', '1', '--json']) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data['diverged'] is True and data['settling_time'] is None
    err = captured.err.splitlines()
    assert len(err) == 1 and 'warning: the run diverged at t = 0.002 s' in err[0]


def test_simulate_law1_is_worse_than_law2(capsys):
    no_gc = _json(capsys, ['simulate', '--law', 'no-gc', '--Kf', '0.05', '--json'])
    gc = _json(capsys, ['simulate', '--law', 'gc', '--Kf', '0.05', '--json'])
    assert no_gc['contact_lost'] and not gc['contact_lost']


def test_simulate_cop_law_and_model_options(capsys):
    data = _json(capsys, ['simulate', '--law', 'gc-cop', '--Kf', '36', '--inertia', '0.2',
                          '--foot-mass', '0.3', '--duration', '10', '--json'])
    assert data['final_theta'] == pytest.approx(-0.1, abs=1e-3)
    ramp = _json(capsys, ['simulate', '--alpha', '0.3', '--onset', '1', '--ramp-time', '2',
                          '--duration', '8', '--json'])
    assert ramp['contact_lost'] is False  # Fig. 8: a 2 s ramp keeps F_H > 0
    assert ramp['final_theta'] == pytest.approx(-0.3, abs=1e-3)


def test_simulate_writes_csv_and_png(tmp_path, capsys):
    csv_path = tmp_path / 'run.csv'
    png_path = tmp_path / 'run.png'
    assert main(['simulate', '--duration', '2', '--csv', str(csv_path),
                 '--plot', str(png_path)]) == 0
    capsys.readouterr()
    lines = csv_path.read_text().splitlines()
    assert lines[0].split(',')[:6] == ['time_s', 'theta_rad', 'dtheta_radps', 'tau_nm',
                                       'heel_n', 'toe_n']
    assert len(lines) == 2002  # header + 2001 samples at 1 ms
    last = [float(v) for v in lines[-1].split(',')]
    assert last[0] == pytest.approx(2.0)
    assert png_path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_analyze_both_laws(capsys):
    data = _json(capsys, ['analyze', '--model', 'paper', '--json'])
    assert set(data) == {'model', 'damping', 'gc', 'no-gc'}
    assert (data.pop('model'), data.pop('damping')) == ('paper', 0.0)
    for report in data.values():
        assert set(report) >= ANALYZE_KEYS
        assert report['theta_eq'] == pytest.approx(-0.1)
    assert data['gc']['routh_stable'] is True
    assert data['no-gc']['routh_stable'] is False
    assert data['gc']['gain_margin'] > 0.0 > data['no-gc']['gain_margin']
    assert data['gc']['kf_critical'] > 0.075 > data['no-gc']['kf_critical']


def test_analyze_dalpha_applies_to_the_compensated_law_only(capsys):
    both = _json(capsys, ['analyze', '--model', 'paper', '--dalpha', '-0.1', '--json'])
    plain = _json(capsys, ['analyze', '--model', 'paper', '--json'])
    assert both['no-gc'] == plain['no-gc']
    assert both['gc']['tau_f_eq'] != plain['gc']['tau_f_eq']
    assert main(['analyze', '--law', 'no-gc', '--dalpha', '-0.1']) == 2
    assert '--dalpha: (law 22)' in capsys.readouterr().err


def test_analyze_one_law_text(capsys):
    assert main(['analyze', '--model', 'paper', '--law', 'gc', '--Kf', '0.3']) == 0
    table = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert set(table) >= ANALYZE_KEYS
    assert table['routh_stable'].split()[0] == 'false'  # Fig. 4: K_f = 0.3 is unstable
    assert float(table['gain_margin'].split()[0]) < 0.0
    assert table['supervisor'].startswith('refuses: gains make the linearised loop unstable')


def _text_table(capsys) -> dict[str, str]:
    lines = capsys.readouterr().out.splitlines()
    return dict(line.split(None, 1) for line in lines[1:])


def test_analyze_the_paper_pilot_gains_as_run_and_the_supervisor_do(capsys):
    """The default model is the mock robot's, with the drives' damping: one verdict."""
    import dataclasses

    from balance_controller.supervisor.config import PAPER_PILOT_LAW
    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import builtin_scenario

    pilot = ['analyze', '--law', 'gc-cop', '--Kd', '0.001', '--Kp', '20', '--Kf', '90']
    assert main(pilot) == 0
    head = capsys.readouterr().out.splitlines()[0]
    assert head.startswith('model mock: M 3.62 kg, m 0.5 kg, L 0.15 m, l 0.07 m, I 0.09869')
    assert 'damping 0.3 N m s/rad' in head
    assert main(pilot) == 0
    table = _text_table(capsys)
    assert table['routh_stable'].startswith('true ')
    assert table['supervisor'].startswith('accepts the gains')
    # every printed value carries its unit (the CoP law's K_f in N m/(m s))
    assert table['kf_critical'].endswith('N m/(m s)') and table['theta_eq'].endswith('rad')
    assert all(len(v.split()) >= 2 for v in table.values()), table
    # the supervisor `run` builds accepts them on the same model: the same check
    runner = LockstepRunner(builtin_scenario('pilot-slope').runs[0])
    config = runner.supervisor.config
    runner.close()  # the cycle's buses are opened when it is built
    assert config.sagittal_law.kf == PAPER_PILOT_LAW.kf == 90.0
    assert config.stability_refusal('sagittal', PAPER_PILOT_LAW) is None
    params = config.sagittal_params
    data = _json(capsys, [*pilot, '--json'])
    assert data['p3'] == pytest.approx(params.body_inertia_kgm2 * params.foot_half_length_m)
    # without the drives' damping K_d = 0.001 is unstable, and both say so
    assert main([*pilot, '--damping', '0']) == 0
    table = _text_table(capsys)
    assert table['routh_stable'].startswith('false')
    assert table['supervisor'].startswith('refuses: gains make the linearised loop unstable')
    no_damping = dataclasses.replace(config, plant_damping_nms_per_rad=0.0,
                                     unstable_gains='warn')
    assert no_damping.stability_refusal('sagittal', PAPER_PILOT_LAW) is not None


def test_analyze_model_options_override_the_preset(capsys):
    data = _json(capsys, ['analyze', '--law', 'gc', '--half-foot-length', '0.06', '--json'])
    mock = _json(capsys, ['analyze', '--law', 'gc', '--json'])
    assert data['p3'] == pytest.approx(mock['p3'] * 0.06 / 0.07)
    frontal = _json(capsys, ['analyze', '--law', 'gc', '--model', 'mock-frontal', '--json'])
    assert frontal['p3'] > mock['p3']


def test_analyze_non_finite_results_are_null_with_the_reason(capsys):
    # K_f = 0: the integral has no equilibrium (NaN) and the margin is infinite. Strict
    # JSON has no NaN/Infinity: null, and `non_finite` says what each null stands for.
    # (Before: the strings "nan" and "inf" in a number field.)
    data = _json(capsys, ['analyze', '--law', 'gc', '--Kf', '0', '--json'],
                 non_finite={'tau_f_eq': 'nan', 'gain_margin': 'inf'})
    assert data['tau_f_eq'] is None
    assert data['gain_margin'] is None
    assert data['kf_critical'] > 0.0


def test_lqr_reproduces_the_papers_kf(capsys):
    data = _json(capsys, ['lqr', '--state-weights', '1000,1,1', '--input-weight', '30',
                          '--json'])
    assert data['Kf'] == pytest.approx(math.sqrt(1 / 30), rel=1e-6)
    assert data['Kd'] > 0.0 and data['Kp'] > 0.0
    assert all(re < 0 for re, _ in data['closed_loop_eigenvalues'])
    assert main(['lqr', '--law', 'no-gc']) == 0
    table = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert set(table) >= {'Kd', 'Kp', 'Kf'}


@pytest.mark.parametrize(
    ('argv', 'reason'),
    [
        (['simulate', '--body-mass', '-1'], '--body-mass: -1 is outside the stated range'),
        (['simulate', '--body-mass', 'nan'], "'nan' is not finite"),
        (['analyze', '--com-distance', 'inf'], "'inf' is not finite"),
        (['simulate', '--half-foot-length', '0'], '--half-foot-length: 0 is outside'),
        (['simulate', '--foot-mass', '-0.1'], '--foot-mass: -0.1 is outside the stated range'),
        (['simulate', '--inertia', '0.01'], '--inertia: 0.01 kg m^2 is outside [M L^2, 10'),
        (['simulate', '--dt', '0'], '--dt: must be in (0, 0.1] s, got 0'),
        (['simulate', '--dt', '-0.001'], '--dt: must be in'),
        (['simulate', '--duration', '0'], '--duration: must be in'),
        (['simulate', '--ramp-time', '-1'], '--ramp-time: -1 is outside the stated range'),
        (['simulate', '--onset', '-1'], '--onset: -1 is outside the stated range [0, 3'),
        (['simulate', '--law', 'pid'], "invalid choice: 'pid'"),
        (['simulate', '--law', 'no-gc', '--dalpha', '0.1'], '--dalpha: (law 22)'),
        (['simulate', '--Kp', 'abc'], "'abc' is not a number"),
        (['lqr', '--state-weights', '1,2'], '--state-weights: needs 3 comma-separated'),
        (['lqr', '--state-weights', '1,x,2'], "'x' is not a number"),
        (['lqr', '--input-weight', '0'], '--input-weight: 0 is outside the stated range'),
        (['analyze', '--law', 'gc-cop', '--inertia', '-1'], '--inertia: -1 is outside'),
        (['frobnicate'], "invalid choice: 'frobnicate'"),
        ([], 'required: COMMAND'),
        (['figures'], 'required: --out'),
        (['simulate', '--bogus'], 'unrecognized arguments: --bogus'),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, reason):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('biped-balance: error: ')
    assert reason in lines[0]


def test_unwritable_output_exits_2(tmp_path, capsys):
    missing = tmp_path / 'no' / 'such' / 'dir' / 'run.csv'
    assert main(['simulate', '--duration', '0.1', '--csv', str(missing)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and '--csv: cannot write' in err[0] and 'run.csv' in err[0]
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    assert main(['figures', '--out', str(blocker / 'sub'), '--no-progress']) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and '--out: cannot create' in err[0] and 'is a file' in err[0]


def _one_error(capsys):
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('biped-balance: error: ')
    assert 'Traceback' not in captured.err and 'Warning' not in captured.err
    return lines[0][len('biped-balance: error: '):]


@pytest.fixture
def no_work(monkeypatch):
    """Record whether the simulator, the LQR or the figure generator ran."""
    import balance_controller.analysis
    import balance_controller.simulation
    import biped_balance.figures

    calls = []

    def record(name):
        def fake(*args, **kwargs):
            calls.append(name)
            msg = f'{name} ran'
            raise AssertionError(msg)
        return fake

    monkeypatch.setattr(balance_controller.simulation, 'simulate', record('simulate'))
    monkeypatch.setattr(balance_controller.analysis, 'lqr_gains', record('lqr_gains'))
    monkeypatch.setattr(biped_balance.figures, 'generate_figures', record('figures'))
    return calls


@pytest.mark.parametrize(('argv', 'reason'), [
    (['simulate', '--csv', '{tmp}/no/run.csv'], '--csv: cannot write'),
    (['simulate', '--csv', '{tmp}'], '--csv: {tmp} is a directory, not a file'),
    (['simulate', '--csv', ''], '--csv: empty path'),
    (['simulate', '--plot', '{tmp}/run.txt'], '--plot: {tmp}/run.txt: the file name must end'),
    (['simulate', '--plot', '{tmp}/run'], '--plot: {tmp}/run: the file name must end in .png or'),
    (['simulate', '--plot', '{tmp}/file/run.png'], '--plot: cannot write'),
    (['simulate', '--csv', '{tmp}/a.png', '--plot', '{tmp}/a.png'],
     '--plot: {tmp}/a.png is also the --csv output'),
    (['figures', '--out', '{tmp}/file'], '--out: {tmp}/file exists and is not a directory'),
    (['simulate', '--csv', '{tmp}/' + 'a' * 300 + '.csv'], "--csv: the name 'aaaa"),
    (['figures', '--out', '{tmp}/file/sub'], '--out: cannot create'),
])
def test_output_paths_are_checked_before_the_work(tmp_path, capsys, no_work, argv, reason):
    # Before: the whole run (or the 54 figure runs) came first, then the write failed.
    (tmp_path / 'file').write_text('x')
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    assert _one_error(capsys).startswith(reason.format(tmp=tmp_path))
    assert no_work == []


def test_empty_out_is_refused_not_the_current_directory(tmp_path, capsys, monkeypatch,
                                                        no_work):
    # Before: `--out ''` wrote 14 files into the current directory.
    monkeypatch.chdir(tmp_path)
    assert main(['figures', '--out', '', '--no-progress']) == 2
    assert _one_error(capsys).startswith('--out: empty path')
    assert no_work == [] and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(('argv', 'reason'), [
    (['simulate', '--alpha', '1e6'], '--alpha: 1e+06 is outside the stated range'),
    (['analyze', '--alpha', '-2'], '--alpha: -2 is outside the stated range'),
    (['simulate', '--theta-d', '1e300'], '--theta-d: 1e+300 is outside'),
    (['simulate', '--dalpha', '3'], '--dalpha: 3 is outside'),
    (['simulate', '--Kp', '-5'], '--Kp: -5 is outside the stated range [0, 10000]'),
    (['simulate', '--Kd', '-1'], '--Kd: -1 is outside'),
    (['analyze', '--Kf', '-0.1'], '--Kf: -0.1 is outside'),
    (['simulate', '--half-foot-length', '0.5'],
     '--half-foot-length: l = 0.5 m (--half-foot-length) is not shorter than L = 0.15 m'),
    (['simulate', '--com-distance', '0.05', '--inertia', '0.05'],
     '--com-distance: l = 0.06 m (--half-foot-length) is not shorter'),
    (['simulate', '--foot-mass', '5'], '--foot-mass: the foot (m = 5 kg) is heavier'),
    (['simulate', '--body-mass', '0.1', '--inertia', '0.003'],
     '--body-mass: the foot (m = 0.12 kg, the default --foot-mass) is heavier'),
    (['simulate', '--csv', '-'], "--csv: '-' (standard output) is not supported"),
    (['simulate', '--foot-mass', '1e300'], '--foot-mass: 1e+300 is outside'),
    (['simulate', '--onset', '1e300'], '--onset: 1e+300 is outside'),
    (['simulate', '--onset', '20'], '--onset: the slope would start at 20 s, after the end'),
    (['simulate', '--ramp-time', '1e300'], '--ramp-time: 1e+300 is outside'),
    (['simulate', '--inertia', '100'], '--inertia: 100 kg m^2 is outside'),
    (['lqr', '--state-weights', '1e300,1,1'], '--state-weights: value 1 (1e+300) is outside'),
    (['lqr', '--state-weights', '0,1,1'], '--state-weights: the first (theta) weight'),
    (['lqr', '--input-weight', '1e-300'], '--input-weight: 1e-300 is outside'),
])
def test_physically_meaningless_values_are_refused(capsys, argv, reason):
    # Before: a slope of 10^6 rad, a 1 m foot on a 0.3 m robot, negative gains were
    # simulated; huge LQR weights printed scipy's texts and a RuntimeWarning.
    assert main(argv) == 2
    assert _one_error(capsys).startswith(reason)


@pytest.mark.parametrize(('argv', 'blamed'), [
    (['simulate', '--body-mass', '100'], '--body-mass: '),
    (['analyze', '--body-mass', '1e300'], '--body-mass: '),
    (['lqr', '--com-distance', '1'], '--com-distance: '),
    (['simulate', '--body-mass', '0.5'], '--body-mass: '),  # default I above 10 M L^2
])
def test_errors_name_the_option_that_was_given(capsys, argv, blamed):
    # Before: "--inertia: 0.15 is below M L^2 = 2.25e+298", though --inertia was not given.
    assert main(argv) == 2
    text = _one_error(capsys)
    assert text.startswith(blamed)
    assert '--inertia in that range' in text or 'outside the stated range' in text


def test_inertia_is_blamed_when_it_was_given(capsys):
    assert main(['simulate', '--body-mass', '100', '--inertia', '0.15']) == 2
    assert _one_error(capsys).startswith('--inertia: 0.15 kg m^2 is outside')


@pytest.mark.parametrize('argv', [
    ['lqr', '--state-weights', '-1,1,1'],
    ['lqr', '--state-weights=-1,1,1'],
])
def test_negative_number_lists_are_read_as_values(capsys, argv):
    # Before: "argument --state-weights: expected one argument" (read as an option), and
    # with '=' the library's "state weight 0 must be ..." without the option's name.
    assert main(argv) == 2
    assert _one_error(capsys) == ('--state-weights: value 1 (-1) is outside the stated range '
                                  '[0, 1e+08]')


def test_negative_numbers_in_exponent_notation_are_values(capsys):
    # Before: '-1e-2' was taken for an option ("expected one argument").
    data = _json(capsys, ['simulate', '--alpha', '-1e-2', '--duration', '0.5', '--json'])
    assert data['fell'] is False


def test_numerical_failures_name_the_options_not_the_library(capsys, monkeypatch):
    import scipy.linalg

    import balance_controller.analysis

    def failing_lqr(*args, **kwargs):
        import numpy as np
        return np.float64(1e308) * np.float64(10.0)  # RuntimeWarning: overflow

    monkeypatch.setattr(balance_controller.analysis, 'lqr_gains', failing_lqr)
    assert main(['lqr', '--input-weight', '1e-6', '--inertia', '0.5']) == 2
    text = _one_error(capsys)
    assert text.startswith('--input-weight, --inertia: the LQR design failed numerically '
                           '(a number overflowed)')

    def scipy_lqr(*args, **kwargs):
        import numpy as np
        return scipy.linalg.solve_continuous_are(np.array([[np.nan]]), np.ones((1, 1)),
                                                 np.ones((1, 1)), np.ones((1, 1)))

    monkeypatch.setattr(balance_controller.analysis, 'lqr_gains', scipy_lqr)
    assert main(['lqr']) == 2  # nothing typed: every option it depends on is named
    text = _one_error(capsys)
    assert text.startswith('--state-weights, --input-weight, --alpha, --body-mass')
    assert 'must not contain' not in text


def test_in_range_extremes_give_a_result_or_a_one_line_error(capsys):
    for argv in (['lqr', '--state-weights', '1e8,1e8,1e8', '--input-weight', '1e-6'],
                 ['lqr', '--state-weights', '1e-8,0,0', '--input-weight', '1e8'],
                 ['analyze', '--Kd', '1e4', '--Kp', '1e4', '--Kf', '1e4'],
                 ['analyze', '--Kd', '0', '--Kp', '0', '--Kf', '0', '--alpha', '0.78'],
                 ['lqr', '--body-mass', '1000', '--com-distance', '10', '--inertia', '1e6',
                  '--half-foot-length', '1']):
        status = main(argv)
        captured = capsys.readouterr()
        assert 'Warning' not in captured.err and 'Traceback' not in captured.err
        if status == 2:
            assert len(captured.err.splitlines()) == 1
        else:
            assert status == 0 and captured.err == ''


def test_help_states_the_ranges(capsys):
    with pytest.raises(SystemExit):
        main(['simulate', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert 'range [-0.785398, 0.785398] rad' in text  # --alpha
    assert 'range [0, 10000] N m/rad' in text  # --Kp
    assert 'in [M L^2, 10 M L^2]' in text


def _console_script() -> str | None:
    candidate = Path(sys.executable).parent / 'biped-balance'
    if candidate.exists():
        return str(candidate)
    # A colcon install space puts it in <prefix>/lib/biped_balance (what `ros2 run` runs).
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'lib' / 'biped_balance' / 'biped-balance'
        if prefix and candidate.exists():
            return str(candidate)
    return shutil.which('biped-balance')


def test_console_script_figures_end_to_end(tmp_path):
    script = _console_script()
    if script is None:
        pytest.skip('biped-balance console script not installed')
    out = tmp_path / 'figs'
    env = dict(os.environ, MPLBACKEND='Agg')
    proc = subprocess.run([script, 'figures', '--out', str(out), '--json'], capture_output=True,
                          text=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ''  # stderr is a pipe: no progress bar in it
    for n in range(4, 10):
        assert (out / f'fig{n}.png').read_bytes()[:4] == b'\x89PNG'
        assert (out / f'fig{n}.csv').read_text().startswith('contact_model,time_s,')
    summary = json.loads((out / 'summary.json').read_text())
    assert json.loads(proc.stdout) == summary
    assert [f['name'] for f in summary['figures']] == [f'fig{n}' for n in range(4, 10)]
    fig7 = summary['figures'][3]['curves'][-1]
    assert fig7['label'] == 'alpha=0.25'
    # a second run into the same directory is refused before the work, nothing rewritten
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    again = subprocess.run([script, 'figures', '--out', str(out)], capture_output=True,
                           text=True, timeout=120, env=env, check=False)
    assert again.returncode == 2
    assert again.stderr == (f'biped-balance: error: --out: {out} holds a previous output '
                            '(fig4.png, fig4.csv, fig5.png, ...); give a new directory or '
                            'remove it (nothing is overwritten)\n')
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    assert fig7['bilateral']['fell'] is False and fig7['bilateral']['min_fh'] < 0
    assert fig7['unilateral']['fell'] is True
    assert '## fig9' in (out / 'summary.md').read_text()
    bad = subprocess.run([script, 'simulate', '--dt', '0'], capture_output=True, text=True,
                         timeout=60, check=False)
    assert bad.returncode == 2
    assert bad.stderr.count('\n') == 1 and 'Traceback' not in bad.stderr


def test_errors_name_the_flags_not_the_internal_parameters(capsys):
    for argv, flag in ((['simulate', '--dt', '0'], '--dt: '),
                       (['simulate', '--ramp-time', '-1'], '--ramp-time: '),
                       (['simulate', '--inertia', '0.01'], '--inertia: ')):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f'biped-balance: error: {flag}'), err
        for internal in ('dt_s', 'ramp_s', 'body_inertia_kgm2'):
            assert internal not in err


def test_lqr_input_weight_help_names_the_feedback_input_v(capsys):
    with pytest.raises(SystemExit):
        main(['lqr', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert 'Q on the torque' not in text
    assert 'LQR input v' in text and 'without its gravity term' in text


def test_figures_refuses_a_previous_output_before_the_work(tmp_path, capsys, monkeypatch):
    import biped_balance.figures

    ran = []
    monkeypatch.setattr(biped_balance.figures, 'generate_figures',
                        lambda *a, **k: ran.append(1) or {})
    (tmp_path / 'summary.md').write_text('old')
    (tmp_path / 'notes.txt').write_text('mine')
    assert main(['figures', '--out', str(tmp_path), '--no-progress']) == 2
    assert capsys.readouterr().err == (
        f'biped-balance: error: --out: {tmp_path} holds a previous output (summary.md); give '
        'a new directory or remove it (nothing is overwritten)\n')
    assert not ran and (tmp_path / 'summary.md').read_text() == 'old'
    (tmp_path / 'summary.md').unlink()
    assert main(['figures', '--out', str(tmp_path), '--no-progress']) == 0   # other files: fine
    assert ran == [1]
