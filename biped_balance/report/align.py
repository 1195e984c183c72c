"""Realignment of several runs of one experiment and their mean with a 95 % band (Fig. 14).

The paper (Sec. 4.4) realigns five runs "to base the value at 9.5 s, right before the slope
change, as well as the instant in which the magnitude of the CoP response exceeds 0.05 m"
and plots their mean with "the shaded 95 % confident area". Here:

- **time alignment**: every run's time axis is shifted so the chosen time `ref_s`
  (common to all runs, in each run's own time) is 0;
- **threshold alignment**: every run's time axis is shifted so the first instant at or
  after `ref_s` where |CoP| = sqrt(x^2 + y^2) exceeds `threshold_m` is 0 (runs that never
  exceed it are left out and listed);
- in both, the ankle angles are based at `ref_s` (their value there, linearly
  interpolated, is subtracted: the initial posture differs between runs); the CoP is kept
  as measured (its reference is the sole centre and the foot edge applies to it);
- the runs are resampled (linear interpolation, NaN outside a run or next to a NaN sample)
  on a common grid of step `step_s` over the span every run covers;
- at each grid point with n >= 2 finite values: mean m, sample standard deviation s
  (n - 1 in the denominator), and the two-sided 95 % confidence interval of the mean,
  m +- t_{0.975, n-1} s / sqrt(n), with Student's t quantile for n - 1 degrees of freedom.
  With fewer than 2 values the band is NaN;
- runs that fell are never averaged with runs that survived (`align_by_outcome`): the runs
  are grouped by outcome (kept balance / fell or faulted / unknown) and each group is
  aligned on its own, the other groups' runs listed as left out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

#: The series aligned, in CSV and figure order: (key, label, unit, based at ref_s).
ALIGNED_SERIES: tuple[tuple[str, str, str, bool], ...] = (
    ('ankle_pitch_rad', 'ankle pitch - value at ref', 'rad', True),
    ('cop_x_m', 'CoP x', 'm', False),
    ('ankle_roll_rad', 'ankle roll - value at ref', 'rad', True),
    ('cop_y_m', 'CoP y', 'm', False),
)

#: Grid points this close outside a record still take its end value (float rounding), s.
_EDGE_S = 1e-9

#: Confidence level of the band.
CONFIDENCE = 0.95

#: Outcome groups, in report order: kept balance, outcome unknown, fell or faulted.
OUTCOME_GROUPS: tuple[str, ...] = ('survived', 'unknown', 'fell')

#: How each group is named in the left-out reasons and the report.
GROUP_TEXT: dict[str, str] = {'survived': 'kept balance', 'unknown': 'outcome unknown',
                              'fell': 'fell or faulted'}


@dataclass
class AlignInput:
    """One run's series for the alignment.

    Attributes:
        name: run label.
        joint_t_s: times of the ankle angles, s (sorted).
        ankle_pitch_rad, ankle_roll_rad: the angles.
        cop_t_s: times of the CoP, s (sorted).
        cop_x_m, cop_y_m: the CoP.
    """

    name: str
    joint_t_s: np.ndarray
    ankle_pitch_rad: np.ndarray
    ankle_roll_rad: np.ndarray
    cop_t_s: np.ndarray
    cop_x_m: np.ndarray
    cop_y_m: np.ndarray

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, values) of an ALIGNED_SERIES key."""
        if key.startswith('cop'):
            return self.cop_t_s, getattr(self, key)
        return self.joint_t_s, getattr(self, key)


@dataclass
class Aligned:
    """The runs on a common grid, with mean and band per series.

    Attributes:
        mode: 'time' or 'threshold'.
        ref_s: the chosen time (each run's own clock).
        threshold_m: the |CoP| threshold (threshold mode).
        tau_s: the common grid, s (0 = each run's origin).
        names: the runs used, in order.
        origins_s: each used run's origin in its own time.
        excluded: runs left out, with the reason.
        runs: key -> (n_runs, n_grid) values.
        mean, low, high: key -> (n_grid,) mean and band edges; count: finite runs per point.
    """

    mode: str
    ref_s: float
    threshold_m: float | None
    tau_s: np.ndarray
    names: list[str]
    origins_s: list[float]
    excluded: list[tuple[str, str]] = field(default_factory=list)
    runs: dict[str, np.ndarray] = field(default_factory=dict)
    mean: dict[str, np.ndarray] = field(default_factory=dict)
    low: dict[str, np.ndarray] = field(default_factory=dict)
    high: dict[str, np.ndarray] = field(default_factory=dict)
    count: dict[str, np.ndarray] = field(default_factory=dict)


def resample(t: np.ndarray, v: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of (t, v) at `grid`; NaN outside [t0, tn] or next to a NaN."""
    out = np.full(grid.shape, np.nan)
    if t.size == 0:
        return out
    if t.size == 1:
        out[grid == t[0]] = v[0]
        return out
    inside = (grid >= t[0] - _EDGE_S) & (grid <= t[-1] + _EDGE_S)
    g = grid[inside]
    i = np.clip(np.searchsorted(t, g, side='right') - 1, 0, t.size - 2)
    span = t[i + 1] - t[i]
    with np.errstate(invalid='ignore', divide='ignore'):
        w = np.clip(np.where(span > 0, (g - t[i]) / span, 0.0), 0.0, 1.0)
    with np.errstate(invalid='ignore'):
        blend = v[i] * (1.0 - w) + v[i + 1] * w
    # On a sample the value is that sample's, even next to a NaN one.
    out[inside] = np.where(w == 0.0, v[i], np.where(w == 1.0, v[i + 1], blend))
    return out


def value_at(t: np.ndarray, v: np.ndarray, at_s: float) -> float:
    """Linearly interpolated value at `at_s` (NaN outside the record)."""
    return float(resample(t, v, np.array([at_s]))[0])


def threshold_crossing_s(t: np.ndarray, x: np.ndarray, y: np.ndarray, ref_s: float,
                         threshold_m: float) -> float | None:
    """First t >= ref_s with sqrt(x^2 + y^2) > threshold_m (None if never)."""
    mag = np.hypot(x, y)
    hits = np.flatnonzero((t >= ref_s) & (mag > threshold_m))
    return float(t[hits[0]]) if hits.size else None


def mean_band(values: np.ndarray, confidence: float = CONFIDENCE
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean and two-sided confidence band of the mean over runs (axis 0), per grid point.

    Args:
        values: (n_runs, n_grid), NaN where a run has no value.
        confidence: e.g. 0.95.

    Returns:
        (mean, low, high, count): NaN mean where no run has a value, NaN band where fewer
        than 2 have; low/high = mean -+ t_{(1+c)/2, n-1} * s / sqrt(n).
    """
    finite = np.isfinite(values)
    n = finite.sum(axis=0)
    filled = np.where(finite, values, 0.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        mean = filled.sum(axis=0) / n
        dev = np.where(finite, values - mean, 0.0)
        var = (dev ** 2).sum(axis=0) / (n - 1)
        q = stats.t.ppf(0.5 + confidence / 2.0, np.maximum(n - 1, 1))
        half = q * np.sqrt(var) / np.sqrt(n)
    mean = np.where(n > 0, mean, np.nan)
    half = np.where(n >= 2, half, np.nan)
    return mean, mean - half, mean + half, n


def align(runs: Sequence[AlignInput], mode: str, ref_s: float, step_s: float,
          threshold_m: float | None = None) -> Aligned:
    """Realign runs (see the module docstring) and compute their mean and 95 % band.

    Args:
        runs: the runs.
        mode: 'time' or 'threshold'.
        ref_s: the chosen time.
        step_s: grid step, s (> 0).
        threshold_m: |CoP| threshold for mode 'threshold'.

    Returns:
        The aligned set (an empty grid when no run is usable or they do not overlap).

    Raises:
        ValueError: an unknown mode, a step <= 0, or threshold mode without threshold.
    """
    if mode not in ('time', 'threshold'):
        msg = f"mode must be 'time' or 'threshold', got {mode!r}"
        raise ValueError(msg)
    if not (step_s > 0 and math.isfinite(step_s)):
        msg = f'step_s must be > 0, got {step_s}'
        raise ValueError(msg)
    if mode == 'threshold' and (threshold_m is None or not threshold_m > 0):
        msg = f'threshold_m must be > 0 for the threshold alignment, got {threshold_m}'
        raise ValueError(msg)
    used: list[AlignInput] = []
    origins: list[float] = []
    excluded: list[tuple[str, str]] = []
    for run in runs:
        if run.joint_t_s.size < 2 or run.cop_t_s.size < 2:
            excluded.append((run.name, 'fewer than 2 samples'))
            continue
        if not (run.joint_t_s[0] <= ref_s <= run.joint_t_s[-1]):
            excluded.append((run.name, f'the record does not cover the chosen time {ref_s:g} s'))
            continue
        if mode == 'time':
            origin: float | None = ref_s
        else:
            origin = threshold_crossing_s(run.cop_t_s, run.cop_x_m, run.cop_y_m, ref_s,
                                          float(threshold_m))
            if origin is None:
                excluded.append((run.name, f'|CoP| never exceeds {threshold_m:g} m after '
                                           f'{ref_s:g} s'))
                continue
        used.append(run)
        origins.append(float(origin))
    out = Aligned(mode=mode, ref_s=ref_s, threshold_m=threshold_m if mode == 'threshold'
                  else None, tau_s=np.empty(0), names=[r.name for r in used],
                  origins_s=origins, excluded=excluded)
    if not used:
        return out
    start = max(max(r.joint_t_s[0], r.cop_t_s[0]) - o for r, o in zip(used, origins, strict=True))
    stop = min(min(r.joint_t_s[-1], r.cop_t_s[-1]) - o for r, o in zip(used, origins, strict=True))
    if stop < start:
        return out
    first = math.ceil(start / step_s - 1e-9)
    last = math.floor(stop / step_s + 1e-9)
    out.tau_s = np.arange(first, last + 1) * step_s
    for key, _, _, based in ALIGNED_SERIES:
        rows = []
        for run, origin in zip(used, origins, strict=True):
            t, v = run.series(key)
            if based:
                v = v - value_at(t, v, ref_s)
            rows.append(resample(t - origin, v, out.tau_s))
        values = np.vstack(rows)
        out.runs[key] = values
        out.mean[key], out.low[key], out.high[key], out.count[key] = mean_band(values)
    return out


def outcome_group(outcome: str | None) -> str:
    """'fell' (FAULT or ESTOP), 'survived' (any other known state) or 'unknown'.

    Args:
        outcome: a run's outcome as the report's metrics give it ('balance', 'fault: fall:
            ...', 'estop: ...', '... (from /diagnostics)', '... (cut short)', 'unknown ...').
    """
    text = (outcome or '').strip()
    if not text or text.startswith('unknown'):
        return 'unknown'
    state = text.split(':', 1)[0].split(' ', 1)[0]
    return 'fell' if state in ('fault', 'estop') else 'survived'


def align_by_outcome(runs: Sequence[AlignInput], outcomes: Sequence[str | None], mode: str,
                     ref_s: float, step_s: float, threshold_m: float | None = None
                     ) -> dict[str, Aligned]:
    """`align` per outcome group, so that runs that fell never enter the survivors' mean.

    Args:
        runs: the runs.
        outcomes: each run's outcome (see `outcome_group`), same order.
        mode: as `align`.
        ref_s: as `align`.
        step_s: as `align`.
        threshold_m: as `align`.

    Returns:
        group -> its aligned set, in OUTCOME_GROUPS order, for every group with a run; the
        runs of the other groups are listed in its `excluded` with their group.

    Raises:
        ValueError: as `align`, or outcomes not one per run.
    """
    if len(outcomes) != len(runs):
        msg = f'outcomes: expected one per run ({len(runs)}), got {len(outcomes)}'
        raise ValueError(msg)
    groups = [outcome_group(o) for o in outcomes]
    out: dict[str, Aligned] = {}
    for group in OUTCOME_GROUPS:
        members = [r for r, g in zip(runs, groups, strict=True) if g == group]
        if not members:
            continue
        aligned = align(members, mode, ref_s, step_s, threshold_m)
        aligned.excluded = [
            *((r.name, f'{GROUP_TEXT[g]}: not averaged with the runs that '
                       f'{GROUP_TEXT[group]}' if group != 'unknown' else
               f'{GROUP_TEXT[g]}: not averaged with the runs of unknown outcome')
              for r, g in zip(runs, groups, strict=True) if g != group),
            *aligned.excluded]
        out[group] = aligned
    return out
