"""A foot's vertical wrench about its sole centre from its load cells (one formula for all)."""

from __future__ import annotations

from collections.abc import Sequence


def wrench_sums(
    forces_n: Sequence[float], cells: Sequence[tuple[int, float, float]]
) -> tuple[float, float, float]:
    """Return (Fz, Mx, My) about a sole centre from the cells `(index, x, y)` of one foot.

    A vertical force f at (x, y) gives the moment r x F = (y f, -x f, 0), so the CoP in the
    sole frame is (-My / Fz, Mx / Fz). Plain tuples: the bridge calls it every cycle.
    """
    fz = mx = my = 0.0
    for i, x, y in cells:
        f = forces_n[i]
        fz += f
        mx += y * f
        my -= x * f
    return fz, mx, my
