"""Run length and memory: step cap, chunked runs, automatic decimation, series caps."""

from __future__ import annotations

import numpy as np
import pytest

import balance_controller.simulation.batch as batch_mod
import balance_controller.simulation.single as single_mod
from balance_controller.control_law import BalanceLaw
from balance_controller.simulation import simulate, simulate_batch
from biped_balance.cli import main
from biped_common.model import PlaneParams
from biped_common.model.loads import ramp_profile

P = PlaneParams()


@pytest.mark.parametrize('dt_s', [1e-9, 1e-300, 1e-320])
def test_too_many_steps_are_refused_naming_duration_dt_and_cap(dt_s):
    with pytest.raises(ValueError, match=r'duration_s 15 s at dt_s .* s is .* steps, above '
                       r'the cap of 3600000 steps'):
        simulate(P, BalanceLaw(), dt_s=dt_s)
    with pytest.raises(ValueError, match='above the cap of 3600000 steps'):
        simulate_batch(P, BalanceLaw(), dt_s=dt_s)


@pytest.mark.parametrize('argv', [['--dt', '1e-9'], ['--dt', '1e-300']])
def test_cli_refuses_too_many_steps_on_one_line(capsys, argv):
    assert main(['simulate', *argv]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1
    assert err[0].startswith('biped-balance: error: --duration: 15 s at --dt ')
    assert 'above the cap of 3600000 steps' in err[0]


def test_cli_reports_memory_error_on_one_line(capsys, monkeypatch):
    def boom(*args, **kwargs):
        raise MemoryError
    monkeypatch.setattr('balance_controller.simulation.simulate', boom)
    assert main(['simulate']) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ['biped-balance: error: out of memory (reduce --duration or use a larger --dt)']


def _same_result(a, b):
    assert a.summary == b.summary
    for name in ('time_s', 'theta_rad', 'tau_nm', 'heel_n', 'toe_n', 'integral', 'contact'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize('kwargs', [
    {'law': BalanceLaw(kf=0.3), 'slope': 0.1, 'duration_s': 4.0},              # lift, fall
    {'law': BalanceLaw(), 'slope': ramp_profile(0.3, 1.0, 0.5), 'duration_s': 3.0},
])
def test_chunked_run_equals_one_chunk(monkeypatch, kwargs):
    whole = simulate(P, record_every=3, **kwargs)
    monkeypatch.setattr(single_mod, 'CHUNK_STEPS', 7)
    _same_result(simulate(P, record_every=3, **kwargs), whole)
    _same_result(simulate(P, record_every=1, **kwargs), simulate(P, **kwargs))


def test_chunked_batch_handoff_equals_one_chunk(monkeypatch):
    lanes = {'kf': [0.075, 0.3, 0.075]}
    slopes = [0.1, 0.1, ramp_profile(0.3, 1.0, 0.5)]
    whole = simulate_batch(P, BalanceLaw(), lanes, slope=slopes, duration_s=4.0, record_every=5)
    monkeypatch.setattr(batch_mod, 'CHUNK_STEPS', 11)
    chunked = simulate_batch(P, BalanceLaw(), lanes, slope=slopes, duration_s=4.0,
                             record_every=5)
    assert chunked.summaries == whole.summaries
    for name, series in whole.series.items():
        assert np.array_equal(chunked.series[name], series), name


def test_record_every_none_decimates_below_the_cap(monkeypatch):
    monkeypatch.setattr(single_mod, 'MAX_RECORDED_SAMPLES', 100)
    auto = simulate(P, BalanceLaw(), slope=0.1, duration_s=1.0, record_every=None)
    assert auto.time_s.size <= 100 and auto.time_s[1] == pytest.approx(0.011)
    full = simulate(P, BalanceLaw(), slope=0.1, duration_s=1.0, record_every=11)
    _same_result(auto, full)
    with pytest.raises(ValueError, match=r'record_every 1 keeps 1001 samples of duration_s '
                       r'1.0 s at dt_s 0.001 s, above the cap of 100; use record_every >= 11'):
        simulate(P, BalanceLaw(), slope=0.1, duration_s=1.0, record_every=1)


def test_batch_series_cap(monkeypatch):
    monkeypatch.setattr(batch_mod, 'MAX_BATCH_SERIES_VALUES', 1000)
    with pytest.raises(ValueError, match=r'record_every 1 keeps 1001 samples x 2 lanes .* '
                       r'above the cap of 1000 values per series'):
        simulate_batch(P, BalanceLaw(), {'kf': [0.05, 0.1]}, duration_s=1.0, record_every=1)
    simulate_batch(P, BalanceLaw(), {'kf': [0.05, 0.1]}, duration_s=1.0)   # no series: fine
