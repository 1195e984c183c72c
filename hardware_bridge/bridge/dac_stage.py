"""Stage 4 of the bridge cycle: the D/A conversion, joint torques to DAC codes.

The arithmetic is `hardware_bridge.calibration.dac.DacCalibration.convert`'s (the torque
limit, the quantisation, the converter's range), written out in one loop over the joints
with each calibration's constants read once (the calibrations are frozen): one call per
cycle instead of one per joint, the same codes and torques (tested against `convert`). A
cycle that may not enable the torque sends zero codes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from hardware_bridge.calibration import DacCalibration


class DacStage:
    """Joint torques -> saturated DAC codes and the torques they apply.

    Args:
        dacs: one calibration per joint, in the configured joint order.
    """

    def __init__(self, dacs: Sequence[DacCalibration]) -> None:
        self._dacs = tuple(dacs)
        self._n = len(self._dacs)
        # per joint: (torque limit N·m, N·m per code, code min, code max)
        self._plan = tuple((d.torque_limit_nm, d.torque_per_code_nm, d.code_min, d.code_max)
                           for d in self._dacs)

    def convert(self, efforts_nm: Sequence[float]) -> tuple[list[int], list[float]]:
        """The codes to send and the applied (saturated, quantised) torques, N·m.

        The efforts are finite (the command stage let no other through).

        Raises:
            ValueError: a non-finite effort (as `DacCalibration.convert`).
        """
        isfinite = math.isfinite
        codes: list[int] = []
        applied: list[float] = []
        for (lim, k, lo, hi), t in zip(self._plan, efforts_nm, strict=True):
            if not isfinite(t):
                msg = f'torque {t} is not finite'
                raise ValueError(msg)
            if t > lim:
                t = lim
            elif t < -lim:
                t = -lim
            code = round(t / k)
            if code > hi:
                code = hi
            elif code < lo:
                code = lo
            codes.append(code)
            applied.append(code * k)
        return codes, applied

    def zero(self) -> tuple[list[int], list[float]]:
        """Zero codes and zero applied torques (a faulted cycle, the shutdown)."""
        return [0] * self._n, [0.0] * self._n
