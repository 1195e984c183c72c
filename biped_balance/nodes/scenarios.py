"""Named mock scenarios of the suite (until the lockstep runner's scenario set is merged)."""

from __future__ import annotations

import dataclasses
import math

from hardware_bridge.mock import MockConfig, PiecewiseLinear, Scenario

#: The paper's Sec. 4.2 pilot: an upward 0.11 rad slope, flattened at this time within 0.5 s.
PILOT_SLOPE_RAD = -0.11
PILOT_FLATTEN_S = 6.0


def _pilot(config: MockConfig) -> MockConfig:
    robot = config.robot
    theta0 = -PILOT_SLOPE_RAD + math.asin(robot.ankle_height_m * math.sin(-PILOT_SLOPE_RAD)
                                          / robot.com_height_m)
    scenario = Scenario(ground_pitch=PiecewiseLinear(
        [0.0, PILOT_FLATTEN_S, PILOT_FLATTEN_S + 0.5],
        [PILOT_SLOPE_RAD, PILOT_SLOPE_RAD, 0.0]))
    return dataclasses.replace(config, robot=dataclasses.replace(
        robot, initial_sagittal_theta_rad=theta0), scenario=scenario)


SCENARIOS = {'pilot-slope': _pilot, 'flat': lambda c: dataclasses.replace(c, scenario=Scenario())}


def scenario_mock_config(config: MockConfig, name: str) -> MockConfig:
    """The mock configuration with the named scenario applied.

    Raises:
        ValueError: an unknown name.
    """
    try:
        make = SCENARIOS[name]
    except KeyError:
        msg = f'unknown scenario {name!r} (known: {", ".join(sorted(SCENARIOS))})'
        raise ValueError(msg) from None
    return make(config)


