"""`biped-balance report` and `runs`: outputs, JSON, and bad input as one line with exit 2."""

from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from biped_balance.cli import main
from biped_common.messages import TOPICS


def _err_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and 'Traceback' not in err, err
    assert lines[0].startswith('biped-balance: error: ')
    return lines[0]


def test_report_of_three_runs_writes_figures_csv_and_markdown(make_bag, short_run, tmp_path,
                                                              capsys):
    bags = [make_bag(f'run{k}', dataclasses.replace(short_run, cop_peak_m=peak,
                                                    disturbance_s=dist))
            for k, (peak, dist) in enumerate([(0.055, 3.0), (0.07, 3.1), (0.058, 2.9)])]
    out = tmp_path / 'out'
    assert main(['report', *map(str, bags), '--out', str(out), '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['bags'] == 3 and summary['non_finite'] == {}
    exp = summary['experiment']
    assert exp['runs_exceeding_foot_edge'] == 1                # only run1 passes 0.06 m
    assert exp['runs_exceeding_foot_edge_names'] == ['run1']
    assert exp['align_ref_s'] == pytest.approx(2.4)                    # 0.5 s before 2.9 s
    assert exp['alignments']['threshold']['origins_s']
    for name in ('run_run0.png', 'aligned_time.png', 'aligned_threshold.png',
                 'aligned_time.csv', 'aligned_threshold.csv', 'report.md', 'report.json'):
        assert (out / name).stat().st_size > 0, name
    header = (out / 'aligned_time.csv').read_text().splitlines()[0].split(',')
    assert header[:4] == ['tau_s', 'ankle_pitch_rad[run0]', 'ankle_pitch_rad[run1]',
                          'ankle_pitch_rad[run2]']
    assert 'cop_x_m_ci95_low' in header
    md = (out / 'report.md').read_text()
    assert '| run | scenario |' in md and '![aligned time](aligned_time.png)' in md
    assert 'Runs whose CoP went beyond the foot edge' in md


def test_report_text_output_of_one_plain_recording(make_bag, tmp_path, capsys):
    bag = make_bag('plain', topics=[t.name for t in TOPICS if not t.name.startswith('mock/')],
                   run_info_topic=False, run_info_metadata=False)
    out = tmp_path / 'o'
    assert main(['report', str(bag), '--out', str(out), '--no-progress']) == 0
    text = capsys.readouterr().out
    assert ('plain: outcome balance, settling x unknown, y unknown, peak CoP x 40 mm, y 0 mm'
            in text)
    md = (out / 'report.md').read_text()
    assert 'the bag carries no run_info' in md and 'give --disturbance-time' in md
    assert main(['report', str(bag), '--out', str(out), '--disturbance-time', '3',
                 '--json']) == 0
    run = json.loads(capsys.readouterr().out)['runs'][0]
    assert run['disturbance_source'] == 'option' and run['settling_time_x_s'] is not None


def test_a_bag_cut_short_is_reported_with_a_warning(mcap_bag, tmp_path, capsys):
    bag = tmp_path / 'crashed'
    bag.mkdir()
    src = next(mcap_bag.glob('*.mcap'))
    (bag / src.name).write_bytes(src.read_bytes()[:1_200_000])
    assert main(['report', str(bag), '--out', str(tmp_path / 'o'), '--json']) == 0
    captured = capsys.readouterr()
    assert 'warning' in captured.err and 'cut short' in captured.err
    run = json.loads(captured.out)['runs'][0]
    assert run['truncated'] is True and run['outcome'].endswith('(cut short)')


def test_missing_topic_names_topic_and_bag_and_writes_nothing(make_bag, mcap_bag, tmp_path,
                                                              capsys):
    bad = make_bag('nocop', topics=[t.name for t in TOPICS if t.name != 'cop'])
    out = tmp_path / 'never'
    assert main(['report', str(mcap_bag), str(bad), '--out', str(out)]) == 2
    line = _err_line(capsys)
    assert f'{bad}: the bag has no topic /cop' in line
    assert not out.exists()


@pytest.mark.parametrize('kind', ['missing', 'empty_dir', 'text_file', 'not_mcap'])
def test_not_a_bag_exits_2_with_one_line(tmp_path, capsys, kind):
    path = tmp_path / kind
    if kind == 'empty_dir':
        path.mkdir()
    elif kind == 'text_file':
        path.write_text('x')
    elif kind == 'not_mcap':
        path.mkdir()
        (path / 'x_0.mcap').write_bytes(b'garbage')
    assert main(['report', str(path), '--out', str(tmp_path / 'o')]) == 2
    line = _err_line(capsys)
    assert str(path) in line and ('not' in line or 'no such' in line)


def test_bad_options_exit_2(mcap_bag, tmp_path, capsys):
    target = tmp_path / 'file'
    target.write_text('')
    assert main(['report', str(mcap_bag), '--out', str(target)]) == 2
    assert 'exists and is not a directory' in _err_line(capsys)
    assert main(['report', str(mcap_bag), '--out', '']) == 2
    assert 'empty path' in _err_line(capsys)
    assert main(['report', '', '--out', str(tmp_path / 'o')]) == 2
    assert 'empty bag path' in _err_line(capsys)
    assert main(['report', str(mcap_bag), '--out', str(tmp_path / 'o'),
                 '--settle-band', '-1']) == 2
    assert '--settle-band' in _err_line(capsys)


def test_runs_lists_a_directory_of_bags(make_bag, short_run, tmp_path, capsys):
    lab = tmp_path / 'lab'
    lab.mkdir()
    for k in range(2):
        # b1's CoP y stays 10 mm off the centre: its y plane never settles
        shutil.move(make_bag(f'b{k}', dataclasses.replace(short_run, scenario=f'slope{k}',
                                                          cop_y_m=0.01 * k)), lab / f'b{k}')
    (lab / 'broken').mkdir()
    (lab / 'broken' / 'metadata.yaml').write_text('not: a bag')
    (lab / 'notes.txt').write_text('ignored')
    assert main(['runs', str(lab)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ['bag', 'scenario', 'date', 'duration', 's', 'outcome',
                                'settling', 'x', 's', 'settling', 'y', 's']
    assert lines[1].startswith('b0') and 'slope0' in lines[1] and 'balance' in lines[1]
    assert lines[3].startswith('broken') and 'unreadable' in lines[3]
    assert main(['runs', str(lab), '--json']) == 0
    rows = json.loads(capsys.readouterr().out)['runs']
    assert [r['bag'] for r in rows] == ['b0', 'b1', 'broken']
    assert rows[0]['duration_s'] == pytest.approx(5.995) and rows[0]['settling_time_x_s'] > 0
    # both planes: x settles after the slope change in both, y never leaves the band in b0
    # and never enters it in b1 (a table settling only x would show b1 as settled)
    assert rows[0]['settling_time_y_s'] == 0.0 and rows[1]['settling_time_y_s'] is None
    assert rows[1]['settling_time_x_s'] == pytest.approx(rows[0]['settling_time_x_s'])
    assert lines[1].split()[-2:] == [f"{rows[0]['settling_time_x_s']:.3f}", '0.000']
    assert lines[2].split()[-2:] == [f"{rows[1]['settling_time_x_s']:.3f}", '-']
    assert main(['runs', str(tmp_path / 'nowhere')]) == 2
    assert 'no such directory' in _err_line(capsys)


def test_runs_finds_bags_in_experiment_folders_below_the_directory(make_bag, short_run,
                                                                   tmp_path, capsys):
    lab = tmp_path / 'lab'
    (lab / 'slope' / 'run1').mkdir(parents=True)
    shutil.move(make_bag('b', short_run), lab / 'slope' / 'run1' / 'bag')
    (lab / 'empty' / 'deeper').mkdir(parents=True)
    assert main(['runs', str(lab), '--json']) == 0
    rows = json.loads(capsys.readouterr().out)['runs']
    assert [r['bag'] for r in rows] == ['slope/run1/bag']
