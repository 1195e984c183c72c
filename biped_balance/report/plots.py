"""PNG figures of the report: per-run time courses (Figs. 11-13 style), aligned runs (Fig. 14)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.report.align import ALIGNED_SERIES, Aligned
from biped_balance.report.series import RunSeries

#: Supervisor states on the state axis, bottom to top.
STATE_LEVELS = ('init', 'hold', 'balance', 'fault', 'estop')

#: At most this many points per plotted line (every k-th sample beyond it).
MAX_POINTS = 20000

#: Smallest y span of an angle panel, rad: a still joint autoscaled to its encoder's
#: resolution (one count of the roll joint: 4.8e-5 rad) would draw the quantisation as
#: full-height bars.
ANGLE_MIN_SPAN_RAD = 0.02

#: Smallest y span of a push panel, N.
PUSH_MIN_SPAN_N = 1.0

#: CoP on the plots in mm (the metrics and CSVs keep m).
MM_PER_M = 1e3


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _thin(t: np.ndarray, *values: np.ndarray) -> tuple[np.ndarray, ...]:
    step = max(1, -(-t.size // MAX_POINTS))
    return (t[::step], *(v[::step] for v in values))


def min_span_limits(values: Sequence[np.ndarray], min_span: float,
                    pad: float = 0.08) -> tuple[float, float] | None:
    """The y limits holding every finite value, at least `min_span` wide (None: no finite value).

    Args:
        values: the plotted series.
        min_span: the smallest span, in the values' unit.
        pad: margin beyond the data, as a fraction of its span.
    """
    finite = [v[np.isfinite(v)] for v in values if np.size(v)]
    finite = [v for v in finite if v.size]
    if not finite:
        return None
    lo = min(float(np.min(v)) for v in finite)
    hi = max(float(np.max(v)) for v in finite)
    span = (hi - lo) * (1.0 + 2.0 * pad)
    if span < min_span:
        mid = 0.5 * (lo + hi)
        return mid - 0.5 * min_span, mid + 0.5 * min_span
    margin = pad * (hi - lo)
    return lo - margin, hi + margin


def set_min_span(ax: Any, values: Sequence[np.ndarray], min_span: float) -> None:
    """Set ax's y limits by `min_span_limits` (left to autoscale without finite data)."""
    limits = min_span_limits(values, min_span)
    if limits is not None:
        ax.set_ylim(*limits)


def event_label(kind: str | None) -> str:
    """The marker label of a disturbance of `kind` ('slope change', 'push', or unknown)."""
    return kind if kind in ('slope change', 'push') else 'disturbance'


def _markers(axes: Any, metrics: dict[str, Any]) -> None:
    for key, label, style in (('control_switch_s', 'control switch (HOLD -> BALANCE)', '--'),
                              ('disturbance_s', event_label(metrics.get('disturbance_kind')),
                               '-.')):
        t = metrics.get(key)
        if t is None:
            continue
        for i, ax in enumerate(axes):
            ax.axvline(t, color='0.3', linestyle=style, linewidth=0.9,
                       label=label if i == 0 else None)


def plot_environment(ax: Any, t_ground: np.ndarray, ground: dict[str, np.ndarray],
                     t_push: np.ndarray, push: dict[str, np.ndarray], ylabel: str) -> None:
    """The slope (ground angles, rad, left axis) and the push profile (N, right axis).

    Args:
        ax: the panel.
        t_ground: times of the ground samples, s.
        ground: label -> ground angle series, rad (e.g. 'ground pitch').
        t_push: times of the push samples, s.
        push: label -> push force series, N.
        ylabel: the panel's (left) label.
    """
    lines = []
    if t_ground.size:
        for label, v in ground.items():
            tt, vv = _thin(t_ground, v)
            lines += ax.plot(tt, vv, linewidth=1.0, label=label)
        set_min_span(ax, list(ground.values()), ANGLE_MIN_SPAN_RAD)
    ax.set_ylabel(ylabel)
    if t_push.size:
        right = ax.twinx()
        for (label, v), color in zip(push.items(), ('tab:red', 'tab:purple'), strict=False):
            tt, vv = _thin(t_push, v)
            lines += right.plot(tt, vv, linewidth=1.0, linestyle='--', color=color, label=label)
        set_min_span(right, list(push.values()), PUSH_MIN_SPAN_N)
        right.set_ylabel('push, N (dashed)', fontsize=8)
    if lines:
        ax.legend(lines, [ln.get_label() for ln in lines], loc='upper right', fontsize=7)
    else:
        ax.text(0.5, 0.5, 'no ground or push record (mock/truth/ground, mock/truth/push)',
                transform=ax.transAxes, ha='center', fontsize=8)


def plot_run(path: Path, run: RunSeries, metrics: dict[str, Any]) -> Path:
    """Write one run's time courses: ankle pitch and roll, CoP, slope and push, torque, state.

    Times are from the run's start (the bag's first sample); the CoP is in mm; the angle
    panels span at least `ANGLE_MIN_SPAN_RAD`. Broken vertical lines mark the control
    switch (HOLD -> BALANCE) and the disturbance, labelled by kind (slope change, push).

    Args:
        path: the PNG to write.
        run: the run's series.
        metrics: its `run_metrics` (markers, foot edges, settling band).

    Returns:
        path.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(6, 1, figsize=(8.0, 12.5), sharex=True,
                             gridspec_kw={'height_ratios': [1, 1, 1.2, 0.9, 1, 0.6]})
    tj = run.joint_t_s
    for ax, joints, title in ((axes[0], ('left_ankle_pitch', 'right_ankle_pitch'),
                               '(a) ankle pitch, rad'),
                              (axes[1], ('left_ankle_roll', 'right_ankle_roll'),
                               '(b) ankle roll, rad')):
        for joint in joints:
            t, v = _thin(tj, run.joint(joint))
            ax.plot(t, v, linewidth=1.0, label=joint.split('_', 1)[0])
        set_min_span(ax, [run.joint(j) for j in joints], ANGLE_MIN_SPAN_RAD)
        ax.set_ylabel(title)
        ax.legend(loc='upper right', fontsize=7)
    ax = axes[2]
    t, x, y = _thin(run.cop_t_s, run.cop_x_m * MM_PER_M, run.cop_y_m * MM_PER_M)
    ax.plot(t, x, linewidth=1.0, label='CoP x')
    ax.plot(t, y, linewidth=1.0, label='CoP y')
    ex, band = metrics['foot_edge_x_m'] * MM_PER_M, metrics['settle_band_m'] * MM_PER_M
    for v in (ex, -ex):
        ax.axhline(v, color='tab:red', linewidth=0.8, linestyle=':')
    ax.axhspan(-band, band, color='tab:green', alpha=0.12, label=f'settling band +-{band:g} mm')
    ax.set_ylabel('(c) CoP, mm')
    reach = 1.25 * max(ex, np.nanmax(np.abs(x), initial=0.0), np.nanmax(np.abs(y), initial=0.0))
    ax.set_ylim(-reach, reach)
    ax.legend(loc='upper right', fontsize=7, title=f'foot edge x +-{ex:g} mm (dotted)',
              title_fontsize=7)
    push = run.push_n
    plot_environment(axes[3], run.ground_t_s,
                     {'ground pitch (slope)': run.ground_pitch_rad,
                      'ground roll': run.ground_roll_rad},
                     run.push_t_s, {'push x': push[:, 0], 'push y': push[:, 1]},
                     '(d) slope (ground angle), rad')
    ax = axes[4]
    tt, effort, source = run.torque_source()
    if tt.size:
        names = run.joint_names
        pitch = effort[:, names.index('left_ankle_pitch')] + \
            effort[:, names.index('right_ankle_pitch')]
        roll = effort[:, names.index('left_ankle_roll')] + \
            effort[:, names.index('right_ankle_roll')]
        t, p, r = _thin(tt, pitch, roll)
        ax.plot(t, p, linewidth=1.0, label='ankle pitch (both)')
        ax.plot(t, r, linewidth=1.0, label='ankle roll (both)')
        ax.legend(loc='upper right', fontsize=7, title=source, title_fontsize=7)
    else:
        ax.text(0.5, 0.5, 'no torque data', transform=ax.transAxes, ha='center')
    ax.set_ylabel('(e) torque, N m')
    ax = axes[5]
    if run.states:
        end = tj[-1] if tj.size else run.states[-1][0]
        ts = [s[0] for s in run.states] + [max(end, run.states[-1][0])]
        levels = [STATE_LEVELS.index(s[1]) if s[1] in STATE_LEVELS else -1
                  for s in run.states]
        ax.step(ts, levels + levels[-1:], where='post', linewidth=1.2)
    else:
        ax.text(0.5, 0.5, 'no balance/state', transform=ax.transAxes, ha='center')
    ax.set_yticks(range(len(STATE_LEVELS)), STATE_LEVELS, fontsize=7)
    ax.set_ylim(-0.5, len(STATE_LEVELS) - 0.5)
    ax.set_ylabel('(f) state')
    ax.set_xlabel("time from the run's start, s")
    _markers(axes, metrics)
    axes[0].legend(loc='upper right', fontsize=7)
    for a in axes:
        a.grid(True, linewidth=0.3)
    if tj.size:
        axes[-1].set_xlim(float(tj[0]), float(tj[-1]))
    scenario = metrics.get('scenario') or 'scenario unknown'
    fig.suptitle(run.name if scenario == run.name else f'{run.name}: {scenario}', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_aligned(path: Path, aligned: Aligned, edge_x_m: float, edge_y_m: float) -> Path:
    """Write the aligned runs (thin), their mean (thick) and the 95 % band (shaded).

    Args:
        path: the PNG to write.
        aligned: the aligned set.
        edge_x_m: foot edge in x (dotted lines on the CoP x panel), m.
        edge_y_m: foot edge in y, m.

    Returns:
        path.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 6.5), sharex=True)
    tau = aligned.tau_s
    origin = ('the chosen time' if aligned.mode == 'time'
              else f'|CoP| > {aligned.threshold_m * MM_PER_M:g} mm')
    for ax, (key, label, unit, _) in zip(axes.T.ravel(), ALIGNED_SERIES, strict=True):
        # the CoP in mm as on the run plots (the CSV keeps the series' own unit)
        scale, unit = (MM_PER_M, 'mm') if unit == 'm' else (1.0, unit)
        edge = scale * (edge_x_m if key == 'cop_x_m' else edge_y_m if key == 'cop_y_m'
                        else 0.0)
        if tau.size and key in aligned.runs:
            rows = scale * np.asarray(aligned.runs[key])
            ax.fill_between(tau, scale * aligned.low[key], scale * aligned.high[key],
                            color='0.75', alpha=0.6, linewidth=0, label='95 % CI of the mean')
            for name, row in zip(aligned.names, rows, strict=True):
                ax.plot(tau, row, linewidth=0.8, alpha=0.8, label=name)
            ax.plot(tau, scale * aligned.mean[key], color='k', linewidth=1.6, label='mean')
            # the band of few runs can be far wider than the runs: show the runs' range
            if np.any(np.isfinite(rows)):
                lo = min(float(np.nanmin(rows)), -edge)
                hi = max(float(np.nanmax(rows)), edge)
                if unit == 'rad' and hi - lo < ANGLE_MIN_SPAN_RAD:
                    mid = 0.5 * (lo + hi)
                    lo, hi = mid - 0.5 * ANGLE_MIN_SPAN_RAD, mid + 0.5 * ANGLE_MIN_SPAN_RAD
                pad = 0.15 * (hi - lo) or 1e-3
                ax.set_ylim(lo - pad, hi + pad)
        else:
            ax.text(0.5, 0.5, 'no runs to align', transform=ax.transAxes, ha='center')
        if key in ('cop_x_m', 'cop_y_m'):
            for v in (edge, -edge):
                ax.axhline(v, color='tab:red', linewidth=0.8, linestyle=':')
        ax.axvline(0.0, color='0.3', linestyle='--', linewidth=0.8)
        ax.set_ylabel(f'{label}, {unit}', fontsize=8)
        ax.grid(True, linewidth=0.3)
    for ax in axes[-1]:
        ax.set_xlabel(f'time from {origin}, s')
    handles, labels = axes[0, 1].get_legend_handles_labels()
    if handles:
        axes[0, 1].legend(handles, labels, fontsize=6, loc='upper right')
    left_out = f'; left out: {", ".join(n for n, _ in aligned.excluded)}' if aligned.excluded \
        else ''
    fig.suptitle(f'{len(aligned.names)} runs aligned on {origin} (ref {aligned.ref_s:g} s); '
                 f'angles based at the ref{left_out}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
