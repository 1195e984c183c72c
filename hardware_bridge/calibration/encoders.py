"""Encoders: wrapping hardware counters -> joint angle (rad), zero at start-up, and velocity."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EncoderCalibration:
    """One joint's encoder constants.

    angle_rad = sign * 2 pi * (unwrapped - counts_at_start) / (counts_per_motor_rev * gear_ratio)
    + zero_offset_rad.

    Attributes:
        counts_per_motor_rev: counts per motor revolution incl. quadrature (500 CPT x4 = 2000).
        gear_ratio: motor revolutions per joint revolution.
        sign: +1 or -1 (joint direction vs counter direction).
        zero_offset_rad: joint angle at the start-up position, rad.
        counter_bits: width of the board's wrapping counter (the bridge takes it from the
            DBC signal's width; 16 in the shipped DBCs).
    """

    counts_per_motor_rev: float
    gear_ratio: float
    sign: float = 1.0
    zero_offset_rad: float = 0.0
    counter_bits: int = 16

    def __post_init__(self) -> None:
        for name in ('counts_per_motor_rev', 'gear_ratio', 'zero_offset_rad'):
            v = getattr(self, name)
            if not math.isfinite(v):
                msg = f'encoder {name} = {v} is not finite'
                raise ValueError(msg)
        if self.counts_per_motor_rev <= 0 or self.gear_ratio <= 0:
            msg = (
                f'encoder counts_per_motor_rev ({self.counts_per_motor_rev}) and gear_ratio '
                f'({self.gear_ratio}) must be > 0'
            )
            raise ValueError(msg)
        if self.sign not in (1.0, -1.0):
            msg = f'encoder sign must be +1 or -1, got {self.sign}'
            raise ValueError(msg)
        if not 2 <= self.counter_bits <= 64:
            msg = f'encoder counter_bits must be in 2..64, got {self.counter_bits}'
            raise ValueError(msg)

    @property
    def rad_per_count(self) -> float:
        """Joint radians per counter count, with the sign."""
        return self.sign * 2.0 * math.pi / (self.counts_per_motor_rev * self.gear_ratio)


class EncoderUnwrapper:
    """Unwraps one wrapping counter and converts it to a joint angle.

    The first sample sets the start-up zero. Between two samples the counter must move
    less than half its range, so the shortest wrap-around difference is the motion. For
    16 bits that is 32768 counts = 16.4 motor revolutions at 2000 counts/rev, i.e. 0.59
    joint revolutions per sample at 28:1 (0.25 at 66:1, 0.15 at 111:1): far more than the
    joints move in one 1 ms sample, but a bound to respect (the bridge refuses a
    `max_step_counts` of half the counter range or more).

    Args:
        calibration: the joint's constants.
    """

    def __init__(self, calibration: EncoderCalibration) -> None:
        self.calibration = calibration
        self._modulus = 1 << calibration.counter_bits
        self._half = self._modulus >> 1
        self._k = calibration.rad_per_count
        self.last_raw: int | None = None
        self.unwrapped_counts = 0  # relative to the start-up sample
        self.last_step_counts = 0

    @property
    def started(self) -> bool:
        """True once the start-up sample was seen."""
        return self.last_raw is not None

    def update(self, raw: int) -> float:
        """Add one raw counter sample and return the joint angle, rad."""
        raw = int(raw) % self._modulus
        if self.last_raw is None:
            step = 0
        else:
            step = ((raw - self.last_raw + self._half) % self._modulus) - self._half
        self.last_raw = raw
        self.last_step_counts = step
        self.unwrapped_counts += step
        return self.angle_rad

    @property
    def angle_rad(self) -> float:
        """The current joint angle, rad (the zero offset before the first sample)."""
        return self._k * self.unwrapped_counts + self.calibration.zero_offset_rad

    def rezero(self) -> None:
        """Make the next sample the new start-up zero."""
        self.last_raw = None
        self.unwrapped_counts = 0


class DifferentiatingFilter:
    """Velocity from a sampled angle: a backward difference through a first-order low-pass.

    Discrete form, with T the measured sample interval and a = exp(-2 pi f_c T):

        v_k = a * v_{k-1} + (1 - a) * (theta_k - theta_{k-1}) / T

    i.e. H(s) = s / (1 + s / (2 pi f_c)) with the low-pass discretised exactly for a held
    difference quotient; stable for any T > 0, unit gain on a ramp, -3 dB at f_c (for
    f_c << 1/T). The first sample gives v = 0.

    Args:
        cutoff_hz: the low-pass cut-off f_c, Hz (> 0, finite).
    """

    def __init__(self, cutoff_hz: float) -> None:
        if not math.isfinite(cutoff_hz) or cutoff_hz <= 0:
            msg = f'velocity filter cut-off must be finite and > 0 Hz, got {cutoff_hz}'
            raise ValueError(msg)
        self.cutoff_hz = float(cutoff_hz)
        self._wc = 2.0 * math.pi * self.cutoff_hz
        self._last_x: float | None = None
        self._last_dt = -1.0
        self._a = 0.0
        self.value = 0.0

    def update(self, x: float, dt_s: float) -> float:
        """Add a sample taken dt_s after the previous one; return the filtered derivative.

        A non-positive or non-finite dt_s keeps the previous value (the sample is only
        remembered).
        """
        last = self._last_x
        self._last_x = x
        if last is None or not dt_s > 0 or not math.isfinite(dt_s):
            return self.value
        if dt_s != self._last_dt:
            self._last_dt = dt_s
            self._a = math.exp(-self._wc * dt_s)
        a = self._a
        self.value = a * self.value + (1.0 - a) * (x - last) / dt_s
        return self.value

    def reset(self) -> None:
        """Forget the history (the next sample restarts at v = 0)."""
        self._last_x = None
        self.value = 0.0
