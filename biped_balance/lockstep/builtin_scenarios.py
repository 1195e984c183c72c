"""The built-in scenarios: the paper's Sec. 4 experiments and two more (`builtin_scenario`)."""

from __future__ import annotations

import math
from typing import Any, Final

from biped_balance.lockstep.run_spec import (
    PILOT_SLOPE_RAD,
    SEC33_DEMO_GAINS,
    SEC43_GAINS,
    PlaneGains,
    RunSpec,
    ScenarioSpec,
    did_you_mean,
)


def _profile(times: list[float], values: list[float]) -> dict[str, list[float]]:
    return {'times_s': list(times), 'values': list(values)}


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


def builtin_scenario(name: str) -> ScenarioSpec:
    """Return a built-in scenario.

    Raises:
        ValueError: unknown name (naming the closest one and the list).
    """
    if name not in SCENARIOS:
        msg = (f'unknown scenario {name!r}{did_you_mean(name, SCENARIOS)} '
               f'(known: {", ".join(SCENARIOS)})')
        raise ValueError(msg)
    return SCENARIOS[name]()
