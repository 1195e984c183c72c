"""Calibration maths against hand computations: cells, tare, wrench, encoders, velocity, D/A."""

from __future__ import annotations

import math
import random

import pytest

from hardware_bridge.calibration import (
    DacCalibration,
    DacOutput,
    DifferentiatingFilter,
    EncoderCalibration,
    EncoderUnwrapper,
    LoadCellCalibration,
    TareAccumulator,
    foot_wrench,
)

X = (0.07, 0.07, -0.07, -0.07)
Y = (0.04, -0.04, 0.04, -0.04)


def test_load_cell_counts_to_newtons() -> None:
    cal = LoadCellCalibration([0.001] * 4, [5000.0] * 4)
    # 55000 counts = 50 N (rated), 5000 = 0 N, 0 counts = -5 N.
    assert cal.forces_n([55000, 5000, 0, 6234]) == pytest.approx([50.0, 0.0, -5.0, 1.234])


def test_tare_replaces_offsets_with_the_mean() -> None:
    cal = LoadCellCalibration([0.001, 0.002], [5000.0, 5000.0])
    tare = TareAccumulator(2, 4)
    samples = [(5100, 4900), (5102, 4901), (5098, 4899), (5100, 4904), (9999, 9999)]
    done = [tare.add(s) for s in samples]
    assert done == [False, False, False, True, True]  # the 5th sample is ignored
    assert tare.offsets() == pytest.approx((5100.0, 4901.0))
    cal.set_offsets(tare.offsets())
    assert cal.forces_n([6100, 4901]) == pytest.approx([1.0, 0.0])
    with pytest.raises(ValueError, match='tare incomplete: 0 of 3'):
        TareAccumulator(2, 3).offsets()
    with pytest.raises(ValueError, match='at least 1'):
        TareAccumulator(2, 0)


def test_load_cell_bad_parameters() -> None:
    with pytest.raises(ValueError, match=r'newtons_per_count\[1\] = 0.0 must be > 0'):
        LoadCellCalibration([0.001, 0.0], [0, 0])
    with pytest.raises(ValueError, match=r'offset_counts\[0\] = nan is not finite'):
        LoadCellCalibration([0.001], [math.nan])
    with pytest.raises(ValueError, match='expected 2 values'):
        LoadCellCalibration([0.001, 0.001], [0.0])


def test_foot_wrench_hand_computed() -> None:
    # 10 N on the front-left cell only: Fz = 10, Mx = 0.04 * 10, My = -0.07 * 10.
    w = foot_wrench([10.0, 0.0, 0.0, 0.0], X, Y)
    assert (w.force_z_n, w.torque_x_nm, w.torque_y_nm) == pytest.approx((10.0, 0.4, -0.7))
    # Forces 4, 3, 2, 1 N: Fz 10; Mx = 0.04 (4 - 3 + 2 - 1) = 0.08;
    # My = -0.07 (4 + 3 - 2 - 1) = -0.28 -> CoP x = 0.028 m forward, y = 0.008 m left.
    w = foot_wrench([4.0, 3.0, 2.0, 1.0], X, Y)
    assert (w.force_z_n, w.torque_x_nm, w.torque_y_nm) == pytest.approx((10.0, 0.08, -0.28))
    assert -w.torque_y_nm / w.force_z_n == pytest.approx(0.028)
    assert w.torque_x_nm / w.force_z_n == pytest.approx(0.008)


def test_encoder_counts_to_radians_with_wrap_around() -> None:
    cal = EncoderCalibration(counts_per_motor_rev=2000, gear_ratio=28)
    enc = EncoderUnwrapper(cal)
    # Start-up at 65000: zero there.
    assert enc.update(65000) == 0.0
    # +1000 counts across the wrap: 65000 -> 464 (65000 + 1000 - 65536).
    assert enc.update(464) == pytest.approx(2 * math.pi * 1000 / (2000 * 28))
    # Back down across the wrap to 64000: -1000 counts from start.
    assert enc.update(64000) == pytest.approx(-2 * math.pi * 1000 / (2000 * 28))
    assert enc.unwrapped_counts == -1000 and enc.last_step_counts == -2000
    # A full joint revolution in 56 steps of 1000 counts ends at +2 pi.
    enc2 = EncoderUnwrapper(cal)
    raw = 30000
    enc2.update(raw)
    for _ in range(56):
        raw = (raw + 1000) % 65536
        angle = enc2.update(raw)
    assert angle == pytest.approx(2 * math.pi)


def test_encoder_sign_gear_and_zero_offset() -> None:
    cal = EncoderCalibration(2000, 66, sign=-1.0, zero_offset_rad=0.1)
    enc = EncoderUnwrapper(cal)
    enc.update(100)
    # -2 pi * 500 / 132000 + 0.1
    assert enc.update(600) == pytest.approx(-2 * math.pi * 500 / 132000 + 0.1)
    enc.rezero()
    assert enc.update(7) == pytest.approx(0.1)
    with pytest.raises(ValueError, match='sign must be'):
        EncoderCalibration(2000, 66, sign=2.0)
    with pytest.raises(ValueError, match='must be > 0'):
        EncoderCalibration(2000, 0.0)
    with pytest.raises(ValueError, match='not finite'):
        EncoderCalibration(2000, 66, zero_offset_rad=math.inf)


def test_differentiating_filter_discrete_form() -> None:
    f = DifferentiatingFilter(50.0)
    a = math.exp(-2 * math.pi * 50.0 * 0.001)
    assert f.update(0.0, 0.001) == 0.0  # first sample
    # One step of 0.001 rad in 1 ms: v = (1 - a) * 1 rad/s.
    assert f.update(0.001, 0.001) == pytest.approx(1 - a)
    # Second step: v = a (1 - a) + (1 - a) * 1.
    assert f.update(0.002, 0.001) == pytest.approx(a * (1 - a) + (1 - a))
    # A ramp of 2 rad/s converges to 2 rad/s.
    g = DifferentiatingFilter(50.0)
    for k in range(200):
        v = g.update(2.0 * k * 0.001, 0.001)
    assert v == pytest.approx(2.0, rel=1e-6)
    # A non-positive dt keeps the value.
    assert g.update(5.0, 0.0) == v
    with pytest.raises(ValueError, match='cut-off'):
        DifferentiatingFilter(0.0)


def test_differentiating_filter_attenuates_at_cutoff() -> None:
    # A 50 Hz sine through a 50 Hz filter: amplitude about omega / sqrt(2).
    f = DifferentiatingFilter(50.0)
    w = 2 * math.pi * 50.0
    peak = 0.0
    for k in range(400):
        v = f.update(math.sin(w * k * 1e-4), 1e-4)
        if k > 200:
            peak = max(peak, abs(v))
    assert peak == pytest.approx(w / math.sqrt(2), rel=0.03)


def test_dac_hand_computed() -> None:
    pitch = DacCalibration(gear_ratio=28, efficiency=0.80, torque_limit_nm=1.2)
    k = 10.0 / 32768 * 0.3 * 0.0234 * 28 * 0.80  # N m per code
    assert pitch.torque_per_code_nm == pytest.approx(k)
    out = pitch.convert(1.0)
    assert out.code == round(1.0 / k) == 20838
    assert out.applied_torque_nm == pytest.approx(20838 * k)
    assert not out.torque_limited and not out.dac_saturated
    # Saturates at the 1.2 N m joint limit before the DAC range (10 V = 1.572 N m).
    out = pitch.convert(-5.0)
    assert out.torque_limited and not out.dac_saturated
    assert out.code == round(-1.2 / k) and out.applied_torque_nm == pytest.approx(-1.2, abs=k)
    assert pitch.convert(0.0) == (0, 0.0, False, False)


def test_dac_range_saturation() -> None:
    # A limit above the DAC range: 10 V * 0.3 A/V * kt * 66 * 0.75 = 3.4749 N m.
    roll = DacCalibration(gear_ratio=66, efficiency=0.75, torque_limit_nm=5.0)
    full = 10.0 * 0.3 * 0.0234 * 66 * 0.75
    out = roll.convert(4.0)
    assert out.code == 32767 and out.dac_saturated and not out.torque_limited
    assert out.applied_torque_nm == pytest.approx(full * 32767 / 32768)
    out = roll.convert(-4.0)
    assert out.code == -32768 and out.dac_saturated
    assert out.applied_torque_nm == pytest.approx(-full)
    with pytest.raises(ValueError, match='not finite'):
        roll.convert(math.nan)
    with pytest.raises(ValueError, match='efficiency'):
        DacCalibration(gear_ratio=66, efficiency=1.5, torque_limit_nm=1.0)
    with pytest.raises(ValueError, match='torque_limit_nm'):
        DacCalibration(gear_ratio=66, efficiency=0.5, torque_limit_nm=-1.0)


def _reference_convert(d: DacCalibration, torque_nm: float) -> tuple:
    """The conversion written plainly from its definition (limit, quantise, clip)."""
    k = (d.full_scale_v / -d.code_min * d.amplifier_gain_a_per_v * d.torque_constant_nm_per_a
         * d.gear_ratio * d.efficiency)
    t = max(-d.torque_limit_nm, min(d.torque_limit_nm, torque_nm))
    raw = round(t / k)
    code = max(d.code_min, min(d.code_max, raw))
    return (code, code * k, abs(torque_nm) > d.torque_limit_nm, code != raw)


@pytest.mark.parametrize('limit_nm', [4.0, 1e6])  # the torque limit or the DAC range binds
def test_dac_convert_matches_its_definition(limit_nm) -> None:
    d = DacCalibration(28.0, 0.8, limit_nm)
    rng = random.Random(7)
    torques = [0.0, -0.0, limit_nm, -limit_nm, 1e9, -1e9, 5e-324]
    torques += [rng.uniform(-2 * limit_nm, 2 * limit_nm) for _ in range(2000)]
    torques += [rng.uniform(-3.0, 3.0) for _ in range(2000)]
    for t in torques:
        out = d.convert(t)
        assert type(out) is DacOutput and tuple(out) == _reference_convert(d, t), t
        assert (out.code, out.applied_torque_nm) == (out[0], out[1])
    assert d.torque_per_code_nm == d.code_to_torque_nm(1)
