"""DacStage (one loop per cycle) gives DacCalibration.convert's codes and torques, bit for bit."""

from __future__ import annotations

import math

import pytest

from hardware_bridge.bridge.dac_stage import DacStage
from hardware_bridge.calibration import DacCalibration

DACS = (
    DacCalibration(gear_ratio=100.0, efficiency=0.8, torque_limit_nm=2.0),
    DacCalibration(gear_ratio=50.0, efficiency=0.9, torque_limit_nm=30.0),  # the DAC range clips
    DacCalibration(gear_ratio=120.0, efficiency=0.7, torque_limit_nm=1.5, code_min=-2048,
                   code_max=2047),
)


def test_codes_and_torques_are_those_of_convert_per_joint():
    stage = DacStage(DACS)
    steps = [i * 0.0137 - 40.0 for i in range(5840)]
    special = [0.0, -0.0, 2.0, -2.0, 1.5, -1.5, 30.0, -30.0, 1e-12, -1e-12, 1e9, -1e9]
    for t in steps + special:
        efforts = (t, -0.5 * t, 0.25 * t)
        codes, applied = stage.convert(efforts)
        want = [d.convert(e) for d, e in zip(DACS, efforts, strict=True)]
        assert codes == [w.code for w in want]
        # repr: the same float bits (a -0.0 too)
        assert [repr(a) for a in applied] == [repr(w.applied_torque_nm) for w in want]
        assert all(type(c) is int for c in codes)


def test_a_non_finite_effort_is_refused_as_convert_refuses_it():
    stage = DacStage(DACS)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match='not finite'):
            stage.convert((0.0, bad, 0.0))
    with pytest.raises(ValueError):
        stage.convert((0.0, 0.0))  # one effort per joint


def test_zero_is_zero_codes_and_torques():
    assert DacStage(DACS).zero() == ([0, 0, 0], [0.0, 0.0, 0.0])
