"""PNG figures of the report: per-run time courses (Figs. 11-13 style), aligned runs (Fig. 14)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.report.align import ALIGNED_SERIES, Aligned
from biped_balance.report.series import RunSeries

#: Supervisor states on the state axis, bottom to top.
STATE_LEVELS = ('init', 'hold', 'balance', 'fault', 'estop')

#: At most this many points per plotted line (every k-th sample beyond it).
MAX_POINTS = 20000


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _thin(t: np.ndarray, *values: np.ndarray) -> tuple[np.ndarray, ...]:
    step = max(1, -(-t.size // MAX_POINTS))
    return (t[::step], *(v[::step] for v in values))


def _markers(axes: Any, metrics: dict[str, Any]) -> None:
    for key, label, style in (('control_switch_s', 'control switch', '--'),
                              ('disturbance_s', 'disturbance', '-.')):
        t = metrics.get(key)
        if t is None:
            continue
        for i, ax in enumerate(axes):
            ax.axvline(t, color='0.3', linestyle=style, linewidth=0.9,
                       label=label if i == 0 else None)


def plot_run(path: Path, run: RunSeries, metrics: dict[str, Any]) -> Path:
    """Write the time courses of one run: ankle pitch, ankle roll, CoP, torques, state.

    Broken vertical lines mark the control switch (HOLD -> BALANCE) and the disturbance.

    Args:
        path: the PNG to write.
        run: the run's series.
        metrics: its `run_metrics` (markers, foot edges, settling band).

    Returns:
        path.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(8.0, 10.5), sharex=True,
                             gridspec_kw={'height_ratios': [1, 1, 1.2, 1, 0.6]})
    tj = run.joint_t_s
    for ax, joints, title in ((axes[0], ('left_ankle_pitch', 'right_ankle_pitch'),
                               '(a) ankle pitch, rad'),
                              (axes[1], ('left_ankle_roll', 'right_ankle_roll'),
                               '(b) ankle roll, rad')):
        for joint in joints:
            t, v = _thin(tj, run.joint(joint))
            ax.plot(t, v, linewidth=1.0, label=joint.split('_', 1)[0])
        ax.set_ylabel(title)
        ax.legend(loc='upper right', fontsize=7)
    ax = axes[2]
    t, x, y = _thin(run.cop_t_s, run.cop_x_m, run.cop_y_m)
    ax.plot(t, x, linewidth=1.0, label='CoP x')
    ax.plot(t, y, linewidth=1.0, label='CoP y')
    ex, band = metrics['foot_edge_x_m'], metrics['settle_band_m']
    for v in (ex, -ex):
        ax.axhline(v, color='tab:red', linewidth=0.8, linestyle=':')
    ax.axhspan(-band, band, color='tab:green', alpha=0.12, label=f'settling band +-{band:g} m')
    ax.set_ylabel('(c) CoP, m')
    ax.set_ylim(-1.25 * max(ex, np.nanmax(np.abs(x), initial=0.0)),
                1.25 * max(ex, np.nanmax(np.abs(x), initial=0.0)))
    ax.legend(loc='upper right', fontsize=7, title=f'foot edge x +-{ex:g} m (dotted)',
              title_fontsize=7)
    ax = axes[3]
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
    ax.set_ylabel('(d) torque, N m')
    ax = axes[4]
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
    ax.set_ylabel('(e) state')
    ax.set_xlabel('time, s')
    _markers(axes, metrics)
    axes[0].legend(loc='upper right', fontsize=7)
    for a in axes:
        a.grid(True, linewidth=0.3)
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
              else f'|CoP| > {aligned.threshold_m:g} m')
    for ax, (key, label, unit, _) in zip(axes.T.ravel(), ALIGNED_SERIES, strict=True):
        if tau.size and key in aligned.runs:
            rows = aligned.runs[key]
            ax.fill_between(tau, aligned.low[key], aligned.high[key], color='0.75', alpha=0.6,
                            linewidth=0, label='95 % CI of the mean')
            for name, row in zip(aligned.names, rows, strict=True):
                ax.plot(tau, row, linewidth=0.8, alpha=0.8, label=name)
            ax.plot(tau, aligned.mean[key], color='k', linewidth=1.6, label='mean')
            # the band of few runs can be far wider than the runs: show the runs' range
            edge = edge_x_m if key == 'cop_x_m' else edge_y_m if key == 'cop_y_m' else 0.0
            if np.any(np.isfinite(rows)):
                lo = min(float(np.nanmin(rows)), -edge)
                hi = max(float(np.nanmax(rows)), edge)
                pad = 0.15 * (hi - lo) or 1e-3
                ax.set_ylim(lo - pad, hi + pad)
        else:
            ax.text(0.5, 0.5, 'no runs to align', transform=ax.transAxes, ha='center')
        if key == 'cop_x_m':
            for v in (edge_x_m, -edge_x_m):
                ax.axhline(v, color='tab:red', linewidth=0.8, linestyle=':')
        if key == 'cop_y_m':
            for v in (edge_y_m, -edge_y_m):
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
