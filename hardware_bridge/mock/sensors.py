"""Sensor realism: load-cell A/D counts (offset, gain, noise, clipping) and encoder counters."""

from __future__ import annotations

import math

import numpy as np

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.mock.params import JointParams, LoadCellParams, MotorParams

#: Largest count of the 16-bit converters.
FULL_SCALE_COUNTS = 65535

#: Counter modulus of the 16-bit encoder counters.
COUNTER_MODULUS = 65536

#: Noise samples drawn at once (cycles per block), to keep the per-cycle cost low.
_NOISE_BLOCK_CYCLES = 16


class LoadCellADC:
    """The A/D board reading the 8 load-cell amplifiers.

    Each cell i reads `round(offset_i + gain_i * force_i + noise)`, clipped to 0..65535,
    with offset_i and gain_i drawn once (seeded) around the nominal values.

    Args:
        params: nominal gain, offset, their spreads, noise.
        rng: the seeded generator (draws the deviations now and the noise later).
    """

    def __init__(self, params: LoadCellParams, rng: np.random.Generator) -> None:
        n = len(CELL_NAMES)
        self.params = params
        self._rng = rng
        offsets = params.offset_counts + params.offset_spread_counts * rng.standard_normal(n)
        gains = params.counts_per_newton * (1.0 + params.gain_spread * rng.standard_normal(n))
        #: True unloaded reading of each cell (CELL_NAMES order), counts.
        self.offsets_counts: tuple[float, ...] = tuple(float(v) for v in offsets)
        #: True gain of each cell, counts/N.
        self.gains_counts_per_n: tuple[float, ...] = tuple(float(v) for v in gains)
        self._noise: list[float] = []
        self._noise_pos = 0
        self.overrange = False

    def _next_noise(self) -> list[float]:
        n = len(CELL_NAMES)
        if self._noise_pos + n > len(self._noise):
            sigma = self.params.noise_std_counts
            block = sigma * self._rng.standard_normal(n * _NOISE_BLOCK_CYCLES)
            self._noise = block.tolist()
            self._noise_pos = 0
        k = self._noise_pos
        self._noise_pos = k + n
        return self._noise[k:k + n]

    def ideal_counts(self, forces_n: list[float]) -> list[float]:
        """Return the noise-free, unrounded, unclipped counts for the cell forces (N)."""
        return [o + g * f for o, g, f in zip(self.offsets_counts, self.gains_counts_per_n,
                                             forces_n, strict=True)]

    def sample(self, forces_n: list[float]) -> list[int]:
        """Return this cycle's counts (CELL_NAMES order) and set `overrange` if any clipped."""
        noise = self._next_noise()
        floor = math.floor
        out = [floor(o + g * f + e + 0.5)
               for o, g, f, e in zip(self.offsets_counts, self.gains_counts_per_n, forces_n,
                                     noise, strict=True)]
        over = min(out) < 0 or max(out) > FULL_SCALE_COUNTS
        if over:
            out = [0 if c < 0 else (FULL_SCALE_COUNTS if c > FULL_SCALE_COUNTS else c)
                   for c in out]
        self.overrange = over
        return out


class EncoderCounters:
    """The counter board: one 16-bit quadrature counter per motor.

    count = (start + floor(sign * (q - q_start) * ratio * cpr / (2 pi) + phase)) mod 65536,
    with a seeded sub-count phase per joint (where the first edge lies), and q_start the joint
    angle at t = 0 (the counters start at `start` whatever the posture, as incremental
    encoders do).

    Args:
        motors: counts per revolution and start counts (-1: seeded random).
        joints: gear ratio and encoder sign per joint.
        initial_angles_rad: joint angles at t = 0 (JOINT_NAMES order).
        rng: the seeded generator.
    """

    def __init__(
        self,
        motors: MotorParams,
        joints: dict[str, JointParams],
        initial_angles_rad: list[float],
        rng: np.random.Generator,
    ) -> None:
        n = len(JOINT_NAMES)
        if motors.encoder_start_counts < 0:
            starts = [int(v) for v in rng.integers(0, COUNTER_MODULUS, n)]
        else:
            starts = [motors.encoder_start_counts] * n
        #: Counter value at t = 0 per joint (JOINT_NAMES order).
        self.start_counts: tuple[int, ...] = tuple(starts)
        #: Counts per joint radian, with the encoder sign (JOINT_NAMES order).
        self.counts_per_rad: tuple[float, ...] = tuple(
            joints[j].encoder_sign * joints[j].gear_ratio * motors.encoder_counts_per_rev
            / (2.0 * math.pi)
            for j in JOINT_NAMES
        )
        self._phase = [float(v) for v in rng.random(n)]
        self._q0 = [float(q) for q in initial_angles_rad]

    def sample(self, angles_rad: list[float]) -> list[int]:
        """Return the 6 counter values (JOINT_NAMES order) for the true joint angles."""
        return [
            (s + math.floor((q - q0) * k + p)) % COUNTER_MODULUS
            for s, k, p, q, q0 in zip(self.start_counts, self.counts_per_rad, self._phase,
                                      angles_rad, self._q0, strict=True)
        ]
