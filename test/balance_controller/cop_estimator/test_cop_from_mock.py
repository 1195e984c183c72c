"""CoP estimator fed the bridge's wrench outputs from the mock hardware, against its truth.

Only this test imports hardware_bridge (the estimator itself never does). Error budget of
the untared bridge: per-cell offset deviation 40 counts (0.04 N) std, gain spread 0.5 %,
noise 20 counts (0.02 N) rms; over ~40 N with 0.07 m levers that is a few 0.1 mm of CoP.
"""

from __future__ import annotations

import dataclasses
import math

import can
import pytest

from balance_controller.cop_estimator import CopEstimator, CopEstimatorConfig
from hardware_bridge.bridge import BridgeCore, load_bridge_config
from hardware_bridge.mock import MockHardware, PiecewiseLinear, load_mock_config

DT_S = 0.001
TOL_M = 1.5e-3  # CoP tolerance: ~3x the 0.5 mm error seen (seed 0)


def wrench(w) -> tuple[float, float, float]:
    """(Fz, Mx, My) of a WrenchStampedData."""
    return (w.force[2], w.torque[0], w.torque[1])


# A constant lateral push (N along +y) moves the CoP sideways, so the frontal sign (Mx and
# the sole offsets in y) is checked as well as the sagittal one.
@pytest.mark.parametrize('push_y_n', [0.0, 6.0], ids=['sagittal-sway', 'lateral-push'])
def test_cop_from_bridge_wrenches_matches_mock_truth(push_y_n: float) -> None:
    config = load_bridge_config('hardware_bridge.yaml')
    lc = config.load_cells
    mock_config = load_mock_config()
    if push_y_n:
        mock_config = mock_config.with_scenario(dataclasses.replace(
            mock_config.scenario, push_y=PiecewiseLinear.constant(push_y_n, 'push_y')))
    sole_y_m = mock_config.robot.sole_y_m
    est = CopEstimator(CopEstimatorConfig(
        left_sole_in_base_m=(0.0, sole_y_m), right_sole_in_base_m=(0.0, -sole_y_m),
        cell_x_in_sole_m=lc.x_in_sole_m, cell_y_in_sole_m=lc.y_in_sole_m))

    def open_bus(bus_config):
        return can.Bus(interface='virtual', channel='cop-est-' + bus_config.channel,
                       fd=bus_config.fd)

    mock_buses = [open_bus(b) for b in config.layout.buses]
    truth_y_m = []
    core = BridgeCore(config, open_bus)
    try:
        mock = MockHardware(mock_config, buses=mock_buses)
        core.open(0.0)
        out = None
        errors_m = []
        truth_x_m = []
        for k in range(400):
            t = k * DT_S
            mock.cycle(t)
            out = core.cycle(t)
            # Hold the posture (joint PD to 0) with a slow sagittal sway, so the CoP moves.
            q, v = out.joint_state.position, out.joint_state.velocity
            target = [0.0] * 6
            target[2] = target[3] = 0.03 * math.sin(2 * math.pi * 2 * t)
            core.set_command(t, core.joint_names,
                             [4.0 * (target[j] - q[j]) - 0.1 * v[j] for j in range(6)])
            if k < 100 or k % 10:
                continue
            e = est.update(out.stamp_s, wrench(out.left_wrench), wrench(out.right_wrench))
            truth = mock.truth()
            assert e.valid and e.support == 'double' and not e.clipped, e.reason
            assert e.stamp_s == t == truth.time_s
            truth_x_m.append(truth.cop_in_base_m[0])
            truth_y_m.append(truth.cop_in_base_m[1])
            errors_m.append(math.dist((e.cop_x_in_base_m, e.cop_y_in_base_m),
                                      truth.cop_in_base_m))
            # A foot's CoP error is its moment error over its load: the tolerance set for
            # ~20 N per foot grows as a pushed foot unloads (a 6 N push leaves ~5 N on it).
            tol_left = TOL_M * max(1.0, 20.0 / e.left_force_z_n)
            tol_right = TOL_M * max(1.0, 20.0 / e.right_force_z_n)
            assert e.left_cop_in_sole_m == pytest.approx(truth.cop_in_left_sole_m, abs=tol_left)
            assert e.right_cop_in_sole_m == pytest.approx(truth.cop_in_right_sole_m,
                                                          abs=tol_right)
            assert e.total_force_z_n == pytest.approx(truth.total_force_n, abs=8 * 0.2)
        assert out is not None and out.faults == ()
        assert max(truth_x_m) - min(truth_x_m) > 5 * TOL_M  # the CoP did move (~15 mm)
        assert len(errors_m) == 30 and max(errors_m) < TOL_M, max(errors_m)
        if push_y_n:  # pushed to +y: the CoP sits well left of the centre line
            assert min(truth_y_m) > 10 * TOL_M
    finally:
        core.close()
        for b in mock_buses:
            b.shutdown()
