"""The report's CSV files: one run's series and the runs aligned on the paper's time axis."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from biped_balance.report.align import (
    ALIGNED_SERIES,
    Aligned,
    resample,
)
from biped_balance.report.csvtext import write_csv
from biped_balance.report.plots import STATE_LEVELS
from biped_balance.report.series import (
    RunSeries,
)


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
