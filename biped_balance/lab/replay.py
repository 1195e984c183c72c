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
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Final

import numpy as np
import yaml

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig
from balance_controller.supervisor import PLANES, BalanceSupervisor, SupervisorConfig
from balance_controller.supervisor.parameters import GAIN_PARAMETERS, MODEL_PARAMETERS
from biped_balance.loop.cycle import ControlCycle
from biped_balance.report.bagio import Bag, BagError, open_bag, typestore
from biped_common.joints import CELL_NAMES
from biped_common.model import PlaneParams

#: The sensor topics a sample is made of and the command topic (relative names).
SENSOR_TOPICS: Final[tuple[str, ...]] = ('joint_states', 'left_foot/wrench',
                                         'right_foot/wrench', 'load_cells')
COMMAND_TOPIC: Final[str] = 'joint_commands'
OTHER_TOPICS: Final[tuple[str, ...]] = ('cop', 'balance/state', 'run_info')

#: The SupervisorConfig options a parameters file may set besides gains and model.
OPTION_FIELDS: Final[tuple[str, ...]] = (
    'hold_duration_s', 'hold_kp_nm_per_rad', 'hold_kd_nms_per_rad', 'hip_kp_nm_per_rad',
    'hip_kd_nms_per_rad', 'auto_start', 'max_input_age_s', 'max_clock_step_s',
    'fall_angle_limit_rad', 'unstable_gains')

_NS: Final[int] = 1_000_000_000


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


# -- reading the bag ------------------------------------------------------------------------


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
    return int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)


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


# -- the parameters -------------------------------------------------------------------------


def _law(data: Mapping[str, Any]) -> BalanceLaw:
    return BalanceLaw(kind=LawKind(data['law']), kd=float(data['kd']), kp=float(data['kp']),
                      kf=float(data['kf']), pd_m=float(data.get('pd_m', 0.0)),
                      dalpha_rad=float(data.get('dalpha_rad', 0.0)))


def recorded_configs(info: Mapping[str, Any]) -> tuple[SupervisorConfig, CopEstimatorConfig]:
    """The supervisor's and the estimator's configurations of a recorded run.

    From run_info: the laws, the model, the hold duration; the supervisor's other options
    at their defaults (run_info does not carry them); the estimator of the shipped bridge
    file's cells and, with the mock, the mock robot's soles (`core_defaults`).

    Raises:
        ReplayError: no run_info (a ``ros2 bag record`` without /run_info: give --params).
    """
    from biped_balance.lockstep.scenarios import RunSpec
    from biped_balance.loop import core_defaults, load_bridge

    if not info or 'laws' not in info or 'model' not in info:
        msg = ('the bag carries no run_info (the run\'s laws and model): record /run_info '
               'too, or give --params FILE')
        raise ReplayError(msg)
    try:
        laws = {p: _law(info['laws'][p]) for p in PLANES}
        init = {f.name for f in dataclasses.fields(PlaneParams) if f.init}
        model = {p: PlaneParams(**{k: v for k, v in info['model'][p].items() if k in init})
                 for p in PLANES}
        config = SupervisorConfig(
            sagittal_law=laws['sagittal'], frontal_law=laws['frontal'],
            sagittal_params=model['sagittal'], frontal_params=model['frontal'],
            hold_duration_s=float(info.get('hold_duration_s', 2.0)))
    except (KeyError, TypeError, ValueError) as exc:
        msg = f'the bag\'s run_info does not give a configuration: {exc}'
        raise ReplayError(msg) from None
    mock = 'mock' in info or info.get('description') != 'robot (no mock)'
    overrides = dict((info.get('mock') or {}).get('overrides') or {})
    run = RunSpec('replay', mock=overrides) if mock else None
    estimator = core_defaults(load_bridge('hardware_bridge.yaml'), run).estimator
    return config, estimator


def apply_parameters(config: SupervisorConfig, path: str | Path) -> SupervisorConfig:
    """The configuration with a parameters file's balance values (tune's output layout).

    Gains (`<plane>.kd` ...), `<plane>.law`, the model (`<plane>.body_mass_kg` ...) and the
    supervisor's options of the ``/**/balance`` (or ``balance``) key; validated as the node
    validates them at start-up (`SupervisorConfig`).

    Raises:
        ReplayError: unreadable, no balance parameters, an unknown name, or refused.
    """
    from biped_balance.lab.tune import range_refusal

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf8'))
    except (OSError, yaml.YAMLError) as exc:
        msg = f'cannot read {path}: {str(exc).splitlines()[0]}'
        raise ReplayError(msg) from None
    blocks = [v['ros__parameters'] for k, v in (data or {}).items()
              if isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict)
              and str(k).rstrip('/').rsplit('/', 1)[-1] == 'balance'] \
        if isinstance(data, dict) else []
    if not blocks:
        msg = f'{path}: no balance node parameters (a `/**/balance: ros__parameters:` key)'
        raise ReplayError(msg)
    laws = {p: config.sagittal_law if p == 'sagittal' else config.frontal_law for p in PLANES}
    law_changes: dict[str, dict[str, Any]] = {p: {} for p in PLANES}
    model_changes: dict[str, dict[str, float]] = {p: {} for p in PLANES}
    options: dict[str, Any] = {}
    for name, value in blocks[0].items():
        plane, _, fld = str(name).partition('.')
        if plane in PLANES and fld == 'law':
            law_changes[plane]['kind'] = LawKind(value)
        elif plane in PLANES and fld in (*GAIN_PARAMETERS, *MODEL_PARAMETERS):
            reason = range_refusal(str(name), float(value))
            if reason is not None:
                raise ReplayError(f'{path}: {reason}')
            target = law_changes if fld in GAIN_PARAMETERS else model_changes
            target[plane][fld] = float(value)
        elif name in OPTION_FIELDS:
            options[name] = value
        # other balance parameters (the estimator's soles, ...) are not the supervisor's
    try:
        kwargs: dict[str, Any] = {}
        for p in PLANES:
            kwargs[f'{p}_law'] = dataclasses.replace(laws[p], **law_changes[p])
            kwargs[f'{p}_params'] = dataclasses.replace(config.params(p), **model_changes[p])
        return dataclasses.replace(config, **kwargs, **options)
    except (TypeError, ValueError) as exc:
        msg = f'{path}: the balance node would refuse it: {exc}'
        raise ReplayError(msg) from None


# -- the replay -----------------------------------------------------------------------------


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
        tick_ns = round(tick_s * _NS)
        if all(ns % tick_ns == 0 for ns in stamps_ns):
            return (lambda ns: (ns // tick_ns) * tick_s), True
    return (lambda ns: ns / _NS), info.get('mode') in ('composed', 'distributed')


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
        clock, exact = (lambda ns: ns / _NS), False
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
        if prev is not None and (s.stamp_ns - prev) > 1.5 * period_s * _NS:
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
        rows_t.append((s.stamp_ns - t0_ns) / _NS)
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


# -- the command ----------------------------------------------------------------------------


def _add_replay_arguments(rep: Any) -> None:
    rep.add_argument('bag', metavar='BAG',
                     help='a rosbag2 bag (lockstep runner, balance_suite or ros2 bag record; '
                     'MCAP or sqlite3; a bag cut short replays to the cut)')
    rep.add_argument('--params', metavar='FILE',
                     help='a balance parameters YAML (biped-balance tune output, '
                     'config/balance.yaml layout) replacing the recorded gains / model; '
                     'default: the recorded parameters (run_info)')
    rep.add_argument('--plot', metavar='FILE',
                     help='write the recorded and replayed plane torques and their '
                     'difference (.png, .pdf or .svg)')
    rep.add_argument('--json', action='store_true', help='print the summary as JSON')


def _run_replay(args: Any) -> int:
    from biped_balance.cli_support import CliError, check_output_file, json_dumps

    plot = None if args.plot is None else check_output_file(
        '--plot', args.plot, suffixes=('.png', '.pdf', '.svg'))
    try:
        result = replay_bag(args.bag, args.params)
    except ReplayError as exc:
        option = '--params' if args.params and str(args.params) in str(exc) else 'BAG'
        raise CliError(option, str(exc)) from None
    summary = result.summary()
    if plot is not None:
        plot_difference(result, plot, title=f'replay of {args.bag} ({result.parameters})')
        summary['plot'] = str(plot)
    if args.json:
        print(json_dumps(summary))
        return 0 if args.params or result.identical else 1
    cut = ' (cut short: replayed to the cut)' if result.truncated else ''
    print(f'{args.bag}: {result.samples} samples{cut}, {summary["compared"]} commands '
          f'compared over {summary["duration_s"]:.3f} s; parameters: {result.parameters}')
    if result.incomplete:
        print(f'  {result.incomplete} incomplete samples dropped (a message missing)')
    if result.gaps:
        print(f'  {result.gaps} stamp gaps > 1.5 periods (periods the cycle did not run, '
              'or the bag lost)')
    if result.identical:
        print('  commands bit-identical to the recorded ones'
              + ('' if result.exact_inputs else ' (clock not known: stamps as ns / 1e9)'))
    else:
        print(f'  {summary["differing_commands"]} commands differ, the first at '
              f'{result.first_difference_s:.3f} s; max |difference| '
              f'{summary["max_abs_difference_nm"]:.6g} N·m')
        for name, v in summary['per_joint'].items():
            print(f'    {name:<18} max {v["max_abs_nm"]:.6g} N·m, rms {v["rms_nm"]:.6g} N·m')
    print(f'  CoP estimate {"bit-identical" if summary["cop_identical"] else "differs"}')
    states = lambda seq: ' -> '.join(f'{s}@{t:.3f}s' for t, s in seq)  # noqa: E731
    print(f'  states recorded: {states(result.states_recorded)}')
    print(f'  states replayed: {states(result.states_replayed)}')
    for w in result.warnings:
        print(f'  warning: {w}')
    if plot is not None:
        print(f'plot: {plot}')
    # with the recorded parameters a difference is a regression: exit 1
    return 0 if args.params or result.identical else 1


def replay_command() -> Any:
    """The `replay` subcommand."""
    from biped_balance.cli_support import Command

    return Command('replay', "a bag's sensor stream through the control cycle offline "
                   '(open loop), its commands compared with the recorded ones',
                   _add_replay_arguments, _run_replay)
