"""bench/lockstep_ab.py: both trees run in child processes, alternated, medians and ratios."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def ab():
    path = ROOT / 'bench' / 'lockstep_ab.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_lockstep_ab', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_a_tree_against_itself_prints_every_run_and_the_ratios(ab, capsys):
    assert ab.main(['--baseline', str(ROOT), '--runs', '1', '--duration', '0.05']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[:2]] == ['baseline', 'tree']
    assert all('cpu/tick' in line and 'bag' in line for line in lines[:2])
    assert lines[-1].startswith('tree / baseline: realtime x')


def test_bad_arguments_are_refused(ab):
    with pytest.raises(SystemExit):
        ab.main(['--baseline', str(ROOT), '--runs', '0'])
