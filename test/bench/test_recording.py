"""bench/recording.py's verdicts (the recording itself is a benchmark: not run here)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope='module')
def recording():
    path = Path(__file__).resolve().parents[2] / 'bench' / 'recording.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_recording', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_targets_judge_the_bag_the_face_and_the_report(recording):
    good = {'lost_total': 0.0, 'topics_checked': 12.0, 'suite.face_records_lost': 0.0,
            'report_wall_s': 50.0, 'bag_sequenced': 1.0}
    assert [met for _, met, _ in recording.targets(good, 3600.0)] == [True, True, True]
    # the report target scales with the bag: 50 s for a minute is far too slow
    assert [met for _, met, _ in recording.targets(good, 60.0)] == [True, True, False]
    bad = dict(good, lost_total=3.0, **{'suite.face_records_lost': 7.0})
    assert [met for _, met, _ in recording.targets(bad, 3600.0)] == [False, False, True]
    none_checked = dict(good, topics_checked=0.0)
    assert recording.targets(none_checked, 3600.0)[0][1] is False
    # how the losses were counted: by the messages' sequences, or by the stamps alone
    assert 'by the sequences' in recording.targets(good, 3600.0)[0][2]
    assert 'by the stamps' in recording.targets(dict(good, bag_sequenced=0.0), 3600.0)[0][2]
    no_diag = {k: v for k, v in good.items() if k != 'suite.face_records_lost'}
    assert recording.targets(no_diag, 3600.0)[1][1] is None
