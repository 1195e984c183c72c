"""The report of a set of bags: figures, aligned CSV, metrics, report.md and report.json."""

from __future__ import annotations

import csv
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
    ALIGNED_SERIES,
    CONFIDENCE,
    GROUP_TEXT,
    Aligned,
    AlignInput,
    align_by_outcome,
    outcome_group,
    resample,
)
from biped_balance.report.bagio import Bag, open_bag
from biped_balance.report.csvtext import write_csv
from biped_balance.report.metrics import MetricOptions, run_metrics
from biped_balance.report.plots import STATE_LEVELS, plot_aligned, plot_run
from biped_balance.report.series import (
    RunSeries,
    check_topics,
    find_namespace,
    series_of_bag,
    topics_read,
)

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


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return 'unknown'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{digits}g}' if math.isfinite(value) else 'n/a'
    return str(value)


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


def write_run_csv(path: Path, run: RunSeries) -> Path:
    """CSV of one run on its joint_states stamps: angles, CoP, ankle torques, state code.

    The CoP and torques are linearly interpolated onto those stamps (equal stamps in the
    runner's bags: the values themselves); the state code is that of STATE_LEVELS
    (init 0, hold 1, balance 2, fault 3, estop 4; -1 before the first transition).
    """
    t = run.joint_t_s
    names = run.joint_names
    tt, effort, _ = run.torque_source()
    cols = {'t_s': t}
    for j in ('left_ankle_pitch', 'right_ankle_pitch', 'left_ankle_roll', 'right_ankle_roll'):
        cols[f'{j}_rad'] = run.joint(j)
    cols['cop_x_m'] = resample(run.cop_t_s, run.cop_x_m, t)
    cols['cop_y_m'] = resample(run.cop_t_s, run.cop_y_m, t)
    for plane in ('pitch', 'roll'):
        total = effort[:, names.index(f'left_ankle_{plane}')] + \
            effort[:, names.index(f'right_ankle_{plane}')] if tt.size else np.empty(0)
        cols[f'ankle_{plane}_torque_nm'] = resample(tt, total, t)
    code = np.full(t.shape, -1.0)
    for ts, state, _ in run.states:
        code[t >= ts] = STATE_LEVELS.index(state) if state in STATE_LEVELS else -1
    cols['state'] = code
    # the text of np.savetxt(fmt='%.9g', delimiter=','), formatted by array arithmetic
    return write_csv(path, np.column_stack(list(cols.values())), ','.join(cols))


def write_aligned_csv(path: Path, aligned: Aligned) -> Path:
    """CSV of an aligned set: tau_s, then per series every run, mean, ci_low, ci_high, n."""
    header = ['tau_s']
    columns = [aligned.tau_s]
    for key, _, _, _ in ALIGNED_SERIES:
        if key not in aligned.runs:
            continue
        for name, row in zip(aligned.names, aligned.runs[key], strict=True):
            header.append(f'{key}[{name}]')
            columns.append(row)
        header += [f'{key}_mean', f'{key}_ci95_low', f'{key}_ci95_high', f'{key}_n']
        columns += [aligned.mean[key], aligned.low[key], aligned.high[key],
                    aligned.count[key]]
    data = np.column_stack(columns) if aligned.tau_s.size else np.empty((0, len(header)))
    with path.open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row in data:
            writer.writerow(['' if not math.isfinite(v) else f'{v:.9g}' for v in row])
    return path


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


#: The metrics table: (header, key, significant digits, scale); the CoP in mm as on the
#: plots (report.json keeps m).
_TABLE = (
    ('run', 'name', None, 1.0), ('scenario', 'scenario', None, 1.0),
    ('duration s', 'duration_s', 4, 1.0), ('outcome', 'outcome', None, 1.0),
    ('switch s', 'control_switch_s', 4, 1.0), ('disturbance s', 'disturbance_s', 4, 1.0),
    ('settling x s', 'settling_time_x_s', 3, 1.0), ('peak CoP x mm', 'peak_cop_x_m', 3, 1e3),
    ('final CoP x mm', 'final_cop_x_m', 2, 1e3),
    ('pitch displ. rad', 'ankle_pitch_displacement_rad', 3, 1.0),
    ('beyond edge x s', 'time_beyond_edge_x_s', 3, 1.0),
    ('settling y s', 'settling_time_y_s', 3, 1.0), ('peak CoP y mm', 'peak_cop_y_m', 3, 1e3),
    ('contact losses', 'contact_losses', None, 1.0),
)


def _cell(m: dict[str, Any], key: str, digits: int | None, scale: float) -> str:
    value = m.get(key)
    if isinstance(value, float) and scale != 1.0:
        value *= scale
    text = _fmt(value, digits) if digits else _fmt(value)
    if key == 'disturbance_s' and value is not None and m.get('disturbance_kind'):
        text += f' ({m["disturbance_kind"]})'
    return text


def _row(cells: Sequence[str]) -> str:
    return '| ' + ' | '.join(c.replace('|', '/') for c in cells) + ' |'


def _seconds(value: Any) -> str:
    return 'unknown' if value is None else f'{_fmt(value)} s'


#: A nested run-description value shown inline when its JSON is at most this long.
_INLINE_JSON = 120


def _run_info_lines(info: dict[str, Any]) -> list[str]:
    """Key facts of a run description as a list, then all of it folded as JSON."""
    lines = []
    for key, value in info.items():
        if isinstance(value, (dict, list)):
            text = json.dumps(value, sort_keys=True)
            if len(text) <= _INLINE_JSON:
                lines.append(f'- {key}: `{text}`')
            elif isinstance(value, dict):          # one level down: laws.sagittal, ...
                parts = {k: json.dumps(v, sort_keys=True) for k, v in value.items()}
                if all(len(t) <= _INLINE_JSON for t in parts.values()):
                    lines += [f'- {key}.{k}: `{t}`' for k, t in parts.items()]
        else:
            lines.append(f'- {key}: {_fmt(value)}')
    lines += ['', '<details><summary>the whole run description (JSON)</summary>', '',
              '```json', json.dumps(info, indent=1, sort_keys=True), '```', '', '</details>', '']
    return lines


def _integrity_lines(integrity: dict[str, dict[str, float]]) -> list[str]:
    """The recording's integrity table: per 1 kHz topic, messages, losses, stamp gaps.

    With sequences (the cycle record's number in each message's MCAP sequence): lost =
    the records the sequence skips (what the recorder lost), and the stamp gaps whose
    sequence is contiguous are the cycle's own missed periods. Without: stamp gaps only.
    """
    if integrity and all(v.get('sequenced') for v in integrity.values()):
        lost = sum(v['lost'] for v in integrity.values())
        missed = max(v['missed_periods'] for v in integrity.values())
        lines = [f'Recording integrity ({"no message lost" if not lost else f"{lost:.0f} lost"}'
                 f' by the sequences, all topics; the cycle missed {missed:.0f} periods, the'
                 ' most on one topic): lost = records'
                 ' the message sequence skips (what the recorder lost); a stamp gap (a step'
                 ' over 1.5 periods) with a contiguous sequence is a period the cycle itself'
                 ' missed (a deadline), not a loss:', '',
                 '| topic | messages | lost (sequence gaps) | stamp gaps | missed by the cycle'
                 ' (gaps, periods) | longest step (ms) |', '|---|---|---|---|---|---|']
        for topic, v in integrity.items():
            lines.append(f'| {topic} | {v["messages"]:.0f} | {v["lost"]:.0f} '
                         f'({v["seq_gaps"]:.0f}) | {v["gaps"]:.0f} | {v["missed_gaps"]:.0f}, '
                         f'{v["missed_periods"]:.0f} | {1e3 * v["max_gap_s"]:.3g} |')
        return [*lines, '']
    lost = sum(v['missing'] for v in integrity.values())
    lines = [f'Recording integrity ({"no message lost" if not lost else f"{lost:.0f} lost"}'
             ' by the stamps: a step over 1.5 periods is a gap; the bag carries no message'
             ' sequences, so a period the cycle missed counts as lost too):', '',
             '| topic | messages | gaps | missing | longest step (ms) |', '|---|---|---|---|---|']
    for topic, v in integrity.items():
        lines.append(f'| {topic} | {v["messages"]:.0f} | {v["gaps"]:.0f} | {v["missing"]:.0f}'
                     f' | {1e3 * v["max_gap_s"]:.3g} |')
    return [*lines, '']


def render_markdown(summary: dict[str, Any]) -> str:
    """The report as Markdown (figures beside it, linked by file name)."""
    runs = summary['runs']
    lines = ['# Bag report', '',
             f'{summary["bags"]} bag(s), generated {summary["generated"]} by '
             '`biped-balance report`. Metric definitions: docs/report.md; in short: settling '
             'time = time after the disturbance until |CoP| stays within the band around 0 '
             '(unknown = not settled or no disturbance time); peak = largest |CoP| after the '
             'disturbance; displacement = ankle angle, last 0.5 s minus the 0.5 s before the '
             'disturbance; beyond edge = time with |CoP| past the foot edge; contact loss = '
             'a foot Fz dropping below the contact force.', '',
             '## Metrics', '', 'Times in s from the run\'s start (its first sample), CoP in mm.',
             '', _row([h for h, _, _, _ in _TABLE]),
             _row(['---'] * len(_TABLE))]
    for m in runs:
        lines.append(_row([_cell(m, k, d, scale) for _, k, d, scale in _TABLE]))
    if runs:
        m0 = runs[0]
        lines += ['', f'Settling band +-{_fmt(m0["settle_band_m"] * 1e3)} mm; foot edge '
                  f'x +-{_fmt(m0["foot_edge_x_m"] * 1e3)} mm, '
                  f'y +-{_fmt(m0["foot_edge_y_m"] * 1e3)} mm '
                  f'({m0["foot_edge_source"]}).']
    exp = summary.get('experiment')
    if exp:
        lines += ['', '## Experiment: runs aligned (Fig. 14 (c)(d))', '',
                  f'{exp["runs"]} runs; chosen time {_fmt(exp["align_ref_s"])} s '
                  f'({exp["align_ref_source"]}). '
                  f'Runs whose CoP went beyond the foot edge: '
                  f'**{exp["runs_exceeding_foot_edge"]} of {exp["runs"]}**'
                  + (f' ({", ".join(exp["runs_exceeding_foot_edge_names"])})'
                     if exp['runs_exceeding_foot_edge_names'] else '') + '.']
        if exp.get('note'):
            lines += ['', f'Note: {exp["note"]}.']
        lines += ['', _row(['metric', 'n', 'mean', 'std', 'min', 'max']),
                  _row(['---'] * 6)]
        for key, a in exp['across_runs'].items():
            lines.append(_row([key, str(a['n'])] + [_fmt(a[k]) for k in ('mean', 'std', 'min',
                                                                           'max')]))
        groups = exp.get('alignment_groups') or {}
        if len(groups) > 1:
            lines += ['', 'Runs of different outcomes are aligned apart, never averaged '
                      'together: ' + '; '.join(f'{g["outcome"]}: {", ".join(g["runs"])}'
                                               for g in groups.values()) + '.']
        for group in groups.values():
            if group.get('note'):
                lines += ['', f'Runs that {group["outcome"]} ({", ".join(group["runs"])}): '
                          f'{group["note"]}.']
            for mode, a in group['alignments'].items():
                title = ('on the chosen time' if mode == 'time'
                         else f'on the first |CoP| > {_fmt(a["threshold_m"])} m after it')
                who = f', runs that {group["outcome"]}' if len(groups) > 1 else ''
                lines += ['', f'### Aligned {title}{who}', '',
                          f'Runs: {", ".join(a["runs"]) or "none"}; band: {a["band"]}. '
                          f'Angles are based at the chosen time, the CoP is as measured. '
                          f'CSV: [{a["csv"]}]({a["csv"]}).']
                if 'band_beyond_foot_edge_x' in a:
                    lines.append(f'The 95 % band of CoP x goes beyond the foot edge: '
                                 f'{_fmt(a["band_beyond_foot_edge_x"])} (its largest |CoP x| '
                                 f'{_fmt(a.get("band_max_abs_cop_x_m"))} m).')
                for ex in a['excluded']:
                    lines.append(f'- left out: {ex["run"]}: {ex["reason"]}')
                lines += ['', f'![aligned {mode}]({a["figure"]})']
    for m in runs:
        lines += ['', f'## Run {m["name"]}', '', f'Bag: `{m["bag"]}`; {m["messages"]} '
                  f'messages; outcome: {m["outcome"]}; control switch '
                  f'{_seconds(m["control_switch_s"])}; {m["disturbance_kind"]} '
                  f'{_seconds(m["disturbance_s"])} ({m["disturbance_source"]}); times from '
                  "the run's start.", '']
        info = m.get('run_info')
        if info is not None:
            lines += [f'Run description (from {m["run_info_source"]}):', '']
            lines += _run_info_lines(info)
        if m['unknown']:
            lines.append('Unknown:')
            lines += [f'- {u}' for u in m['unknown']]
            lines.append('')
        if m['warnings']:
            lines.append('Warnings:')
            lines += [f'- {w}' for w in m['warnings']]
            lines.append('')
        if m.get('margin_samples'):
            lines += [f'Stability margin (`balance/margin`, {m["margin_samples"]} samples): '
                      f'smallest CoP distance to the edge '
                      f'{_fmt(_mm(m["margin_sagittal_min_edge_distance_m"]))} mm sagittal, '
                      f'{_fmt(_mm(m["margin_frontal_min_edge_distance_m"]))} mm frontal; '
                      f'smallest torque headroom to the no-tip bound '
                      f'{_fmt(m["margin_sagittal_min_headroom_nm"])} N·m sagittal, '
                      f'{_fmt(m["margin_frontal_min_headroom_nm"])} N·m frontal; '
                      f'tip warnings in {m["margin_warning_samples"]} samples'
                      + (f', the first at {_seconds(m["margin_first_warning_s"])}'
                         if m['margin_first_warning_s'] is not None else '')
                      + (f', {_fmt(m["margin_warning_lead_s"] * 1e3)} ms before the FAULT'
                         if m['margin_warning_lead_s'] is not None else '') + '.', '']
        if m.get('integrity'):
            lines += _integrity_lines(m['integrity'])
        lines.append(f'![{m["name"]}]({m["figure"]})')
    return '\n'.join(lines) + '\n'


def _mm(value: float | None) -> float | None:
    return None if value is None else value * 1e3
