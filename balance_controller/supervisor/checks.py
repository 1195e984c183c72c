"""The supervisor's input checks off the cycle's path: the faults it names, and their texts.

The cycle tests its inputs with plain sums and comparisons; only when one fails (or the
joint order changes) does it call here, to name what failed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from balance_controller.supervisor.config import SupervisorInputs
from balance_controller.supervisor.layout import N_JOINTS, SUPPORT_EDGES
from biped_common.faults import Fault, FaultKind, FaultSource
from biped_common.joints import JOINT_NAMES

_K = FaultKind
_ISFINITE = math.isfinite


def supervisor_fault(kind: FaultKind, detail: str) -> Fault:
    """A fault the supervisor found (a FAULT reason, or a reason INIT waits for)."""
    return Fault(kind, detail, source=FaultSource.SUPERVISOR)


def low_edge(cells: Sequence[float], zero: float) -> str:
    """The first support edge whose force is below `zero`, as text ('' if none)."""
    for label, cell_idx in SUPPORT_EDGES:
        force = 0.0
        for i in cell_idx:
            force += cells[i]
        if force < zero:
            return f'{label} force {force:.3g} N'
    return ''


def joint_order(names: object) -> tuple[tuple[int, ...] | None, Fault | None]:
    """How the inputs' joint order maps onto JOINT_NAMES: (indices or None, why not or None).

    The indices are None when the order is JOINT_NAMES already.
    """
    try:
        given: tuple[str, ...] = tuple(names)  # type: ignore[arg-type]
    except TypeError:
        given = ()
    if given == JOINT_NAMES:
        return None, None
    if len(given) != N_JOINTS or sorted(given) != sorted(JOINT_NAMES):
        return None, supervisor_fault(
            _K.BAD_INPUT, f'joint names {given!r} are not the joints {JOINT_NAMES}')
    return tuple(given.index(n) for n in JOINT_NAMES), None


def non_finite_fault(now_s: object, inputs: SupervisorInputs) -> Fault:
    """Name the first non-finite (or non-numeric) value of the inputs."""
    groups = (('now_s', (now_s,)), ('stamp_s', (inputs.stamp_s,)),
              ('position_rad', inputs.position_rad), ('velocity_radps', inputs.velocity_radps),
              ('cell_forces_n', inputs.cell_forces_n))
    for name, values in groups:
        for i, v in enumerate(values):
            try:
                ok = _ISFINITE(v)  # type: ignore[arg-type]  # any object: TypeError below
            except TypeError:
                return supervisor_fault(_K.BAD_INPUT, f'{name}[{i}] is not a number: {v!r}')
            if not ok:
                return supervisor_fault(_K.NON_FINITE, f'{name}[{i}] = {v!r}')
    return supervisor_fault(_K.NON_FINITE, 'the inputs sum to a non-finite value')
