"""The analogues of the paper's Figs. 4-9: run specs, CSV and PNG writers, summary tables."""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from balance_controller.analysis import Load, analyze_law, pole_placement_gains
from balance_controller.control_law.laws import BalanceLaw
from balance_controller.model.loads import PiecewiseLinearProfile, constant_profile, ramp_profile
from balance_controller.model.params import PlaneParams
from balance_controller.simulation import SimulationResult, simulate

#: Fig. 9 ("about 0.6 s settling without inverse response"): law (2) with the gains that
#: put all three roots of (25) at -FIG9_POLE_RADPS (linearised at alpha = 0.1). The
#: response of theta to the slope is (l s - K_f) / (25): a triple real pole gives no
#: overshoot, and the zero at K_f / l (~56 rad/s here) leaves an inverse response of
#: under 0.5 % of the step. 13 rad/s gives a 2 % settling time of about 0.6 s.
FIG9_POLE_RADPS = 13.0

#: The slope onset of Figs. 7 and 8 (F_H goes negative "around 1.1 s" for alpha = 0.25).
STEP_ONSET_S = 1.0

#: One CSV / plot sample every this many 1 ms steps (the summaries use every step).
RECORD_EVERY = 10


@dataclass(frozen=True)
class Curve:
    """One run of a figure.

    Attributes:
        label: legend label.
        law: the balance law.
        slope: slope angle profile, rad.
        params: model parameters.
    """

    label: str
    law: BalanceLaw
    slope: PiecewiseLinearProfile
    params: PlaneParams = field(default_factory=PlaneParams)


@dataclass(frozen=True)
class FigureSpec:
    """A figure: its runs and what to plot.

    Attributes:
        name: file stem, e.g. 'fig4'.
        title: what the paper's figure shows.
        curves: the runs.
        panels: series plotted, one panel each ('theta', 'tau', 'heel', 'toe', 'forces',
            'slope').
        duration_s: run length.
    """

    name: str
    title: str
    curves: tuple[Curve, ...]
    panels: tuple[str, ...]
    duration_s: float = 15.0


def inverse_response_rad(time_s: np.ndarray, theta_rad: np.ndarray) -> float:
    """Largest excursion of theta opposite to its final displacement from theta(0), rad.

    Args:
        time_s: sample times (unused except for shape checks).
        theta_rad: the angle series.

    Returns:
        max(0, max_t(-sign(d) * (theta(t) - theta(0)))) with d = theta(end) - theta(0).
    """
    theta = np.asarray(theta_rad, dtype=float)
    if theta.shape != np.asarray(time_s).shape or theta.size < 2:
        msg = 'time_s and theta_rad must be 1-D series of the same length (>= 2)'
        raise ValueError(msg)
    displacement = theta[-1] - theta[0]
    if displacement == 0.0:
        return 0.0
    return float(max(0.0, np.max(-np.sign(displacement) * (theta - theta[0]))))


def fig9_law(params: PlaneParams | None = None, alpha_rad: float = 0.1) -> BalanceLaw:
    """Return law (2) with the Fig. 9 gains for a model (triple root at -FIG9_POLE_RADPS).

    Args:
        params: model parameters (default PlaneParams()).
        alpha_rad: slope of the linearisation point.

    Returns:
        The law.
    """
    p = PlaneParams() if params is None else params
    pole = -FIG9_POLE_RADPS
    gains = pole_placement_gains(p, Load(ground_tilt_rad=alpha_rad), (pole, pole, pole))
    return BalanceLaw(kind='gc', kd=gains.kd, kp=gains.kp, kf=gains.kf)


def figure_specs(params: PlaneParams | None = None) -> tuple[FigureSpec, ...]:
    """Return the runs of Figs. 4-9 on the given model (default: Table 1 + default I, m).

    Args:
        params: model parameters.

    Returns:
        The six figure specs.
    """
    p = PlaneParams() if params is None else params
    alpha = 0.1
    on = constant_profile(alpha)
    fig4 = tuple(
        Curve(f'Kf={kf:g}', BalanceLaw(kind='gc', kf=kf), on, p)
        for kf in (0.0, 0.025, 0.075, 0.15, 0.3)
    )
    fig5 = tuple(
        Curve(f'Kf={kf:g}', BalanceLaw(kind='no-gc', kf=kf), on, p)
        for kf in (0.005, 0.01, 0.025, 0.05)
    )
    fig6 = tuple(
        Curve(f'dalpha={da:g}', BalanceLaw(kind='gc', dalpha_rad=da), on, p)
        for da in (-0.15, -0.1, -0.05, 0.0, 0.05, 0.1)
    )
    fig7 = tuple(
        Curve(f'alpha={a:g}', BalanceLaw(kind='gc'), ramp_profile(a, STEP_ONSET_S, 0.0), p)
        for a in (0.1, 0.15, 0.2, 0.25)
    )
    fig8 = tuple(
        Curve(f'dT={dt:g}s', BalanceLaw(kind='gc'), ramp_profile(0.3, STEP_ONSET_S, dt), p)
        for dt in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
    )
    fast = fig9_law(p, alpha)
    fig9 = (
        Curve('Table 1 gains', BalanceLaw(kind='gc'), on, p),
        Curve(f'Kd={fast.kd:.3g} Kp={fast.kp:.3g} Kf={fast.kf:.3g}', fast, on, p),
    )
    return (
        FigureSpec('fig4', 'Effect of GRF feedback: law (2), alpha = 0.1, K_f swept',
                   fig4, ('theta', 'forces', 'tau')),
        FigureSpec('fig5', 'Removal of gravity compensation: law (1), K_f swept',
                   fig5, ('theta',)),
        FigureSpec('fig6', 'Robustness to the compensation error dalpha: law (22)',
                   fig6, ('theta',)),
        FigureSpec('fig7', 'Steps of the slope at t = 1 s: law (2)', fig7, ('theta', 'heel')),
        FigureSpec('fig8', 'Ramps of the slope to 0.3 rad over dT from t = 1 s: law (2)',
                   fig8, ('slope', 'theta', 'heel')),
        FigureSpec('fig9', 'Faster response: law (2), roots of (25) placed at -13 rad/s', fig9,
                   ('theta', 'forces'), duration_s=5.0),
    )


def run_curve(curve: Curve, duration_s: float, dt_s: float = 0.001) -> SimulationResult:
    """Simulate one curve (the summary uses every step, the series every RECORD_EVERY).

    Args:
        curve: the run.
        duration_s: run length, s.
        dt_s: RK4 step, s.

    Returns:
        The simulation result.
    """
    return simulate(curve.params, curve.law, slope=curve.slope, duration_s=duration_s,
                    dt_s=dt_s, record_every=RECORD_EVERY)


def curve_summary(curve: Curve, result: SimulationResult) -> dict[str, Any]:
    """Key numbers of one run: the simulator's summary plus inverse response and margin.

    Args:
        curve: the run.
        result: its simulation.

    Returns:
        A JSON-friendly dict.
    """
    row: dict[str, Any] = {'label': curve.label}
    row.update(result.summary)
    row['stationary_angle'] = result.stationary_angle_rad
    row['fell'] = result.fell
    row['fall_time'] = result.fall_time_s
    row['inverse_response'] = inverse_response_rad(result.time_s, result.theta_rad)
    final_alpha = curve.slope.final_value
    try:
        report = analyze_law(curve.params, curve.law, Load(ground_tilt_rad=final_alpha))
        row['gain_margin'] = report.gain_margin
        row['routh_stable'] = report.routh_stable
    except ValueError:
        row['gain_margin'] = math.nan
        row['routh_stable'] = None
    return row


def write_series_csv(path: Path, result: SimulationResult) -> None:
    """Write one run's series as CSV (time_s, theta_rad, tau_nm, heel_n, toe_n, ...).

    Args:
        path: output file.
        result: the run.
    """
    columns = {
        'time_s': result.time_s,
        'theta_rad': result.theta_rad,
        'dtheta_radps': result.dtheta_radps,
        'tau_nm': result.tau_nm,
        'heel_n': result.heel_n,
        'toe_n': result.toe_n,
        'integral': result.integral,
        'foot_angle_rad': result.foot_angle_rad,
        'contact': result.contact,
    }
    _write_columns(Path(path), columns)


def _write_columns(path: Path, columns: dict[str, np.ndarray]) -> None:
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        writer.writerows([f'{v:.9g}' for v in row] for row in data)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


_PANEL_LABELS = {
    'theta': 'theta [rad]',
    'tau': 'tau [N m]',
    'heel': 'F_H [N]',
    'toe': 'F_T [N]',
    'forces': 'F_H, F_T [N]',
    'slope': 'alpha [rad]',
}


def _plot_panel(ax: Any, panel: str, curve: Curve | None, result: SimulationResult,
                label: str, color: Any) -> None:
    t = result.time_s
    if panel == 'theta':
        ax.plot(t, result.theta_rad, label=label, color=color)
    elif panel == 'tau':
        ax.plot(t, result.tau_nm, label=label, color=color)
    elif panel == 'heel':
        ax.plot(t, result.heel_n, label=label, color=color)
    elif panel == 'toe':
        ax.plot(t, result.toe_n, label=label, color=color)
    elif panel == 'forces':
        ax.plot(t, result.heel_n, label=f'{label} F_H', color=color)
        ax.plot(t, result.toe_n, label=f'{label} F_T', color=color, linestyle='--')
    elif panel == 'slope' and curve is not None:
        ax.plot(t, curve.slope.sample(t), label=label, color=color)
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


def _plot_figure(path: Path, spec: FigureSpec, runs: Sequence[tuple[Curve, SimulationResult]]
                 ) -> None:
    plt = _pyplot()
    n = len(spec.panels)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(7, 2.6 * n + 0.6), squeeze=False)
    for i, (curve, result) in enumerate(runs):
        color = f'C{i % 10}'
        for ax, panel in zip(axes[:, 0], spec.panels, strict=True):
            _plot_panel(ax, panel, curve, result, curve.label, color)
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel('time [s]')
    fig.suptitle(f'{spec.name}: {spec.title}', fontsize=10)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)


def _figure_csv(path: Path, runs: Sequence[tuple[Curve, SimulationResult]]) -> None:
    columns: dict[str, np.ndarray] = {'time_s': runs[0][1].time_s}
    for curve, result in runs:
        for name, series in (('theta_rad', result.theta_rad), ('tau_nm', result.tau_nm),
                             ('heel_n', result.heel_n), ('toe_n', result.toe_n)):
            columns[f'{curve.label} {name}'] = series
    _write_columns(path, columns)


def _markdown(summary: dict[str, Any]) -> str:
    keys = ('label', 'final_theta', 'final_tau', 'min_fh', 'min_ft', 'settling_time',
            'contact_lost_time', 'inverse_response', 'gain_margin')
    lines = ['# Figures 4-9: key numbers per curve', '']
    params = summary['params']
    lines.append('Model: ' + ', '.join(f'{k} = {v:g}' for k, v in params.items()) + '.')
    lines.append('Times in s, angles in rad, forces in N, torque in N·m; "-" = never '
                 '(no contact loss) or not settled.')
    lines.append('')
    for fig in summary['figures']:
        lines.append(f"## {fig['name']}: {fig['title']}")
        lines.append('')
        lines.append('| ' + ' | '.join(keys) + ' |')
        lines.append('|' + '---|' * len(keys))
        for row in fig['curves']:
            cells = [_cell(row.get(k)) for k in keys]
            lines.append('| ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def _cell(value: Any) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def json_safe(value: Any) -> Any:
    """Return value with numpy scalars as Python numbers and non-finite floats as strings.

    Strict JSON has no NaN or Infinity: they become 'nan', 'inf', '-inf'.

    Args:
        value: a number, string, None, or nested dicts/lists/tuples of them.

    Returns:
        The JSON-safe copy.
    """
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def generate_figures(
    out_dir: Path,
    progress: bool = True,
    params: PlaneParams | None = None,
    specs: Sequence[FigureSpec] | None = None,
    runner: Callable[[Curve, float], SimulationResult] = run_curve,
) -> dict[str, Any]:
    """Run Figs. 4-9 and write figN.png, figN.csv, summary.md and summary.json in out_dir.

    Args:
        out_dir: output directory (created if missing).
        progress: show a tqdm progress bar on stderr.
        params: model parameters (default Table 1 with the default I and m).
        specs: the figures to run (default `figure_specs(params)`).
        runner: runs one curve (tests pass a shorter one).

    Returns:
        The summary (also written as summary.json).
    """
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = PlaneParams() if params is None else params
    specs = tuple(figure_specs(p) if specs is None else specs)
    summary: dict[str, Any] = {
        'params': {
            'M_kg': p.body_mass_kg,
            'L_m': p.com_distance_m,
            'l_m': p.foot_half_length_m,
            'I_kgm2': p.body_inertia_kgm2,
            'm_kg': p.foot_mass_kg,
        },
        'figures': [],
    }
    total = sum(len(s.curves) for s in specs)
    with tqdm(total=total, disable=not progress, file=sys.stderr, unit='run',
              desc='figures') as bar:
        for spec in specs:
            runs = []
            for curve in spec.curves:
                runs.append((curve, runner(curve, spec.duration_s)))
                bar.update(1)
            _plot_figure(out / f'{spec.name}.png', spec, runs)
            _figure_csv(out / f'{spec.name}.csv', runs)
            summary['figures'].append({
                'name': spec.name,
                'title': spec.title,
                'curves': [curve_summary(c, r) for c, r in runs],
            })
    safe = json_safe(summary)
    (out / 'summary.json').write_text(json.dumps(safe, indent=1) + '\n')
    (out / 'summary.md').write_text(_markdown(summary) + '\n')
    return safe
