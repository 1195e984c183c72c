"""The supervisor's stability margin: the tip warning every cycle, the full margin when read.

Per cycle only what the warning needs (the CoP's filtered rate and the three tests of
`plane_margin`, written out with the same expressions so the warning is its to the bit);
the full `PlaneMargin` of both planes is computed from the kept inputs when `margin` is
read, so a reader that publishes it every N cycles pays for it every N cycles.
`MarginTracker` is a base of `BalanceSupervisor`: the cycle calls `_margins` once per
command, as a method of the supervisor (no call more than before the split).
"""

from __future__ import annotations

import math

from balance_controller.control_law.constrained import (
    COP_RATE_FILTER_S,
    CopLever,
    MarginConfig,
    PlaneMargin,
    plane_margin,
)
from balance_controller.supervisor.config import SupervisorConfig

_COS = math.cos
#: The margin of a cycle without a command (INIT, FAULT, ESTOP): unknown, no warning.
NO_MARGIN: PlaneMargin = PlaneMargin(math.nan, math.nan, math.nan, False)
#: The torque history of a cycle without a command: both planes' last two torques zero.
ZERO_TORQUE_HISTORY: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))


class MarginTracker:
    """The margin's state of one supervisor: the CoP's rate, the torque history, the warning.

    Attributes:
        margin_warning: (sagittal, frontal) tip warning of the last update, computed every
            cycle (the same value as `margin`'s warnings, at the same cycle).
    """

    #: the last (theta, omega) of the sagittal, then the frontal plane (set by the cycle).
    _last_planes: tuple[float, float, float, float]

    def _init_margin(self, config: SupervisorConfig) -> None:
        """Set the margin's constants from `config` and clear its state (construction)."""
        self._lever_s = CopLever.of(config.params('sagittal'))
        self._lever_f = CopLever.of(config.params('frontal'))
        self._margin_cfg: MarginConfig = config.margin_config()
        cfg_m = self._margin_cfg
        # The warning's constants per plane (the same expressions as `plane_margin`'s, so
        # the per-cycle warning is that function's to the bit): half length, the edge
        # distance that warns, h M L / I.
        self._warn_s = (self._lever_s.half_length_m,
                        cfg_m.warn_edge_fraction * self._lever_s.half_length_m,
                        self._lever_s.h_ml_over_i)
        self._warn_f = (self._lever_f.half_length_m,
                        cfg_m.warn_edge_fraction * self._lever_f.half_length_m,
                        self._lever_f.h_ml_over_i)
        self._warn_common = (cfg_m.horizon_s, cfg_m.warn_headroom_fraction)
        #: the inputs of this cycle's full margin (computed when `margin` is read), or None
        #: without a command; the computed margin, or None until read.
        self._margin_inputs: tuple[float, ...] | None = None
        self._margin_value: tuple[PlaneMargin, PlaneMargin] | None = None
        self.margin_warning: tuple[bool, bool] = (False, False)
        #: per plane (sagittal, frontal): the plane torques of the last two commands, oldest
        #: first (what the measured CoP shows: `_anchor`).
        self._torque_history: tuple[tuple[float, float], tuple[float, float]] = (
            ZERO_TORQUE_HISTORY)
        self._cop_prev: tuple[float, float] | None = None
        self._cop_rate = (0.0, 0.0)
        period = config.control_period_s
        self._inv_period = 1.0 / period
        self._rate_gain = period / (COP_RATE_FILTER_S + period)

    def _anchor(self, plane: str) -> float:
        """The plane torque whose effect this sample shows: the command of two cycles back."""
        return self._torque_history[0 if plane == 'sagittal' else 1][0]

    def _margins(self, cop: object, cop_ok: bool, tau_s: float, tau_f: float) -> None:
        """This cycle's tip warning per plane and the full margin's inputs, then the history.

        Per cycle only what the warning needs (the CoP's filtered rate and the three tests
        of `plane_margin`, written out with the same expressions so the warning is its to
        the bit); the full `margin` is computed from the kept inputs when read.
        """
        (anchor_s, last_s), (anchor_f, last_f) = self._torque_history
        self._torque_history = ((last_s, tau_s), (last_f, tau_f))
        self._margin_value = None
        if not cop_ok:
            self._cop_prev = None
            self._cop_rate = (0.0, 0.0)
            self._margin_inputs = None
            self.margin_warning = (False, False)
            return
        px = cop.cop_x_in_base_m  # type: ignore[attr-defined]
        py = cop.cop_y_in_base_m  # type: ignore[attr-defined]
        fz = cop.total_force_z_n  # type: ignore[attr-defined]
        prev = self._cop_prev
        if prev is None:
            rate_x = rate_y = 0.0
        else:  # the CoP's rate, low-pass filtered (nominal period)
            k = self._rate_gain
            inv = self._inv_period
            rate_x, rate_y = self._cop_rate
            rate_x += k * ((px - prev[0]) * inv - rate_x)
            rate_y += k * ((py - prev[1]) * inv - rate_y)
        self._cop_prev = (px, py)
        self._cop_rate = (rate_x, rate_y)
        th_s, _om_s, th_f, _om_f = self._last_planes
        self._margin_inputs = (px, py, tau_s, tau_f, th_s, th_f, fz, anchor_s, anchor_f,
                               rate_x, rate_y)
        if not fz > 0.0:
            self.margin_warning = (False, False)
            return
        # abs(x) written as a comparison (the same value, without the call)
        horizon, frac = self._warn_common
        half, edge, k_lever = self._warn_s
        ahead = px + horizon * rate_x
        if (half - (px if px >= 0.0 else -px) < edge
                or half - (ahead if ahead >= 0.0 else -ahead) < edge):
            warn_s = True
        else:
            gain = fz / (1.0 + k_lever * _COS(th_s))
            if tau_s >= 0.0:
                bound = anchor_s + (px + half) * gain
                warn_s = bound - tau_s < frac * (bound if bound >= 0.0 else -bound)
            else:
                bound = anchor_s + (px - half) * gain
                warn_s = tau_s - bound < frac * (bound if bound >= 0.0 else -bound)
        half, edge, k_lever = self._warn_f
        ahead = py + horizon * rate_y
        if (half - (py if py >= 0.0 else -py) < edge
                or half - (ahead if ahead >= 0.0 else -ahead) < edge):
            warn_f = True
        else:
            gain = fz / (1.0 + k_lever * _COS(th_f))
            if tau_f >= 0.0:
                bound = anchor_f + (py + half) * gain
                warn_f = bound - tau_f < frac * (bound if bound >= 0.0 else -bound)
            else:
                bound = anchor_f + (py - half) * gain
                warn_f = tau_f - bound < frac * (bound if bound >= 0.0 else -bound)
        self.margin_warning = (warn_s, warn_f)

    @property
    def margin(self) -> tuple[PlaneMargin, PlaneMargin]:
        """(sagittal, frontal) `PlaneMargin` of the last update (computed on first read)."""
        value = self._margin_value
        if value is None:
            inputs = self._margin_inputs
            if inputs is None:
                value = (NO_MARGIN, NO_MARGIN)
            else:
                px, py, tau_s, tau_f, th_s, th_f, fz, anchor_s, anchor_f, rate_x, rate_y = inputs
                cfg = self._margin_cfg
                value = (plane_margin(self._lever_s, cfg, px, tau_s, th_s, fz, anchor_s, True,
                                      rate_x),
                         plane_margin(self._lever_f, cfg, py, tau_f, th_f, fz, anchor_f, True,
                                      rate_y))
            self._margin_value = value
        return value
