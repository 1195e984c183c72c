"""Fixtures of the mock hardware tests: noise-free configs and a command-frame builder."""

from __future__ import annotations

import can
import pytest

from biped_common.joints import JOINT_NAMES
from hardware_bridge.mock import LoadCellParams, MockConfig, MockHardware, MotorParams
from hardware_bridge.mock.frames import DAC_SIGNALS


@pytest.fixture
def quiet_config() -> MockConfig:
    """Nominal cells (no spread, no noise), encoders starting at 1000."""
    return MockConfig(
        load_cells=LoadCellParams(offset_spread_counts=0.0, gain_spread=0.0,
                                  noise_std_counts=0.0),
        motors=MotorParams(encoder_start_counts=1000),
    )


@pytest.fixture
def make_command():
    """Build the D/A command frame(s) of a mock's layout from codes per joint."""

    def build(mock: MockHardware, codes: dict[str, int] | None = None, counter: int = 0,
              enabled: bool = True) -> list[can.Message]:
        codes = codes or {}
        unknown = set(codes) - set(JOINT_NAMES)
        assert not unknown, unknown
        out = []
        for group in mock.frames.command_groups:
            signals: dict[str, int] = {group.counter_signal: counter & 0xFF,
                                       group.status_signal: 1 if enabled else 0}
            for signal, joint in group.channels:
                signals[signal] = int(codes.get(JOINT_NAMES[joint], 0))
            assert all(s in DAC_SIGNALS or s in (group.counter_signal, group.status_signal)
                       for s in signals)
            out.append(mock.codec.encode(group.message, signals))
        return out

    return build

