"""What a lockstep run produced: its `RunResult` and JSON summary (CoP, angles, states, costs)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.lockstep.columns import COL, STAGES
from biped_balance.lockstep.scenarios import RunSpec


def _f(x: Any) -> float | None:
    """A finite float, or None (JSON null) for NaN / inf."""
    x = float(x)
    return x if math.isfinite(x) else None


def _max_abs(a: np.ndarray) -> float | None:
    finite = a[np.isfinite(a)]
    return _f(np.max(np.abs(finite))) if finite.size else None


def summarize(spec: RunSpec, series: np.ndarray, transitions: Sequence[tuple[float, str, str]],
              stage_ns: Mapping[str, int], ticks: int, wall_s: float) -> dict[str, Any]:
    """The run's summary (every number finite or None).

    Keys: run, duration_s (simulated), final_cop_x, final_cop_y (m, the estimate; the
    mean of the last 100 ms), final_ankle_pitch, final_ankle_roll (rad, the bridge's
    left ankle), max_abs_cop_x, max_abs_cop_y (m, after the control switch),
    contact_lost (a foot left the ground flat in the mock), fault (None or the first
    FAULT/ESTOP reason), states (the supervisor's timeline), final_state,
    stage_us_per_tick, realtime_factor (simulated s per wall s), notes (why a value is
    null).
    """
    out: dict[str, Any] = {'run': spec.name, 'duration_s': ticks * 1e-3}
    n = series.shape[0]
    notes = []
    if n:
        tail = series[max(0, n - 100):]
        t = series[:, COL['t_s']]
        switch = next((tt for tt, s, _ in transitions if s == 'balance'), None)
        after = series[t >= switch] if switch is not None else series[:0]
        for key, col in (('final_cop_x', 'cop_x_m'), ('final_cop_y', 'cop_y_m')):
            vals = tail[:, COL[col]]
            vals = vals[np.isfinite(vals)]
            out[key] = _f(vals.mean()) if vals.size else None
            if out[key] is None:
                notes.append(f'{key}: no trusted CoP in the last 100 ms')
        out['final_ankle_pitch'] = _f(series[-1, COL['q_left_ankle_pitch']])
        out['final_ankle_roll'] = _f(series[-1, COL['q_left_ankle_roll']])
        out['max_abs_cop_x'] = _max_abs(after[:, COL['cop_x_m']]) if after.size else None
        out['max_abs_cop_y'] = _max_abs(after[:, COL['cop_y_m']]) if after.size else None
        if not after.size:
            notes.append('max_abs_cop_*: the balance law never ran')
        out['contact_lost'] = bool(np.any(series[:, COL['contact_flat']] < 0.5))
        out['final_true_ankle_pitch'] = _f(series[-1, COL['true_ankle_pitch_rad']])
        out['final_true_ankle_roll'] = _f(series[-1, COL['true_ankle_roll_rad']])
    else:
        for key in ('final_cop_x', 'final_cop_y', 'final_ankle_pitch', 'final_ankle_roll',
                    'max_abs_cop_x', 'max_abs_cop_y'):
            out[key] = None
        out['contact_lost'] = False
        notes.append('no tick ran')
    faults = [(tt, s, r) for tt, s, r in transitions if s in ('fault', 'estop')]
    out['fault'] = faults[0][2] or faults[0][1] if faults else None
    out['states'] = [{'t': _f(tt), 'state': s, 'reason': r} for tt, s, r in transitions]
    out['final_state'] = transitions[-1][1] if transitions else 'init'
    per = max(1, ticks)
    out['stage_us_per_tick'] = {s: _f(stage_ns.get(s, 0) / per * 1e-3) for s in STAGES}
    out['realtime_factor'] = _f(ticks * 1e-3 / wall_s) if wall_s and wall_s > 0 else None
    out['disturbance_s'] = spec.disturbance_time_s()
    out['notes'] = notes
    return out


@dataclass
class RunResult:
    """What a run produced.

    Attributes:
        spec: the run.
        series: one row per tick, columns `COLUMNS` (`column(name)`).
        transitions: the supervisor's (t, state, reason) timeline.
        summary: the JSON summary (see `summarize`).
        bag: the bag directory (None without --bag).
        run_info: the run description written to the bag.
        interrupted: the run was stopped by Ctrl-C.
    """

    spec: RunSpec
    series: np.ndarray
    transitions: list[tuple[float, str, str]]
    summary: dict[str, Any]
    bag: Path | None
    run_info: dict[str, Any]
    interrupted: bool = False

    @property
    def survived(self) -> bool:
        """The robot stood through the run: no fault, and it ended balancing."""
        return self.summary['fault'] is None and self.summary['final_state'] == 'balance'

    def column(self, name: str) -> np.ndarray:
        """One column of the series."""
        return self.series[:, COL[name]]
