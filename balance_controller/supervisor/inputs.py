"""SupervisorInputs from a bridge sample, the cells put in CELL_NAMES order (every driver)."""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Sequence

from balance_controller.cop_estimator import CopEstimate
from balance_controller.fast_init import positional_maker
from balance_controller.supervisor.config import SupervisorInputs
from biped_common.joints import CELL_NAMES

#: SupervisorInputs(*fields) without the frozen __init__'s per-field cost (every cycle).
_make_inputs = positional_maker(SupervisorInputs)

#: (cell_names, number of forces, getter of the forces in CELL_NAMES order).
CellOrderEntry = tuple[tuple[str, ...], int, Callable[[Sequence[float]], tuple[float, ...]]]


class CellOrderCache:
    """The last cell order `supervisor_inputs` saw, kept while the names stay equal.

    `last` is one tuple (`CellOrderEntry`), swapped whole: safe across threads.
    """

    __slots__ = ('last',)

    def __init__(self) -> None:
        self.last: CellOrderEntry = ((), -1, tuple)


#: The cache `supervisor_inputs` uses (one per process: the cell order of its bridge).
CELL_ORDER_CACHE = CellOrderCache()


def _cell_getter(cell_names: tuple[str, ...], count: int
                 ) -> Callable[[Sequence[float]], tuple[float, ...]] | None:
    """Return the getter of the forces in CELL_NAMES order, or None if a cell is missing.

    A repeated name takes its last force, as the dict of the general path keeps; only the
    first `count` names have a force (zip stops there).
    """
    if not all(type(c) is str for c in cell_names):
        return None
    index = {c: i for i, c in enumerate(cell_names[:count])}
    if any(c not in index for c in CELL_NAMES):
        return None
    return operator.itemgetter(*(index[c] for c in CELL_NAMES))


def supervisor_inputs(stamp_s: float, names: Sequence[str], position: Sequence[float],
                      velocity: Sequence[float], cop: CopEstimate, cell_names: Sequence[str],
                      cell_forces_n: Sequence[float], sensors_valid: bool,
                      upstream_faults: Sequence[str] = ()) -> SupervisorInputs:
    """SupervisorInputs with the cells put in CELL_NAMES order (a missing cell is NaN)."""
    getter = None
    if type(cell_forces_n) in (tuple, list) and type(cell_names) in (tuple, list):
        # The cell order rarely changes: its index map is kept while the names are equal.
        key = cell_names if type(cell_names) is tuple else tuple(cell_names)
        count = len(cell_forces_n)
        known, known_count, known_getter = CELL_ORDER_CACHE.last
        if known_count == count and (known is key or known == key):
            getter = known_getter
        else:
            getter = _cell_getter(key, count)
            if getter is not None:
                CELL_ORDER_CACHE.last = (key, count, getter)
    if getter is not None:
        cells = tuple(map(float, getter(cell_forces_n)))
    else:
        by_name = dict(zip(cell_names, cell_forces_n, strict=False))
        cells = tuple(float(by_name.get(c, math.nan)) for c in CELL_NAMES)
    return _make_inputs(stamp_s, tuple(names), tuple(position), tuple(velocity), cop, cells,
                        bool(sensors_valid), tuple(upstream_faults))

