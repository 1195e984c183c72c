"""D/A: joint torque -> motor current -> DAC code, saturating at the torque limit and DAC range."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from biped_common.validation import check_positive


class DacOutput(NamedTuple):
    """One channel's conversion.

    Attributes:
        code: the DAC code to send.
        applied_torque_nm: the joint torque that code produces (after saturation and
            quantisation), N·m.
        torque_limited: the request exceeded the joint torque limit.
        dac_saturated: the code was clipped at the DAC range.
    """

    code: int
    applied_torque_nm: float
    torque_limited: bool
    dac_saturated: bool


@dataclass(frozen=True)
class DacCalibration:
    """One joint's actuation chain.

    torque_nm = code * (full_scale_v / 2^(bits-1)) * amplifier_gain_a_per_v
    * torque_constant_nm_per_a * gear_ratio * efficiency.

    Attributes:
        gear_ratio: motor revolutions per joint revolution.
        efficiency: gearhead efficiency, 0 < eta <= 1.
        torque_limit_nm: software joint torque limit, N·m (> 0).
        torque_constant_nm_per_a: motor torque constant kt, N·m/A.
        amplifier_gain_a_per_v: current-mode amplifier gain, A/V.
        full_scale_v: volts at code 2^(bits-1) (10 V for -32768..32767).
        code_min: smallest code (-32768).
        code_max: largest code (32767).
    """

    gear_ratio: float
    efficiency: float
    torque_limit_nm: float
    torque_constant_nm_per_a: float = 0.0234
    amplifier_gain_a_per_v: float = 0.3
    full_scale_v: float = 10.0
    code_min: int = -32768
    code_max: int = 32767

    def __post_init__(self) -> None:
        for name in (
            'gear_ratio',
            'efficiency',
            'torque_limit_nm',
            'torque_constant_nm_per_a',
            'amplifier_gain_a_per_v',
            'full_scale_v',
        ):
            check_positive(f'D/A {name}', float(getattr(self, name)))  # numpy scalars too
        if self.efficiency > 1:
            msg = f'D/A efficiency = {self.efficiency} must be <= 1'
            raise ValueError(msg)
        if not self.code_min < 0 < self.code_max:
            msg = f'D/A code range [{self.code_min}, {self.code_max}] must contain 0'
            raise ValueError(msg)

    @property
    def volts_per_code(self) -> float:
        """DAC volts per code: full_scale_v / |code_min|."""
        return self.full_scale_v / -self.code_min

    @property
    def torque_per_code_nm(self) -> float:
        """Joint torque per DAC code, N·m."""
        return (
            self.volts_per_code
            * self.amplifier_gain_a_per_v
            * self.torque_constant_nm_per_a
            * self.gear_ratio
            * self.efficiency
        )

    def convert(self, torque_nm: float) -> DacOutput:
        """Convert a requested joint torque to a saturated DAC code.

        Raises:
            ValueError: a non-finite torque (the bridge zeroes those before).
        """
        if not math.isfinite(torque_nm):
            msg = f'torque {torque_nm} is not finite'
            raise ValueError(msg)
        lim = self.torque_limit_nm
        limited = torque_nm > lim or torque_nm < -lim
        t = lim if torque_nm > lim else (-lim if torque_nm < -lim else torque_nm)
        k = self.torque_per_code_nm
        code = round(t / k)
        saturated = code > self.code_max or code < self.code_min
        if code > self.code_max:
            code = self.code_max
        elif code < self.code_min:
            code = self.code_min
        return DacOutput(code, code * k, limited, saturated)

    def code_to_torque_nm(self, code: int) -> float:
        """The joint torque a DAC code produces, N·m."""
        return code * self.torque_per_code_nm
