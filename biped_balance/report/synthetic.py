"""Synthetic experiment bags following the topic table (tests, benchmarks, demos).

The signals are closed-form (no physics): the robot holds its posture until `switch_s`,
balances, and at `disturbance_s` the ground pitch steps from `slope_rad` to 0 (the paper's
slope change); the CoP x then swings to `cop_peak_m` and back,
`cop_x = cop_peak_m * u * exp(1 - u)` with `u = (t - disturbance_s) / cop_tau_s`, and the
ankle pitch moves by `pitch_shift_rad` with the same time constant. Tests compare what the
report extracts with these formulas.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from biped_balance.report.bagio import typestore
from biped_common.joints import CELL_NAMES, JOINT_NAMES
from biped_common.messages import (
    BASE_FRAME,
    LEFT_SOLE_FRAME,
    RIGHT_SOLE_FRAME,
    TOPICS,
    DiagnosticData,
    bag_topic_name,
    diagnostic_array,
    float64_multi_array,
    joint_state,
    json_string,
    json_text,
    point_stamped,
    rosbags_types,
    vector3_stamped,
    wrench_stamped,
)


@dataclass(frozen=True)
class SyntheticRun:
    """The closed-form experiment a synthetic bag holds (times in s from the bag start).

    Attributes:
        duration_s: run length.
        rate_hz: rate of the 1 kHz topics.
        switch_s: HOLD -> BALANCE.
        disturbance_s: the ground pitch steps from `slope_rad` to 0 (None: never).
        slope_rad: ground pitch before the disturbance.
        cop_peak_m: peak CoP x after the disturbance (reached `cop_tau_s` after it).
        cop_tau_s: time constant of the CoP and ankle responses.
        cop_y_m: constant CoP y.
        pitch_start_rad: ankle pitch (both ankles) before the disturbance.
        pitch_shift_rad: final ankle pitch displacement.
        roll_rad: ankle roll (both ankles), constant.
        foot_force_n: Fz of each foot.
        contact_losses: (foot, t_start, t_end): that foot's Fz is 0 in [t_start, t_end).
        fault_s: the supervisor goes to FAULT here (None: never).
        time_offset_s: added to every stamp (an epoch-like clock for a live recording).
        scenario: run_info scenario.
    """

    duration_s: float = 15.0
    rate_hz: float = 1000.0
    switch_s: float = 2.0
    disturbance_s: float | None = 10.0
    slope_rad: float = 0.1
    cop_peak_m: float = 0.03
    cop_tau_s: float = 0.5
    cop_y_m: float = 0.0
    pitch_start_rad: float = 0.1
    pitch_shift_rad: float = -0.16
    roll_rad: float = 0.0
    foot_force_n: float = 20.0
    contact_losses: tuple[tuple[str, float, float], ...] = ()
    fault_s: float | None = None
    time_offset_s: float = 0.0
    scenario: str = 'synthetic'
    extra_run_info: dict[str, Any] = field(default_factory=dict)

    def times_s(self) -> np.ndarray:
        """Sample times (from the bag start)."""
        n = round(self.duration_s * self.rate_hz)
        return np.arange(n) / self.rate_hz

    def _u(self, t: np.ndarray) -> np.ndarray:
        if self.disturbance_s is None:
            return np.zeros_like(t)
        return np.clip((t - self.disturbance_s) / self.cop_tau_s, 0.0, None)

    def cop_x_m(self, t: np.ndarray) -> np.ndarray:
        """CoP x at times t."""
        u = self._u(np.asarray(t, dtype=float))
        return self.cop_peak_m * u * np.exp(1.0 - u)

    def ankle_pitch_rad(self, t: np.ndarray) -> np.ndarray:
        """Ankle pitch (each ankle) at times t."""
        u = self._u(np.asarray(t, dtype=float))
        return self.pitch_start_rad + self.pitch_shift_rad * (1.0 - (1.0 + u) * np.exp(-u))

    def ground_pitch_rad(self, t: np.ndarray) -> np.ndarray:
        """Ground pitch at times t."""
        t = np.asarray(t, dtype=float)
        if self.disturbance_s is None:
            return np.full_like(t, self.slope_rad)
        return np.where(t < self.disturbance_s, self.slope_rad, 0.0)

    def run_info(self) -> dict[str, Any]:
        """The run description the bag carries."""
        info = {'scenario': self.scenario, 'law': 'gc-cop', 'source': 'synthetic',
                'gains': {'sagittal': {'kd': 0.2, 'kp': 28.2, 'kf': 0.18}},
                'version': 'synthetic'}
        if self.disturbance_s is not None:
            info['disturbance_time_s'] = self.disturbance_s
        info.update(self.extra_run_info)
        return info

    def states(self) -> list[tuple[float, str, str]]:
        """Supervisor transitions (t, state, reason)."""
        out = [(0.0, 'hold', 'inputs valid'), (self.switch_s, 'balance', 'hold done')]
        if self.fault_s is not None:
            out.append((self.fault_s, 'fault', 'fall: cop at the edge'))
        return out


def write_synthetic_bag(path: str | Path, run: SyntheticRun | None = None, *,
                        storage: str = 'mcap', compression: bool = False,
                        topics: Iterable[str] | None = None, namespace: str = '',
                        run_info_topic: bool = True, run_info_metadata: bool = True) -> Path:
    """Write a rosbag2 bag of `run` with the topic table's topics.

    Args:
        path: the bag directory to create (must not exist).
        run: the experiment (default `SyntheticRun()`).
        storage: 'mcap' or 'sqlite3'.
        compression: zstd-compressed MCAP chunks.
        topics: relative names of the table to write (default all).
        namespace: graph namespace of the relative topics.
        run_info_topic: write the `run_info` message.
        run_info_metadata: put run_info in the metadata custom_data.

    Returns:
        The bag path.
    """
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

    run = run or SyntheticRun()
    path = Path(path)
    ts = typestore()
    types = rosbags_types(ts)
    wanted = set(topics) if topics is not None else {t.name for t in TOPICS}
    if not run_info_topic:
        wanted.discard('run_info')
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    info = run.run_info()
    if run_info_metadata:
        writer.set_custom_data('run_info', json_text(info))
    writer.open()
    conns = {spec.name: writer.add_connection(bag_topic_name(spec.name, namespace),
                                              spec.msgtype, typestore=ts)
             for spec in TOPICS if spec.name in wanted}
    serialize = ts.serialize_cdr
    off = run.time_offset_s

    def put(name: str, t_s: float, msg: Any) -> None:
        conn = conns.get(name)
        if conn is not None:
            writer.write(conn, round((t_s + off) * 1e9), serialize(msg, conn.msgtype))

    t = run.times_s()
    pitch = run.ankle_pitch_rad(t)
    cop_x = run.cop_x_m(t)
    ground = run.ground_pitch_rad(t)
    states = run.states()
    put('run_info', 0.0, json_string(types, info))
    next_state = 0
    next_diag = 0.0
    names = list(JOINT_NAMES)
    cells = list(CELL_NAMES)
    for i, ti in enumerate(t):
        ti = float(ti)
        stamp = ti + off
        state = 'init'
        while next_state < len(states) and states[next_state][0] <= ti:
            st, name, reason = states[next_state]
            put('balance/state', ti, json_string(types, {'t': st + off, 'state': name,
                                                         'reason': reason}))
            next_state += 1
        if next_state:
            state = states[next_state - 1][1]
        p = float(pitch[i])
        position = [run.roll_rad, run.roll_rad, p, p, 0.0, 0.0]
        effort = [0.01 * p, 0.01 * p, 0.5 * p, 0.5 * p, 0.0, 0.0] if state in (
            'hold', 'balance') else [0.0] * 6
        put('joint_states', ti, joint_state(types, stamp, names, position, [0.0] * 6, effort))
        put('mock/truth/joint_states', ti,
            joint_state(types, stamp, names, position, [0.0] * 6))
        forces = {}
        for foot in ('left', 'right'):
            lost = any(f == foot and a <= ti < b for f, a, b in run.contact_losses)
            forces[foot] = 0.0 if lost else run.foot_force_n
        x = float(cop_x[i])
        both = forces['left'] + forces['right'] > 0.0
        cx, cy = (x, run.cop_y_m) if both else (math.nan, math.nan)
        put('left_foot/wrench', ti, wrench_stamped(types, stamp, LEFT_SOLE_FRAME,
                                                   (0.0, 0.0, forces['left']),
                                                   (0.0, -x * forces['left'], 0.0)))
        put('right_foot/wrench', ti, wrench_stamped(types, stamp, RIGHT_SOLE_FRAME,
                                                    (0.0, 0.0, forces['right']),
                                                    (0.0, -x * forces['right'], 0.0)))
        put('load_cells', ti, float64_multi_array(
            types, cells, [forces['left'] / 4] * 4 + [forces['right'] / 4] * 4))
        put('cop', ti, point_stamped(types, stamp, BASE_FRAME, cx, cy))
        put('left_foot/cop', ti, point_stamped(types, stamp, LEFT_SOLE_FRAME, x, 0.0))
        put('right_foot/cop', ti, point_stamped(types, stamp, RIGHT_SOLE_FRAME, x, 0.0))
        put('mock/truth/cop', ti, point_stamped(types, stamp, BASE_FRAME, x, run.cop_y_m))
        put('joint_commands', ti, joint_state(types, stamp, names, effort=effort))
        put('mock/truth/ground', ti, vector3_stamped(types, stamp, BASE_FRAME, 0.0,
                                                     float(ground[i])))
        put('mock/truth/push', ti, vector3_stamped(types, stamp, BASE_FRAME, 0.0, 0.0))
        if ti >= next_diag:
            put('/diagnostics', ti, diagnostic_array(types, stamp, [DiagnosticData(
                'biped_balance: balance', 0, state, values=(('state', state),
                                                            ('overruns', 0)))]))
            next_diag += 1.0
    writer.close()
    return path
