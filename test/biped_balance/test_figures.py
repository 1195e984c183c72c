"""Tests of the Figs. 4-9 generator (specs, summaries, CSV/PNG writers)."""

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from balance_controller.analysis import Load
from balance_controller.analysis.stability import equilibrium, linearized_matrix, loop_from_law
from balance_controller.simulation import settling_time
from biped_balance.figures import (
    CONTACT_MODELS,
    CSV_SERIES,
    FIG9_POLE_RADPS,
    curve_summary,
    figure_specs,
    generate_figures,
    inverse_response_rad,
    run_curve,
    with_contact,
)

#: Keys every contact model's entry of a curve summary must carry.
RUN_KEYS = {'final_theta', 'final_tau', 'min_fh', 'min_ft', 'settling_time',
            'contact_lost', 'contact_lost_time', 'fell', 'fall_time', 'swing_end',
            'max_abs_theta', 'inverse_response', 'stationary_angle'}


def _spec(name):
    return {s.name: s for s in figure_specs()}[name]


def _closed_form_settling_s(curve, alpha, duration_s=6.0):
    """2 % settling time of theta on the linearised loop (24) from rest (matrix exponential)."""
    load = Load(ground_tilt_rad=alpha)
    loop = loop_from_law(curve.law, curve.params, load)
    a = linearized_matrix(curve.params, loop.gains, load, loop.rho)
    eq = equilibrium(curve.params, loop.gains, load, loop.rho)
    x0 = np.array([-eq.theta_rad, 0.0, -eq.tau_f_ns])
    t = np.arange(0.0, duration_s, 0.01)
    theta = np.array([eq.theta_rad + (expm(a * tt) @ x0)[0] for tt in t])
    return settling_time(t, theta, -alpha)


def _both(curve, duration_s):
    return {m: run_curve(with_contact(curve, m), duration_s) for m in CONTACT_MODELS}


def test_inverse_response_measures_the_wrong_way_swing():
    t = np.linspace(0.0, 1.0, 5)
    assert inverse_response_rad(t, np.array([0.0, 0.03, -0.02, -0.09, -0.1])) == 0.03
    assert inverse_response_rad(t, np.array([0.0, -0.01, 0.05, 0.1, 0.1])) == 0.01
    assert inverse_response_rad(t, np.zeros(5)) == 0.0
    assert inverse_response_rad(t, np.array([0.0, -0.05, -0.08, -0.1, -0.1])) == 0.0
    with pytest.raises(ValueError, match='same length'):
        inverse_response_rad(t, np.zeros(4))


def test_specs_cover_figs_4_to_9_with_the_papers_sweeps():
    specs = {s.name: s for s in figure_specs()}
    assert list(specs) == ['fig4', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9']
    fig4 = [c.law.kf for c in specs['fig4'].curves]
    assert fig4[0] == 0.0 and max(fig4) == 0.3 and 0.075 in fig4
    assert all(c.law.kind.value == 'no-gc' for c in specs['fig5'].curves)
    dalphas = [c.law.dalpha_rad for c in specs['fig6'].curves]
    assert min(dalphas) == -0.15 and max(dalphas) == 0.1
    assert [c.slope.final_value for c in specs['fig7'].curves] == [0.1, 0.15, 0.2, 0.25]
    assert {c.slope.final_value for c in specs['fig8'].curves} == {0.3}
    assert specs['fig9'].curves[1].law.kf > specs['fig9'].curves[0].law.kf
    assert FIG9_POLE_RADPS > 0


def test_with_contact_switches_only_the_contact_model():
    curve = _spec('fig7').curves[-1]
    bilateral = with_contact(curve, 'bilateral')
    unilateral = with_contact(curve, 'unilateral')
    assert bilateral.params.bilateral_contact is True
    assert unilateral.params.bilateral_contact is False
    assert replace(bilateral.params, bilateral_contact=False) == unilateral.params
    assert bilateral.law == curve.law and bilateral.slope == curve.slope
    with pytest.raises(ValueError, match='contact_model'):
        with_contact(curve, 'sticky')


def test_curve_summary_has_the_key_numbers_for_both_models():
    curve = _spec('fig6').curves[1]  # dalpha = -0.1, the matched compensation
    row = curve_summary(curve, _both(curve, 6.0))
    assert row['label'] == 'dalpha=-0.1'
    closed = _closed_form_settling_s(curve, 0.1)
    assert row['routh_stable'] is True and row['gain_margin'] > 0
    for model in CONTACT_MODELS:
        run = row[model]
        assert set(run) >= RUN_KEYS, model
        assert run['final_theta'] == pytest.approx(-0.1, abs=1e-3)
        assert run['contact_lost'] is False and run['fell'] is False
        # Fig. 6: "within 2.0 s": missed, by what the closed form predicts (2.64 s)
        assert run['settling_time'] == pytest.approx(closed, abs=0.05)
        assert closed > 2.0 + 0.5
        assert run['inverse_response'] < 1e-3
        assert run['swing_end'] < 0.002  # inside the 2 % settling band


def test_fig5_smallest_kf_bounded_bilateral_but_unilateral_loses_the_heel():
    """Claim 6: law (1) at small K_f oscillates but stays bounded in the paper's simulator."""
    curves = _spec('fig5').curves
    smallest = min(curves, key=lambda c: c.law.kf)
    assert smallest.law.kf == 0.005
    row = curve_summary(smallest, _both(smallest, 15.0))
    bil, uni = row['bilateral'], row['unilateral']
    assert row['gain_margin'] > 0  # linearly stable
    assert bil['fell'] is False and bil['max_abs_theta'] < 0.6
    assert bil['min_fh'] < 0.0  # the heel force goes negative: a bilateral-only run
    assert bil['settling_time'] is None  # still oscillating at 15 s ...
    assert 0.05 < bil['swing_end'] < 0.7 * bil['max_abs_theta']  # ... with a decaying swing
    assert uni['fell'] is True and uni['contact_lost_time'] < 1.0
    assert uni['fall_time'] > uni['contact_lost_time']


def test_fig5_kf_005_grows_under_both_models():
    """Claim 5: law (1) is unstable at K_f = 0.05 (bilateral: a growing swing, no fall)."""
    curve = next(c for c in _spec('fig5').curves if c.law.kf == 0.05)
    row = curve_summary(curve, _both(curve, 15.0))
    assert row['gain_margin'] < 0
    bil = row['bilateral']
    assert bil['fell'] is False and bil['swing_end'] > 0.6 and bil['min_fh'] < -10.0
    assert row['unilateral']['fell'] is True


def test_fig7_alpha_025_converges_bilateral_with_negative_heel_force():
    """Claims 9-10: theta -> -alpha with F_H < 0 after the step; unilateral falls.

    The paper's "around 1.1 s" is missed: the linearised loop's F_H crosses 0 at 1.196 s
    (test/balance_controller/simulation/test_paper_claims.py), the run at 1.208 s.
    """
    curve = _spec('fig7').curves[-1]
    assert curve.slope.final_value == 0.25
    row = curve_summary(curve, _both(curve, 8.0))
    bil, uni = row['bilateral'], row['unilateral']
    assert bil['final_theta'] == pytest.approx(-0.25, abs=1e-3)
    assert bil['settling_time'] is not None and bil['fell'] is False
    assert bil['min_fh'] < 0.0
    assert bil['contact_lost_time'] > 1.1 + 0.05
    assert uni['contact_lost_time'] == bil['contact_lost_time']  # same run until then
    assert uni['fell'] is True and uni['fall_time'] < 2.0
    assert uni['settling_time'] is None


def test_generate_figures_writes_every_output(tmp_path):
    short = tuple(
        replace(spec, curves=spec.curves[:2], duration_s=0.5) for spec in figure_specs()
    )
    summary = generate_figures(tmp_path, progress=False, specs=short)
    names = [f['name'] for f in summary['figures']]
    assert names == ['fig4', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9']
    assert [f['paper_figure'] for f in summary['figures']] == [f'Fig. {n}' for n in range(4, 10)]
    assert set(summary['contact_models']) == set(CONTACT_MODELS)
    for name in names:
        assert (tmp_path / f'{name}.png').read_bytes()[:4] == b'\x89PNG'
        lines = (tmp_path / f'{name}.csv').read_text().splitlines()
        header = lines[0].split(',')
        assert header[:2] == ['contact_model', 'time_s']
        assert len(header) == 2 + 2 * len(CSV_SERIES)
        models = [line.split(',', 1)[0] for line in lines[1:]]
        assert models == ['bilateral'] * 51 + ['unilateral'] * 51  # 0.5 s every 10 ms
    on_disk = json.loads((tmp_path / 'summary.json').read_text())
    assert on_disk == summary
    assert on_disk['params']['I_kgm2'] == 0.15 and on_disk['params']['m_kg'] == 0.12
    for fig in on_disk['figures']:
        for row in fig['curves']:
            for model in CONTACT_MODELS:
                assert set(row[model]) >= RUN_KEYS, (fig['name'], row['label'], model)
    fig4 = on_disk['figures'][0]['curves']
    # Strict JSON: K_f = 0's infinite gain margin is null, and `non_finite` says why.
    assert fig4[0]['label'] == 'Kf=0' and fig4[0]['gain_margin'] is None
    assert on_disk['non_finite']['figures.0.curves.0.gain_margin'] == 'inf'
    assert set(on_disk['non_finite'].values()) <= {'nan', 'inf', '-inf'}
    markdown = (tmp_path / 'summary.md').read_text()
    assert markdown.count('## fig') == 6
    assert '| Kf=0 | bilateral |' in markdown and '| Kf=0 | unilateral |' in markdown
    assert markdown.count(' | bilateral | ') == markdown.count(' | unilateral | ') == 12


def test_generate_figures_runs_each_curve_under_both_models(tmp_path):
    seen = []

    def runner(curve, duration_s):
        seen.append((curve.label, curve.params.bilateral_contact))
        return run_curve(curve, 0.2)

    spec = replace(_spec('fig7'), curves=_spec('fig7').curves[:2])
    generate_figures(tmp_path, progress=False, specs=(spec,), runner=runner)
    assert seen == [('alpha=0.1', True), ('alpha=0.1', False),
                    ('alpha=0.15', True), ('alpha=0.15', False)]
