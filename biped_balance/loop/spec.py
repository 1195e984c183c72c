"""CycleSpec: a ControlCycle as plain, picklable data, and the builder (no ROS).

The configurations of the bridge and the mock hold compiled codecs (not picklable), so a
spec names their sources (the bridge's parameter file and bus overrides, the lockstep run
the mock simulates); the supervisor's and the estimator's configurations are complete.
`build_cycle` makes the cycle in the process that runs it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import can

from balance_controller.control_law import BalanceLaw
from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig
from balance_controller.supervisor import (
    PLANES,
    RESET_WINDOW_CYCLES,
    BalanceSupervisor,
    SupervisorConfig,
)
from biped_balance.lockstep.canbus import open_virtual_bus
from biped_balance.lockstep.scenarios import PlaneGains, RunSpec
from biped_balance.loop.cycle import (
    BOARDS_AFTER_WRITE,
    BOARDS_BEFORE_READ,
    BOARDS_NONE,
    BOARDS_PLACEMENTS,
    ControlCycle,
)
from biped_common.model import PlaneParams
from hardware_bridge.bridge import BridgeConfig, load_bridge_config
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord
from hardware_bridge.codec.layout import BusConfig
from hardware_bridge.mock.physics import RobotPhysics
from hardware_bridge.nodes.rig import Rig, with_bus_override


@dataclass(frozen=True)
class CycleSpec:
    """Everything a ControlCycle is built from (picklable: sent to the cycle's process).

    Attributes:
        supervisor: the supervisor's configuration.
        estimator: the CoP estimator's configuration.
        bridge_file: the bridge's parameter YAML (path or name in config/).
        interface: python-can interface override of every bus ('' = the file's).
        channel: channel override ('' = the file's; comma-separated, one per bus).
        command_timeout_s: the bridge's command age limit, s (0 = the file's).
        run: the lockstep run whose mock robot simulates the boards (None: real boards,
            the buses of the file).
        boards: where the simulated boards run (`BOARDS_PLACEMENTS`; 'none' without a run).
        reset_window_cycles: cycles a reset asks the bridge to clear its latch.
        fast_can: with a run, python-can's virtual bus with the cheaper copy and receive
            (`LockstepVirtualBus`) rather than the stock `virtual` interface (same frames).
        calibration: a stored load-cell calibration the bridge starts with (a
            `calibration_file`'s; with a run, it replaces the calibration on the mock);
            None: the bridge file's (or the mock's).
    """

    supervisor: SupervisorConfig
    estimator: CopEstimatorConfig
    bridge_file: str = 'hardware_bridge.yaml'
    interface: str = ''
    channel: str = ''
    command_timeout_s: float = 0.0
    run: RunSpec | None = None
    boards: str = BOARDS_BEFORE_READ
    reset_window_cycles: int = RESET_WINDOW_CYCLES
    fast_can: bool = True
    calibration: LoadCellCalibrationRecord | None = None

    def __post_init__(self) -> None:
        if self.boards not in BOARDS_PLACEMENTS:
            msg = f'boards must be one of {BOARDS_PLACEMENTS}, got {self.boards!r}'
            raise ValueError(msg)
        if self.command_timeout_s < 0:
            msg = f'command_timeout_s must be >= 0, got {self.command_timeout_s!r}'
            raise ValueError(msg)


def law_of(gains: PlaneGains) -> BalanceLaw:
    """The BalanceLaw of a scenario's PlaneGains."""
    # BalanceLaw takes a kind's string value ('gc-cop') and makes it the LawKind
    return BalanceLaw(kind=gains.law, kd=gains.kd, kp=gains.kp, kf=gains.kf)  # type: ignore[arg-type]


def load_bridge(bridge_file: str = 'hardware_bridge.yaml', interface: str = '',
                channel: str = '', command_timeout_s: float = 0.0) -> BridgeConfig:
    """The bridge configuration of a file, its bus overrides and command timeout (0: the file's).

    Raises:
        ConfigError: a bad file; ValueError: a bad override.
    """
    config = load_bridge_config(bridge_file)
    config = dataclasses.replace(config, layout=with_bus_override(config.layout, interface,
                                                                  channel))
    if command_timeout_s > 0:
        config = dataclasses.replace(config, command_timeout_s=command_timeout_s)
    return config


def mock_plane_params(run: RunSpec) -> dict[str, PlaneParams]:
    """The model parameters per plane of the mock robot of a run (the supervisor's model)."""
    cfg = run.mock_config()
    return dict(RobotPhysics(cfg.robot, cfg.motors, dict(cfg.joints)).plane_params)


@dataclass(frozen=True)
class CoreDefaults:
    """The defaults of the cores' configurations for a bridge file and an optional run.

    What the parameters start from (the suite declares them with these defaults; the
    lockstep runner uses them as they are).

    Attributes:
        plane_params: the supervisor's model per plane (the mock's with a run, else
            PlaneParams()).
        laws: the law per plane of the run (None: the supervisor parameters' defaults).
        options: SupervisorConfig field defaults of the run (None without a run).
        estimator: the estimator's configuration (the cell positions of the bridge file;
            the soles of the mock robot with a run).
    """

    plane_params: dict[str, PlaneParams]
    laws: dict[str, BalanceLaw] | None
    options: dict[str, object] | None
    estimator: CopEstimatorConfig


def core_defaults(bridge: BridgeConfig, run: RunSpec | None) -> CoreDefaults:
    """The defaults of the supervisor and estimator configurations (see CoreDefaults)."""
    lc = bridge.load_cells
    estimator = CopEstimatorConfig(cell_x_in_sole_m=lc.x_in_sole_m,
                                   cell_y_in_sole_m=lc.y_in_sole_m)
    if run is None:
        return CoreDefaults({p: PlaneParams() for p in PLANES}, None, None, estimator)
    sole_y = run.mock_config().robot.sole_y_m
    estimator = dataclasses.replace(estimator, left_sole_in_base_m=(0.0, sole_y),
                                    right_sole_in_base_m=(0.0, -sole_y))
    return CoreDefaults(mock_plane_params(run), {p: law_of(getattr(run, p)) for p in PLANES},
                        {'hold_duration_s': run.hold_duration_s,
                         'control_law': run.control_law, 'cop_margin_m': run.cop_margin_m,
                         'constrained_damping_ratio': run.constrained_damping_ratio,
                         'constrained_damping_deadband_radps':
                             run.constrained_damping_deadband_radps,
                         'ground_observer': run.ground_observer,
                         'push_observer': run.push_observer,
                         'push_cell_bandwidth_radps': run.push_cell_bandwidth_radps},
                        estimator)


def lockstep_spec(run: RunSpec, bridge_file: str = 'hardware_bridge.yaml', *,
                  fast_can: bool = True) -> CycleSpec:
    """The lockstep runner's cycle of a run: the run's laws and hold, the file's bridge."""
    d = core_defaults(load_bridge_config(bridge_file), run)
    assert d.laws is not None and d.options is not None
    supervisor = SupervisorConfig(
        sagittal_law=d.laws['sagittal'], frontal_law=d.laws['frontal'],
        sagittal_params=d.plane_params['sagittal'], frontal_params=d.plane_params['frontal'],
        **d.options)  # type: ignore[arg-type]  # the run's fields, checked by its __init__
    return CycleSpec(supervisor, d.estimator, bridge_file=bridge_file, run=run,
                     boards=BOARDS_BEFORE_READ, fast_can=fast_can)


def build_cycle(spec: CycleSpec, *, clock: Callable[[], float] | None = None,
                open_virtual: Callable[[str, bool], can.BusABC] | None = None,
                bus_factory: Callable[[BusConfig], can.BusABC] | None = None,
                stage_clock: Callable[[], int] | None = None) -> tuple[ControlCycle, Rig]:
    """Build the cycle of a spec (its buses are opened by `ControlCycle.open`).

    With a run, the mock robot and the bridge meet on python-can virtual buses private to
    this cycle, and the bridge is calibrated on the mock (`calibrated_to_mock`).

    Args:
        spec: the cycle.
        clock: the read stamp after boards that ran before the read (ControlCycle).
        open_virtual: with a run, opens a virtual bus (channel, fd) (default
            `open_virtual_bus` of `spec.fast_can`).
        bus_factory: without a run, opens a bus of the layout (default python-can).
        stage_clock: stage timing (ControlCycle).

    Returns:
        The cycle and its rig (the bridge's configuration, the mock, the bus labels).

    Raises:
        ConfigError, ValueError: a bad configuration (nothing is left open).
    """
    config = load_bridge(spec.bridge_file, spec.interface, spec.channel,
                         spec.command_timeout_s)
    mock_config = spec.run.mock_config() if spec.run is not None else None
    if open_virtual is None:
        fast = spec.fast_can

        def open_virtual(channel: str, fd: bool) -> can.BusABC:
            return open_virtual_bus(channel, fd=fd, fast=fast)

    rig = Rig(config, mock_config, bus_factory=bus_factory, open_virtual=open_virtual)
    try:
        if spec.calibration is not None:
            rig.bridge.set_calibration(spec.calibration)
        supervisor = BalanceSupervisor(spec.supervisor, rig.bridge.joint_names)
        estimator = CopEstimator(spec.estimator)
        boards = rig.mock_cycle if rig.mock is not None and spec.boards != BOARDS_NONE else None
        cycle = ControlCycle(rig.bridge, estimator, supervisor, boards=boards,
                             boards_at=spec.boards, clock=clock,
                             boards_catch_up=rig.mock_catch_up if boards else None,
                             reset_window_cycles=spec.reset_window_cycles,
                             stage_clock=stage_clock, on_close=rig.close)
    except BaseException:
        rig.close()
        raise
    return cycle, rig


def supervisor_config_of(defaults: CoreDefaults,
                         values: Mapping[str, object] | None = None) -> SupervisorConfig:
    """The SupervisorConfig of a run's defaults, every parameter at its default value.

    What the suite's balance parameters give when none is overridden (`declare_supervisor`
    declares them with these defaults); `values` replaces SupervisorConfig fields.

    Raises:
        ValueError: defaults without a run's laws, or a bad value.
    """
    if defaults.laws is None:
        msg = 'supervisor_config_of needs the laws of a run (core_defaults with a run)'
        raise ValueError(msg)
    kwargs: dict[str, object] = {f'{p}_law': defaults.laws[p] for p in PLANES}
    kwargs |= {f'{p}_params': defaults.plane_params[p] for p in PLANES}
    kwargs |= defaults.options or {}
    kwargs |= values or {}
    return SupervisorConfig(**kwargs)  # type: ignore[arg-type]  # checked by its __init__


def suite_spec(bridge_params: Mapping[str, str], run: RunSpec | None, *,
               supervisor: SupervisorConfig, estimator: CopEstimatorConfig,
               command_timeout_s: float = 0.0, boards_after_write: bool = False,
               reset_window_cycles: int = RESET_WINDOW_CYCLES,
               calibration: LoadCellCalibrationRecord | None = None) -> CycleSpec:
    """The composed suite's cycle of its parameters (the values its nodes declared).

    Args:
        bridge_params: the bridge's `config_file`, `interface` and `channel`.
        run: the lockstep run of the mock (None: the robot's boards).
        supervisor: the balance parameters' configuration.
        estimator: the estimator parameters' configuration.
        command_timeout_s: the composed command age limit, s (0 = the file's).
        boards_after_write: with a run, the boards run after the D/A write.
        reset_window_cycles: cycles a reset asks the bridge to clear its latch.
        calibration: the load-cell calibration loaded from `calibration_file` (None: none).
    """
    boards = (BOARDS_NONE if run is None
              else BOARDS_AFTER_WRITE if boards_after_write else BOARDS_BEFORE_READ)
    return CycleSpec(supervisor, estimator, bridge_file=bridge_params['config_file'],
                     interface=bridge_params.get('interface', ''),
                     channel=bridge_params.get('channel', ''),
                     command_timeout_s=command_timeout_s, run=run, boards=boards,
                     reset_window_cycles=reset_window_cycles, fast_can=True,
                     calibration=calibration)
