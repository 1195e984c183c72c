"""The analogues of the paper's Figs. 4-9: run specs, CSV and PNG writers, summary tables.

Every curve is run under both contact models of the plant:

- **bilateral** (`PlaneParams(bilateral_contact=True)`): the edges never lift and the
  reactions may go negative. This is the paper's reproduction (its Fig. 7(b) shows F_H < 0
  while theta converges, and its Fig. 5 shows law (1) oscillating but bounded), plotted
  with solid lines;
- **unilateral** (the default model): an edge whose reaction would go negative lifts, the
  foot rotates and the robot can fall. This is the physical check, plotted with thin dashed
  lines of the same colour, with the instant it loses contact (x) and falls (o) marked.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from balance_controller.analysis import Load, analyze_law, pole_placement_gains
from balance_controller.control_law.laws import BalanceLaw
from balance_controller.simulation import SimulationResult, simulate
from biped_balance.cli_support import json_dumps
from biped_common.model.loads import PiecewiseLinearProfile, constant_profile, ramp_profile
from biped_common.model.params import PlaneParams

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

#: The contact models every curve is run under: the paper's reproduction first.
CONTACT_MODELS = ('bilateral', 'unilateral')

#: `swing_end` is measured over this final fraction of a run (5 s of the 15 s runs).
END_FRACTION = 1.0 / 3.0

#: Paper figure number per figure file stem (for titles).
PAPER_FIGURE = {f'fig{n}': f'Fig. {n}' for n in range(4, 10)}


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
        ylims: panel -> (low, high) y-axis limits where a diverging curve would squash the
            others (the axes are then clipped; the numbers are in the summary).
    """

    name: str
    title: str
    curves: tuple[Curve, ...]
    panels: tuple[str, ...]
    duration_s: float = 15.0
    ylims: Mapping[str, tuple[float, float]] = field(default_factory=dict)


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
        FigureSpec('fig4', 'Effect of GRF feedback: law (2), alpha = 0.1 rad, K_f swept',
                   fig4, ('theta', 'tau', 'heel', 'toe'),
                   ylims={'theta': (-0.7, 0.5), 'tau': (-4.0, 4.0), 'heel': (-20.0, 60.0),
                          'toe': (-20.0, 60.0)}),
        FigureSpec('fig5', 'Removal of gravity compensation: law (1), alpha = 0.1 rad, '
                   'K_f swept', fig5, ('theta', 'heel')),
        FigureSpec('fig6', 'Robustness to the compensation error dalpha: law (22), '
                   'alpha = 0.1 rad', fig6, ('theta',)),
        FigureSpec('fig7', 'Steps of the slope alpha at t = 1 s: law (2)', fig7,
                   ('theta', 'heel')),
        FigureSpec('fig8', 'Ramps of the slope to 0.3 rad over dT from t = 1 s: law (2)',
                   fig8, ('slope', 'theta', 'heel')),
        FigureSpec('fig9', 'Faster response: law (2), roots of (25) at -13 rad/s, '
                   'alpha = 0.1 rad', fig9, ('theta', 'heel', 'toe'), duration_s=5.0),
    )

def with_contact(curve: Curve, contact_model: str) -> Curve:
    """Return the curve with its model switched to one contact model.

    Args:
        curve: the run.
        contact_model: 'bilateral' (edges never lift) or 'unilateral' (edges lift, the
            robot can fall).

    Returns:
        A copy of the curve whose params have `bilateral_contact` set accordingly.

    Raises:
        ValueError: unknown contact model.
    """
    if contact_model not in CONTACT_MODELS:
        msg = f'contact_model must be one of {CONTACT_MODELS}, got {contact_model!r}'
        raise ValueError(msg)
    bilateral = contact_model == 'bilateral'
    return replace(curve, params=replace(curve.params, bilateral_contact=bilateral))


def run_curve(curve: Curve, duration_s: float, dt_s: float = 0.001) -> SimulationResult:
    """Simulate one curve (the summary uses every step, the series every RECORD_EVERY).

    One scalar run per curve: with 1-6 curves per figure, `simulate_batch` costs more than
    the single runs it replaces (measured: fig4's 5 runs 1.0 s in a batch, 0.27 s single;
    all 21 law (2) runs of 15 s in one batch 1.34 s, about 1.1 s single), so the figures
    stay on `simulate`.

    Args:
        curve: the run (its params say which contact model).
        duration_s: run length, s.
        dt_s: RK4 step, s.

    Returns:
        The simulation result.
    """
    return simulate(curve.params, curve.law, slope=curve.slope, duration_s=duration_s,
                    dt_s=dt_s, record_every=RECORD_EVERY)


def run_summary(result: SimulationResult) -> dict[str, Any]:
    """Key numbers of one run under one contact model.

    Args:
        result: the simulation.

    Returns:
        The simulator's summary (`SUMMARY_KEYS`, which carries fell and fall_time) plus
        stationary_angle, inverse_response, max_abs_theta and swing_end: half the
        peak-to-peak of theta over the last END_FRACTION of the recorded series (~0 for a
        run at rest, the remaining oscillation amplitude otherwise; None if the robot fell,
        its state being frozen).
    """
    row: dict[str, Any] = dict(result.summary)
    row['stationary_angle'] = result.stationary_angle_rad
    row['inverse_response'] = inverse_response_rad(result.time_s, result.theta_rad)
    theta = np.asarray(result.theta_rad, dtype=float)
    time_s = np.asarray(result.time_s, dtype=float)
    row['max_abs_theta'] = float(np.max(np.abs(theta)))
    late = theta[time_s >= time_s[-1] * (1.0 - END_FRACTION)]
    row['swing_end'] = None if result.fell else float(0.5 * (np.max(late) - np.min(late)))
    return row


def curve_summary(curve: Curve, results: Mapping[str, SimulationResult]) -> dict[str, Any]:
    """Key numbers of one curve: per contact model, plus the linear gain margin.

    Args:
        curve: the run.
        results: contact model name -> its simulation (normally both CONTACT_MODELS).

    Returns:
        A dict with 'label', 'gain_margin' and 'routh_stable' (the linear analysis at the
        final slope, the same for both models) and one `run_summary` per contact model.
    """
    row: dict[str, Any] = {'label': curve.label}
    final_alpha = curve.slope.final_value
    try:
        report = analyze_law(curve.params, curve.law, Load(ground_tilt_rad=final_alpha))
        row['gain_margin'] = report.gain_margin
        row['routh_stable'] = report.routh_stable
    except ValueError:
        row['gain_margin'] = math.nan
        row['routh_stable'] = None
    for model, result in results.items():
        row[model] = run_summary(result)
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


def unilateral_events(result: SimulationResult) -> dict[str, float | None]:
    """The instants a unilateral run loses contact and falls (None if never).

    Args:
        result: a run.

    Returns:
        {'contact_lost': s or None, 'fell': s or None}.
    """
    return {'contact_lost': result.summary['contact_lost_time'],
            'fell': result.fall_time_s if result.fell else None}


def _mark(ax: Any, result: SimulationResult, series: np.ndarray, when: float | None,
          marker: str, color: Any) -> None:
    if when is None:
        return
    y = float(np.interp(when, result.time_s, series))
    ax.plot([when], [y], marker=marker, color=color, markersize=8, markeredgewidth=1.8,
            markerfacecolor='none', linestyle='none')


def _plot_figure(path: Path, spec: FigureSpec,
                 runs: Sequence[tuple[Curve, Mapping[str, SimulationResult]]]) -> None:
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


#: Per-curve series in the figure CSVs.
CSV_SERIES = ('theta_rad', 'tau_nm', 'heel_n', 'toe_n', 'contact')


def _figure_csv(path: Path, runs: Sequence[tuple[Curve, Mapping[str, SimulationResult]]]
                ) -> None:
    names = ['contact_model', 'time_s']
    names += [f'{curve.label} {s}' for curve, _ in runs for s in CSV_SERIES]
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for model in CONTACT_MODELS:
            results = [res[model] for _, res in runs]
            data = np.column_stack(
                [results[0].time_s]
                + [np.asarray(getattr(r, s), dtype=float) for r in results for s in CSV_SERIES])
            writer.writerows([model, *(f'{v:.9g}' for v in row)] for row in data)


#: Columns of the summary.md tables (one row per curve and contact model).
MARKDOWN_KEYS = ('label', 'contact', 'final_theta', 'final_tau', 'min_fh', 'min_ft',
                 'settling_time', 'contact_lost_time', 'fell', 'fall_time', 'swing_end',
                 'inverse_response', 'gain_margin')


def _markdown(summary: dict[str, Any]) -> str:
    lines = ['# Figures 4-9: key numbers per curve', '']
    params = summary['params']
    lines.append('Model: ' + ', '.join(f'{k} = {v:g}' for k, v in params.items()) + '.')
    lines.append('')
    lines.append('Each curve is run twice: **bilateral** contacts (edges never lift, reactions '
                 'may go negative: the paper\'s simulator, solid lines in the PNGs) and '
                 '**unilateral** contacts (an edge lifts when its reaction would go negative, '
                 'the foot rotates, the robot can fall: the physical check, dashed lines).')
    lines.append('')
    lines.append('Times in s, angles in rad, forces in N, torque in N·m; "-" = never (no '
                 'contact loss, no fall) or not settled. contact_lost_time: first sample with '
                 'F_H <= 0 or F_T <= 0 (bilateral: a reaction went negative; unilateral: an '
                 'edge lifted; a fall counts, at the latest at its time). swing_end: half '
                 'the peak-to-peak of theta over the last third of the run (- if fell). '
                 'gain_margin: linear analysis (28), the same for both models.')
    lines.append('')
    for fig in summary['figures']:
        title = PAPER_FIGURE.get(fig['name'], fig['name'])
        lines.append(f"## {fig['name']} ({title}): {fig['title']}")
        lines.append('')
        lines.append('| ' + ' | '.join(MARKDOWN_KEYS) + ' |')
        lines.append('|' + '---|' * len(MARKDOWN_KEYS))
        for row in fig['curves']:
            for model in CONTACT_MODELS:
                if model not in row:
                    continue
                merged = dict(row[model], label=row['label'], contact=model,
                              gain_margin=row['gain_margin'])
                cells = [_cell(merged.get(k)) for k in MARKDOWN_KEYS]
                lines.append('| ' + ' | '.join(cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


def _cell(value: Any) -> str:
    if value is None:
        return '-'
    if isinstance(value, (bool, np.bool_)):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def output_names(specs: Sequence[FigureSpec] | None = None) -> list[str]:
    """The files `generate_figures` writes into its directory (figN.png, figN.csv, summaries)."""
    specs = figure_specs() if specs is None else specs
    return [f'{s.name}.{ext}' for s in specs for ext in ('png', 'csv')] + [
        'summary.json', 'summary.md']


def generate_figures(
    out_dir: Path,
    progress: bool = True,
    params: PlaneParams | None = None,
    specs: Sequence[FigureSpec] | None = None,
    runner: Callable[[Curve, float], SimulationResult] = run_curve,
) -> dict[str, Any]:
    """Run Figs. 4-9 and write figN.png, figN.csv, summary.md and summary.json in out_dir.

    Every curve is run under both CONTACT_MODELS (bilateral: the paper's reproduction;
    unilateral: the physical check). figN.csv holds both, told apart by its first column
    `contact_model` (all bilateral rows, then all unilateral rows).

    Args:
        out_dir: output directory (created if missing).
        progress: show a tqdm progress bar on stderr when it is a terminal (never into a
            pipe or a log file).
        params: model parameters (default Table 1 with the default I and m); its
            `bilateral_contact` is overridden per run.
        specs: the figures to run (default `figure_specs(params)`).
        runner: runs one curve (tests pass a shorter one).

    Returns:
        The summary as written to summary.json (strict JSON: a non-finite number is null,
        and its path is under 'non_finite', see `cli_support.json_dumps`): per figure and
        curve, 'label', 'gain_margin', 'routh_stable' and a `run_summary` dict under
        'bilateral' and 'unilateral'.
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
        'contact_models': {
            'bilateral': "edges never lift, reactions may go negative (the paper's simulator)",
            'unilateral': 'an edge lifts when its reaction would go negative; the foot '
                          'rotates and the robot can fall (the physical check)',
        },
        'figures': [],
    }
    total = len(CONTACT_MODELS) * sum(len(s.curves) for s in specs)
    with tqdm(total=total, disable=not (progress and sys.stderr.isatty()), file=sys.stderr,
              unit='run',
              desc='figures') as bar:
        for spec in specs:
            runs = []
            for curve in spec.curves:
                results = {}
                for model in CONTACT_MODELS:
                    results[model] = runner(with_contact(curve, model), spec.duration_s)
                    bar.update(1)
                runs.append((curve, results))
            _plot_figure(out / f'{spec.name}.png', spec, runs)
            _figure_csv(out / f'{spec.name}.csv', runs)
            summary['figures'].append({
                'name': spec.name,
                'paper_figure': PAPER_FIGURE.get(spec.name),
                'title': spec.title,
                'curves': [curve_summary(c, r) for c, r in runs],
            })
    text = json_dumps(summary, indent=1)
    (out / 'summary.json').write_text(text + '\n')
    (out / 'summary.md').write_text(_markdown(summary) + '\n')
    return json.loads(text)
