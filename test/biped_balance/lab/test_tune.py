"""tune: the designs, the nodes' checks, the parameters file, the command's errors."""

from __future__ import annotations

import json

import pytest
import yaml

from biped_balance.cli import main
from biped_balance.lab import tune


def test_lqr_on_the_shipped_robot_is_the_analysis_lqr_minus_the_drives_damping():
    from balance_controller.analysis import Load, lqr_gains

    model = tune.shipped_model()
    d = tune.design_plane('sagittal', model['sagittal'], method='lqr')
    import dataclasses

    flat = dataclasses.replace(model['sagittal'], ankle_height_m=0.0)
    ref = lqr_gains(flat, Load(), 1.0, (1000.0, 1.0, 1.0), 30.0)
    assert d.law.kd == pytest.approx(ref.kd - 0.3, rel=1e-12)
    assert d.law.kp == pytest.approx(ref.kp, rel=1e-12)
    # law (20)'s K_f: the force-unit K_f over l / (m g + M g)
    total = (flat.foot_mass_kg + flat.body_mass_kg) * flat.gravity_mps2
    assert d.law.kf == pytest.approx(ref.kf * total / flat.foot_half_length_m, rel=1e-12)
    assert d.analysis['routh_stable'] and d.supervisor is None


def test_pole_placement_puts_the_closed_loop_poles_where_asked():
    model = tune.shipped_model()
    for plane in ('sagittal', 'frontal'):
        d = tune.design_plane(plane, model[plane], method='poles', settling_time_s=2.0)
        got = [complex(re, im) for re, im in d.analysis['eigenvalues']]
        want = list(tune.settling_poles(2.0))
        for g, w in zip(sorted(got, key=lambda c: (c.real, c.imag)),
                        sorted(want, key=lambda c: (c.real, c.imag)), strict=True):
            assert abs(g - w) < 1e-6, (plane, got, want)


def test_a_slow_design_needing_negative_kd_is_refused():
    model = tune.shipped_model()
    with pytest.raises(tune.TuneError, match='less than the drives'):
        tune.design_plane('sagittal', model['sagittal'], method='poles', settling_time_s=20.0)


def test_the_file_round_trips_exactly_and_loads_as_a_model_file(tmp_path):
    model = tune.shipped_model()
    laws = {p: tune.design_plane(p, model[p], method='lqr').law for p in ('sagittal', 'frontal')}
    params = tune.parameters_of(laws, model)
    path = tmp_path / 'p.yaml'
    tune.write_parameters(path, tune.parameters_yaml(params, 'a header\nsecond line'))
    assert tune.read_parameters(path) == params
    assert all(type(v) is float for k, v in tune.read_parameters(path).items()
               if not k.endswith('.law'))
    assert tune.load_model(path) == model  # a parameters file is a model file too
    assert not list(tmp_path.glob('.*.tmp'))


def test_a_model_file_changes_the_design_and_bad_ones_are_refused(tmp_path):
    heavy = tmp_path / 'heavy.yaml'
    heavy.write_text(yaml.safe_dump({'sagittal': {'body_mass_kg': 6.0,
                                                  'body_inertia_kgm2': 0.16}}))
    model = tune.load_model(heavy)
    assert model['sagittal'].body_mass_kg == 6.0
    assert model['frontal'] == tune.shipped_model()['frontal']
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'sagittal': {'body_mass': 6.0}}))
    with pytest.raises(tune.TuneError, match='not a model field'):
        tune.load_model(bad)
    out_of_range = tmp_path / 'range.yaml'
    out_of_range.write_text(yaml.safe_dump({'sagittal': {'body_mass_kg': 5000.0}}))
    with pytest.raises(tune.TuneError, match='declared range'):
        tune.load_model(out_of_range)


def test_the_command_writes_never_overwrites_and_names_the_option(tmp_path, capsys):
    out = tmp_path / 'g.yaml'
    assert main(['tune', '--out', str(out), '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['nodes_accept'] and result['written'] == str(out)
    assert tune.read_parameters(out) == result['parameters']
    assert main(['tune', '--out', str(out)]) == 2
    assert 'exists' in capsys.readouterr().err
    assert main(['tune', '--method', 'poles']) == 2
    assert '--settling-time: required' in capsys.readouterr().err
    assert main(['tune', '--method', 'poles', '--settling-time', '0.1',
                 '--out', str(tmp_path / 'fast.yaml')]) == 2
    err = capsys.readouterr().err
    assert 'declared range' in err and 'nothing written' in err
    assert not (tmp_path / 'fast.yaml').exists()
