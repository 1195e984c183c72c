"""The mock robot's and its boards' parameters: frozen dataclasses, validated when built.

The mechanics (`RobotParams`), the A/D board and cells (`LoadCellParams`), the drive
trains (`JointParams`, `DEFAULT_JOINTS`), the D/A board and motors (`MotorParams`), the
shipped bus layouts, and `MockConfig`, the whole. Reading them from
config/mock_hardware.yaml is `hardware_bridge.mock.config`'s.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Final

from biped_common.joints import JOINT_NAMES
from biped_common.validation import check_in_range, check_int_in_range
from hardware_bridge.codec.layout import BusLayout, layout_from_params
from hardware_bridge.codec.params import ConfigError, Params
from hardware_bridge.mock.errors import MockConfigError
from hardware_bridge.mock.faults import FaultSpec
from hardware_bridge.mock.scenario import Scenario

#: Node name of the mock's parameter section.
NODE_NAME: Final[str] = 'mock_hardware'


def _check_fields(obj: object, section: str, ranges: Mapping[str, tuple[float, float]]) -> None:
    for name, (lo, hi) in ranges.items():
        x = check_in_range(f'{section}.{name}', getattr(obj, name), lo, hi,
                           error=MockConfigError, expected='a number')
        object.__setattr__(obj, name, x)


@dataclass(frozen=True)
class RobotParams:
    """The mock robot's mechanics (the "true" robot, both planes).

    The 4.12 kg robot of the paper's Sec. 4.1 is split into a body (everything above the
    ankle joints) and the two feet. Body inertias about the ankle axis: M L^2 plus a
    uniform block 0.225 m tall (0.29 m robot minus the 0.065 m ankle height) about its CoM,
    0.27 m wide in the frontal plane: sagittal 3.62 (0.15^2 + 0.225^2/12) = 0.097,
    frontal 3.62 (0.15^2 + (0.225^2 + 0.27^2)/12) = 0.119 kg m^2.

    Attributes:
        body_mass_kg: M, body above the ankles, kg.
        foot_mass_kg: m, both feet together, kg.
        com_height_m: L, ankle axis to body CoM, m.
        body_inertia_sagittal_kgm2: body inertia about the ankle pitch axis, kg m^2.
        body_inertia_frontal_kgm2: body inertia about the ankle roll axis, kg m^2.
        ankle_height_m: ankle axis above the sole, m.
        foot_com_height_m: feet CoM above the sole, m (matters only while a foot tips).
        gravity_mps2: g, m/s^2.
        cell_x_m: |x| of the front/rear cells in the sole frame, m.
        cell_y_m: |y| of the left/right cells in the sole frame, m.
        sole_y_m: |y| of each sole centre in base_footprint, m.
        initial_sagittal_theta_rad: ankle pitch angle (paper theta, sagittal) at t = 0.
        initial_frontal_theta_rad: paper theta of the frontal plane at t = 0
            (= -ankle roll).
        start_balanced: start both planes in the posture the balance law settles to for
            the ground and push at t = 0 (`stationary_angle_rad`: the CoP at the support
            centre, the ankle height included), instead of the two angles above.
        max_step_s: longest physics step; longer cycles are sub-stepped, s.
    """

    body_mass_kg: float = 3.62
    foot_mass_kg: float = 0.50
    com_height_m: float = 0.15
    body_inertia_sagittal_kgm2: float = 0.097
    body_inertia_frontal_kgm2: float = 0.119
    ankle_height_m: float = 0.065
    foot_com_height_m: float = 0.02
    gravity_mps2: float = 9.81
    cell_x_m: float = 0.07
    cell_y_m: float = 0.04
    sole_y_m: float = 0.075
    initial_sagittal_theta_rad: float = 0.0
    initial_frontal_theta_rad: float = 0.0
    start_balanced: bool = False
    max_step_s: float = 0.001

    def __post_init__(self) -> None:
        """Validate ranges; raise MockConfigError naming the field."""
        if not isinstance(self.start_balanced, bool):
            msg = f'robot.start_balanced must be true or false, got {self.start_balanced!r}'
            raise MockConfigError(msg)
        _check_fields(self, 'robot', {
            'body_mass_kg': (0.1, 100.0), 'foot_mass_kg': (0.0, 20.0),
            'com_height_m': (0.01, 2.0), 'body_inertia_sagittal_kgm2': (1e-4, 100.0),
            'body_inertia_frontal_kgm2': (1e-4, 100.0), 'ankle_height_m': (0.0, 0.5),
            'foot_com_height_m': (0.0, 0.5), 'gravity_mps2': (0.1, 50.0),
            'cell_x_m': (0.005, 0.5), 'cell_y_m': (0.005, 0.5), 'sole_y_m': (0.0, 0.5),
            'initial_sagittal_theta_rad': (-0.6, 0.6), 'initial_frontal_theta_rad': (-0.6, 0.6),
            'max_step_s': (1e-5, 0.01),
        })
        if self.sole_y_m <= self.cell_y_m:
            msg = f'robot.sole_y_m ({self.sole_y_m}) must exceed robot.cell_y_m ({self.cell_y_m})'
            raise MockConfigError(msg)

    @property
    def total_mass_kg(self) -> float:
        """Body plus feet, kg."""
        return self.body_mass_kg + self.foot_mass_kg


@dataclass(frozen=True)
class LoadCellParams:
    """The A/D board and the load cells' "true" hardware (before the bridge's calibration).

    counts = offset + gain * force + noise, rounded, clipped to 0..65535; each cell's offset
    and gain deviate from nominal by a seeded normal draw (std `offset_spread_counts`,
    `gain_spread` relative), so that tare and calibration matter.

    Attributes:
        counts_per_newton: nominal gain, counts/N.
        offset_counts: nominal unloaded reading, counts.
        offset_spread_counts: std of the per-cell offset deviation, counts.
        gain_spread: std of the per-cell relative gain deviation.
        noise_std_counts: white measurement noise, counts (1000 counts = 1 N).
    """

    counts_per_newton: float = 1000.0
    offset_counts: float = 5000.0
    offset_spread_counts: float = 40.0
    gain_spread: float = 0.005
    noise_std_counts: float = 20.0

    def __post_init__(self) -> None:
        """Validate ranges; raise MockConfigError naming the field."""
        _check_fields(self, 'load_cells', {
            'counts_per_newton': (1.0, 1e5), 'offset_counts': (0.0, 65535.0),
            'offset_spread_counts': (0.0, 5000.0), 'gain_spread': (0.0, 0.2),
            'noise_std_counts': (0.0, 5000.0),
        })


@dataclass(frozen=True)
class JointParams:
    """One joint's drive train and friction (joint side).

    Attributes:
        gear_ratio: gearhead reduction.
        efficiency: gearhead efficiency (joint torque = motor torque * ratio * efficiency).
        viscous_nms_per_rad: viscous friction at the joint, N m s/rad.
        coulomb_nm: Coulomb friction at the joint, N m (smoothed, see MotorParams).
        encoder_sign: +1 or -1, counting direction of the encoder relative to the joint.
    """

    gear_ratio: float
    efficiency: float
    viscous_nms_per_rad: float
    coulomb_nm: float
    encoder_sign: float = 1.0

    def __post_init__(self) -> None:
        """Validate ranges; raise MockConfigError naming the field."""
        _check_fields(self, 'joint', {
            'gear_ratio': (1.0, 1000.0), 'efficiency': (0.05, 1.0),
            'viscous_nms_per_rad': (0.0, 10.0), 'coulomb_nm': (0.0, 10.0),
            'encoder_sign': (-1.0, 1.0),
        })
        if self.encoder_sign not in (-1.0, 1.0):
            msg = f'joint.encoder_sign must be +1 or -1, got {self.encoder_sign}'
            raise MockConfigError(msg)


#: Default drive trains: the robot's ratios and efficiencies. Ankle friction: Coulomb
#: 0.03 N m (the specified figure) and viscous 0.15 N m s/rad per joint. In the composed
#: cycle's pilot-slope scenario (bridge, estimator, supervisor; slope flattened within
#: 1 s) the Coulomb term is what holds the robot: viscous 0.0, 0.02 or 0.15 all hold it,
#: without the Coulomb term it falls (5 s, 12.7 s). The viscous 0.15 matters for the
#: harsher 0.5 s flattening through the frames with a minimal bridge (the Sec. 4.2 gains
#: fall within 3 s with 0.0 or 0.02, hold with 0.15; test_mock_closed_loop.py) and for
#: the Sec. 4.3 gains through 5, 6.3 and 9 deg (docs/mock-hardware.md). The hip joints
#: are held rigid, their friction is never used.
DEFAULT_JOINTS: Final[dict[str, JointParams]] = {
    'left_ankle_roll': JointParams(66.0, 0.75, 0.15, 0.03),
    'right_ankle_roll': JointParams(66.0, 0.75, 0.15, 0.03),
    'left_ankle_pitch': JointParams(28.0, 0.80, 0.15, 0.03),
    'right_ankle_pitch': JointParams(28.0, 0.80, 0.15, 0.03),
    'leg_swing': JointParams(111.0, 0.72, 0.06, 0.10),
    'lateral_sway': JointParams(111.0, 0.72, 0.06, 0.10),
}


@dataclass(frozen=True)
class MotorParams:
    """The D/A board, the current amplifiers and the motors (shared by all joints).

    Attributes:
        dac_full_scale_v: output for code +32768 (code -32768 -> -full scale), V.
        dac_bits: effective D/A resolution (16: every code; fewer drop low bits).
        amplifier_a_per_v: current-mode amplifier gain, A/V.
        torque_constant_nm_per_a: motor torque constant (Maxon RE25: 0.0234), N m/A.
        rotor_inertia_kgm2: motor rotor inertia (RE25 ~1.1e-6); each ankle joint adds
            ratio^2 times it to its plane's body inertia, kg m^2.
        coulomb_smoothing_radps: Coulomb friction is coulomb_nm * tanh(qdot / this), rad/s.
        actuation_delay_cycles: cycles between a command's arrival and the physics step
            it drives (1: the command read at cycle k acts over [t_k, t_k+1]).
        watchdog_s: the D/A board zeroes its outputs after this long without a command, s.
        encoder_counts_per_rev: encoder counts per motor revolution (500 CPT x4).
        encoder_start_counts: counter value at t = 0 for every joint; -1 draws a seeded
            random value per joint (incremental counters start anywhere).
    """

    dac_full_scale_v: float = 10.0
    dac_bits: int = 16
    amplifier_a_per_v: float = 0.3
    torque_constant_nm_per_a: float = 0.0234
    rotor_inertia_kgm2: float = 1.08e-6
    coulomb_smoothing_radps: float = 0.01
    actuation_delay_cycles: int = 1
    watchdog_s: float = 0.010
    encoder_counts_per_rev: int = 2000
    encoder_start_counts: int = -1

    def __post_init__(self) -> None:
        """Validate ranges; raise MockConfigError naming the field."""
        _check_fields(self, 'motors', {
            'dac_full_scale_v': (0.1, 100.0), 'amplifier_a_per_v': (0.0, 100.0),
            'torque_constant_nm_per_a': (1e-4, 10.0), 'rotor_inertia_kgm2': (0.0, 1e-2),
            'coulomb_smoothing_radps': (1e-5, 10.0), 'watchdog_s': (1e-4, 10.0),
        })
        for name, lo, hi in (('dac_bits', 1, 16), ('actuation_delay_cycles', 0, 100),
                             ('encoder_counts_per_rev', 1, 1 << 20),
                             ('encoder_start_counts', -1, 65535)):
            check_int_in_range(f'motors.{name}', getattr(self, name), lo, hi,
                               error=MockConfigError)


def default_layout(kind: str = 'fd') -> BusLayout:
    """Return the shipped bus layout: 'fd' (one CAN FD bus) or 'classic' (two buses).

    The virtual channels are 'biped_fd' (FD) and 'biped_sensors' / 'biped_dac' (classic).

    Raises:
        MockConfigError: unknown kind.
    """
    if kind == 'fd':
        values: dict[str, Any] = {
            'dbc_file': 'biped_io_fd.dbc',
            'bus_names': ['can0'],
            'buses': {'can0': {
                'interface': 'virtual', 'channel': 'biped_fd', 'fd': True,
                'bitrate': 1_000_000, 'data_bitrate': 2_000_000,
                'messages': ['ADC_LOADCELLS', 'ENC_COUNTS', 'DAC_COMMAND', 'DAC_ACK'],
            }},
        }
    elif kind == 'classic':
        values = {
            'dbc_file': 'biped_io_classic.dbc',
            'bus_names': ['can0', 'can1'],
            'buses': {
                'can0': {
                    'interface': 'virtual', 'channel': 'biped_sensors', 'fd': False,
                    'bitrate': 1_000_000,
                    'messages': ['ADC_LOADCELLS_A', 'ADC_LOADCELLS_B', 'ADC_LOADCELLS_C',
                                 'ENC_COUNTS_A', 'ENC_COUNTS_B'],
                },
                'can1': {
                    'interface': 'virtual', 'channel': 'biped_dac', 'fd': False,
                    'bitrate': 1_000_000,
                    'messages': ['DAC_COMMAND_A', 'DAC_COMMAND_B', 'DAC_ACK'],
                },
            },
        }
    else:
        msg = f"unknown layout {kind!r} (known: 'fd', 'classic')"
        raise MockConfigError(msg)
    try:
        return layout_from_params(Params(values, f'<default {kind} layout>', NODE_NAME))
    except ConfigError as exc:
        raise MockConfigError(str(exc)) from exc


@dataclass(frozen=True)
class MockConfig:
    """Everything the mock hardware needs: robot, boards, bus layout, scenario, faults.

    Attributes:
        seed: seeds every random draw (cell deviations, noise, encoder phases, garbage).
        robot: mechanics.
        load_cells: A/D board and cells.
        motors: D/A board, amplifiers, motors, encoders.
        joints: per-joint drive train (all six joints).
        scenario: ground and pushes over time.
        faults: scheduled faults.
        layout: bus layout (DBC, buses, which message on which bus); None: default FD.
    """

    seed: int = 0
    robot: RobotParams = field(default_factory=RobotParams)
    load_cells: LoadCellParams = field(default_factory=LoadCellParams)
    motors: MotorParams = field(default_factory=MotorParams)
    joints: Mapping[str, JointParams] = field(default_factory=lambda: dict(DEFAULT_JOINTS))
    scenario: Scenario = field(default_factory=Scenario)
    faults: tuple[FaultSpec, ...] = ()
    layout: BusLayout | None = None

    def __post_init__(self) -> None:
        """Check the joint set and the types of the parts."""
        check_int_in_range('seed', self.seed, 0, (1 << 63) - 1, error=MockConfigError)
        if set(self.joints) != set(JOINT_NAMES):
            missing = sorted(set(JOINT_NAMES) - set(self.joints))
            unknown = sorted(set(self.joints) - set(JOINT_NAMES))
            msg = f'joints: missing {missing}, unknown {unknown}'
            raise MockConfigError(msg)
        object.__setattr__(self, 'faults', tuple(self.faults))
        for fault in self.faults:
            if not isinstance(fault, FaultSpec):
                msg = f'faults must be FaultSpec instances, got {type(fault).__name__}'
                raise MockConfigError(msg)
        if self.layout is None:
            object.__setattr__(self, 'layout', default_layout('fd'))

    def with_faults(self, *faults: FaultSpec) -> MockConfig:
        """Return a copy with `faults` added to the schedule."""
        return replace(self, faults=(*self.faults, *faults))

    def with_scenario(self, scenario: Scenario) -> MockConfig:
        """Return a copy with another scenario."""
        return replace(self, scenario=scenario)

