"""A lockstep run's spec: the law per plane (`PlaneGains`), one run (`RunSpec`), a scenario."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from balance_controller.control_law.constrained import (
    CONTROL_LAWS,
    DEFAULT_CONSTRAINED_DAMPING_DEADBAND_RADPS,
    DEFAULT_CONSTRAINED_DAMPING_RATIO,
    DEFAULT_COP_MARGIN_M,
    MAX_CONSTRAINED_DAMPING_DEADBAND_RADPS,
    MAX_CONSTRAINED_DAMPING_RATIO,
)
from balance_controller.control_law.ground import GROUND_OBSERVER_MODES
from balance_controller.control_law.laws import LawKind
from balance_controller.control_law.push import (
    DEFAULT_CELL_BANDWIDTH_RADPS,
    MAX_CELL_BANDWIDTH_RADPS,
    PUSH_OBSERVER_MODES,
)
from biped_common.messages import TOPIC_BY_NAME
from biped_common.validation import (
    check_finite,
    check_in_range,
    check_int_in_range,
    check_positive,
)
from hardware_bridge.mock import MockConfig, mock_config_from_dict

#: Law (20) gains of the paper's Sec. 4.2 pilot experiment (K_f in CoP units).
PILOT_GAINS: Final[tuple[float, float, float]] = (0.001, 20.0, 90.0)
#: Sec. 4.3 / 4.4 gains (the LQR design after the friction identification), K_f in force
#: units (law (2) / (1)).
SEC43_GAINS: Final[tuple[float, float, float]] = (0.2, 28.2, 0.18)
#: Gains of the Sec. 3.3 demonstration in gc-vs-nogc (law (2) / (1), K_f in force units):
#: Table 1's K_d and K_p, K_f 0.11, chosen near law (1)'s limit. At the paper's Sec. 4.3 gains
#: the analysis predicts nearly equal loops with and without the compensation (critical K_f
#: 0.288 with law (1), 0.298 with law (2), with the drives' 0.3 N·m·s/rad: K_p = 28.2 dwarfs
#: M g L = 5.3 N·m), so the mock shows no difference there; with K_p = 6 ~ M g L it matters as
#: in Sec. 3.3: law (1)'s critical K_f is 0.123, law (2)'s 0.58, and K_f = 0.11 keeps law
#: (1) stable (the supervisor accepts it) but lightly damped.
SEC33_DEMO_GAINS: Final[tuple[float, float, float]] = (1.25, 6.0, 0.11)
#: The paper gives no frontal gains: the Sec. 4.3 set in CoP units for law (20)
#: (K_f = 0.18 / K_w, K_w = l / W with l = 0.115 m, the half width of the two feet, and
#: W = 40.4 N): K_f = 0.18 x 40.4 / 0.115 = 63.
FRONTAL_COP_GAINS: Final[tuple[float, float, float]] = (0.2, 28.2, 63.0)

#: The Sec. 4.2 slope: sin^-1(45/410) = 0.11 rad (6.3 degrees), upward for the robot
#: (ground_pitch = -0.11: toe up).
PILOT_SLOPE_RAD: Final[float] = 0.11


def did_you_mean(key: str, known: Any) -> str:
    """The hint " (did you mean 'x'?)" naming the closest of `known` to `key`, or ''."""
    close = difflib.get_close_matches(str(key), sorted(str(k) for k in known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ''


@dataclass(frozen=True)
class PlaneGains:
    """The balance law of one plane.

    Attributes:
        law: 'gc-cop' (law (20), K_f in N·m/(m·s)), 'gc' (law (2), K_f in N·m/(N·s)) or
            'no-gc' (law (1)).
        kd: K_d, N·m·s/rad.
        kp: K_p, N·m/rad.
        kf: K_f (units of the law).
    """

    law: str = 'gc-cop'
    kd: float = PILOT_GAINS[0]
    kp: float = PILOT_GAINS[1]
    kf: float = PILOT_GAINS[2]

    def __post_init__(self) -> None:
        """Validate (ValueError naming the field)."""
        try:
            LawKind(self.law)
        except ValueError:
            known = ', '.join(k.value for k in LawKind)
            msg = f'law: unknown law {self.law!r} (known: {known})'
            raise ValueError(msg) from None
        for name in ('kd', 'kp', 'kf'):
            value = check_finite(name, getattr(self, name))
            if value < 0.0:
                msg = f'{name} must be >= 0, got {value}'
                raise ValueError(msg)
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class RunSpec:
    """One lockstep run: the robot's environment, the law, the duration.

    Profiles (`ground_pitch`, `ground_roll` in rad, `push_x`, `push_y` in N) are a number
    (constant) or `{times_s: [...], values: [...]}`, piecewise linear, constant outside;
    `ground_pitch` + = toe down (the paper's upward slope is negative), `ground_roll` + =
    left side up, pushes on the body CoM in base_footprint.

    Attributes:
        name: the run's name (the bag's directory name).
        description: one line.
        duration_s: simulated time, s (1 kHz ticks).
        hold_duration_s: PD hold before the balance law (paper: 2 s).
        sagittal: law of the ankle pitch.
        frontal: law of the ankle roll.
        ground_pitch: ground pitch profile, rad.
        ground_roll: ground roll profile, rad.
        push_x: push along +x, N.
        push_y: push along +y, N.
        start_balanced: the robot starts in the posture the law settles to on the initial
            ground (CoP centred; the experimenter's manual set-up in Sec. 4.2).
        seed: the mock's random seed (noise, offsets, encoder phases).
        faults: mock faults, `{name: {kind, target, start_s, ...}}` (docs/mock-hardware.md).
        mock: other mock parameters (`robot`, `joints`, `load_cells`, `motors` sections of
            config/mock_hardware.yaml).
        disturbance_s: when the disturbance starts (plots, settle checks); None: the first
            change of a profile after t = 0.
        rates_hz: per-topic bag rate, Hz (default: each topic's nominal rate); 0 = not
            recorded.
        control_law: 'paper' (default: the laws as given) or 'constrained' (the torque
            bounded so that its CoP stays inside the support polygon shrunk by
            `cop_margin_m`: docs/constrained-law.md).
        cop_margin_m: the constrained law's margin inside each support edge, m.
        constrained_damping_ratio: the constrained law's damping ratio of the ankle loop
            (each plane's K_d at least ``2 ratio sqrt(K_p I)``; 0: the gains' K_d), in
            [0, 10].
        constrained_damping_deadband_radps: the dead band of that added damping on the
            ankle rate, rad/s, in [0, 10].
        ground_observer: the constrained law's ground observer, 'on' (default: the law on
            the observed body angle in space, docs/constrained-law.md) or 'off'.
        push_observer: the constrained law's push observer, 'on' (default: the sudden
            external moment on the body fed forward, docs/constrained-law.md) or 'off'.
        push_cell_bandwidth_radps: the push observer's load-cell measurement's bandwidth,
            rad/s, in [0, 400] (0: the body's angle alone).
    """

    name: str
    description: str = ''
    duration_s: float = 20.0
    hold_duration_s: float = 2.0
    sagittal: PlaneGains = field(default_factory=PlaneGains)
    frontal: PlaneGains = field(default_factory=lambda: PlaneGains('gc-cop',
                                                                   *FRONTAL_COP_GAINS))
    ground_pitch: Any = 0.0
    ground_roll: Any = 0.0
    push_x: Any = 0.0
    push_y: Any = 0.0
    start_balanced: bool = True
    seed: int = 0
    faults: Mapping[str, Any] = field(default_factory=dict)
    mock: Mapping[str, Any] = field(default_factory=dict)
    disturbance_s: float | None = None
    rates_hz: Mapping[str, float] = field(default_factory=dict)
    control_law: str = 'paper'
    cop_margin_m: float = DEFAULT_COP_MARGIN_M
    constrained_damping_ratio: float = DEFAULT_CONSTRAINED_DAMPING_RATIO
    constrained_damping_deadband_radps: float = DEFAULT_CONSTRAINED_DAMPING_DEADBAND_RADPS
    ground_observer: str = 'on'
    push_observer: str = 'on'
    push_cell_bandwidth_radps: float = DEFAULT_CELL_BANDWIDTH_RADPS

    def __post_init__(self) -> None:
        """Validate what does not need the mock (ValueError naming the field)."""
        check_positive('duration_s', self.duration_s)
        if self.duration_s > 3600.0:
            msg = f'duration_s must be <= 3600 s, got {self.duration_s}'
            raise ValueError(msg)
        hold = check_finite('hold_duration_s', self.hold_duration_s)
        if hold < 0.0:
            msg = f'hold_duration_s must be >= 0, got {hold}'
            raise ValueError(msg)
        if not isinstance(self.start_balanced, bool):
            msg = f'start_balanced must be true or false, got {self.start_balanced!r}'
            raise ValueError(msg)
        check_int_in_range('seed', self.seed, 0, (1 << 63) - 1)
        for plane in ('sagittal', 'frontal'):
            if not isinstance(getattr(self, plane), PlaneGains):
                msg = f'{plane} must be PlaneGains, got {getattr(self, plane)!r}'
                raise ValueError(msg)
        for topic, rate in self.rates_hz.items():
            if topic not in TOPIC_BY_NAME:
                msg = f'rates_hz: unknown topic {topic!r}{did_you_mean(topic, TOPIC_BY_NAME)}'
                raise ValueError(msg)
            r = check_finite(f'rates_hz.{topic}', rate)
            if r < 0.0 or r > 1000.0:
                msg = f'rates_hz.{topic} must be in [0, 1000] Hz, got {r}'
                raise ValueError(msg)
        if self.disturbance_s is not None:
            check_finite('disturbance_s', self.disturbance_s)
        if self.control_law not in CONTROL_LAWS:
            msg = (f'control_law must be one of {", ".join(CONTROL_LAWS)}, got '
                   f'{self.control_law!r}')
            raise ValueError(msg)
        if check_finite('cop_margin_m', self.cop_margin_m) < 0.0:
            msg = f'cop_margin_m must be >= 0, got {self.cop_margin_m}'
            raise ValueError(msg)
        check_in_range('constrained_damping_ratio', self.constrained_damping_ratio, 0.0,
                       MAX_CONSTRAINED_DAMPING_RATIO)
        check_in_range('constrained_damping_deadband_radps',
                       self.constrained_damping_deadband_radps, 0.0,
                       MAX_CONSTRAINED_DAMPING_DEADBAND_RADPS)
        if self.ground_observer not in GROUND_OBSERVER_MODES:
            msg = (f'ground_observer must be one of {", ".join(GROUND_OBSERVER_MODES)}, got '
                   f'{self.ground_observer!r}')
            raise ValueError(msg)
        if self.push_observer not in PUSH_OBSERVER_MODES:
            msg = (f'push_observer must be one of {", ".join(PUSH_OBSERVER_MODES)}, got '
                   f'{self.push_observer!r}')
            raise ValueError(msg)
        check_in_range('push_cell_bandwidth_radps', self.push_cell_bandwidth_radps, 0.0,
                       MAX_CELL_BANDWIDTH_RADPS)

    def mock_config(self) -> MockConfig:
        """The mock's configuration of this run: `mock` overrides, seed, start, scenario, faults.

        Raises:
            MockConfigError: a bad `mock` section (naming the run).
        """
        values: dict[str, Any] = dict(self.mock)
        robot = dict(values.pop('robot', {}) or {})
        robot.setdefault('start_balanced', self.start_balanced)
        values.update(seed=self.seed, robot=robot, scenario=self.mock_scenario(),
                      faults=dict(self.faults))
        return mock_config_from_dict(values, f'run {self.name}')

    def mock_scenario(self) -> dict[str, Any]:
        """The mock's `scenario` section (config/mock_hardware.yaml format)."""
        units = {'ground_pitch': 'rad', 'ground_roll': 'rad', 'push_x': 'n', 'push_y': 'n'}
        out: dict[str, Any] = {}
        for name, unit in units.items():
            value = getattr(self, name)
            if isinstance(value, Mapping):
                extra = set(value) - {'times_s', 'values'}
                if extra:
                    key = sorted(extra)[0]
                    msg = (f'{name}: unknown key {key!r}{did_you_mean(key, ("times_s", "values"))}'
                           ' (a profile is {times_s: [...], values: [...]})')
                    raise ValueError(msg)
                out[name] = {'times_s': value.get('times_s'), f'values_{unit}': value.get('values')}
            else:
                out[name] = value
        return out

    def disturbance_time_s(self) -> float | None:
        """`disturbance_s`, or the first breakpoint after 0 where a profile changes."""
        if self.disturbance_s is not None:
            return self.disturbance_s
        first = math.inf
        for name in ('ground_pitch', 'ground_roll', 'push_x', 'push_y'):
            value = getattr(self, name)
            if isinstance(value, Mapping):
                times = list(value.get('times_s') or ())
                vals = list(value.get('values') or ())
                for k in range(1, min(len(times), len(vals))):
                    if vals[k] != vals[k - 1]:
                        first = min(first, float(times[k - 1]))
                        break
        return None if math.isinf(first) else first


@dataclass(frozen=True)
class ScenarioSpec:
    """A named set of runs (one for most; gc-vs-nogc, reproducibility, flatten-speed have more).

    Attributes:
        name: the scenario's name.
        description: what it reproduces.
        runs: the runs, each with a distinct name.
    """

    name: str
    description: str
    runs: tuple[RunSpec, ...]
