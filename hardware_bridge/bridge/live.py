"""The live loop beside the core: absolute deadlines, overruns, period, jitter and cycle time."""

from __future__ import annotations

import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LoopStats:
    """Timing of a live run (µs figures over the recorded cycles).

    Attributes:
        cycles: cycles run.
        overruns: cycles that ended after the next deadline.
        missed_deadlines: deadlines skipped because a cycle ran past more than one period.
        period_p50_us: median start-to-start period.
        period_p99_us: 99th percentile period.
        period_max_us: longest period.
        jitter_p50_us: median |start - deadline|.
        jitter_p99_us: 99th percentile |start - deadline|.
        jitter_max_us: largest |start - deadline|.
        cycle_p50_us: median step duration.
        cycle_p99_us: 99th percentile step duration.
        cycle_max_us: longest step.
        drift_us: start of the last cycle minus its ideal time t0 + k * period (bounded by
            the jitter: deadlines are absolute, so errors never accumulate).
        step_error: '' or the exception that stopped the run ('<type>: <message> in cycle
            <k>', k counted from 0; that cycle is not in `cycles`).
    """

    cycles: int
    overruns: int
    missed_deadlines: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    jitter_p50_us: float
    jitter_p99_us: float
    jitter_max_us: float
    cycle_p50_us: float
    cycle_p99_us: float
    cycle_max_us: float
    drift_us: float
    step_error: str = ''


def _pct(values: array, q: float) -> float:
    if not values:
        return 0.0
    return float(np.percentile(np.frombuffer(values, dtype=np.int64), q)) * 1e-3


def _max(values: array) -> float:
    return max(values) * 1e-3 if values else 0.0


class LiveLoop:
    """Calls `step(now_s)` at absolute deadlines t0 + k * period.

    It sleeps to the next absolute deadline (never "period after the last wake-up", so
    lateness does not accumulate into drift) and counts overruns (a step ending after the
    next deadline). A cycle late by less than a period starts at once; if a step runs past
    more than one period, the deadlines already gone are skipped (counted as missed)
    instead of run in a burst. An exception raised by the step (an `Exception`, not a
    KeyboardInterrupt / SystemExit) stops the run: `run` returns normally, with the error
    in `LoopStats.step_error` and the exception in `error`, so the caller's shutdown (the
    zero-torque cycles) still runs; see docs/hardware-bridge.md for the try/finally form.

    Args:
        step: the cycle, called with the cycle start time in seconds (clock_ns / 1e9).
        period_s: loop period, s (> 0).
        clock_ns: monotonic clock in integer nanoseconds (default `time.perf_counter_ns`).
        sleep_s: sleeps for a duration in seconds (default `time.sleep`).
        max_samples: timing samples kept for the percentiles (the first ones).

    Raises:
        ValueError: a non-positive or non-finite period, or max_samples < 1.
    """

    def __init__(
        self,
        step: Callable[[float], object],
        period_s: float = 0.001,
        clock_ns: Callable[[], int] = time.perf_counter_ns,
        sleep_s: Callable[[float], object] = time.sleep,
        max_samples: int = 1_000_000,
    ) -> None:
        if not period_s > 0 or period_s != period_s or period_s == float('inf'):
            msg = f'loop period must be finite and > 0 s, got {period_s}'
            raise ValueError(msg)
        if max_samples < 1:
            msg = f'max_samples must be >= 1, got {max_samples}'
            raise ValueError(msg)
        self.step = step
        self.period_ns = round(period_s * 1e9)
        self.clock_ns = clock_ns
        self.sleep_s = sleep_s
        self.max_samples = max_samples
        self._stop = False
        self._reset()

    def _reset(self) -> None:
        self._periods = array('q')
        self._jitters = array('q')
        self._cycles_ns = array('q')
        self.cycles = 0
        self.overruns = 0
        self.missed = 0
        self._drift_ns = 0
        self.error: Exception | None = None
        self._step_error = ''

    def stop(self) -> None:
        """Ask a running `run` to return after the current cycle (e.g. from a signal)."""
        self._stop = True

    def run(
        self,
        n_cycles: int | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> LoopStats:
        """Run cycles until `n_cycles`, `should_stop()`, `stop()` or an exception in the step.

        An exception in the step is recorded in `step_error` (and `error`), not re-raised.

        Returns:
            The timing statistics of this run.

        Raises:
            ValueError: neither n_cycles nor should_stop given (it would never end), or
                n_cycles < 0.
        """
        if n_cycles is None and should_stop is None:
            msg = 'give n_cycles or should_stop'
            raise ValueError(msg)
        if n_cycles is not None and n_cycles < 0:
            msg = f'n_cycles must be >= 0, got {n_cycles}'
            raise ValueError(msg)
        self._reset()
        self._stop = False
        clock = self.clock_ns
        sleep = self.sleep_s
        period = self.period_ns
        keep = self.max_samples
        t0 = clock()
        k = 0  # index of the next deadline
        last_start: int | None = None
        while not self._stop:
            if n_cycles is not None and self.cycles >= n_cycles:
                break
            if should_stop is not None and should_stop():
                break
            deadline = t0 + k * period
            now = clock()
            if now < deadline:
                sleep((deadline - now) * 1e-9)
                now = clock()
            start = now
            try:
                self.step(start * 1e-9)
            except Exception as exc:  # stop and report: the caller's shutdown must run
                self.error = exc
                self._step_error = f'{type(exc).__name__}: {exc} in cycle {self.cycles}'
                break
            end = clock()
            n = self.cycles
            if n < keep:
                self._jitters.append(abs(start - deadline))
                self._cycles_ns.append(end - start)
                if last_start is not None:
                    self._periods.append(start - last_start)
            last_start = start
            self._drift_ns = start - deadline
            self.cycles = n + 1
            k += 1
            if end > t0 + k * period:
                self.overruns += 1
                # Late by less than a period: start the next cycle at once (late). Later
                # than that: skip the deadlines already gone, resume on the grid.
                behind = (end - t0) // period  # the latest deadline already past
                if behind > k:
                    self.missed += behind - k
                    k = behind
        return self.stats()

    def stats(self) -> LoopStats:
        """Return the statistics of the last (or current) run."""
        return LoopStats(
            cycles=self.cycles,
            overruns=self.overruns,
            missed_deadlines=self.missed,
            period_p50_us=_pct(self._periods, 50),
            period_p99_us=_pct(self._periods, 99),
            period_max_us=_max(self._periods),
            jitter_p50_us=_pct(self._jitters, 50),
            jitter_p99_us=_pct(self._jitters, 99),
            jitter_max_us=_max(self._jitters),
            cycle_p50_us=_pct(self._cycles_ns, 50),
            cycle_p99_us=_pct(self._cycles_ns, 99),
            cycle_max_us=_max(self._cycles_ns),
            drift_us=self._drift_ns * 1e-3,
            step_error=self._step_error,
        )
