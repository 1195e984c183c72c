"""Reading a bag for a replay: its sensor samples, commands, CoP, states and run_info.

A bag of the lockstep runner, the suite or ``ros2 bag record`` (MCAP or sqlite3, cut or
not), its topics found under the namespace of joint_commands.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from biped_balance.report.bagio import Bag, BagError, open_bag, typestore

#: The sensor topics a sample is made of and the command topic (relative names).
SENSOR_TOPICS: Final[tuple[str, ...]] = ('joint_states', 'left_foot/wrench',
                                         'right_foot/wrench', 'load_cells')
COMMAND_TOPIC: Final[str] = 'joint_commands'
OTHER_TOPICS: Final[tuple[str, ...]] = ('cop', 'balance/state', 'run_info')

#: Nanoseconds per second.
NS_PER_S: Final[int] = 1_000_000_000


class ReplayError(ValueError):
    """The bag cannot be replayed (no sensor stream, no parameters, a bad parameters file)."""


@dataclass
class Sample:
    """One period's recorded inputs (what the bridge handed the cycle)."""

    stamp_ns: int
    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    names: tuple[str, ...] = ()
    left: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    right: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    cells: tuple[float, ...] | None = None

    @property
    def complete(self) -> bool:
        """Every sensor message of the period is there."""
        return bool(self.names) and self.left is not None and self.right is not None \
            and self.cells is not None


def _topic_names(bag: Bag) -> dict[str, str]:
    """Relative name -> the bag's topic name (a namespace found from joint_commands)."""
    cmd = [t for t in bag.topics if t.rstrip('/').endswith(COMMAND_TOPIC)]
    sensors = [t for t in bag.topics if t.endswith('/joint_states') and '/truth/' not in t]
    if not sensors:
        msg = f'{bag.path}: no joint_states topic: not a sensor stream to replay'
        raise ReplayError(msg)
    base = cmd[0] if cmd else sensors[0]
    prefix = base[: -len(COMMAND_TOPIC if cmd else 'joint_states')]
    out = {}
    for name in (*SENSOR_TOPICS, COMMAND_TOPIC, *OTHER_TOPICS):
        if prefix + name in bag.topics:
            out[name] = prefix + name
    missing = [n for n in SENSOR_TOPICS if n not in out]
    if missing:
        shown = ', '.join(prefix + n for n in missing)
        msg = f'{bag.path}: no {shown}: the sensor stream is incomplete'
        raise ReplayError(msg)
    return out


def _stamp_ns(msg: Any) -> int:
    """A message's header stamp, ns."""
    return int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)


@dataclass
class Recording:
    """What a bag holds for a replay.

    Attributes:
        samples: stamp ns -> the period's inputs, in stamp order.
        commands: stamp ns -> (names, recorded efforts).
        cop: stamp ns -> the recorded whole-robot CoP (x, y).
        states: recorded balance/state transitions (t, state, reason).
        run_info: the run description (custom_data or the run_info topic; {} if none).
        truncated: the bag was cut short (read to the cut).
        warnings: the bag reader's.
    """

    samples: dict[int, Sample]
    commands: dict[int, tuple[tuple[str, ...], tuple[float, ...]]]
    cop: dict[int, tuple[float, float]]
    states: list[tuple[float, str, str]]
    run_info: dict[str, Any]
    truncated: bool
    warnings: list[str] = field(default_factory=list)


def read_recording(path: str | Path) -> Recording:
    """Read a bag (runner, suite, ``ros2 bag record``; MCAP or sqlite3; cut or not).

    Raises:
        ReplayError: not a bag, or no sensor stream.
    """
    try:
        bag = open_bag(path)
    except BagError as exc:
        raise ReplayError(str(exc)) from None
    names = _topic_names(bag)
    relative = {v: k for k, v in names.items()}
    store = typestore()
    samples: dict[int, Sample] = {}
    commands: dict[int, tuple[tuple[str, ...], tuple[float, ...]]] = {}
    cop: dict[int, tuple[float, float]] = {}
    states: list[tuple[float, str, str]] = []
    info: dict[str, Any] = {}
    custom = bag.custom_data.get('biped_balance.run_info')
    if custom:
        try:
            info = json.loads(custom)
        except ValueError:
            info = {}
    cells_in_order: list[tuple[float, ...]] = []
    js_in_order: list[int] = []
    cells_after_js: list[tuple[int | None, tuple[float, ...]]] = []
    for topic, msgtype, _log_ns, raw in bag.messages(set(names.values())):
        name = relative[topic]
        msg = store.deserialize_cdr(raw, msgtype)
        if name == 'load_cells':
            cells = tuple(float(v) for v in msg.data)
            cells_in_order.append(cells)
            cells_after_js.append((js_in_order[-1] if js_in_order else None, cells))
            continue
        if name in ('balance/state', 'run_info'):
            data = json.loads(msg.data)
            if name == 'run_info':
                info = info or data
            else:
                states.append((float(data.get('t', math.nan)), str(data.get('state', '')),
                               str(data.get('reason', ''))))
            continue
        ns = _stamp_ns(msg)
        if name == COMMAND_TOPIC:
            commands[ns] = (tuple(msg.name), tuple(float(v) for v in msg.effort))
            continue
        if name == 'cop':
            cop[ns] = (float(msg.point.x), float(msg.point.y))
            continue
        s = samples.setdefault(ns, Sample(ns))
        if name == 'joint_states':
            s.names = tuple(msg.name)
            s.position = tuple(float(v) for v in msg.position)
            s.velocity = tuple(float(v) for v in msg.velocity)
            js_in_order.append(ns)
        else:
            w = (tuple(float(v) for v in (msg.wrench.force.x, msg.wrench.force.y,
                                         msg.wrench.force.z)),
                 tuple(float(v) for v in (msg.wrench.torque.x, msg.wrench.torque.y,
                                          msg.wrench.torque.z)))
            if name == 'left_foot/wrench':
                s.left = w
            else:
                s.right = w
    # load_cells has no stamp. Each period publishes it with its joint_states, in that
    # period's order: with as many of each, the n-th cells are the n-th joint_states'
    # (each topic's messages keep their publishing order in any recorder); otherwise
    # (messages lost) the cells go to the joint_states logged just before them.
    warnings = list(bag.warnings)
    if len(cells_in_order) == len(js_in_order):
        for ns, cells in zip(js_in_order, cells_in_order, strict=True):
            samples[ns].cells = cells
    else:
        warnings.append(f'{len(js_in_order)} joint_states but {len(cells_in_order)} '
                        'load_cells: the cells paired with the joint_states logged before '
                        'them')
        for ns, cells in cells_after_js:
            if ns is not None and samples[ns].cells is None:
                samples[ns].cells = cells
    ordered = dict(sorted(samples.items()))
    return Recording(ordered, commands, cop, states, info, bag.truncated, warnings)
