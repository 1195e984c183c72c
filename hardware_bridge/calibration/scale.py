"""Known-weight scale calibration of the load cells: per-cell gains from static stances.

What one static stance can tell. The robot stands still (torque off) on its 8 cells with a
known total mass m. The cells' true forces are unknown individually: a rigid robot on more
than three supports is statically indeterminate. The model used here is the one of a rigid
body on cells of equal stiffness (the minimum-norm statics): the true forces are planar in
the cell positions, ``f_i = A + B x_i + C y_i`` (base_footprint, m). Each stance then gives

- 8 equations ``g_i (counts_i - offset_i) = A + B x_i + C y_i`` (g_i: the cell's gain),
- 1 equation ``sum_i f_i = m g`` (the known weight),
- 2 more ``sum_i f_i x_i = m g cop_x`` and ``sum_i f_i y_i = m g cop_y`` when the CoP of
  the stance is known (e.g. the robot standing upright, its CoM over the support centre).

Unknowns: the 8 gains and (A, B, C) per stance. One stance with a known CoP has 11
equations for 11 unknowns: every gain is identified. One stance without it has 9 for 11:
two combinations (the gains that shift the measured CoP in x and in y) are not
identifiable, so the solve is refused; a second stance with the CoP elsewhere, or the
stance's CoP, removes them. A scale calibration from the total alone (no distribution
model) only fixes the common gain, which never moves the CoP.

The solve is linear least squares on the gains relative to the current ones; the rank is
checked with the singular values, and the gains are refused if any moves by more than
`max_gain_change` (a wrong mass or a moved foot rather than a calibration).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Standard gravity used with a known mass, m/s^2.
GRAVITY_MPS2 = 9.80665
#: Largest relative gain change a solve may apply (0.5: a gain between 0.5x and 1.5x).
DEFAULT_MAX_GAIN_CHANGE = 0.5
#: Singular values below this times the largest count as zero (the rank check).
RANK_RTOL = 1e-9


class ScaleCalibrationError(ValueError):
    """The stances do not identify the gains (the reason says which and what to add)."""


@dataclass(frozen=True)
class Stance:
    """One static stance: the cells' mean raw counts, the known mass, the CoP if known.

    Attributes:
        counts: mean raw counts per cell (the bridge's cell order).
        mass_kg: the total mass standing on the cells, kg (> 0).
        cop_in_base_m: the stance's known CoP (x, y) in base_footprint, m; None: unknown.
        samples: samples averaged.
    """

    counts: tuple[float, ...]
    mass_kg: float
    cop_in_base_m: tuple[float, float] | None = None
    samples: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and self.mass_kg > 0.0):
            msg = f'mass_kg must be finite and > 0, got {self.mass_kg!r}'
            raise ValueError(msg)
        if not all(math.isfinite(c) for c in self.counts):
            msg = f'counts must be finite, got {self.counts!r}'
            raise ValueError(msg)
        if self.cop_in_base_m is not None:
            cop = tuple(float(v) for v in self.cop_in_base_m)
            if len(cop) != 2 or not all(math.isfinite(v) for v in cop):
                msg = f'cop_in_base_m must be two finite numbers (x, y), got {cop!r}'
                raise ValueError(msg)
            object.__setattr__(self, 'cop_in_base_m', cop)


@dataclass(frozen=True)
class ScaleSolution:
    """The gains a solve found.

    Attributes:
        newtons_per_count: the new gain per cell, N/count.
        relative_change: new / old gain per cell.
        rank: rank of the system found.
        unknowns: number of unknowns (8 gains + 3 per stance).
        residual_rms_n: RMS residual of the force equations, N.
        stances: stances used.
    """

    newtons_per_count: tuple[float, ...]
    relative_change: tuple[float, ...]
    rank: int
    unknowns: int
    residual_rms_n: float
    stances: int


def solve_scale(stances: Sequence[Stance], newtons_per_count: Sequence[float],
                offset_counts: Sequence[float],
                cell_positions_in_base_m: Sequence[tuple[float, float]], *,
                gravity_mps2: float = GRAVITY_MPS2,
                max_gain_change: float = DEFAULT_MAX_GAIN_CHANGE) -> ScaleSolution:
    """Per-cell gains from static stances (see the module docstring for the model).

    Args:
        stances: the stances (raw counts, known mass, CoP if known).
        newtons_per_count: the current gains, N/count (the unknowns are relative to them).
        offset_counts: the current zero-load offsets (a tare's), counts.
        cell_positions_in_base_m: (x, y) of each cell in base_footprint, m.
        gravity_mps2: g, m/s^2.
        max_gain_change: a gain moving by more than this fraction is refused.

    Returns:
        The solution.

    Raises:
        ScaleCalibrationError: no stance, a cell without load, the gains not identifiable
            (rank), or a gain change beyond `max_gain_change`.
    """
    n = len(newtons_per_count)
    if len(offset_counts) != n or len(cell_positions_in_base_m) != n:
        msg = (f'{n} gains, {len(offset_counts)} offsets and {len(cell_positions_in_base_m)} '
               'cell positions: one each per cell')
        raise ScaleCalibrationError(msg)
    if not stances:
        msg = 'no stance collected'
        raise ScaleCalibrationError(msg)
    g0 = np.asarray(newtons_per_count, dtype=float)
    o = np.asarray(offset_counts, dtype=float)
    pos = np.asarray(cell_positions_in_base_m, dtype=float)
    # positions about their centroid, in units of their spread: a well-conditioned system
    centre = pos.mean(axis=0)
    spread = max(float(np.abs(pos - centre).max()), 1e-9)
    xs, ys = ((pos - centre) / spread).T
    k = len(stances)
    unknowns = n + 3 * k
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    for s, st in enumerate(stances):
        if len(st.counts) != n:
            msg = f'stance {s}: {len(st.counts)} counts for {n} cells'
            raise ScaleCalibrationError(msg)
        f0 = g0 * (np.asarray(st.counts, dtype=float) - o)  # forces at the current gains
        weight = st.mass_kg * gravity_mps2
        if float(f0.min()) <= 1e-3 * weight / n:
            i = int(f0.argmin())
            msg = (f'stance {s}: cell {i} carries {f0[i]:.3g} N: every cell must be loaded '
                   '(stand on both feet, tare first)')
            raise ScaleCalibrationError(msg)
        a, b, c = n + 3 * s, n + 3 * s + 1, n + 3 * s + 2
        for i in range(n):  # u_i f0_i - (A + B x_i + C y_i) = 0
            r = np.zeros(unknowns)
            r[i] = f0[i]
            r[a], r[b], r[c] = -1.0, -xs[i], -ys[i]
            rows.append(r)
            rhs.append(0.0)
        heavy = 10.0  # the known weight (and CoP) weigh more than one cell's equation
        r = np.zeros(unknowns)
        r[a], r[b], r[c] = n, xs.sum(), ys.sum()
        rows.append(heavy * r)
        rhs.append(heavy * weight)
        if st.cop_in_base_m is not None:
            cx, cy = ((np.asarray(st.cop_in_base_m) - centre) / spread)
            for coord, value in ((xs, cx), (ys, cy)):
                r = np.zeros(unknowns)
                r[a], r[b], r[c] = coord.sum(), (coord * xs).sum(), (coord * ys).sum()
                rows.append(heavy * r)
                rhs.append(heavy * weight * value)
    mat = np.vstack(rows)
    vec = np.asarray(rhs)
    # columns normalised: the rank check sees the geometry, not the units
    norms = np.linalg.norm(mat, axis=0)
    norms[norms == 0.0] = 1.0
    sol, _res, rank, _sv = np.linalg.lstsq(mat / norms, vec, rcond=RANK_RTOL)
    if rank < unknowns:
        missing = unknowns - rank
        known = sum(st.cop_in_base_m is not None for st in stances)
        msg = (f'the gains are not identifiable from {k} stance(s) ({known} with a known '
               f'CoP): rank {rank} of {unknowns}, {missing} combination(s) free (the gains '
               'that move the measured CoP); give the stance\'s CoP '
               '(calibration.known_cop_m) or add a stance with the CoP elsewhere')
        raise ScaleCalibrationError(msg)
    sol = sol / norms
    u = sol[:n]
    resid = mat @ sol - vec
    cell_resid = resid[np.abs(mat[:, :n]).sum(axis=1) > 0]
    rms = float(np.sqrt(np.mean(cell_resid ** 2))) if cell_resid.size else 0.0
    bad = np.flatnonzero(np.abs(u - 1.0) > max_gain_change)
    if bad.size or not np.all(np.isfinite(u)):
        i = int(bad[0]) if bad.size else 0
        msg = (f'cell {i}: gain x{u[i]:.3g} is beyond the +/-{max_gain_change:.0%} a '
               'calibration may change (a wrong mass, a foot off the ground?): nothing applied')
        raise ScaleCalibrationError(msg)
    new = tuple(float(v) for v in g0 * u)
    return ScaleSolution(new, tuple(float(v) for v in u), int(rank), unknowns, rms, k)


def cell_positions_in_base_m(cell_names: Sequence[str], x_in_sole_m: Sequence[float],
                             y_in_sole_m: Sequence[float],
                             left_sole_in_base_m: tuple[float, float],
                             right_sole_in_base_m: tuple[float, float]
                             ) -> tuple[tuple[float, float], ...]:
    """(x, y) of each cell in base_footprint: its position in its sole plus the sole's.

    'left_*' cells are on the left sole, 'right_*' on the right; the soles are parallel to
    base_footprint.
    """
    out = []
    for name, x, y in zip(cell_names, x_in_sole_m, y_in_sole_m, strict=True):
        if name.startswith('left_'):
            sx, sy = left_sole_in_base_m
        elif name.startswith('right_'):
            sx, sy = right_sole_in_base_m
        else:
            msg = f'cell {name!r} is on neither foot (left_* / right_*)'
            raise ValueError(msg)
        out.append((float(sx + x), float(sy + y)))
    return tuple(out)
