"""PNG time courses of a lockstep run in the style of the paper's Figs. 11-13."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.lockstep.runner import STATE_CODES


def _events(result: Any) -> list[tuple[float, str, str]]:
    """(time, label, line style) of the control switch, the disturbance and any fault."""
    out = []
    switch = next((t for t, s, _ in result.transitions if s == 'balance'), None)
    if switch is not None:
        out.append((switch, 'control switch (HOLD -> BALANCE)', '--'))
    dist = result.spec.disturbance_time_s()
    if dist is not None and dist <= result.summary['duration_s']:
        out.append((dist, 'disturbance starts', ':'))
    fault = next(((t, s) for t, s, _ in result.transitions if s in ('fault', 'estop')), None)
    if fault is not None:
        out.append((fault[0], fault[1].upper(), '-.'))
    return out


def plot_run(result: Any, path: str | Path) -> Path:
    """Write the run's time courses as a PNG (matplotlib, Agg backend).

    Panels: (a) ankle pitch and roll (the bridge's left ankle, rad), (b) CoP x and y in
    base_footprint (the estimate, mm), (c) plane torques tau (paper sign, N·m), (d) the
    supervisor state; vertical lines at the control switch, the disturbance and a fault.

    Returns:
        The file written.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    path = Path(path)
    t = result.column('t_s')
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True,
                             gridspec_kw={'height_ratios': [3, 3, 3, 1.4]})
    ax = axes[0]
    ax.plot(t, result.column('q_left_ankle_pitch'), label='ankle pitch (sagittal)')
    ax.plot(t, result.column('q_left_ankle_roll'), label='ankle roll (frontal)')
    ax.set_ylabel('(a) ankle angle [rad]')
    ax.legend(loc='best', fontsize=8)
    ax = axes[1]
    ax.plot(t, 1e3 * result.column('cop_x_m'), label='CoP x (anterior-posterior)')
    ax.plot(t, 1e3 * result.column('cop_y_m'), label='CoP y (lateral)')
    ax.axhspan(-5, 5, color='0.9', zorder=0, label='+-5 mm')
    ax.set_ylabel('(b) CoP [mm]')
    ax.legend(loc='best', fontsize=8)
    ax = axes[2]
    ax.plot(t, result.column('sagittal_torque_nm'), label='sagittal tau (both ankles)')
    ax.plot(t, result.column('frontal_torque_nm'), label='frontal tau (both ankles)')
    ax.set_ylabel('(c) torque [N m]')
    ax.legend(loc='best', fontsize=8)
    ax = axes[3]
    ax.step(t, result.column('state'), where='post', color='k')
    ax.set_yticks(list(STATE_CODES.values()), [s.upper() for s in STATE_CODES])
    ax.set_ylim(-0.5, max(STATE_CODES.values()) + 0.5)
    ax.set_ylabel('(d) state')
    ax.set_xlabel('time [s]')
    for when, label, style in _events(result):
        for i, a in enumerate(axes):
            a.axvline(when, color='0.3', linestyle=style, linewidth=1.0,
                      label=label if i == 0 else None)
    axes[0].legend(loc='best', fontsize=8)
    for a in axes:
        a.grid(True, alpha=0.3)
    if t.size:
        axes[-1].set_xlim(float(np.min(t)), float(np.max(t)))
    desc = result.spec.description or result.spec.name
    fig.suptitle(f'{result.spec.name}: {desc}', fontsize=9, wrap=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
