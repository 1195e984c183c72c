"""The run figure: units, angle spans, the slope and push panel, the event labels."""

from __future__ import annotations

import dataclasses

import matplotlib.figure
import numpy as np
import pytest

from biped_balance.report.metrics import MetricOptions, run_metrics
from biped_balance.report.plots import ANGLE_MIN_SPAN_RAD, min_span_limits, plot_run
from biped_balance.report.series import load_series

#: One count of the mock's roll encoder (2000 counts/rev, gear 66), rad.
ROLL_COUNT_RAD = 2 * np.pi / (2000 * 66)


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[matplotlib.figure.Figure]:
    """Every figure saved (its axes are read after savefig)."""
    seen: list[matplotlib.figure.Figure] = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, *args, **kwargs):
        seen.append(fig)
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', savefig)
    return seen


def _axis(fig: matplotlib.figure.Figure, label: str) -> matplotlib.axes.Axes:
    return next(ax for ax in fig.axes if label in ax.get_ylabel())


def _legend(ax: matplotlib.axes.Axes) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_min_span_limits_widen_a_still_signal_only():
    lo, hi = min_span_limits([np.array([0.0, ROLL_COUNT_RAD, 0.0])], ANGLE_MIN_SPAN_RAD)
    assert hi - lo == pytest.approx(ANGLE_MIN_SPAN_RAD)
    assert lo < 0.0 < ROLL_COUNT_RAD < hi
    lo, hi = min_span_limits([np.array([0.0, 0.15])], ANGLE_MIN_SPAN_RAD)
    assert lo < 0.0 and hi > 0.15 and hi - lo < 0.2          # a moving joint: its own range
    assert min_span_limits([np.array([np.nan])], 1.0) is None


def test_run_figure_in_mm_with_slope_push_and_labelled_events(mcap_bag, short_run, tmp_path,
                                                              figures):
    run = load_series(mcap_bag)
    # a still roll joint dithering by one encoder count
    roll = [run.joint_names.index(j) for j in ('left_ankle_roll', 'right_ankle_roll')]
    run.joint_position_rad[:, roll] = ROLL_COUNT_RAD * (np.arange(run.joint_t_s.size) % 2)[:,
                                                                                          None]
    m = run_metrics(run, MetricOptions())
    plot_run(tmp_path / 'run.png', run, m)
    fig = figures[-1]
    lo, hi = _axis(fig, 'ankle roll').get_ylim()
    assert hi - lo >= ANGLE_MIN_SPAN_RAD                      # not +-4.8e-5 rad bars
    cop = _axis(fig, 'CoP')
    assert 'mm' in cop.get_ylabel()
    peak_mm = max(np.nanmax(np.abs(line.get_ydata())) for line in cop.get_lines()
                  if line.get_label() == 'CoP x')
    assert peak_mm == pytest.approx(short_run.cop_peak_m * 1e3, rel=0.02)
    slope = _axis(fig, 'slope')
    pitch = next(line for line in slope.get_lines() if line.get_label().startswith('ground pitch'))
    assert np.nanmax(pitch.get_ydata()) == pytest.approx(short_run.slope_rad)
    labels = _legend(fig.axes[0])
    assert 'slope change' in labels and 'disturbance' not in labels
    assert 'push x' in _legend(slope)


def test_a_push_is_labelled_push(make_bag, short_run, tmp_path, figures, monkeypatch):
    run = load_series(make_bag('flat', dataclasses.replace(short_run, slope_rad=0.0)))
    run.push_n[run.push_t_s >= 2.5, 0] = 4.0
    m = run_metrics(run, MetricOptions())
    assert m['disturbance_s'] == pytest.approx(2.5, abs=0.01) and m['disturbance_kind'] == 'push'
    plot_run(tmp_path / 'push.png', run, m)
    assert 'push' in _legend(figures[-1].axes[0])
