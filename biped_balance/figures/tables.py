"""The figures' CSVs and summary.md table."""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from balance_controller.simulation import SimulationResult
from biped_balance.figures.specs import CONTACT_MODELS, PAPER_FIGURE, Curve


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


#: Per-curve series in the figure CSVs.
CSV_SERIES = ('theta_rad', 'tau_nm', 'heel_n', 'toe_n', 'contact')


def write_figure_csv(path: Path, runs: Sequence[tuple[Curve, Mapping[str, SimulationResult]]]
                     ) -> None:
    """Write one figure's CSV: the CSV_SERIES of every curve, bilateral rows then unilateral."""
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


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary.md text: per figure, one table row per curve and contact model."""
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
