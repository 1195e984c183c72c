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


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)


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
    assert main(['simulate', '--theta-d', '1e300', '--duration', '1', '--json']) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data['diverged'] is True and data['settling_time'] is None
    assert data['final_theta'] == 'nan'
    err = captured.err.splitlines()
    assert len(err) == 1 and 'warning: the run diverged at t = 0.001 s' in err[0]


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
    data = _json(capsys, ['analyze', '--json'])
    assert set(data) == {'gc', 'no-gc'}
    for report in data.values():
        assert set(report) >= ANALYZE_KEYS
        assert report['theta_eq'] == pytest.approx(-0.1)
    assert data['gc']['routh_stable'] is True
    assert data['no-gc']['routh_stable'] is False
    assert data['gc']['gain_margin'] > 0.0 > data['no-gc']['gain_margin']
    assert data['gc']['kf_critical'] > 0.075 > data['no-gc']['kf_critical']


def test_analyze_dalpha_applies_to_the_compensated_law_only(capsys):
    both = _json(capsys, ['analyze', '--dalpha', '-0.1', '--json'])
    plain = _json(capsys, ['analyze', '--json'])
    assert both['no-gc'] == plain['no-gc']
    assert both['gc']['tau_f_eq'] != plain['gc']['tau_f_eq']
    assert main(['analyze', '--law', 'no-gc', '--dalpha', '-0.1']) == 2
    assert '--dalpha: (law 22)' in capsys.readouterr().err


def test_analyze_one_law_text(capsys):
    assert main(['analyze', '--law', 'gc', '--Kf', '0.3']) == 0
    table = dict(line.split(None, 1) for line in capsys.readouterr().out.splitlines())
    assert set(table) >= ANALYZE_KEYS
    assert table['routh_stable'] == 'false'  # Fig. 4: K_f = 0.3 is unstable
    assert float(table['gain_margin']) < 0.0


def test_analyze_non_finite_results_stay_valid_json(capsys):
    # K_f = 0: the integral has no equilibrium (NaN) and the margin is infinite.
    data = _json(capsys, ['analyze', '--law', 'gc', '--Kf', '0', '--json'])
    assert data['tau_f_eq'] == 'nan'
    assert data['gain_margin'] == 'inf'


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
        (['simulate', '--body-mass', '-1'], '--body-mass: must be > 0'),
        (['simulate', '--body-mass', 'nan'], "'nan' is not finite"),
        (['analyze', '--com-distance', 'inf'], "'inf' is not finite"),
        (['simulate', '--half-foot-length', '0'], '--half-foot-length: must be > 0'),
        (['simulate', '--foot-mass', '-0.1'], '--foot-mass: must be >= 0'),
        (['simulate', '--inertia', '0.01'], '--inertia: 0.01 is below M L^2'),
        (['simulate', '--dt', '0'], '--dt: must be in (0, 0.1] s, got 0'),
        (['simulate', '--dt', '-0.001'], '--dt: must be in'),
        (['simulate', '--duration', '0'], '--duration: must be in'),
        (['simulate', '--ramp-time', '-1'], '--ramp-time: must be finite and >= 0'),
        (['simulate', '--onset', '-1'], '--onset: must be >= 0'),
        (['simulate', '--law', 'pid'], "invalid choice: 'pid'"),
        (['simulate', '--law', 'no-gc', '--dalpha', '0.1'], '--dalpha: (law 22)'),
        (['simulate', '--Kp', 'abc'], "'abc' is not a number"),
        (['lqr', '--state-weights', '1,2'], '--state-weights: needs 3 values'),
        (['lqr', '--state-weights', '1,x,2'], "'x' is not a number"),
        (['lqr', '--input-weight', '0'], '--input-weight: must be finite and > 0'),
        (['analyze', '--law', 'gc-cop', '--inertia', '-1'], '--inertia: must be > 0'),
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
    assert len(err) == 1 and 'cannot write' in err[0] and 'run.csv' in err[0]
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    assert main(['figures', '--out', str(blocker / 'sub'), '--no-progress']) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and 'cannot write' in err[0]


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
    assert 'figures' in proc.stderr  # the tqdm bar goes to stderr
    assert 'Traceback' not in proc.stderr
    for n in range(4, 10):
        assert (out / f'fig{n}.png').read_bytes()[:4] == b'\x89PNG'
        assert (out / f'fig{n}.csv').read_text().startswith('contact_model,time_s,')
    summary = json.loads((out / 'summary.json').read_text())
    assert json.loads(proc.stdout) == summary
    assert [f['name'] for f in summary['figures']] == [f'fig{n}' for n in range(4, 10)]
    fig7 = summary['figures'][3]['curves'][-1]
    assert fig7['label'] == 'alpha=0.25'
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
