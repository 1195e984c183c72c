"""What a batch keeps of its lanes: the chunk's samples, the summaries, the series, the result.

Lanes finish at different times (handed to the scalar stepper, fallen, or at the end);
`LaneResults` merges each as it finishes and assembles the `BatchResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from balance_controller.simulation.single import SUMMARY_KEYS, is_diverged
from biped_common.model.stepper import FALLEN

#: Steps of one chunk of the vector path (its loads sampled at once, its samples buffered).
VECTOR_CHUNK_STEPS: Final = 100


@dataclass
class BatchResult:
    """Per-lane summaries and, optionally, decimated time series of a batch.

    Attributes:
        summaries: one dict per lane with exactly the keys of `SUMMARY_KEYS`.
        summary_arrays: the same as arrays (None -> nan for the time keys).
        stationary_angle_rad: analytic stationary angle per lane for its final load.
        fell: per lane, reached FALLEN (a diverged lane too).
        diverged: per lane, the state became non-finite (the run ended there, as a fall).
        fall_time_s: per lane, when (nan if not).
        time_s: sample times of the series (empty if no series were asked for).
        series: name -> (samples, lanes) array, for theta_rad, dtheta_radps, tau_nm, heel_n,
            toe_n, integral, foot_angle_rad, contact (empty dict if no series).
    """

    summaries: list[dict[str, Any]]
    summary_arrays: dict[str, np.ndarray]
    stationary_angle_rad: np.ndarray
    fell: np.ndarray
    fall_time_s: np.ndarray
    diverged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    time_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    series: dict[str, np.ndarray] = field(default_factory=dict)


class ChunkBuffers:
    """Per-chunk samples of theta, F_H, F_T of the active lanes (for the summaries)."""

    def __init__(self, n: int) -> None:
        self.theta = np.empty((VECTOR_CHUNK_STEPS, n))
        self.heel = np.empty((VECTOR_CHUNK_STEPS, n))
        self.toe = np.empty((VECTOR_CHUNK_STEPS, n))
        self.first_step = 0
        self.flushed = 0

    def start(self, first_step: int, n: int) -> None:
        """Begin a chunk whose row 0 is step first_step."""
        if self.theta.shape[1] != n:
            self.__init__(n)
        self.first_step = first_step
        self.flushed = 0

    def put(self, j: int, theta: np.ndarray, heel: np.ndarray, toe: np.ndarray) -> None:
        """Store the samples of row j."""
        self.theta[j] = theta
        self.heel[j] = heel
        self.toe[j] = toe

    def compact(self, keep: np.ndarray) -> None:
        """Drop lanes (their rows were flushed)."""
        self.theta = self.theta[:, keep]
        self.heel = self.heel[:, keep]
        self.toe = self.toe[:, keep]


class LaneResults:
    """Per-lane summary quantities and series, merged as lanes finish."""

    def __init__(self, n: int, steps: int, record_every: int | None) -> None:
        self.n = n
        self.steps = steps
        self.min_fh = np.full(n, np.inf)
        self.min_ft = np.full(n, np.inf)
        self.lost_step = np.full(n, -1)
        self.last_out = np.full(n, -1)
        self.fall_step = np.full(n, -1)
        self.diverged = np.zeros(n, dtype=bool)
        self.final = np.zeros((n, 4))        # theta, tau, heel, toe at the end
        self.band = np.zeros(n)
        self.target = np.zeros(n)
        self.record = record_every is not None
        self.every = record_every or 1
        self.names = ('theta_rad', 'dtheta_radps', 'foot_angle_rad', 'integral', 'contact',
                      'tau_nm', 'heel_n', 'toe_n')
        if self.record:
            n_rec = steps // self.every + 1
            self.series = {name: np.zeros((n_rec, n)) for name in self.names}

    def flush(self, buf: ChunkBuffers, ids: np.ndarray, upto: int) -> None:
        """Fold buffer rows [flushed, upto) of the active lanes ids into the summaries."""
        lo = buf.flushed
        if upto <= lo or ids.size == 0:
            buf.flushed = max(buf.flushed, upto)
            return
        hb, tb, th = buf.heel[lo:upto], buf.toe[lo:upto], buf.theta[lo:upto]
        self.min_fh[ids] = np.minimum(self.min_fh[ids], hb.min(axis=0))
        self.min_ft[ids] = np.minimum(self.min_ft[ids], tb.min(axis=0))
        lost = np.minimum(hb, tb) <= 0.0
        has = lost.any(axis=0)
        if has.any():
            first = buf.first_step + lo + np.argmax(lost, axis=0)
            cur = self.lost_step[ids]
            self.lost_step[ids] = np.where((cur < 0) & has, first, cur)
        outside = ~(np.abs(th - self.target[ids]) <= self.band[ids])   # NaN is outside
        has = outside.any(axis=0)
        if has.any():
            last = buf.first_step + upto - 1 - np.argmax(outside[::-1], axis=0)
            self.last_out[ids] = np.where(has, last, self.last_out[ids])
        buf.flushed = upto

    def record_row(self, step_n: int, ids: np.ndarray, values: tuple[Any, ...]) -> None:
        """Store one recorded sample (theta, omega, phi, z, contact, tau, heel, toe)."""
        r = step_n // self.every
        for name, val in zip(self.names, values, strict=True):
            self.series[name][r, ids] = val

    def finish_rows(self, i: int, start: int, rec: np.ndarray) -> None:
        """Lane i, scalar path: rows for steps start.. (a chunk; the last one ends the run)."""
        contact = rec[:, 4].astype(np.int8)
        alive = contact != FALLEN
        heel, toe = rec[:, 6], rec[:, 7]
        if alive.any():
            self.min_fh[i] = min(self.min_fh[i], heel[alive].min())
            self.min_ft[i] = min(self.min_ft[i], toe[alive].min())
        lost = np.flatnonzero(alive & ((heel <= 0.0) | (toe <= 0.0)))
        if lost.size and self.lost_step[i] < 0:
            self.lost_step[i] = start + lost[0]
        outside = np.flatnonzero(~(np.abs(rec[:, 0] - self.target[i]) <= self.band[i]))
        if outside.size:
            self.last_out[i] = start + outside[-1]
        fallen = np.flatnonzero(~alive)
        if fallen.size:
            if self.fall_step[i] < 0:
                self.fall_step[i] = start + fallen[0]
            # rec columns: theta, omega, phi, z (the foot rate is not recorded: 0 here).
            self.diverged[i] = is_diverged(rec[-1, 0], rec[-1, 1], rec[-1, 2], 0.0, rec[-1, 3])
        self.final[i] = (rec[-1, 0], rec[-1, 5], rec[-1, 6], rec[-1, 7])
        if self.record:
            first = -(-start // self.every) * self.every   # first recorded step >= start
            idx = np.arange(first, start + len(rec), self.every)
            for col, name in enumerate(self.names):
                self.series[name][idx // self.every, i] = rec[idx - start, col]

    def finish_fallen(self, i: int, fall_step: int, frozen: tuple[float, ...]) -> None:
        """Lane i fell during step fall_step - 1; its state stays frozen to the end."""
        self.fall_step[i] = fall_step
        theta, omega, phi, z = frozen
        self.final[i] = (theta, 0.0, 0.0, 0.0)
        self.diverged[i] = is_diverged(theta, omega, phi, 0.0, z)
        if not abs(theta - self.target[i]) <= self.band[i]:
            self.last_out[i] = self.steps
        if self.record:
            first = -(-fall_step // self.every)            # first recorded row after
            rows = np.arange(first, self.steps // self.every + 1)
            for name, val in zip(self.names, (theta, omega, phi, z, FALLEN, 0.0, 0.0, 0.0),
                                 strict=True):
                self.series[name][rows, i] = val

    def finish_active(self, ids: np.ndarray, steps: int, values: tuple[Any, ...]) -> None:
        """The lanes still in the vector at the end: their final sample."""
        theta, _omega, _phi, _z, _contact, tau, heel, toe = values
        self.final[ids] = np.stack([theta, tau, heel, toe], axis=1)
        self.min_fh[ids] = np.minimum(self.min_fh[ids], heel)
        self.min_ft[ids] = np.minimum(self.min_ft[ids], toe)
        lost = (heel <= 0.0) | (toe <= 0.0)
        cur = self.lost_step[ids]
        self.lost_step[ids] = np.where(lost & (cur < 0), steps, cur)
        outside = ~(np.abs(theta - self.target[ids]) <= self.band[ids])
        self.last_out[ids] = np.where(outside, steps, self.last_out[ids])
        if self.record and steps % self.every == 0:
            self.record_row(steps, ids, values)

    def result(self, h: float, target: np.ndarray) -> BatchResult:
        """Assemble the BatchResult."""
        fell = self.fall_step >= 0
        settled = np.isfinite(target) & ~fell & (self.last_out < self.steps)
        # A fall is a contact loss (at the latest at the fall instant), as in `simulate`.
        lost_step = np.where(fell & ((self.lost_step < 0) | (self.fall_step < self.lost_step)),
                             self.fall_step, self.lost_step)
        fall_time = np.where(fell, np.round(self.fall_step * h, 9), np.nan)
        arrays = {
            'final_theta': self.final[:, 0].copy(),
            'final_tau': self.final[:, 1].copy(),
            'final_fh_minus_ft': self.final[:, 2] - self.final[:, 3],
            'min_fh': self.min_fh,
            'min_ft': self.min_ft,
            'contact_lost': lost_step >= 0,
            'contact_lost_time': np.where(lost_step >= 0, np.round(lost_step * h, 9), np.nan),
            'settling_time': np.where(settled, np.round((self.last_out + 1) * h, 9), np.nan),
            'fell': fell,
            'fall_time': fall_time,
            'diverged': self.diverged & fell,
        }
        summaries = []
        for i in range(self.n):
            summary: dict[str, Any] = {}
            for key in SUMMARY_KEYS:
                value = arrays[key][i]
                if key in ('contact_lost', 'fell', 'diverged'):
                    summary[key] = bool(value)
                elif key in ('contact_lost_time', 'settling_time', 'fall_time'):
                    summary[key] = None if math.isnan(value) else float(value)
                else:
                    summary[key] = float(value)
            summaries.append(summary)
        result = BatchResult(
            summaries=summaries,
            summary_arrays=arrays,
            stationary_angle_rad=target,
            fell=fell,
            fall_time_s=fall_time,
            diverged=arrays['diverged'].copy(),
        )
        if self.record:
            n_rec = self.steps // self.every + 1
            result.time_s = np.arange(n_rec) * (self.every * h)
            result.series = dict(self.series)
            result.series['contact'] = result.series['contact'].astype(np.int8)
        return result
