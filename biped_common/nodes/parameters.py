"""ROS parameters: descriptors with unit and range, declare, refuse / accept, callbacks."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node


def describe(description: str, unit: str = '', lo: float | None = None,
             hi: float | None = None, *, integer: bool = False,
             read_only: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor: description with its unit and range (checked by rclpy too)."""
    text = description + (f' [{unit}]' if unit else '')
    kwargs: dict[str, Any] = {'description': text, 'read_only': read_only}
    if lo is not None and hi is not None:
        if integer:
            kwargs['integer_range'] = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                    step=0)]
        else:
            kwargs['floating_point_range'] = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
        kwargs['additional_constraints'] = f'{lo} <= value <= {hi}'
    return ParameterDescriptor(**kwargs)


def declare(node: Node, name: str, default: Any, description: str, unit: str = '',
            lo: float | None = None, hi: float | None = None, *,
            read_only: bool = False) -> Any:
    """Declare a parameter with a descriptor and return its value (overrides applied)."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    desc = describe(description, unit, lo, hi, integer=integer, read_only=read_only)
    return node.declare_parameter(name, default, desc).value


def refuse(reason: str) -> SetParametersResult:
    """A parameter callback's refusal with its reason."""
    return SetParametersResult(successful=False, reason=reason)


def accept() -> SetParametersResult:
    """A parameter callback's acceptance."""
    return SetParametersResult(successful=True, reason='')


def settable(target: Any, attributes: Mapping[str, str]) -> Callable[[list], SetParametersResult]:
    """A parameter callback: refuses non-finite values, copies parameters onto `target`.

    Args:
        target: the object updated.
        attributes: parameter name -> attribute of `target`.
    """
    def callback(params: list) -> SetParametersResult:
        reason = finite_refusal(params)
        if reason:
            return refuse(reason)
        for p in params:
            if p.name in attributes:
                setattr(target, attributes[p.name], p.value)
        return accept()

    return callback


def finite_refusal(params: Sequence[Any]) -> str | None:
    """Why a parameter change must be refused for a non-finite number (None if all finite)."""
    for p in params:
        v = p.value
        values = v if isinstance(v, (list, tuple)) else [v]
        for x in values:
            if isinstance(x, float) and not math.isfinite(x):
                return f'{p.name}: {x} is not finite'
    return None


def declare_realtime(node: Node) -> dict[str, Any]:
    """Declare a cycle thread's real-time settings (read-only); return them as keywords.

    Returns:
        `DeadlineLoop`'s keywords: `realtime_priority` (SCHED_FIFO priority, 0 = none),
        `cpu_latency_us` (the PM QoS CPU wake-up latency held while the cycle runs, -1 = not
        asked), `busy_wait_us` (the clock polled instead of sleeping for the last µs before
        each deadline, 0 = sleep all the way); and `lock_memory` (the cycle process's
        pages locked in RAM, `biped_common.realtime.lock_memory`), which the process builds
        take, not the loop.
    """
    priority = declare(node, 'realtime_priority', 0, 'SCHED_FIFO priority of the cycle '
                       'thread (0 = none)', '', 0, 99, read_only=True)
    latency = declare(node, 'cpu_latency_us', -1, 'CPU wake-up latency held while the cycle '
                      'runs (/dev/cpu_dma_latency, PM QoS; -1 = not asked)', 'µs', -1, 10000,
                      read_only=True)
    busy_wait = declare(node, 'busy_wait_us', 0.0, 'the cycle thread polls the clock instead '
                        'of sleeping for the last this-many µs before each deadline (holding '
                        'the GIL: a wake-up delayed by the scheduler or another thread starts '
                        'the cycle on time; costs that share of a core; 0 = sleep all the way)',
                        'µs', 0.0, 500.0, read_only=True)
    memory = declare(node, 'lock_memory', False, "lock the cycle process's pages in RAM "
                     'before its cycle starts (mlockall: no page of it evicted, read back '
                     'from disk while the cycle waits; needs root, CAP_IPC_LOCK or an '
                     'RLIMIT_MEMLOCK above its size; what was granted is logged)',
                     read_only=True)
    return {'realtime_priority': priority, 'cpu_latency_us': latency, 'busy_wait_us': busy_wait,
            'lock_memory': memory}
