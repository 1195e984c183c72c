"""The analogues of the paper's Figs. 4-9: run specs, CSV and PNG writers, summary tables.

Every curve is run under both contact models of the plant:

- **bilateral** (`PlaneParams(bilateral_contact=True)`): the edges never lift and the
  reactions may go negative. This is the paper's reproduction (its Fig. 7(b) shows F_H < 0
  while theta converges, and its Fig. 5 shows law (1) oscillating but bounded), plotted
  with solid lines;
- **unilateral** (the default model): an edge whose reaction would go negative lifts, the
  foot rotates and the robot can fall. This is the physical check, plotted with thin dashed
  lines of the same colour, with the instant it loses contact (x) and falls (o) marked.

`generate_figures` runs them; what is run is in `specs`, running one curve and its numbers
in `runs`, the PNGs in `plotting`, the CSVs and summary.md in `tables`.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from balance_controller.simulation import SimulationResult
from biped_balance.cli_support import json_dumps
from biped_balance.figures.plotting import plot_figure, write_series_plot
from biped_balance.figures.runs import (
    END_FRACTION,
    RECORD_EVERY,
    curve_summary,
    inverse_response_rad,
    run_curve,
    run_summary,
    unilateral_events,
)
from biped_balance.figures.specs import (
    CONTACT_MODELS,
    FIG9_POLE_RADPS,
    PAPER_FIGURE,
    STEP_ONSET_S,
    Curve,
    FigureSpec,
    fig9_law,
    figure_specs,
    with_contact,
)
from biped_balance.figures.tables import (
    CSV_SERIES,
    MARKDOWN_KEYS,
    summary_markdown,
    write_figure_csv,
    write_series_csv,
)
from biped_common.model.params import PlaneParams

__all__ = [
    'CONTACT_MODELS', 'CSV_SERIES', 'END_FRACTION', 'FIG9_POLE_RADPS', 'MARKDOWN_KEYS',
    'PAPER_FIGURE', 'RECORD_EVERY', 'STEP_ONSET_S', 'Curve', 'FigureSpec', 'curve_summary',
    'fig9_law', 'figure_specs', 'generate_figures', 'inverse_response_rad', 'output_names',
    'run_curve', 'run_summary', 'unilateral_events', 'with_contact', 'write_series_csv',
    'write_series_plot',
]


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
            plot_figure(out / f'{spec.name}.png', spec, runs)
            write_figure_csv(out / f'{spec.name}.csv', runs)
            summary['figures'].append({
                'name': spec.name,
                'paper_figure': PAPER_FIGURE.get(spec.name),
                'title': spec.title,
                'curves': [curve_summary(c, r) for c, r in runs],
            })
    text = json_dumps(summary, indent=1)
    (out / 'summary.json').write_text(text + '\n')
    (out / 'summary.md').write_text(summary_markdown(summary) + '\n')
    return json.loads(text)
