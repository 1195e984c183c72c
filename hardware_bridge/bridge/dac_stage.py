"""Stage 4 of the bridge cycle: the D/A conversion, joint torques to DAC codes.

One implementation: `hardware_bridge.calibration.dac.DacCalibration.convert` (the torque
limit, the quantisation, the converter's range) per joint, from the configuration's `dacs`.
A cycle that may not enable the torque sends zero codes.
"""

from __future__ import annotations

from collections.abc import Sequence

from hardware_bridge.calibration import DacCalibration


class DacStage:
    """Joint torques -> saturated DAC codes and the torques they apply.

    Args:
        dacs: one calibration per joint, in the configured joint order.
    """

    def __init__(self, dacs: Sequence[DacCalibration]) -> None:
        self._convert = tuple(d.convert for d in dacs)
        self._n = len(self._convert)

    def convert(self, efforts_nm: Sequence[float]) -> tuple[list[int], list[float]]:
        """The codes to send and the applied (saturated, quantised) torques, N·m.

        The efforts are finite (the command stage let no other through).
        """
        outs = [convert(t) for convert, t in zip(self._convert, efforts_nm, strict=True)]
        return [o[0] for o in outs], [o[1] for o in outs]  # (code, applied_torque_nm)

    def zero(self) -> tuple[list[int], list[float]]:
        """Zero codes and zero applied torques (a faulted cycle, the shutdown)."""
        return [0] * self._n, [0.0] * self._n
