"""Events (control switch, disturbance) and the per-run metrics of the report.

Definitions (times in s from the run's start: its first `joint_states` / `cop` sample; CoP
in m in base_footprint):

- control switch: the first supervisor transition into BALANCE from HOLD (`balance/state`).
- disturbance: `--disturbance-time` if given; else the first sample where the true ground
  (`mock/truth/ground`, roll or pitch) differs from its first value by more than
  `GROUND_CHANGE_RAD`, or the true push (`mock/truth/push`) by more than
  `PUSH_CHANGE_N`; else a time the run description names (`disturbance_time_s`,
  `slope_change_s`, ...); else unknown. Its kind (`disturbance_kind`): 'slope change'
  (from the ground), 'push' (from the push), else 'disturbance'.
- settling time: the CoP enters the band |CoP - 0| <= `band_m` (the law's reference is the
  sole centre, P_d = 0) and stays in it to the end of the record; the settling time is that
  entry time minus the disturbance time (0 if the CoP never leaves the band after the
  disturbance; None if it is outside the band at the end of the record — not settled).
  A NaN CoP (not trusted: no contact) counts as outside the band. Per axis (x, y).
- peak CoP excursion: the largest |CoP| after the disturbance (after the switch when the
  disturbance is unknown, over the whole record when both are), with its time and sign.
- final displacement: the ankle angle's mean over the last `window_s` of the record
  minus its mean over the `window_s` before the disturbance (None without a disturbance);
  the CoP's final value is its mean over the last `window_s`.
- time beyond the foot edge: the summed sample durations with |CoP x| at or beyond edge_x
  (within EDGE_TOLERANCE_M: the estimator clips the CoP to the support polygon, so a CoP
  past an edge of the polygon reads as on it), and separately |CoP y| and edge_y.
- contact losses: per foot, how many times its wrench Fz falls below `contact_force_n`
  after having been at or above it (the estimator's `min_foot_force_n`, 2 N), and the
  total time it spent below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from biped_balance.report.series import RunSeries, run_info_value, scenario_of

#: A true ground roll/pitch change larger than this marks the slope change, rad.
GROUND_CHANGE_RAD = 1e-4
#: A true push change larger than this marks the push onset, N.
PUSH_CHANGE_N = 1e-3
#: Run-description keys that may name the disturbance time (searched at any depth).
DISTURBANCE_KEYS = ('disturbance_time_s', 'slope_change_s', 'slope_change_time_s',
                    'disturbance_s', 'push_onset_s', 'onset_s')


@dataclass(frozen=True)
class MetricOptions:
    """Thresholds of the metrics (see the module docstring).

    Attributes:
        settle_band_m: half-width of the CoP settling band, m.
        foot_edge_x_m: |CoP x| beyond this is past the toe/heel edge, m (None: from the
            run description, else DEFAULT_FOOT_EDGE_X_M).
        foot_edge_y_m: |CoP y| beyond this is past the outer foot edge, m (None: likewise).
        contact_force_n: a foot is in contact while its Fz >= this, N.
        window_s: averaging window of the final (and pre-disturbance) values, s.
        disturbance_time_s: the user's disturbance time (None: found from the bag).
    """

    settle_band_m: float = 0.005
    foot_edge_x_m: float | None = None
    foot_edge_y_m: float | None = None
    contact_force_n: float = 2.0
    window_s: float = 0.5
    disturbance_time_s: float | None = None


#: The paper's CoP limit (Sec. 4.3/4.4: +-0.06 m, ankle joint to the foot end).
DEFAULT_FOOT_EDGE_X_M = 0.06
#: Outer edge of the two feet in y with the mock's defaults (sole 0.075 + cell 0.04), m.
DEFAULT_FOOT_EDGE_Y_M = 0.115


def control_switch_s(states: list[tuple[float, str, str]]) -> float | None:
    """Time of the first HOLD -> BALANCE transition (None if there is none)."""
    previous = ''
    for t, state, _ in states:
        if state == 'balance' and previous == 'hold':
            return t
        previous = state
    return None


def first_change_s(t: np.ndarray, values: np.ndarray, tolerance: float) -> float | None:
    """Time of the first sample whose value differs from the first one by > tolerance.

    Args:
        t: sample times (n,).
        values: (n,) or (n, k) samples (any column counts).
        tolerance: the change that counts.
    """
    if t.size < 2:
        return None
    v = values.reshape(t.size, -1)
    changed = np.any(np.abs(v - v[0]) > tolerance, axis=1)
    hits = np.flatnonzero(changed)
    return float(t[hits[0]]) if hits.size else None


def disturbance_s(run: RunSeries, override_s: float | None = None) -> tuple[float | None, str]:
    """The disturbance time of a run and where it came from.

    Returns:
        (time or None, source): source is 'option', 'mock/truth/ground',
        'mock/truth/push', 'run_info' or 'unknown'.
    """
    if override_s is not None:
        return override_s, 'option'
    candidates = []
    if run.ground_t_s.size:
        t = first_change_s(run.ground_t_s,
                           np.column_stack([run.ground_roll_rad, run.ground_pitch_rad]),
                           GROUND_CHANGE_RAD)
        if t is not None:
            candidates.append((t, 'mock/truth/ground'))
    if run.push_t_s.size:
        t = first_change_s(run.push_t_s, run.push_n, PUSH_CHANGE_N)
        if t is not None:
            candidates.append((t, 'mock/truth/push'))
    if candidates:
        return min(candidates)
    value = run_info_value(run.run_info, *DISTURBANCE_KEYS)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value) - run.time_origin_s if value >= 1e8 else float(value), 'run_info'
    return None, 'unknown'


#: What kind of disturbance each source of `disturbance_s` marks.
DISTURBANCE_KINDS = {'mock/truth/ground': 'slope change', 'mock/truth/push': 'push'}


def disturbance_kind(source: str) -> str:
    """The kind of the disturbance found from `source`.

    'slope change' (the true ground changed), 'push' (the true push did), else
    'disturbance' (a time given by the option or the run description).
    """
    return DISTURBANCE_KINDS.get(source, 'disturbance')


def foot_edges_m(run: RunSeries, options: MetricOptions) -> tuple[float, float, str]:
    """(edge x, edge y, source) of the CoP limits: the option, the run description, or default.

    The run description is searched for `foot_edge_x_m` / `foot_edge_y_m`, else a
    `foot_half_length_m` under a 'sagittal' / 'frontal' key.
    """
    info = run.run_info
    ex, ey = options.foot_edge_x_m, options.foot_edge_y_m
    sources = []
    for axis, plane, given in (('x', 'sagittal', ex), ('y', 'frontal', ey)):
        if given is not None:
            sources.append('option')
            continue
        value = run_info_value(info, f'foot_edge_{axis}_m')
        if value is None:
            value = _value_under(info, plane, 'foot_half_length_m')
        if isinstance(value, (int, float)) and value > 0:
            sources.append('run_info')
            if axis == 'x':
                ex = float(value)
            else:
                ey = float(value)
        else:
            sources.append('default')
    ex = DEFAULT_FOOT_EDGE_X_M if ex is None else ex
    ey = DEFAULT_FOOT_EDGE_Y_M if ey is None else ey
    return ex, ey, '/'.join(sources)


def _value_under(obj: Any, parent: str, key: str) -> Any:
    """The first `key` inside any object stored under `parent`, at any depth (None if none)."""
    if isinstance(obj, dict):
        inner = obj.get(parent)
        if isinstance(inner, dict) and key in inner:
            return inner[key]
        for value in obj.values():
            found = _value_under(value, parent, key)
            if found is not None:
                return found
    return None


def sample_durations_s(t: np.ndarray) -> np.ndarray:
    """Duration each sample stands for: the gap to the next one (the median gap last)."""
    if t.size == 0:
        return np.empty(0)
    if t.size == 1:
        return np.zeros(1)
    gaps = np.diff(t)
    return np.append(gaps, np.median(gaps))


def settling_time_s(t: np.ndarray, x: np.ndarray, start_s: float, band: float,
                    target: float = 0.0) -> float | None:
    """Settling time after `start_s` into |x - target| <= band (see the module docstring).

    Returns:
        Seconds from `start_s` to the entry into the band for good; 0 if x never leaves it
        after `start_s`; None if x is outside it at the end (or there are no samples).
    """
    after = t >= start_s
    if not np.any(after):
        return None
    ta, xa = t[after], x[after]
    outside = ~(np.abs(xa - target) <= band)       # NaN -> outside
    if not np.any(outside):
        return 0.0
    last = int(np.flatnonzero(outside)[-1])
    if last == ta.size - 1:
        return None
    return float(ta[last + 1] - start_s)


def peak_excursion(t: np.ndarray, x: np.ndarray, start_s: float) -> tuple[float, float] | None:
    """(signed value, time) of the largest |x| at t >= start_s (None: no finite sample)."""
    mask = (t >= start_s) & np.isfinite(x)
    if not np.any(mask):
        return None
    idx = np.flatnonzero(mask)
    k = idx[int(np.argmax(np.abs(x[idx])))]
    return float(x[k]), float(t[k])


def window_mean(t: np.ndarray, x: np.ndarray, start_s: float, end_s: float) -> float | None:
    """Mean of the finite samples with start_s <= t < end_s (None if there are none)."""
    mask = (t >= start_s) & (t < end_s) & np.isfinite(x)
    return float(np.mean(x[mask])) if np.any(mask) else None


#: |CoP| within this of the edge counts as at the edge, m: the CoP estimator clips the CoP
#: to the support polygon, so a CoP beyond an edge on the polygon reads as on it.
EDGE_TOLERANCE_M = 1e-6


def time_beyond_s(t: np.ndarray, x: np.ndarray, edge: float) -> float:
    """Summed sample durations with |x| >= edge - EDGE_TOLERANCE_M (NaN: not counted)."""
    beyond = np.abs(x) >= edge - EDGE_TOLERANCE_M
    return float(np.sum(sample_durations_s(t)[beyond]))


def contact_losses(t: np.ndarray, fz: np.ndarray, threshold_n: float) -> tuple[int, float]:
    """(losses, time without contact) of one foot (see the module docstring)."""
    if t.size == 0:
        return 0, 0.0
    contact = fz >= threshold_n                      # NaN -> no contact
    lost = int(np.count_nonzero(contact[:-1] & ~contact[1:]))
    seen = np.flatnonzero(contact)
    if seen.size == 0:
        return 0, float(np.sum(sample_durations_s(t)))
    off = ~contact
    off[:seen[0]] = False                            # not yet standing: not a loss
    return lost, float(np.sum(sample_durations_s(t)[off]))


def outcome(run: RunSeries) -> str:
    """'balance' / 'fault: reason' / ... : the last supervisor state, or 'unknown'.

    From `balance/state`; without it, the last state `/diagnostics` reported (marked so).
    """
    if run.states:
        _, state, reason = run.states[-1]
        text = f'{state}: {reason}' if state in ('fault', 'estop') and reason else state
    elif run.diagnostics_state is not None:
        _, state, reason = run.diagnostics_state
        text = f'{state}: {reason}' if state in ('fault', 'estop') and reason else state
        text += ' (from /diagnostics)'
    else:
        text = 'unknown (no balance/state)'
    return f'{text} (cut short)' if run.truncated else text


def run_metrics(run: RunSeries, options: MetricOptions) -> dict[str, Any]:
    """All metrics of one run, as a flat JSON-ready dict (None: unknown)."""
    switch = control_switch_s(run.states)
    dist, dist_source = disturbance_s(run, options.disturbance_time_s)
    edge_x, edge_y, edge_source = foot_edges_m(run, options)
    t_cop, cx, cy = run.cop_t_s, run.cop_x_m, run.cop_y_m
    peak_from, peak_window = ((dist, 'after the disturbance') if dist is not None else
                              (switch, 'after the control switch') if switch is not None else
                              (-math.inf, 'whole record'))
    end = float(run.joint_t_s[-1]) if run.joint_t_s.size else math.nan
    out: dict[str, Any] = {
        'bag': str(run.path), 'name': run.name,
        'scenario': scenario_of(run.run_info),
        'duration_s': run.duration_s(), 'messages': run.message_count,
        'truncated': run.truncated, 'outcome': outcome(run),
        'control_switch_s': switch, 'disturbance_s': dist, 'disturbance_source': dist_source,
        'disturbance_kind': disturbance_kind(dist_source),
        'settle_band_m': options.settle_band_m,
        'foot_edge_x_m': edge_x, 'foot_edge_y_m': edge_y, 'foot_edge_source': edge_source,
        'peak_window': peak_window,
    }
    for axis, x in (('x', cx), ('y', cy)):
        out[f'settling_time_{axis}_s'] = (settling_time_s(t_cop, x, dist, options.settle_band_m)
                                          if dist is not None else None)
        peak = peak_excursion(t_cop, x, peak_from)
        out[f'peak_cop_{axis}_m'] = peak[0] if peak else None
        out[f'peak_cop_{axis}_t_s'] = peak[1] if peak else None
        out[f'final_cop_{axis}_m'] = window_mean(t_cop, x, end - options.window_s, math.inf)
    out['time_beyond_edge_x_s'] = time_beyond_s(t_cop, cx, edge_x)
    out['time_beyond_edge_y_s'] = time_beyond_s(t_cop, cy, edge_y)
    out['exceeded_foot_edge'] = bool(out['time_beyond_edge_x_s'] > 0.0
                                     or out['time_beyond_edge_y_s'] > 0.0)
    for plane, angle in (('pitch', run.ankle_pitch_rad()), ('roll', run.ankle_roll_rad())):
        tj = run.joint_t_s
        final = window_mean(tj, angle, end - options.window_s, math.inf)
        before = (window_mean(tj, angle, dist - options.window_s, dist)
                  if dist is not None else None)
        out[f'final_ankle_{plane}_rad'] = final
        out[f'ankle_{plane}_displacement_rad'] = (final - before if final is not None
                                                  and before is not None else None)
    total_losses = 0
    for foot in ('left', 'right'):
        if foot in run.foot_t_s:
            n, off = contact_losses(run.foot_t_s[foot], run.foot_force_z_n[foot],
                                    options.contact_force_n)
            out[f'contact_losses_{foot}'] = n
            out[f'time_without_contact_{foot}_s'] = off
            total_losses += n
        else:
            out[f'contact_losses_{foot}'] = None
            out[f'time_without_contact_{foot}_s'] = None
    out['contact_losses'] = (total_losses if any(f in run.foot_t_s for f in ('left', 'right'))
                             else None)
    out['cop_invalid_s'] = float(np.sum(sample_durations_s(t_cop)[~np.isfinite(cx)]))
    out.update(margin_metrics(run))
    return out


def margin_metrics(run: RunSeries) -> dict[str, Any]:
    """The stability margin's figures (`balance/margin`; None without the topic).

    Per plane the smallest CoP distance to the edge and torque headroom; the samples with a
    tip warning (either plane), the first one's time and the FAULT that followed it.
    """
    out: dict[str, Any] = {'margin_samples': int(run.margin_t_s.size) or None}
    m = run.margin
    for j, plane in enumerate(('sagittal', 'frontal')):
        for k, name in ((0, 'min_edge_distance_m'), (1, 'min_headroom_nm')):
            col = m[:, 4 * j + k] if m.size else np.empty(0)
            col = col[np.isfinite(col)]
            out[f'margin_{plane}_{name}'] = float(col.min()) if col.size else None
    if not m.size:
        out.update(margin_warning_samples=None, margin_first_warning_s=None,
                   margin_warning_lead_s=None)
        return out
    warn = (m[:, 3] > 0.5) | (m[:, 7] > 0.5)
    out['margin_warning_samples'] = int(warn.sum())
    first = float(run.margin_t_s[warn][0]) if warn.any() else None
    out['margin_first_warning_s'] = first
    fault = next((t for t, state, _ in run.states if state == 'fault'), None)
    out['margin_warning_lead_s'] = (fault - first if fault is not None and first is not None
                                    and first <= fault else None)
    return out
