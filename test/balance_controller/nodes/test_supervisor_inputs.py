"""supervisor_inputs: its cached cell order against the dict-based mapping it replaced."""

from __future__ import annotations

import math
import random
import re

import pytest

from balance_controller.cop_estimator import CopEstimator
from balance_controller.nodes.balance_node import supervisor_inputs
from balance_controller.supervisor import SupervisorInputs
from balance_controller.supervisor import inputs as inputs_module
from biped_common.joints import CELL_NAMES, JOINT_NAMES

COP = CopEstimator().update(0.0, (20.0, 0.0, 0.0), (20.0, 0.0, 0.0))
Q = (0.0,) * len(JOINT_NAMES)


def reference_cells(cell_names, cell_forces_n) -> tuple[float, ...]:
    """The mapping before the cache: a dict of the names, NaN for a missing cell."""
    by_name = dict(zip(cell_names, cell_forces_n, strict=False))
    return tuple(float(by_name.get(c, math.nan)) for c in CELL_NAMES)


def cells_of(cell_names, cell_forces_n) -> tuple[float, ...]:
    inputs = supervisor_inputs(1.0, JOINT_NAMES, Q, Q, COP, cell_names, cell_forces_n, True)
    assert type(inputs) is SupervisorInputs
    return inputs.cell_forces_n


def assert_same(cell_names, cell_forces_n) -> None:
    assert repr(cells_of(cell_names, cell_forces_n)) == repr(
        reference_cells(cell_names, cell_forces_n))


def test_orders_counts_and_repeats_match_the_dict_mapping() -> None:
    rng = random.Random(5)
    orders = [tuple(CELL_NAMES), tuple(reversed(CELL_NAMES)), CELL_NAMES[:6],
              (*CELL_NAMES, 'spare'), (CELL_NAMES[1], *CELL_NAMES), (), ('x',) * 8]
    for _ in range(400):
        names = rng.choice(orders)
        names = list(names) if rng.random() < 0.3 else names
        forces = [rng.gauss(10.0, 3.0) for _ in range(rng.choice([8, 8, 7, 9, 0]))]
        forces = tuple(forces) if rng.random() < 0.5 else forces
        assert_same(names, forces)


def test_a_changed_or_reordered_cell_names_object_is_remapped() -> None:
    forces = tuple(float(i) for i in range(8))
    names = list(CELL_NAMES)
    assert cells_of(names, forces) == forces
    names.reverse()  # the same list object, reordered in place
    assert cells_of(names, forces) == forces[::-1]
    assert cells_of(tuple(names), forces) == forces[::-1]
    equal = tuple(reversed(CELL_NAMES))  # another object, equal names: same mapping
    assert cells_of(equal, forces) == forces[::-1]
    assert inputs_module.CELL_ORDER_CACHE.last[0] == equal
    assert cells_of(CELL_NAMES, forces) == forces


def test_values_are_floats_and_bad_values_raise_as_before() -> None:
    assert cells_of(CELL_NAMES, list(range(8))) == tuple(float(i) for i in range(8))
    for bad in (['a'] * 8, [None] * 8):
        with pytest.raises((TypeError, ValueError)) as fast:
            cells_of(CELL_NAMES, bad)
        with pytest.raises(type(fast.value), match=re.escape(str(fast.value))):
            reference_cells(CELL_NAMES, bad)


def test_other_sequences_take_the_general_path() -> None:
    assert_same([['not', 'hashable'], 'a'], [])
    assert cells_of(iter(CELL_NAMES), iter(range(8))) == tuple(float(i) for i in range(8))
    assert_same((1, 2, 3), (1.0, 2.0, 3.0))
