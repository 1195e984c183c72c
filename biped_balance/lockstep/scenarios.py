"""The lockstep runner's scenarios (the paper's Sec. 4 experiments and two more) and their YAML."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Final

import yaml

from balance_controller.control_law.constrained import CONTROL_LAWS, DEFAULT_COP_MARGIN_M
from balance_controller.control_law.laws import LawKind
from biped_common.messages import TOPIC_BY_NAME
from biped_common.validation import check_finite, check_int_in_range, check_positive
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


def _profile(times: list[float], values: list[float]) -> dict[str, list[float]]:
    return {'times_s': list(times), 'values': list(values)}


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
                msg = f'rates_hz: unknown topic {topic!r}{_suggest(topic, TOPIC_BY_NAME)}'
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
                    msg = (f'{name}: unknown key {key!r}{_suggest(key, ("times_s", "values"))}'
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


def _flatten(slope: float, at_s: float, over_s: float) -> dict[str, list[float]]:
    return _profile([0.0, at_s, at_s + over_s], [slope, slope, 0.0])


def _pilot_slope() -> ScenarioSpec:
    run = RunSpec(
        name='pilot-slope',
        description='Sec. 4.2: 0.11 rad up-slope, PD hold 2 s, law (20) with Kd 0.001, Kp 20, '
                    'Kf 90, slope flattened at 10 s within 1 s',
        duration_s=20.0,
        ground_pitch=_flatten(-PILOT_SLOPE_RAD, 10.0, 1.0),
    )
    return ScenarioSpec('pilot-slope', run.description, (run,))


#: The Sec. 4.3 slopes, degrees: 6.3 (the pilot's, where the paper's robot fell without the
#: compensation) and 5 (Figs. 12 and 13).
SEC43_SLOPES_DEG: Final[tuple[float, ...]] = (6.3, 5.0)

#: The law of each gc-vs-nogc run-name suffix.
GC_LAWS: Final[dict[str, str]] = {'gc': 'gc', 'nogc': 'no-gc'}


def _slope_name(deg: float) -> str:
    return f'{deg:g}deg'


def _gc_vs_nogc() -> ScenarioSpec:
    runs = []
    kd, kp, kf = SEC43_GAINS
    for deg in SEC43_SLOPES_DEG:
        for suffix, law in GC_LAWS.items():
            what = ('with gravity compensation, law (2)' if suffix == 'gc'
                    else 'without gravity compensation, law (1)')
            runs.append(RunSpec(
                f'sec43-{_slope_name(deg)}-{suffix}',
                f"Sec. 4.3, the paper's gains (Kd 0.2, Kp 28.2, Kf 0.18), {what}: {deg:g} "
                'degree up-slope flattened at 10 s within 1 s',
                duration_s=20.0, sagittal=PlaneGains(law, kd, kp, kf),
                ground_pitch=_flatten(-math.radians(deg), 10.0, 1.0)))
    kd, kp, kf = SEC33_DEMO_GAINS
    for suffix, law in GC_LAWS.items():
        runs.append(RunSpec(
            f'sec33-effect-{suffix}',
            "Sec. 3.3 effect, gains chosen near law (1)'s limit (Kd 1.25, Kp 6, Kf 0.11; not "
            f"the paper's experiment), law {'(2)' if suffix == 'gc' else '(1)'}: 5 degree "
            'up-slope flattened at 10 s within 1 s',
            duration_s=20.0, sagittal=PlaneGains(law, kd, kp, kf),
            ground_pitch=_flatten(-math.radians(5.0), 10.0, 1.0)))
    return ScenarioSpec(
        'gc-vs-nogc', "Sec. 4.3 at the paper's gains on the 6.3 and 5 degree slopes, law (2) "
        "and law (1) (no gravity compensation); then the Sec. 3.3 effect with gains chosen "
        "near law (1)'s limit", tuple(runs))


#: Fig. 14's five runs: (flattening start, flattening time), s. The slope was flattened by
#: hand, fast but survivable, so start and speed varied. With law (1) and the Sec. 4.3
#: gains on 9 degrees the mock falls when flattened within 0.32 s and its |CoP| stays below
#: the paper's 0.05 m alignment threshold from 0.38 s on: the five lie in between.
FIG14_FLATTENINGS: Final[tuple[tuple[float, float], ...]] = (
    (10.0, 0.34), (10.15, 0.345), (9.9, 0.35), (10.3, 0.355), (10.05, 0.36))

#: Flattening times of the speed sweep (flatten-speed), s.
FLATTEN_SPEED_S: Final[tuple[float, ...]] = (0.02, 0.1, 0.3, 1.0, 3.0)

#: The Sec. 4.4 slope, degrees ("on the steeper slope than this, the robot has slipped").
SEC44_SLOPE_DEG: Final[float] = 9.0

#: Fig. 14's law: its caption says "without gravity compensation" (law (1)); the text says
#: the conditions were Sec. 4.3's, which ran both laws.
FIG14_LAW: Final[str] = 'no-gc'


def _reproducibility() -> ScenarioSpec:
    slope = math.radians(SEC44_SLOPE_DEG)
    kd, kp, kf = SEC43_GAINS
    runs = tuple(
        RunSpec(f'fig14-{k}', f'Sec. 4.4 / Fig. 14 run {k}: 9 degree up-slope flattened at '
                f'{at:g} s within {dt:g} s, law (1) (Fig. 14: without gravity compensation), '
                'Sec. 4.3 gains', duration_s=20.0, seed=k - 1,
                sagittal=PlaneGains(FIG14_LAW, kd, kp, kf),
                ground_pitch=_flatten(-slope, at, dt))
        for k, (at, dt) in enumerate(FIG14_FLATTENINGS, start=1))
    return ScenarioSpec('reproducibility', "Sec. 4.4 / Fig. 14: five fast flattenings of a 9 "
                        'degree slope that the robot survives, law (1), Sec. 4.3 gains (the '
                        'report realigns them and draws the mean and 95 % band)', runs)


def _flatten_speed() -> ScenarioSpec:
    slope = math.radians(SEC44_SLOPE_DEG)
    kd, kp, kf = SEC43_GAINS
    runs = tuple(
        RunSpec(f'flatten-{dt:g}s', f'Sec. 4.4: 9 degree up-slope flattened at 10 s within '
                f'{dt:g} s, law (1), Sec. 4.3 gains', duration_s=20.0,
                sagittal=PlaneGains(FIG14_LAW, kd, kp, kf),
                ground_pitch=_flatten(-slope, 10.0, dt))
        for dt in FLATTEN_SPEED_S)
    return ScenarioSpec('flatten-speed', 'Sec. 4.4: the 9 degree slope flattened at several '
                        'speeds ("depending on the slope-flattening speed, the robot sometimes '
                        'fell over: it never did at an intentional slow change")', runs)


def _frontal_slope() -> ScenarioSpec:
    run = RunSpec(
        name='frontal-slope',
        description='the pilot experiment in roll: ground rolled 0.11 rad (left side up), '
                    'PD hold 2 s, law (20), flattened at 10 s within 1 s',
        duration_s=20.0,
        ground_roll=_flatten(PILOT_SLOPE_RAD, 10.0, 1.0),
    )
    return ScenarioSpec('frontal-slope', run.description, (run,))


def _push() -> ScenarioSpec:
    run = RunSpec(
        name='push',
        description='a steady 4 N forward push on the body CoM from 5 s (ramped over 0.5 s), '
                    'flat ground, law (20): the robot leans into it, the CoP back at the centre',
        duration_s=15.0,
        push_x=_profile([0.0, 5.0, 5.5], [0.0, 0.0, 4.0]),
    )
    return ScenarioSpec('push', run.description, (run,))


#: The built-in scenarios by name.
SCENARIOS: Final[dict[str, Any]] = {
    'pilot-slope': _pilot_slope,
    'gc-vs-nogc': _gc_vs_nogc,
    'reproducibility': _reproducibility,
    'flatten-speed': _flatten_speed,
    'frontal-slope': _frontal_slope,
    'push': _push,
}


def _suggest(key: str, known: Any) -> str:
    close = difflib.get_close_matches(str(key), sorted(str(k) for k in known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ''


def builtin_scenario(name: str) -> ScenarioSpec:
    """Return a built-in scenario.

    Raises:
        ValueError: unknown name (naming the closest one and the list).
    """
    if name not in SCENARIOS:
        msg = (f'unknown scenario {name!r}{_suggest(name, SCENARIOS)} '
               f'(known: {", ".join(SCENARIOS)})')
        raise ValueError(msg)
    return SCENARIOS[name]()


_RUN_KEYS: Final[frozenset[str]] = frozenset(f.name for f in fields(RunSpec)) - {'name'}
_FILE_KEYS: Final[frozenset[str]] = _RUN_KEYS | {'scenario', 'runs'}
_GAIN_KEYS: Final[frozenset[str]] = frozenset(f.name for f in fields(PlaneGains))


def _check_keys(where: str, data: Mapping[str, Any], known: frozenset[str]) -> None:
    for key in data:
        if key not in known:
            msg = (f'{where}: unknown key {key!r}{_suggest(key, known)} '
                   f'(known: {", ".join(sorted(known))})')
            raise ValueError(msg)


def _apply(run: RunSpec, where: str, data: Mapping[str, Any]) -> RunSpec:
    """`run` with the overrides of a YAML mapping (keys checked, gains merged)."""
    if not isinstance(data, Mapping):
        msg = f'{where}: expected a mapping, got {data!r}'
        raise ValueError(msg)
    _check_keys(where, data, _RUN_KEYS)
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key in ('sagittal', 'frontal'):
            if not isinstance(value, Mapping):
                msg = f'{where}.{key}: expected a mapping of law, kd, kp, kf, got {value!r}'
                raise ValueError(msg)
            _check_keys(f'{where}.{key}', value, _GAIN_KEYS)
            try:
                changes[key] = replace(getattr(run, key), **value)
            except (TypeError, ValueError) as exc:
                msg = f'{where}.{key}.{exc}'
                raise ValueError(msg) from None
        elif key in ('faults', 'mock', 'rates_hz') and value is not None:
            if not isinstance(value, Mapping):
                msg = f'{where}.{key}: expected a mapping, got {value!r}'
                raise ValueError(msg)
            changes[key] = dict(value)
        else:
            changes[key] = value
    try:
        return replace(run, **changes)
    except TypeError as exc:
        msg = f'{where}: {exc}'
        raise ValueError(msg) from None
    except ValueError as exc:
        msg = f'{where}: {exc}'
        raise ValueError(msg) from None


def scenario_from_mapping(data: Mapping[str, Any], name: str | None = None,
                          source: str = '<mapping>') -> ScenarioSpec:
    """A built-in scenario with the overrides of a scenario file's mapping.

    Top-level keys (any RunSpec field but `name`) apply to every run; `runs: {run name:
    {...}}` overrides single runs; `scenario:` names the built-in to start from (or `name`).

    Raises:
        ValueError: unknown key (with the closest known one), unknown run or scenario, bad
            value (named with its place in the file).
    """
    if not isinstance(data, Mapping):
        msg = f'{source}: a scenario file holds a mapping, got {type(data).__name__}'
        raise ValueError(msg)
    _check_keys(source, data, _FILE_KEYS)
    base_name = name or data.get('scenario')
    if not base_name:
        msg = f'{source}: no scenario named (give --scenario or a scenario: key)'
        raise ValueError(msg)
    base = builtin_scenario(str(base_name))
    common = {k: v for k, v in data.items() if k not in ('scenario', 'runs')}
    per_run = data.get('runs') or {}
    if not isinstance(per_run, Mapping):
        msg = f'{source}: runs must map run names to overrides, got {per_run!r}'
        raise ValueError(msg)
    names = [r.name for r in base.runs]
    for run_name in per_run:
        if run_name not in names:
            msg = (f'{source}: runs: no run {run_name!r} in {base.name}'
                   f'{_suggest(run_name, names)} (runs: {", ".join(names)})')
            raise ValueError(msg)
    runs = []
    for run in base.runs:
        run = _apply(run, source, common)
        if run.name in per_run:
            run = _apply(run, f'{source}: runs.{run.name}', per_run[run.name])
        runs.append(run)
    return replace(base, runs=tuple(runs))


def load_scenario(name: str | None, path: str | Path | None = None) -> ScenarioSpec:
    """A built-in scenario, overridden by a scenario YAML file if given.

    Raises:
        ValueError: bad name, unreadable or invalid file (the reason names the key).
    """
    if path is None:
        if not name:
            msg = 'no scenario given (--scenario NAME)'
            raise ValueError(msg)
        return builtin_scenario(name)
    path = Path(path)
    try:
        text = path.read_text(encoding='utf8')
    except OSError as exc:
        msg = f'--scenario-file: cannot read {path}: {exc.strerror or exc}'
        raise ValueError(msg) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        msg = f'{path}: invalid YAML: {str(exc).splitlines()[0]}'
        raise ValueError(msg) from None
    return scenario_from_mapping(data or {}, name, str(path))
