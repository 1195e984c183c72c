"""`RunSeries`, the time series of one bag as the report reads them, and its run description."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biped_common.joints import JOINT_NAMES

#: metadata custom_data keys that may hold the run description (JSON text).
RUN_INFO_KEYS: tuple[str, ...] = ('biped_balance.run_info', 'run_info')


#: Top-level run-description keys that may name the scenario / run.
SCENARIO_KEYS: tuple[str, ...] = ('scenario', 'scenario_run', 'run', 'name')


@dataclass
class RunSeries:
    """Everything the report uses from one bag, times in s from the run's time origin.

    Arrays are empty when their topic is missing from the bag.

    Attributes:
        path: the bag.
        name: a short label (the bag directory name).
        namespace: the graph namespace its topics were found under ('' for none).
        run_info: the run description (None: the bag carries none).
        run_info_source: 'topic', 'metadata' or '' (none).
        time_origin_s: bag stamp of t = 0: the first `joint_states` or `cop` sample, whatever
            the clock (a simulated one from 0, `time.monotonic()` of `balance_suite`, epoch
            time of a `ros2 bag record`).
        joint_names: column order of the joint arrays (JOINT_NAMES).
        joint_t_s, joint_position_rad, joint_effort_nm: `joint_states` (n, 6 columns).
        cop_t_s, cop_x_m, cop_y_m: `cop` (NaN while not trusted).
        command_t_s, command_effort_nm: `joint_commands`.
        foot_t_s, foot_force_z_n: per foot ('left'/'right'): the wrench Fz, N.
        ground_t_s, ground_roll_rad, ground_pitch_rad: `mock/truth/ground`.
        push_t_s, push_n: `mock/truth/push` (n, 3).
        margin_t_s, margin: `balance/margin` (its log times; n rows of the 8 values in
            `margin_labels` order: per plane the CoP's distance to the support edge m, the
            torque headroom to the no-tip bound N·m, that bound N·m, the tip warning 0/1).
        margin_labels: the labels of its layout (empty without the topic).
        states: supervisor transitions (t_s, state, reason) from `balance/state`.
        diagnostics_count: `/diagnostics` arrays read; diagnostics_worst: highest level
            seen (-1: none); diagnostics_faults: distinct non-OK status messages.
        message_count: messages in the bag (all topics).
        topics: bag topic -> type.
        warnings: what was odd (cut short, unknown topics, bad JSON, ...).
        truncated: the bag was cut short.
        starting_time_ns: the bag's first message time from its metadata (None: unknown).
        integrity: per 1 kHz topic read, `stamp_gaps` of its stamps (messages, gaps,
            missing, longest gap) and, on a bag whose messages carry the cycle record's
            number in their MCAP sequence, `sequence_gaps` (lost: messages the recorder
            lost; missed_gaps / missed_periods: stamp gaps with a contiguous sequence, the
            periods the cycle itself missed); `sequenced` 0 when the bag carries no
            sequences (older bags, `ros2 bag record`, bags read without their index): then
            the stamp gaps are all there is, losses and missed periods together.
    """

    path: Path
    name: str
    namespace: str = ''
    run_info: dict[str, Any] | None = None
    run_info_source: str = ''
    time_origin_s: float = 0.0
    joint_names: tuple[str, ...] = JOINT_NAMES
    joint_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    joint_position_rad: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    joint_effort_nm: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    cop_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    cop_x_m: np.ndarray = field(default_factory=lambda: np.empty(0))
    cop_y_m: np.ndarray = field(default_factory=lambda: np.empty(0))
    command_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    command_effort_nm: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    foot_t_s: dict[str, np.ndarray] = field(default_factory=dict)
    foot_force_z_n: dict[str, np.ndarray] = field(default_factory=dict)
    ground_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    ground_roll_rad: np.ndarray = field(default_factory=lambda: np.empty(0))
    ground_pitch_rad: np.ndarray = field(default_factory=lambda: np.empty(0))
    push_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    push_n: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    margin_t_s: np.ndarray = field(default_factory=lambda: np.empty(0))
    margin: np.ndarray = field(default_factory=lambda: np.empty((0, 8)))
    margin_labels: tuple[str, ...] = ()
    states: list[tuple[float, str, str]] = field(default_factory=list)
    diagnostics_count: int = 0
    diagnostics_worst: int = -1
    diagnostics_faults: list[str] = field(default_factory=list)
    diagnostics_state: tuple[float, str, str] | None = None
    message_count: int = 0
    topics: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False
    starting_time_ns: int | None = None
    integrity: dict[str, dict[str, float]] = field(default_factory=dict)

    def joint(self, name: str) -> np.ndarray:
        """Position series of one joint (rad)."""
        return self.joint_position_rad[:, self.joint_names.index(name)]

    def ankle_pitch_rad(self) -> np.ndarray:
        """Mean of the two ankle pitch joint angles (rad, joint sign = the paper's theta)."""
        return 0.5 * (self.joint('left_ankle_pitch') + self.joint('right_ankle_pitch'))

    def ankle_roll_rad(self) -> np.ndarray:
        """Mean of the two ankle roll joint angles (rad, joint sign)."""
        return 0.5 * (self.joint('left_ankle_roll') + self.joint('right_ankle_roll'))

    def torque_source(self) -> tuple[np.ndarray, np.ndarray, str]:
        """(t, effort (n, 6), source): the commanded torques, else the applied ones."""
        if self.command_t_s.size:
            return self.command_t_s, self.command_effort_nm, 'joint_commands'
        return self.joint_t_s, self.joint_effort_nm, 'joint_states effort'

    def duration_s(self) -> float:
        """Span of the joint_states stamps, s (0 if fewer than two)."""
        t = self.joint_t_s
        return float(t[-1] - t[0]) if t.size > 1 else 0.0


def _find_value(obj: Any, keys: tuple[str, ...]) -> Any:
    """First value under any of `keys` in a nested JSON object (depth first)."""
    if isinstance(obj, dict):
        for key in keys:
            if key in obj:
                return obj[key]
        for value in obj.values():
            found = _find_value(value, keys)
            if found is not None:
                return found
    return None


def scenario_of(info: dict[str, Any] | None) -> str | None:
    """The scenario (or run) name of a run description (None if it names none)."""
    if info is None:
        return None
    for key in SCENARIO_KEYS:
        if isinstance(info.get(key), str) and info[key]:
            return info[key]
    return None


def run_info_value(info: dict[str, Any] | None, *keys: str) -> Any:
    """A value of the run description by any of its possible keys (None if absent)."""
    return None if info is None else _find_value(info, keys)
