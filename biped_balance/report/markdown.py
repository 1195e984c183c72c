"""report.md: the summary of a report as Markdown tables and lines."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return 'unknown'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        return f'{value:.{digits}g}' if math.isfinite(value) else 'n/a'
    return str(value)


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
