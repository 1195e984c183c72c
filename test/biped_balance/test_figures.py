"""Tests of the Figs. 4-9 generator (specs, summaries, CSV/PNG writers)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from biped_balance.figures import (
    FIG9_POLE_RADPS,
    curve_summary,
    figure_specs,
    generate_figures,
    inverse_response_rad,
    run_curve,
)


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


def test_curve_summary_has_the_key_numbers():
    spec = figure_specs()[2]  # fig6
    curve = spec.curves[1]  # dalpha = -0.1, the matched compensation
    row = curve_summary(curve, run_curve(curve, 6.0))
    assert row['label'] == 'dalpha=-0.1'
    assert row['final_theta'] == pytest.approx(-0.1, abs=1e-3)
    assert row['contact_lost'] is False
    assert row['settling_time'] < 3.0  # Fig. 6: "settling time less than 3.0 s"
    assert row['inverse_response'] < 1e-3
    assert row['routh_stable'] is True and row['gain_margin'] > 0


def test_generate_figures_writes_every_output(tmp_path):
    short = tuple(
        replace(spec, curves=spec.curves[:2], duration_s=0.5) for spec in figure_specs()
    )
    summary = generate_figures(tmp_path, progress=False, specs=short)
    names = [f['name'] for f in summary['figures']]
    assert names == ['fig4', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9']
    for name in names:
        assert (tmp_path / f'{name}.png').read_bytes()[:4] == b'\x89PNG'
        header = (tmp_path / f'{name}.csv').read_text().splitlines()[0].split(',')
        assert header[0] == 'time_s' and len(header) == 1 + 2 * 4
    on_disk = json.loads((tmp_path / 'summary.json').read_text())
    assert on_disk == summary
    assert on_disk['params']['I_kgm2'] == 0.15 and on_disk['params']['m_kg'] == 0.12
    fig4 = on_disk['figures'][0]['curves']
    assert fig4[0]['label'] == 'Kf=0' and fig4[0]['gain_margin'] == 'inf'
    markdown = (tmp_path / 'summary.md').read_text()
    assert markdown.count('## fig') == 6
    assert '| Kf=0 |' in markdown
