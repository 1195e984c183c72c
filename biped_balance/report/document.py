"""The report of a set of bags: figures, aligned CSV, metrics, report.md and report.json."""

from __future__ import annotations

import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.report.align import (
    CONFIDENCE,
    GROUP_TEXT,
    Aligned,
    AlignInput,
    align_by_outcome,
    outcome_group,
)
from biped_balance.report.bagio import Bag, open_bag
from biped_balance.report.csv_files import write_aligned_csv, write_run_csv
from biped_balance.report.markdown import render_markdown
from biped_balance.report.metrics import MetricOptions, run_metrics
from biped_balance.report.plots import plot_aligned, plot_run
from biped_balance.report.series import (
    RunSeries,
    check_topics,
    find_namespace,
    series_of_bag,
    topics_read,
)

#: What others import from here (the Markdown lives in `markdown`, the CSVs in `csv_files`).
__all__ = [
    'ALIGN_LEAD_S', 'PAPER_ALIGN_THRESHOLD_M', 'PAPER_ALIGN_TIME_S', 'ReportOptions',
    'build_report', 'check_bags', 'json_ready', 'messages_to_read', 'render_markdown',
    'write_aligned_csv', 'write_run_csv',
]

#: The paper's chosen time (Sec. 4.4: "9.5 s, right before the slope change").
PAPER_ALIGN_TIME_S = 9.5
#: The paper's |CoP| threshold of the second alignment, m.
PAPER_ALIGN_THRESHOLD_M = 0.05
#: Default chosen time before the earliest known disturbance, s.
ALIGN_LEAD_S = 0.5


@dataclass(frozen=True)
class ReportOptions:
    """What the report computes (see docs/report.md).

    Attributes:
        metrics: thresholds of the per-run metrics.
        align_time_s: the chosen time of the alignment (None: ALIGN_LEAD_S before the
            earliest known disturbance, else PAPER_ALIGN_TIME_S).
        align_threshold_m: |CoP| threshold of the second alignment, m.
        grid_step_s: step of the aligned series, s.
        namespace: graph namespace of the topics (None: found per bag).
    """

    metrics: MetricOptions = field(default_factory=MetricOptions)
    align_time_s: float | None = None
    align_threshold_m: float = PAPER_ALIGN_THRESHOLD_M
    grid_step_s: float = 0.005
    namespace: str | None = None


def json_ready(value: Any) -> Any:
    """Numpy scalars as Python numbers, non-finite floats as None (strict JSON null)."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def _slug(name: str, used: set[str]) -> str:
    base = re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('._') or 'bag'
    slug, k = base, 2
    while slug in used:
        slug, k = f'{base}_{k}', k + 1
    used.add(slug)
    return slug


def check_bags(paths: Sequence[str | Path], namespace: str | None = None) -> list[Bag]:
    """Open every bag and check its required topics before any work is done.

    Raises:
        BagError: the first bag that is not a bag or lacks a required topic (named).
    """
    bags = []
    for path in paths:
        bag = open_bag(path)
        check_topics(bag, find_namespace(bag.topics, namespace))
        bags.append(bag)
    return bags


def _unknowns(run: RunSeries, m: dict[str, Any]) -> list[str]:
    out = []
    if run.run_info is None:
        out.append('run description (scenario, gains, law variant, model and calibration '
                   'parameters, package version): the bag carries no run_info')
    if m['disturbance_s'] is None:
        out.append('disturbance time (no mock/truth/ground or push change, none in '
                   'run_info): settling time and displacement not computed; give '
                   '--disturbance-time')
    if m['control_switch_s'] is None:
        out.append('control switch (no HOLD -> BALANCE in balance/state)')
    if not run.states:
        out.append('supervisor state and outcome (no balance/state)')
    if not run.command_t_s.size:
        out.append('commanded torques (no joint_commands): the plot shows joint_states effort')
    if not run.foot_t_s:
        out.append('contact losses (no left_foot/wrench, right_foot/wrench)')
    if run.diagnostics_count == 0:
        out.append('/diagnostics (none recorded)')
    return out


def _across(values: list[float | None]) -> dict[str, Any]:
    vals = np.array([v for v in values if v is not None], dtype=float)
    if vals.size == 0:
        return {'n': 0, 'mean': None, 'std': None, 'min': None, 'max': None}
    return {'n': int(vals.size), 'mean': float(vals.mean()),
            'std': float(vals.std(ddof=1)) if vals.size > 1 else None,
            'min': float(vals.min()), 'max': float(vals.max())}


def messages_to_read(bag: Bag, namespace: str | None) -> int:
    """How many messages of the bag the report reads (its progress total)."""
    ns = find_namespace(bag.topics, namespace)
    return sum(bag.topic_counts.get(name, 0) for name in topics_read(bag, ns))


def _aligned_summary(aligned: Aligned, edge_x: float) -> dict[str, Any]:
    out: dict[str, Any] = {
        'mode': aligned.mode, 'ref_s': aligned.ref_s, 'threshold_m': aligned.threshold_m,
        'runs': aligned.names, 'origins_s': aligned.origins_s,
        'excluded': [{'run': n, 'reason': r} for n, r in aligned.excluded],
        'grid_points': int(aligned.tau_s.size),
        'band': f'two-sided {CONFIDENCE:.0%} confidence interval of the mean, Student t with '
                'n-1 degrees of freedom',
    }
    if aligned.tau_s.size and 'cop_x_m' in aligned.mean:
        low, high = aligned.low['cop_x_m'], aligned.high['cop_x_m']
        out['band_beyond_foot_edge_x'] = bool(np.nanmax(np.abs(np.concatenate([low, high])),
                                                        initial=0.0) > edge_x)
        both = np.fmax(np.abs(low), np.abs(high))
        out['band_max_abs_cop_x_m'] = (float(np.nanmax(both)) if np.any(np.isfinite(both))
                                       else None)
        mean = aligned.mean['cop_x_m']
        out['mean_peak_cop_x_m'] = float(mean[np.nanargmax(np.abs(mean))]) if np.any(
            np.isfinite(mean)) else None
    return out


def build_report(paths: Sequence[str | Path], out_dir: str | Path,
                 options: ReportOptions | None = None, *, progress: bool = True,
                 warn: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Analyse bags and write the report into `out_dir`.

    Writes `run_<name>.png` and `run_<name>.csv` per bag, with two or more bags
    `aligned_time.{png,csv}` and `aligned_threshold.{png,csv}`, and `report.md` +
    `report.json` (the returned summary).

    Args:
        paths: the bags (one experiment when several).
        out_dir: output directory (created if missing).
        options: what to compute.
        progress: show a progress bar on a terminal (stderr).
        warn: called with each warning line (default: printed to stderr).

    Returns:
        The summary (JSON-ready).

    Raises:
        BagError: a bag that is not a bag or lacks a needed topic (checked before any
            output is written).
    """
    options = options or ReportOptions()
    warn = warn or (lambda text: print(f'biped-balance: warning: {text}', file=sys.stderr))
    bags = check_bags(paths, options.namespace)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    runs: list[RunSeries] = []
    metrics: list[dict[str, Any]] = []
    slugs: set[str] = set()
    total = sum(messages_to_read(bag, options.namespace) for bag in bags)
    show = progress and sys.stderr.isatty()
    bar = tqdm(total=total, desc='reading bags', unit='msg', unit_scale=True,
               disable=not show, file=sys.stderr)
    for bag in bags:
        bar.set_postfix_str(bag.path.name)
        run = series_of_bag(bag, namespace=options.namespace, progress=bar.update)
        run.name = _slug(run.name, slugs)
        for text in run.warnings:
            if show:
                tqdm.write(f'biped-balance: warning: {text}', file=sys.stderr)
            else:
                warn(text)
        m = run_metrics(run, options.metrics)
        m['figure'] = plot_run(out / f'run_{run.name}.png', run, m).name
        m['csv'] = write_run_csv(out / f'run_{run.name}.csv', run).name
        m['unknown'] = _unknowns(run, m)
        m['warnings'] = list(run.warnings)
        m['run_info'] = run.run_info
        m['run_info_source'] = run.run_info_source or None
        m['integrity'] = run.integrity
        runs.append(run)
        metrics.append(m)
    bar.close()
    summary: dict[str, Any] = {
        'generated': datetime.now(UTC).isoformat(timespec='seconds'),
        'bags': len(runs), 'runs': metrics,
        'definitions': 'docs/report.md (settling band, edges, contact losses, alignment, band)',
    }
    if len(runs) >= 2:
        summary['experiment'] = _experiment(runs, metrics, options, out)
    (out / 'report.json').write_text(json.dumps(json_ready(summary), indent=1) + '\n')
    (out / 'report.md').write_text(render_markdown(json_ready(summary)))
    return json_ready(summary)


def _experiment(runs: list[RunSeries], metrics: list[dict[str, Any]], options: ReportOptions,
                out: Path) -> dict[str, Any]:
    dists = [m['disturbance_s'] for m in metrics]
    if options.align_time_s is not None:
        ref, ref_source = options.align_time_s, 'option'
    elif all(d is not None for d in dists):
        ref, ref_source = min(dists) - ALIGN_LEAD_S, f'{ALIGN_LEAD_S:g} s before the earliest ' \
            'disturbance'
    else:
        ref, ref_source = PAPER_ALIGN_TIME_S, "the paper's 9.5 s (a disturbance time is unknown)"
    inputs = [AlignInput(r.name, r.joint_t_s, r.ankle_pitch_rad(), r.ankle_roll_rad(),
                         r.cop_t_s, r.cop_x_m, r.cop_y_m) for r in runs]
    edge_x = max(m['foot_edge_x_m'] for m in metrics)
    edge_y = max(m['foot_edge_y_m'] for m in metrics)
    exp: dict[str, Any] = {
        'runs': len(runs), 'align_ref_s': ref, 'align_ref_source': ref_source,
        'runs_exceeding_foot_edge': sum(1 for m in metrics if m['exceeded_foot_edge']),
        'runs_exceeding_foot_edge_names': [m['name'] for m in metrics
                                           if m['exceeded_foot_edge']],
        'across_runs': {key: _across([m[key] for m in metrics]) for key in (
            'settling_time_x_s', 'peak_cop_x_m', 'ankle_pitch_displacement_rad',
            'time_beyond_edge_x_s', 'settling_time_y_s', 'peak_cop_y_m')},
        'alignments': {},
    }
    # runs of one scenario carry different run names: compare the scenario key only
    scenarios = {str(r.run_info.get('scenario')) for r in runs
                 if r.run_info is not None and 'scenario' in r.run_info}
    if len(scenarios) > 1:
        exp['note'] = f'the bags name different scenarios: {sorted(map(str, scenarios))}'
    # Runs that fell are never averaged with runs that survived: one alignment per outcome
    # group. The plain file names hold the runs that kept balance (or every run when no
    # outcome is known); the others carry the group (aligned_time_fell.png).
    outcomes = [m['outcome'] for m in metrics]
    groups: dict[str, list[str]] = {}
    for m in metrics:
        groups.setdefault(outcome_group(m['outcome']), []).append(m['name'])
    primary = 'survived' if 'survived' in groups else (
        next(iter(groups)) if len(groups) == 1 else None)
    exp['alignment_groups'] = {}
    for mode in ('time', 'threshold'):
        by_group = align_by_outcome(inputs, outcomes, mode, ref, options.grid_step_s,
                                    options.align_threshold_m if mode == 'threshold'
                                    else None)
        for group, aligned in by_group.items():
            entry = exp['alignment_groups'].setdefault(group, {
                'outcome': GROUP_TEXT[group], 'runs': groups[group],
                'file_suffix': '' if group == primary else f'_{group}', 'alignments': {}})
            if len(groups[group]) < 2:
                entry['note'] = 'one run: nothing to average'
                continue
            stem = f'aligned_{mode}{entry["file_suffix"]}'
            info = _aligned_summary(aligned, edge_x)
            info['csv'] = write_aligned_csv(out / f'{stem}.csv', aligned).name
            info['figure'] = plot_aligned(out / f'{stem}.png', aligned, edge_x, edge_y).name
            entry['alignments'][mode] = info
            if group == primary:
                exp['alignments'][mode] = info
    return exp


