"""Report pieces: the per-run CSV, the progress count, a sqlite3 bag without metadata.yaml."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest

from biped_balance.report.bagio import open_bag
from biped_balance.report.document import build_report, messages_to_read, write_run_csv
from biped_balance.report.series import load_series, series_of_bag


def test_run_csv_holds_the_series(mcap_bag, tmp_path, short_run):
    run = load_series(mcap_bag)
    path = write_run_csv(tmp_path / 'run.csv', run)
    with path.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ['t_s', 'left_ankle_pitch_rad', 'right_ankle_pitch_rad',
                       'left_ankle_roll_rad', 'right_ankle_roll_rad', 'cop_x_m', 'cop_y_m',
                       'ankle_pitch_torque_nm', 'ankle_roll_torque_nm', 'state']
    data = np.array(rows[1:], dtype=float)
    t = short_run.times_s()
    assert data.shape == (t.size, 10)
    np.testing.assert_allclose(data[:, 5], short_run.cop_x_m(t), rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(data[:, 9], np.where(t >= short_run.switch_s, 2, 1))


def test_progress_counts_every_message_read(mcap_bag):
    bag = open_bag(mcap_bag)
    seen = []
    series_of_bag(bag, progress=seen.append)
    assert sum(seen) == messages_to_read(bag, None) > 0


def test_a_sqlite3_bag_without_metadata_yaml(make_bag, tmp_path):
    src = make_bag('db', storage='sqlite3')
    bag = tmp_path / 'nometa_db'
    bag.mkdir()
    for f in src.glob('*.db3'):
        shutil.copy(f, bag)
    run = load_series(bag)
    assert run.joint_t_s.size > 0 and any('read' in w and '.db3' in w for w in run.warnings)
    out = build_report([bag], tmp_path / 'out', progress=False, warn=lambda _: None)
    assert out['runs'][0]['csv'] == 'run_nometa_db.csv'


def test_report_refuses_nothing_it_can_read_and_names_runs_uniquely(mcap_bag, tmp_path):
    out = build_report([mcap_bag, mcap_bag], tmp_path / 'o', progress=False,
                       warn=lambda _: None)
    names = [m['name'] for m in out['runs']]
    assert names == ['short_mcap', 'short_mcap_2']
    exp = out['experiment']
    band = exp['alignments']['time']
    assert band['runs'] == names and band['grid_points'] > 0
    # two identical runs: a zero-width band equal to the run
    assert exp['across_runs']['peak_cop_x_m']['std'] == pytest.approx(0.0)


def test_report_aligns_runs_that_fell_apart_from_runs_that_survived(make_bag, short_run,
                                                                    tmp_path):
    """The survivors' aligned CSV holds only them; the falls get their own files."""
    import dataclasses

    ok = [make_bag(f'ok{k}', dataclasses.replace(short_run, cop_peak_m=0.055 + 0.005 * k))
          for k in range(2)]
    down = [make_bag(f'down{k}', dataclasses.replace(short_run, cop_peak_m=0.07,
                                                     fault_s=3.5 + 0.1 * k))
            for k in range(2)]
    out = tmp_path / 'o'
    summary = build_report([ok[0], down[0], ok[1], down[1]], out, progress=False,
                           warn=lambda _: None)
    exp = summary['experiment']
    groups = exp['alignment_groups']
    assert groups['survived']['runs'] == ['ok0', 'ok1']
    assert groups['fell']['runs'] == ['down0', 'down1']
    assert exp['alignments']['time']['runs'] == ['ok0', 'ok1']
    for mode in ('time', 'threshold'):
        header = (out / f'aligned_{mode}.csv').read_text().splitlines()[0]
        assert '[ok0]' in header and '[ok1]' in header and 'down' not in header
        fell_header = (out / f'aligned_{mode}_fell.csv').read_text().splitlines()[0]
        assert '[down0]' in fell_header and 'ok' not in fell_header
        assert (out / f'aligned_{mode}_fell.png').stat().st_size > 0
    md = (out / 'report.md').read_text()
    assert 'never averaged together' in md and 'aligned_time_fell.png' in md
