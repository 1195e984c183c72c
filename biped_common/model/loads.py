"""External load profiles over time: constant, step, linear ramp, any piecewise-linear profile."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Self

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class PiecewiseLinearProfile:
    """A value over time, linear between breakpoints, constant outside them.

    Used for the slope angle alpha of eq. (21), rad, or a push, N (and by the mock
    hardware for its ground angles and pushes).
    Two breakpoints at the same time make a step; the profile is right-continuous there
    (the later value holds from that instant on).

    Attributes:
        times_s: breakpoint times, s, non-decreasing, finite, at least one.
        values: value at each breakpoint, finite.
        name: what error messages call the profile (not compared).
    """

    times_s: tuple[float, ...]
    values: tuple[float, ...]
    name: str = field(default='profile', compare=False)
    _constant: float | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        """Validate: same length, at least one point, finite, times non-decreasing."""
        name = self.name
        times = tuple(float(t) for t in self.times_s)
        values = tuple(float(v) for v in self.values)
        if not times:
            msg = f'{name}: needs at least one breakpoint'
            raise ValueError(msg)
        if len(times) != len(values):
            n, m = len(times), len(values)
            msg = f'{name}: times_s has {n} entries but values has {m} ({n} times but {m} values)'
            raise ValueError(msg)
        if not all(math.isfinite(t) for t in times):
            msg = f'{name}: times must be finite, got {times}'
            raise ValueError(msg)
        if not all(math.isfinite(v) for v in values):
            msg = f'{name}: values must be finite, got {values}'
            raise ValueError(msg)
        for i in range(1, len(times)):
            if times[i] < times[i - 1]:
                msg = (f'{name}: times must be sorted (they must not decrease): '
                       f'{times[i]} follows {times[i - 1]}')
                raise ValueError(msg)
        object.__setattr__(self, 'times_s', times)
        object.__setattr__(self, 'values', values)
        constant = values[0] if all(v == values[0] for v in values) else None
        object.__setattr__(self, '_constant', constant)

    @classmethod
    def constant(cls, value: float, name: str = 'profile') -> Self:
        """A profile that is `value` at all times."""
        return cls((0.0,), (value,), name)

    def __call__(self, t_s: float) -> float:
        """The value at time t_s (right-continuous at steps)."""
        if self._constant is not None:
            return self._constant
        times = self.times_s
        i = bisect.bisect_right(times, t_s) - 1
        if i < 0:
            return self.values[0]
        if i >= len(times) - 1:
            return self.values[-1]
        t0, t1 = times[i], times[i + 1]
        v0, v1 = self.values[i], self.values[i + 1]
        return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)

    def rate(self, t_s: float) -> float:
        """The slope (per second) of the segment that holds t_s (0 outside the breakpoints)."""
        times = self.times_s
        i = bisect.bisect_right(times, t_s) - 1
        if i < 0 or i >= len(times) - 1:
            return 0.0
        return (self.values[i + 1] - self.values[i]) / (times[i + 1] - times[i])

    def sample(self, t_s: npt.ArrayLike, *, left: bool = False) -> npt.NDArray[np.float64]:
        """The value at each time of an array (vectorised).

        Args:
            t_s: times, s.
            left: take the left limit at a step (the value just before it) instead of the
                right-continuous value.

        Returns:
            Array of values, same shape as t_s.
        """
        t = np.asarray(t_s, dtype=float)
        if len(self.times_s) == 1:
            return np.full(t.shape, self.values[0])
        times = np.asarray(self.times_s)
        values = np.asarray(self.values)
        side: Literal['left', 'right'] = 'left' if left else 'right'
        idx = np.searchsorted(times, t, side=side) - 1
        before = idx < 0
        after = idx >= len(times) - 1
        i0 = np.clip(idx, 0, len(times) - 1)
        i1 = np.clip(idx + 1, 0, len(times) - 1)
        t0 = times[i0]
        dt = times[i1] - t0
        safe = np.where(dt > 0.0, dt, 1.0)
        frac = np.where(dt > 0.0, (t - t0) / safe, 1.0)
        out = values[i0] + (values[i1] - values[i0]) * np.clip(frac, 0.0, 1.0)
        out = np.where(before, values[0], out)
        sampled: npt.NDArray[np.float64] = np.where(after, values[-1], out)
        return sampled

    @property
    def final_value(self) -> float:
        """The value after the last breakpoint."""
        return self.values[-1]

    def at_end(self, duration_s: float) -> float:
        """The value at the end of a run of duration_s (what it settles to)."""
        return self(duration_s)


def constant_profile(value: float) -> PiecewiseLinearProfile:
    """A constant profile (e.g. the slope applied at the onset, Figs. 4-6)."""
    return PiecewiseLinearProfile.constant(value)


def step_profile(value: float, start_s: float = 0.0, initial: float = 0.0
                 ) -> PiecewiseLinearProfile:
    """``initial`` before ``start_s``, ``value`` from ``start_s`` on (Fig. 7)."""
    return PiecewiseLinearProfile((start_s, start_s), (initial, value))


def ramp_profile(value: float, start_s: float, ramp_s: float, initial: float = 0.0
                 ) -> PiecewiseLinearProfile:
    """Linear from ``initial`` at ``start_s`` to ``value`` at ``start_s + ramp_s`` (Fig. 8)."""
    if not math.isfinite(ramp_s) or ramp_s < 0.0:
        msg = f'ramp_s must be finite and >= 0, got {ramp_s}'
        raise ValueError(msg)
    return PiecewiseLinearProfile((start_s, start_s + ramp_s), (initial, value))


def as_profile(value: float | PiecewiseLinearProfile | Sequence[Sequence[float]],
               name: str = 'profile') -> PiecewiseLinearProfile:
    """Accept a constant, a profile, or a sequence of (time_s, value) pairs."""
    if isinstance(value, PiecewiseLinearProfile):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            msg = f'{name} must be finite, got {value}'
            raise ValueError(msg)
        return constant_profile(float(value))
    try:
        pairs = [(float(t), float(v)) for t, v in value]  # type: ignore[union-attr]
    except (TypeError, ValueError) as exc:
        msg = f'{name} must be a number, a PiecewiseLinearProfile or (time_s, value) pairs'
        raise ValueError(msg) from exc
    return PiecewiseLinearProfile(tuple(p[0] for p in pairs), tuple(p[1] for p in pairs))
