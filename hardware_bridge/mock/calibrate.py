"""A bridge configuration calibrated on the mock at its initial pose, as a lab does it."""

from __future__ import annotations

import dataclasses
from typing import Final

from balance_controller.model.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.bridge import BridgeConfig
from hardware_bridge.mock.core import MockHardware

#: The bridge's frozen-encoder check sums the partner ankle's |steps|, so a still partner
#: dithering across a count boundary trips it on a healthy encoder within seconds (seen
#: here in real time); with the mock the threshold is raised as the lockstep runner does.
MOCK_PARTNER_MOTION_COUNTS: Final[int] = 1_000_000


def calibrated_to_mock(config: BridgeConfig, mock: MockHardware) -> BridgeConfig:
    """The bridge configuration calibrated on the mock at its initial pose (as a lab does).

    Encoder zero offsets = the mock's initial joint
    angles (joint position = the paper's ankle angle), load-cell offsets and gains = the
    mock's true ones (a tare of the unloaded feet and a known-weight calibration), the
    partner-motion threshold raised (MOCK_PARTNER_MOTION_COUNTS).
    """
    q0 = dict(zip(JOINT_NAMES, mock.physics.joint_angles_rad(), strict=True))
    encoders = tuple(dataclasses.replace(e, zero_offset_rad=float(q0[name]))
                     for e, name in zip(config.encoders, config.joint_names, strict=True))
    adc = mock.adc
    order = [CELL_NAMES.index(c) for c in config.cell_names]
    cells = dataclasses.replace(
        config.load_cells, offset_counts=tuple(adc.offsets_counts[i] for i in order),
        newtons_per_count=tuple(1.0 / adc.gains_counts_per_n[i] for i in order))
    return dataclasses.replace(
        config, encoders=encoders, load_cells=cells,
        encoder_partner_motion_counts=max(config.encoder_partner_motion_counts,
                                          MOCK_PARTNER_MOTION_COUNTS))
