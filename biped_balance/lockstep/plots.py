"""PNG time courses of a lockstep run in the style of the paper's Figs. 11-13."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.lockstep.columns import STATE_CODES

#: The line panels: (column, label) per curve, and their y labels (the CoP in mm).
_PANELS = (
    (('q_left_ankle_pitch', 'ankle pitch (sagittal)'),
     ('q_left_ankle_roll', 'ankle roll (frontal)')),
    (('cop_x_m', 'CoP x (anterior-posterior)'), ('cop_y_m', 'CoP y (lateral)')),
    (('sagittal_torque_nm', 'sagittal tau (both ankles)'),
     ('frontal_torque_nm', 'frontal tau (both ankles)')),
)
_PANELS_Y = ('(a) ankle angle [rad]', '(b) CoP [mm]', '(d) torque [N m]')


def disturbance_kind(result: Any) -> str:
    """'slope change' or 'push': which of the run's ground and push profiles changes first."""
    from biped_balance.report.metrics import GROUND_CHANGE_RAD, PUSH_CHANGE_N, first_change_s

    t = result.column('t_s')
    ground = first_change_s(t, np.column_stack([result.column('ground_pitch_rad'),
                                                result.column('ground_roll_rad')]),
                            GROUND_CHANGE_RAD)
    push = first_change_s(t, np.column_stack([result.column('push_x_n'),
                                              result.column('push_y_n')]), PUSH_CHANGE_N)
    if push is not None and (ground is None or push < ground):
        return 'push'
    return 'slope change' if ground is not None else 'disturbance'


def _events(result: Any) -> list[tuple[float, str, str]]:
    """(time, label, line style) of the control switch, the disturbance and any fault."""
    out = []
    switch = next((t for t, s, _ in result.transitions if s == 'balance'), None)
    if switch is not None:
        out.append((switch, 'control switch (HOLD -> BALANCE)', '--'))
    dist = result.spec.disturbance_time_s()
    if dist is not None and dist <= result.summary['duration_s']:
        out.append((dist, disturbance_kind(result), ':'))
    fault = next(((t, s) for t, s, _ in result.transitions if s in ('fault', 'estop')), None)
    if fault is not None:
        out.append((fault[0], fault[1].upper(), '-.'))
    return out


def plot_run(result: Any, path: str | Path) -> Path:
    """Write the run's time courses as a PNG (matplotlib, Agg backend).

    Panels: (a) ankle pitch and roll (the bridge's left ankle, rad, at least
    `ANGLE_MIN_SPAN_RAD` tall), (b) CoP x and y in base_footprint (the estimate, mm),
    (c) the slope (the mock's true ground pitch and roll, rad) and the push on the body
    (N, right axis), (d) plane torques tau (paper sign, N·m), (e) the supervisor state;
    vertical lines at the control switch, the slope change or push, and a fault.

    Returns:
        The file written.
    """
    import matplotlib

    from biped_balance.report.plots import (
        ANGLE_MIN_SPAN_RAD,
        MM_PER_M,
        plot_environment,
        set_min_span,
    )

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    path = Path(path)
    t = result.column('t_s')
    fig, axes = plt.subplots(5, 1, figsize=(9, 12), sharex=True,
                             gridspec_kw={'height_ratios': [3, 3, 2, 3, 1.4]})
    line_axes = (axes[0], axes[1], axes[3])
    for ax, ylabel, scale, curves in zip(line_axes, _PANELS_Y, (1.0, MM_PER_M, 1.0), _PANELS,
                                         strict=True):
        for column, label in curves:
            ax.plot(t, scale * result.column(column), label=label)
        if column.startswith('cop'):
            ax.axhspan(-5, 5, color='0.9', zorder=0, label='+-5 mm')
        if column.startswith('q_'):
            set_min_span(ax, [result.column(c) for c, _ in curves], ANGLE_MIN_SPAN_RAD)
        ax.set_ylabel(ylabel)
        ax.legend(loc='best', fontsize=8)
    plot_environment(axes[2], t, {'ground pitch (slope)': result.column('ground_pitch_rad'),
                                  'ground roll': result.column('ground_roll_rad')},
                     t, {'push x': result.column('push_x_n'),
                         'push y': result.column('push_y_n')}, '(c) slope [rad]')
    ax = axes[4]
    ax.step(t, result.column('state'), where='post', color='k')
    ax.set_yticks(list(STATE_CODES.values()), [s.upper() for s in STATE_CODES])
    ax.set_ylim(-0.5, max(STATE_CODES.values()) + 0.5)
    ax.set_ylabel('(e) state')
    ax.set_xlabel('time from the run\'s start [s]')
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
