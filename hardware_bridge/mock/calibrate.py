"""A bridge configuration calibrated on the mock at its initial pose, as a lab does it."""

from __future__ import annotations

import dataclasses

from biped_common.joints import CELL_NAMES, JOINT_NAMES
from hardware_bridge.bridge import BridgeConfig
from hardware_bridge.mock.core import MockHardware


def calibrated_to_mock(config: BridgeConfig, mock: MockHardware) -> BridgeConfig:
    """The bridge configuration calibrated on the mock at its initial pose (as a lab does).

    Encoder zero offsets = the mock's initial joint angles (joint position = the paper's
    ankle angle), load-cell offsets and gains = the mock's true ones (a tare of the unloaded
    feet and a known-weight calibration). Every safety threshold stays as configured (the
    frozen-encoder check included: it judges the partner's range of motion, which a still
    ankle dithering by a count does not build up).
    """
    q0 = dict(zip(JOINT_NAMES, mock.physics.joint_angles_rad(), strict=True))
    encoders = tuple(dataclasses.replace(e, zero_offset_rad=float(q0[name]))
                     for e, name in zip(config.encoders, config.joint_names, strict=True))
    adc = mock.adc
    order = [CELL_NAMES.index(c) for c in config.cell_names]
    cells = dataclasses.replace(
        config.load_cells, offset_counts=tuple(adc.offsets_counts[i] for i in order),
        newtons_per_count=tuple(1.0 / adc.gains_counts_per_n[i] for i in order))
    return dataclasses.replace(config, encoders=encoders, load_cells=cells)
