"""Times from the run's start everywhere, whatever the bag's clock.

`balance_suite` stamps its samples with `time.monotonic()` (1032 s ... on a machine up for a
while); the lockstep runner with a simulated clock from 0; `ros2 bag record` of a live
graph with epoch time. The report must print and plot the same times for all three.
"""

from __future__ import annotations

import csv
import dataclasses

import matplotlib.figure
import pytest

from biped_balance.report.document import build_report

#: A suite-like clock: the machine's monotonic time when the suite started.
MONOTONIC_OFFSET_S = 1032.417

#: The metrics that are times on the run's axis.
TIME_KEYS = ('control_switch_s', 'disturbance_s', 'peak_cop_x_t_s', 'peak_cop_y_t_s',
             'duration_s', 'settling_time_x_s', 'settling_time_y_s')


@pytest.fixture
def figure_limits(monkeypatch: pytest.MonkeyPatch) -> dict[str, list[tuple[float, float]]]:
    """The x limits of every axis of every figure saved, by file name."""
    seen: dict[str, list[tuple[float, float]]] = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, fname, *args, **kwargs):
        seen[str(fname).rsplit('/', 1)[-1]] = [ax.get_xlim() for ax in fig.axes]
        return original(fig, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', savefig)
    return seen


@pytest.mark.parametrize('offset_s', [MONOTONIC_OFFSET_S, 1.7e9 + 0.25])
def test_a_suite_clock_reports_times_from_the_run_start(make_bag, short_run, tmp_path,
                                                        figure_limits, offset_s):
    SHORT = short_run  # noqa: N806
    ref = make_bag('ref', SHORT)
    bag = make_bag('suite', dataclasses.replace(SHORT, time_offset_s=offset_s))
    summary = build_report([bag, ref], tmp_path / 'out', progress=False, warn=lambda _: None)
    m, m_ref = summary['runs']
    # the synthetic run: switch at 1 s, ground flattened at 3 s, CoP peak 0.3 s later
    assert m['control_switch_s'] == pytest.approx(SHORT.switch_s, abs=1e-6)
    assert m['disturbance_s'] == pytest.approx(SHORT.disturbance_s, abs=1e-6)
    assert m['disturbance_kind'] == 'slope change'
    assert m['peak_cop_x_t_s'] == pytest.approx(SHORT.disturbance_s + SHORT.cop_tau_s,
                                                abs=0.01)
    for key in TIME_KEYS:
        assert m[key] == pytest.approx(m_ref[key], abs=1e-6), key
    # the run CSV starts at 0
    with (tmp_path / 'out' / m['csv']).open() as f:
        rows = list(csv.DictReader(f))
    assert float(rows[0]['t_s']) == 0.0
    assert float(rows[-1]['t_s']) == pytest.approx(SHORT.duration_s - 1 / SHORT.rate_hz)
    # every panel of the run figure spans the run from 0 (not 1032 ... 1038 s)
    limits = figure_limits[m['figure']]
    assert limits and all(lo == pytest.approx(0.0) and hi == pytest.approx(
        SHORT.duration_s - 1 / SHORT.rate_hz) for lo, hi in limits)
    # the aligned figures: runs realigned at the same chosen time
    assert summary['experiment']['align_ref_s'] == pytest.approx(SHORT.disturbance_s - 0.5)
    # report.md prints the run's own times
    text = (tmp_path / 'out' / 'report.md').read_text()
    assert 'control switch 1 s; slope change 3 s (mock/truth/ground)' in text
    assert f'{offset_s:g}'[:4] not in text.replace(str(bag), '')
