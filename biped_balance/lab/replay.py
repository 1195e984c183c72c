"""Replay a bag's sensor stream through the control cycle offline, open loop.

The bag's samples (joint_states, both foot wrenches, load_cells) are handed one period at
a time to the robot's `ControlCycle` through `ReplayBridge`, which stands where the bridge
core stands: its `receive` returns the recorded sample, its `transmit` the command the
cycle handed over. The estimator, the fault filter, the supervisor and the command
hand-over are the cycle's own. The replayed commands are compared with the recorded
joint_commands, sample by sample (matched on the sample's stamp).

Open loop: the sensor stream is the recorded one. With the recorded parameters the
replayed commands must be the recorded ones bit for bit (where the bag lets the cycle's
inputs be rebuilt exactly, see `ReplayResult.exact_inputs`); with new parameters they are
what those gains would have commanded on that stream, not what the robot would have done.

Its parts: reading the bag (`replay_read`), the configurations (`replay_params`), the
subcommand (`replay_command`); this module runs the replay and re-exports their names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig
from balance_controller.supervisor import BalanceSupervisor, SupervisorConfig
from biped_balance.lab.replay_params import OPTION_FIELDS, apply_parameters, recorded_configs
from biped_balance.lab.replay_read import (
    COMMAND_TOPIC,
    NS_PER_S,
    OTHER_TOPICS,
    SENSOR_TOPICS,
    Recording,
    ReplayError,
    Sample,
    read_recording,
)
from biped_balance.loop.cycle import ControlCycle
from biped_common.joints import CELL_NAMES

__all__ = [
    'COMMAND_TOPIC',
    'OPTION_FIELDS',
    'OTHER_TOPICS',
    'SENSOR_TOPICS',
    'Recording',
    'ReplayBridge',
    'ReplayError',
    'ReplayResult',
    'Sample',
    'apply_parameters',
    'plot_difference',
    'read_recording',
    'recorded_clock',
    'recorded_configs',
    'replay',
    'replay_bag',
]


class ReplayBridge:
    """The bridge's side of `ControlCycle`, fed from recorded samples (no bus, no boards).

    `receive` returns the sample set by `feed` as the bridge's outputs (sensors valid, no
    fault: a bag carries no bridge faults per sample); the command the cycle hands over is
    kept in `command` (None when cleared).

    Args:
        loop_rate_hz: the cycle's rate.
        cell_names: the load cells' names (the supervisor's order).
    """

    def __init__(self, loop_rate_hz: float, cell_names: Iterable[str] = CELL_NAMES) -> None:
        self.config = SimpleNamespace(loop_rate_hz=loop_rate_hz, cell_names=tuple(cell_names))
        self.latched_fault = ''
        self.command: tuple[float, tuple[str, ...], tuple[float, ...]] | None = None
        self._out: Any = None

    def open(self, now_s: float = 0.0) -> None:
        """Nothing to open."""

    def close(self) -> None:
        """Nothing to close."""

    def feed(self, stamp_s: float, sample: Sample) -> None:
        """The sample the next `receive` returns."""
        (lf, lt), (rf, rt) = sample.left, sample.right  # type: ignore[misc]
        self._out = SimpleNamespace(
            stamp_s=stamp_s,
            joint_state=SimpleNamespace(name=sample.names, position=sample.position,
                                        velocity=sample.velocity),
            left_wrench=SimpleNamespace(force=lf, torque=lt),
            right_wrench=SimpleNamespace(force=rf, torque=rt),
            load_cells=SimpleNamespace(data=sample.cells), sensors_valid=True, faults=(),
            torque_enabled=True)

    def receive(self, now_s: float) -> Any:
        """The fed sample."""
        return self._out

    def transmit(self) -> Any:
        """The fed sample (the cycle's record keeps it as `out`)."""
        return self._out

    def set_command(self, stamp_s: float, names: tuple[str, ...],
                    effort: tuple[float, ...]) -> None:
        """Keep the command handed over."""
        self.command = (stamp_s, tuple(names), tuple(effort))

    def clear_command(self) -> None:
        """No command."""
        self.command = None

    def reset_faults(self) -> None:
        """No latch to clear."""
        self.latched_fault = ''


def recorded_clock(info: Mapping[str, Any], stamps_ns: Iterable[int]) -> tuple[Any, bool]:
    """The function rebuilding a sample's float stamp from its integer ns, and if it is exact.

    A stamp is written as whole ns (``round(t * 1e9)``); the cycle computed with the float
    ``t``. The lockstep runner's clock is ``k * tick_s`` (simulated time, every stamp a
    whole tick): rebuilt as that product, exactly. The suite's is ``time.monotonic()``,
    which CPython computes as the kernel's integer ns divided by 1e9: ``ns / 1e9`` is that
    float again, exactly. A bag without run_info (an unknown clock) gets ``ns / 1e9``, not
    known to be exact.
    """
    tick_s = info.get('tick_s')
    lockstep = 'mode' not in info and isinstance(tick_s, float) and tick_s > 0.0
    if lockstep:
        tick_ns = round(tick_s * NS_PER_S)
        if all(ns % tick_ns == 0 for ns in stamps_ns):
            return (lambda ns: (ns // tick_ns) * tick_s), True
    return (lambda ns: ns / NS_PER_S), info.get('mode') in ('composed', 'distributed')


@dataclass
class ReplayResult:
    """A replay and its comparison with the recorded commands.

    Attributes:
        t_s: the compared samples' times from the first sample, s.
        recorded: recorded efforts (n, joints), N·m.
        replayed: replayed efforts (n, joints), N·m.
        joint_names: the command's joint order.
        cop_recorded / cop_replayed: whole-robot CoP (n, 2) where both exist, m.
        samples: complete samples replayed; incomplete: dropped (a message missing, e.g.
            at a cut); uncommanded: replayed samples without a recorded command.
        identical: every compared command bit-identical (NaN = NaN).
        first_difference_s: time of the first differing command (None: none).
        exact_inputs: the cycle's float stamps are known to be rebuilt exactly
            (`recorded_clock`).
        states_recorded / states_replayed: the supervisor's transitions (t from the first
            sample, state).
        gaps: stamp gaps longer than 1.5 periods (samples missing from the bag).
        truncated: the bag was cut short.
        parameters: 'recorded' or the parameters file replayed.
    """

    t_s: np.ndarray
    recorded: np.ndarray
    replayed: np.ndarray
    joint_names: tuple[str, ...]
    cop_recorded: np.ndarray
    cop_replayed: np.ndarray
    samples: int
    incomplete: int
    uncommanded: int
    identical: bool
    first_difference_s: float | None
    exact_inputs: bool
    states_recorded: list[tuple[float, str]]
    states_replayed: list[tuple[float, str]]
    gaps: int
    truncated: bool
    parameters: str
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """The comparison in numbers (JSON-friendly; per joint max and RMS |difference|)."""
        diff = self.replayed - self.recorded
        finite = np.where(np.isfinite(diff), diff, 0.0)
        per_joint = {name: {'max_abs_nm': float(np.max(np.abs(finite[:, i]))) if len(diff)
                            else 0.0,
                            'rms_nm': float(np.sqrt(np.mean(finite[:, i] ** 2))) if len(diff)
                            else 0.0}
                     for i, name in enumerate(self.joint_names)}
        bits = (self.recorded.view(np.uint64) != self.replayed.view(np.uint64)) & ~(
            np.isnan(self.recorded) & np.isnan(self.replayed))
        cop_same = bool(np.array_equal(self.cop_recorded, self.cop_replayed, equal_nan=True))
        return {
            'parameters': self.parameters, 'samples': self.samples,
            'compared': len(self.t_s), 'incomplete': self.incomplete,
            'uncommanded': self.uncommanded, 'identical': self.identical,
            'differing_commands': int(np.any(bits, axis=1).sum()) if len(bits) else 0,
            'first_difference_s': self.first_difference_s, 'exact_inputs': self.exact_inputs,
            'cop_identical': cop_same, 'gaps': self.gaps, 'truncated': self.truncated,
            'duration_s': float(self.t_s[-1]) if len(self.t_s) else 0.0,
            'max_abs_difference_nm': max((v['max_abs_nm'] for v in per_joint.values()),
                                         default=0.0),
            'per_joint': per_joint,
            'states_recorded': [list(s) for s in self.states_recorded],
            'states_replayed': [list(s) for s in self.states_replayed],
            'warnings': list(self.warnings),
        }


def replay(recording: Recording, config: SupervisorConfig, estimator: CopEstimatorConfig,
           *, parameters: str = 'recorded', exact_clock: bool = True) -> ReplayResult:
    """Run the recording's samples through a `ControlCycle` of `config`, open loop.

    Args:
        recording: `read_recording` of the bag.
        config: the supervisor's configuration (recorded, or with new parameters).
        estimator: the estimator's configuration.
        parameters: what `config` is, for the summary.
        exact_clock: rebuild the runner's float clock exactly where it can
            (`recorded_clock`); False: ``ns / 1e9`` always.
    """
    complete = [s for s in recording.samples.values() if s.complete]
    incomplete = len(recording.samples) - len(complete)
    if not complete:
        msg = 'no complete sample (joint_states, both wrenches and load_cells of one period)'
        raise ReplayError(msg)
    clock, exact = recorded_clock(recording.run_info, (s.stamp_ns for s in complete))
    if not exact_clock:
        clock, exact = (lambda ns: ns / NS_PER_S), False
    period_s = float(recording.run_info.get('tick_s') or 0.001)
    bridge = ReplayBridge(1.0 / period_s)
    supervisor = BalanceSupervisor(config, complete[0].names)
    cycle = ControlCycle(bridge, CopEstimator(estimator), supervisor)  # type: ignore[arg-type]
    t0_ns = complete[0].stamp_ns
    rows_t, rec, rep, cop_rec, cop_rep = [], [], [], [], []
    uncommanded = 0
    gaps = 0
    prev = None
    names: tuple[str, ...] = ()
    for s in complete:
        if prev is not None and (s.stamp_ns - prev) > 1.5 * period_s * NS_PER_S:
            gaps += 1
        prev = s.stamp_ns
        t = clock(s.stamp_ns)
        bridge.feed(t, s)
        record = cycle.step(t)
        cmd = record.cmd
        got = recording.commands.get(s.stamp_ns)
        if got is None:
            uncommanded += 1
            continue
        names = got[0]
        order = [cmd.joint_names.index(n) for n in names]
        rows_t.append((s.stamp_ns - t0_ns) / NS_PER_S)
        rec.append(got[1])
        rep.append(tuple(cmd.effort_nm[i] for i in order))
        c = recording.cop.get(s.stamp_ns)
        if c is not None:
            est = record.est
            cop_rec.append(c)
            cop_rep.append((est.cop_x_in_base_m, est.cop_y_in_base_m) if est.valid
                           else (math.nan, math.nan))
    recorded = np.array(rec, dtype=np.float64).reshape(len(rec), -1)
    replayed = np.array(rep, dtype=np.float64).reshape(len(rep), -1)
    bits = (recorded.view(np.uint64) != replayed.view(np.uint64)) & ~(
        np.isnan(recorded) & np.isnan(replayed))
    differing = np.flatnonzero(np.any(bits, axis=1)) if bits.size else np.array([], int)
    t_arr = np.array(rows_t)
    t0_s = clock(t0_ns)
    return ReplayResult(
        t_s=t_arr, recorded=recorded, replayed=replayed, joint_names=names,
        cop_recorded=np.array(cop_rec, dtype=np.float64).reshape(-1, 2),
        cop_replayed=np.array(cop_rep, dtype=np.float64).reshape(-1, 2),
        samples=len(complete), incomplete=incomplete, uncommanded=uncommanded,
        identical=len(rec) > 0 and differing.size == 0,
        first_difference_s=float(t_arr[differing[0]]) if differing.size else None,
        exact_inputs=exact,
        states_recorded=[(t - t0_s, st) for t, st, _ in recording.states],
        states_replayed=[(t - t0_s, str(st)) for t, st, _ in supervisor.transitions],
        gaps=gaps, truncated=recording.truncated, parameters=parameters,
        warnings=list(recording.warnings))


def replay_bag(path: str | Path, params: str | Path | None = None, *,
               exact_clock: bool = True) -> ReplayResult:
    """Read a bag, rebuild its configuration (or apply `params`), replay it."""
    recording = read_recording(path)
    config, estimator = recorded_configs(recording.run_info) if recording.run_info else (
        None, None)
    if config is None:
        if params is None:
            recorded_configs({})  # raises the reason
        from biped_balance.lab.tune import shipped_model
        from biped_balance.lockstep.scenarios import RunSpec
        from biped_balance.loop import core_defaults, load_bridge

        model = shipped_model()
        d = core_defaults(load_bridge('hardware_bridge.yaml'), RunSpec('replay'))
        assert d.laws is not None
        config = SupervisorConfig(sagittal_law=d.laws['sagittal'],
                                  frontal_law=d.laws['frontal'],
                                  sagittal_params=model['sagittal'],
                                  frontal_params=model['frontal'])
        estimator = d.estimator
    if params is not None:
        config = apply_parameters(config, params)
    assert estimator is not None
    return replay(recording, config, estimator,
                  parameters='recorded' if params is None else str(params),
                  exact_clock=exact_clock)


def plot_difference(result: ReplayResult, out: str | Path, title: str = '') -> Path:
    """The recorded and replayed plane torques and their difference, one PNG.

    Plane torques as the supervisor's: sagittal = sum of the ankle pitch efforts, frontal =
    minus the sum of the ankle roll efforts (docs/conventions.md).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = result.joint_names
    pitch = [names.index(n) for n in ('left_ankle_pitch', 'right_ankle_pitch')]
    roll = [names.index(n) for n in ('left_ankle_roll', 'right_ankle_roll')]
    planes = (('sagittal', pitch, 1.0), ('frontal', roll, -1.0))
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = result.t_s
    for ax, (plane, idx, sign) in zip(axes[:2], planes, strict=True):
        rec = sign * result.recorded[:, idx].sum(axis=1)
        rep = sign * result.replayed[:, idx].sum(axis=1)
        ax.plot(t, rec, label='recorded', lw=1.2)
        ax.plot(t, rep, label=f'replayed ({result.parameters})', lw=1.0, ls='--')
        ax.set_ylabel(f'{plane} tau, N·m')
        ax.legend(loc='best', fontsize=8)
        ax.grid(True, alpha=0.3)
    for plane, idx, sign in planes:
        d = sign * (result.replayed[:, idx].sum(axis=1) - result.recorded[:, idx].sum(axis=1))
        axes[2].plot(t, d, label=plane, lw=1.0)
    axes[2].set_ylabel('replayed - recorded, N·m')
    axes[2].set_xlabel('t from the first sample, s')
    axes[2].legend(loc='best', fontsize=8)
    axes[2].grid(True, alpha=0.3)
    for ax in axes:
        for ts, st in result.states_replayed:
            if st == 'balance':
                ax.axvline(ts, color='k', lw=0.6, ls=':')
    fig.suptitle(title or 'replay: the commands of the recorded sensor stream (open loop)')
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
