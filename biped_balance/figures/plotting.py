"""The figures' PNGs: one run's panels and a figure's curves under both contact models."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from balance_controller.simulation import SimulationResult
from biped_balance.figures.runs import unilateral_events
from biped_balance.figures.specs import CONTACT_MODELS, PAPER_FIGURE, Curve, FigureSpec


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


_PANEL_LABELS = {
    'theta': 'theta [rad]',
    'tau': 'tau [N·m]',
    'heel': 'F_H (heel) [N]',
    'toe': 'F_T (toe) [N]',
    'forces': 'F_H, F_T [N]',
    'slope': 'slope alpha [rad]',
}


_PANEL_SERIES = {
    'theta': 'theta_rad',
    'tau': 'tau_nm',
    'heel': 'heel_n',
    'toe': 'toe_n',
}


#: Line styles of the two contact models in the figures.
_STYLE = {
    'bilateral': {'linestyle': '-', 'linewidth': 1.6},
    'unilateral': {'linestyle': '--', 'linewidth': 0.9},
}


def _until_fall(result: SimulationResult, series: np.ndarray) -> np.ndarray:
    """The series with NaN after the fall (the frozen FALLEN state is not drawn)."""
    values = np.asarray(series, dtype=float)
    if not result.fell or result.fall_time_s is None:
        return values
    return np.where(np.asarray(result.time_s) > result.fall_time_s, np.nan, values)


def _plot_panel(ax: Any, panel: str, curve: Curve | None, result: SimulationResult,
                label: str, color: Any, **style: Any) -> None:
    t = result.time_s
    if panel in _PANEL_SERIES:
        series = _until_fall(result, getattr(result, _PANEL_SERIES[panel]))
        ax.plot(t, series, label=label, color=color, **style)
    elif panel == 'forces':
        ax.plot(t, result.heel_n, label=f'{label} F_H', color=color)
        ax.plot(t, result.toe_n, label=f'{label} F_T', color=color, linestyle='--')
    elif panel == 'slope' and curve is not None:
        ax.plot(t, curve.slope.sample(t), label=label, color=color, **style)
    ax.set_ylabel(_PANEL_LABELS[panel])


def write_series_plot(path: Path, result: SimulationResult, title: str = '') -> None:
    """Write a PNG of one run: theta, tau, F_H and F_T against time.

    Args:
        path: output file.
        result: the run.
        title: figure title.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 7))
    for ax, panel in zip(axes, ('theta', 'tau', 'forces'), strict=True):
        _plot_panel(ax, panel, None, result, 'run', 'C0')
        ax.grid(True, alpha=0.3)
    axes[2].legend(fontsize=8)
    axes[-1].set_xlabel('time [s]')
    fig.suptitle(title)
    fig.tight_layout()
    try:
        fig.savefig(Path(path), dpi=100)
    finally:
        plt.close(fig)


def _mark(ax: Any, result: SimulationResult, series: np.ndarray, when: float | None,
          marker: str, color: Any) -> None:
    if when is None:
        return
    y = float(np.interp(when, result.time_s, series))
    ax.plot([when], [y], marker=marker, color=color, markersize=8, markeredgewidth=1.8,
            markerfacecolor='none', linestyle='none')


def plot_figure(path: Path, spec: FigureSpec,
                runs: Sequence[tuple[Curve, Mapping[str, SimulationResult]]]) -> None:
    """Write one figure's PNG: every curve under both contact models, edge lift and fall marked."""
    from matplotlib.lines import Line2D

    plt = _pyplot()
    n = len(spec.panels)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(9.5, 2.4 * n + 1.2), squeeze=False)
    handles = []
    for i, (curve, results) in enumerate(runs):
        color = f'C{i % 10}'
        handles.append(Line2D([], [], color=color, linewidth=2.0, label=curve.label))
        for ax, panel in zip(axes[:, 0], spec.panels, strict=True):
            if panel == 'slope':  # the load is the same for both contact models
                _plot_panel(ax, panel, curve, results[CONTACT_MODELS[0]], curve.label, color)
                continue
            for model, result in results.items():
                _plot_panel(ax, panel, curve, result, f'{curve.label} {model}', color,
                            **_STYLE[model])
                series = getattr(result, _PANEL_SERIES[panel])
                events = unilateral_events(result)
                if model == 'unilateral':
                    _mark(ax, result, series, events['contact_lost'], 'x', color)
                _mark(ax, result, series, events['fell'], 'o', color)
    for ax, panel in zip(axes[:, 0], spec.panels, strict=True):
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color='0.4', linewidth=0.6)
        if panel in spec.ylims:
            ax.set_ylim(*spec.ylims[panel])
            ax.text(0.99, 0.02, 'axis clipped', transform=ax.transAxes, ha='right',
                    va='bottom', fontsize=7, color='0.4')
    axes[-1, 0].set_xlabel('time [s]')
    gray = '0.2'
    handles += [
        Line2D([], [], color='none', label=''),
        Line2D([], [], color=gray, label='bilateral\n(paper\'s simulator)', **_STYLE['bilateral']),
        Line2D([], [], color=gray, label='unilateral\n(physical check;\nhidden under solid\n'
               'where they agree)', **_STYLE['unilateral']),
        Line2D([], [], color=gray, marker='x', linestyle='none', markersize=8,
               markeredgewidth=1.8, label='unilateral:\ncontact lost'),
        Line2D([], [], color=gray, marker='o', markerfacecolor='none', linestyle='none',
               markersize=8, markeredgewidth=1.8, label='fell'),
    ]
    fig.legend(handles=handles, loc='center right', fontsize=8, frameon=False,
               labelspacing=0.9)
    fig.suptitle(f'{PAPER_FIGURE.get(spec.name, spec.name)} (model analogue): {spec.title}',
                 fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 0.79, 1.0))
    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
