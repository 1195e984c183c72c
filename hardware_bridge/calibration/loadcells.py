"""Load cells: ADC counts -> N (gain, offset), tare over N samples, per-foot wrench."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from biped_common.validation import check_finite_tuple
from biped_common.wrench import wrench_sums


class LoadCellCalibration:
    """Counts -> force per cell: force_n = (counts - offset_counts) * newtons_per_count.

    Args:
        newtons_per_count: gain per cell, N/count (> 0).
        offset_counts: zero-load reading per cell, counts.

    Raises:
        ValueError: different lengths, a non-finite value, or a gain <= 0.
    """

    def __init__(self, newtons_per_count: Sequence[float], offset_counts: Sequence[float]) -> None:
        n = len(newtons_per_count)
        self.newtons_per_count = check_finite_tuple('newtons_per_count', newtons_per_count, n)
        for i, g in enumerate(self.newtons_per_count):
            if g <= 0:
                msg = f'newtons_per_count[{i}] = {g} must be > 0'
                raise ValueError(msg)
        self.offset_counts = check_finite_tuple('offset_counts', offset_counts, n)

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return len(self.newtons_per_count)

    def forces_n(self, counts: Sequence[float]) -> list[float]:
        """Return the calibrated force of each cell, N (positive = compression)."""
        return [
            (c - o) * g
            for c, o, g in zip(counts, self.offset_counts, self.newtons_per_count, strict=True)
        ]

    def set_offsets(self, offset_counts: Sequence[float]) -> None:
        """Replace the zero-load offsets (after a tare).

        Raises:
            ValueError: wrong length or non-finite.
        """
        self.offset_counts = check_finite_tuple('offset_counts', offset_counts, self.n_cells)


class TareAccumulator:
    """Averages `n_samples` samples of the unloaded cells into new offsets.

    Args:
        n_cells: number of cells.
        n_samples: samples to average (>= 1).
    """

    def __init__(self, n_cells: int, n_samples: int) -> None:
        if n_samples < 1:
            msg = f'tare needs at least 1 sample, got {n_samples}'
            raise ValueError(msg)
        self.n_samples = n_samples
        self._sums = [0.0] * n_cells
        self.count = 0

    @property
    def done(self) -> bool:
        """True once `n_samples` samples were added."""
        return self.count >= self.n_samples

    def add(self, counts: Sequence[float]) -> bool:
        """Add one sample of raw counts; return True when the tare is complete."""
        if not self.done:
            for i, c in enumerate(counts):
                self._sums[i] += c
            self.count += 1
        return self.done

    def offsets(self) -> tuple[float, ...]:
        """Return the mean counts per cell.

        Raises:
            ValueError: not enough samples yet.
        """
        if not self.done:
            msg = f'tare incomplete: {self.count} of {self.n_samples} samples'
            raise ValueError(msg)
        return tuple(s / self.count for s in self._sums)


@dataclass(frozen=True)
class FootWrench:
    """Vertical force and moments about the sole-frame origin (the sole centre).

    Attributes:
        force_z_n: total vertical force Fz, N.
        torque_x_nm: moment about +x, Mx = sum(y_i * f_i), N·m.
        torque_y_nm: moment about +y, My = -sum(x_i * f_i), N·m.
    """

    force_z_n: float
    torque_x_nm: float
    torque_y_nm: float


def foot_wrench(
    forces_n: Sequence[float], x_in_sole_m: Sequence[float], y_in_sole_m: Sequence[float]
) -> FootWrench:
    """Return a foot's wrench about the sole centre from its cells' vertical forces."""
    if not len(forces_n) == len(x_in_sole_m) == len(y_in_sole_m):
        msg = (f'{len(forces_n)} forces for {len(x_in_sole_m)} x and {len(y_in_sole_m)} y '
               'cell positions')
        raise ValueError(msg)
    cells = [(i, x, y) for i, (x, y) in enumerate(zip(x_in_sole_m, y_in_sole_m, strict=True))]
    return FootWrench(*wrench_sums(forces_n, cells))
