"""The bag messages of one lockstep tick, and the tick's /diagnostics array.

`TickMessages` encodes a tick's core data (the bridge's outputs, the CoP estimate, the
command, the mock's ground truth) on the fast CDR path or through the `biped_common.messages`
builders; `lockstep_diagnostics` builds the runner's /diagnostics (bridge, balance, lockstep).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

from balance_controller.control_law.constrained import MARGIN_LABELS, margin_diagnostics
from biped_balance.lockstep.columns import STAGES
from biped_common.messages import (
    BASE_FRAME,
    DIAG_ERROR,
    DIAG_OK,
    DIAG_WARN,
    LEFT_SOLE_FRAME,
    RIGHT_SOLE_FRAME,
    DiagnosticData,
    cop_points,
    diagnostic_array,
    float64_multi_array,
    float64_multi_array_from,
    joint_state,
    joint_state_from,
    point_stamped,
    vector3_stamped,
    wrench_stamped_from,
)
from biped_common.messages.cdr import CycleEncoders, Float64MultiArrayEncoder, LayoutParts

#: The topics of a tick's messages, in the order the runner writes them.
TICK_TOPICS: Final[tuple[str, ...]] = (
    'joint_states', 'left_foot/wrench', 'right_foot/wrench', 'load_cells', 'cop',
    'left_foot/cop', 'right_foot/cop', 'joint_commands', 'mock/truth/joint_states',
    'mock/truth/cop', 'mock/truth/ground', 'mock/truth/push')

NS_PER_S: Final[int] = 1_000_000_000


def cop_xy(est: Any) -> tuple[float, float, float, float, float, float]:
    """(x, y) of the whole robot's CoP in base_footprint and of each foot's in its sole, m.

    NaN where the estimate is not trusted (the messages' convention).
    """
    nan = math.nan
    cx, cy = (est.cop_x_in_base_m, est.cop_y_in_base_m) if est.valid else (nan, nan)
    lx, ly = est.left_cop_in_sole_m if est.left_valid else (nan, nan)
    rx, ry = est.right_cop_in_sole_m if est.right_valid else (nan, nan)
    return cx, cy, lx, ly, rx, ry


class TickMessages(CycleEncoders):
    """Bag messages of one tick from core data: the fast CDR path or the lead's builders.

    `fast=True`: `biped_common.messages.cdr` encoders (byte-equal to serialize_cdr of the
    builders, tested); `fast=False`: the `biped_common.messages` builders (rosbags
    objects serialised by the writer). Both give the same bag bytes.
    """

    def __init__(self, fast: bool, types: Any, joint_names: Sequence[str],
                 cell_names: Sequence[str]) -> None:
        self.fast = fast
        self.types = types
        super().__init__(joint_names, cell_names)
        self.names = tuple(joint_names)
        self.cells = tuple(cell_names)
        self.margins = Float64MultiArrayEncoder(MARGIN_LABELS)

    def bridge(self, ns: int, out: Any) -> tuple[Any, Any, Any, Any]:
        """joint_states, left_foot/wrench, right_foot/wrench, load_cells."""
        if self.fast:
            js = out.joint_state
            lw = out.left_wrench
            rw = out.right_wrench
            return (self.joint_states.encode(ns, js.position, js.velocity, js.effort),
                    self.left_wrench.encode(ns, lw.force, lw.torque),
                    self.right_wrench.encode(ns, rw.force, rw.torque),
                    self.load_cells.encode(out.load_cells.data))
        t = self.types
        return (joint_state_from(t, out.joint_state), wrench_stamped_from(t, out.left_wrench),
                wrench_stamped_from(t, out.right_wrench),
                float64_multi_array_from(t, out.load_cells))

    def cop(self, ns: int, est: Any) -> tuple[Any, Any, Any]:
        """cop, left_foot/cop, right_foot/cop (NaN when not trusted)."""
        if not self.fast:
            return cop_points(self.types, est, BASE_FRAME, LEFT_SOLE_FRAME, RIGHT_SOLE_FRAME)
        cx, cy, lx, ly, rx, ry = cop_xy(est)
        return (self.base_cop.encode(ns, cx, cy, 0.0), self.left_cop.encode(ns, lx, ly, 0.0),
                self.right_cop.encode(ns, rx, ry, 0.0))

    def block_layouts(self) -> list[tuple[str, LayoutParts]]:
        """The tick's topics (`TICK_TOPICS`) with their encoders' layouts, for a RecordBlock."""
        enc = (self.joint_states, self.left_wrench, self.right_wrench, self.load_cells,
               self.base_cop, self.left_cop, self.right_cop, self.joint_commands,
               self.truth_joint_states, self.base_cop, self.base_cop, self.base_cop)
        return [(topic, e.parts) for topic, e in zip(TICK_TOPICS, enc, strict=True)]

    @staticmethod
    def pack_block(pack: Any, ns: int, seq: int, out: Any, est: Any, command_ns: int,
                   effort: Sequence[float], q: Sequence[float], v: Sequence[float],
                   cop: tuple[float, float], ground: tuple[float, float],
                   push: tuple[float, float, float]) -> bytes:
        """The tick's records by the `block_layouts` block's `pack`, in one call.

        The same messages as `bridge`, `cop`, `command` and `truth` (the same values, in
        each encoder's order), each record with sequence `seq` and log = publish time `ns`.
        """
        sec, nsec = divmod(ns, NS_PER_S)
        csec, cnsec = divmod(command_ns, NS_PER_S)
        js = out.joint_state
        lw = out.left_wrench
        rw = out.right_wrench
        cx, cy, lx, ly, rx, ry = cop_xy(est)
        return pack(
            seq, ns,
            sec, nsec, *js.position, *js.velocity, *js.effort,
            sec, nsec, *lw.force, *lw.torque,
            sec, nsec, *rw.force, *rw.torque,
            *out.load_cells.data,
            sec, nsec, cx, cy, 0.0,
            sec, nsec, lx, ly, 0.0,
            sec, nsec, rx, ry, 0.0,
            csec, cnsec, *effort,
            sec, nsec, *q, *v,
            sec, nsec, cop[0], cop[1], 0.0,
            sec, nsec, ground[0], ground[1], 0.0,
            sec, nsec, *push)

    def margin(self, values: Sequence[float]) -> Any:
        """balance/margin (`MARGIN_LABELS`)."""
        if self.fast:
            return self.margins.encode(values)
        return float64_multi_array(self.types, MARGIN_LABELS, values)

    def command(self, ns: int, effort: Sequence[float]) -> Any:
        """joint_commands (effort only, stamp = the sample's)."""
        if self.fast:
            return self.joint_commands.encode(ns, (), (), effort)
        return joint_state(self.types, ns * 1e-9, self.names, effort=effort)

    def truth(self, ns: int, q: Sequence[float], v: Sequence[float], cop: tuple[float, float],
              ground: tuple[float, float], push: tuple[float, float, float]
              ) -> tuple[Any, Any, Any, Any]:
        """mock/truth/joint_states, cop, ground, push."""
        if self.fast:
            b = self.base_cop
            return (self.truth_joint_states.encode(ns, q, v), b.encode(ns, cop[0], cop[1], 0.0),
                    b.encode(ns, ground[0], ground[1], 0.0), b.encode(ns, *push))
        t = self.types
        s = ns * 1e-9
        return (joint_state(t, s, self.names, q, v),
                point_stamped(t, s, BASE_FRAME, cop[0], cop[1]),
                vector3_stamped(t, s, BASE_FRAME, ground[0], ground[1]),
                vector3_stamped(t, s, BASE_FRAME, *push))


def lockstep_diagnostics(types: Any, t: float, out: Any, cmd: Any, bridge_diagnostics: Any,
                         supervisor: Any, tick: int, stage_ns: Mapping[str, int] | None) -> Any:
    """The runner's /diagnostics at simulated time t: the bridge, the balance, the lockstep.

    Args:
        types: the rosbags message types (`rosbags_types()`).
        t: the tick's simulated time, s.
        out: the bridge's outputs of the tick.
        cmd: the supervisor's command of the tick.
        bridge_diagnostics: the bridge's `diagnostics()`.
        supervisor: the cycle's BalanceSupervisor (its transitions and margin).
        tick: the ticks run so far.
        stage_ns: the time per stage so far, ns (None without stage timing).
    """
    d = bridge_diagnostics
    level = DIAG_ERROR if out.faults else (DIAG_WARN if out.warnings else DIAG_OK)
    bridge = DiagnosticData(
        'biped_balance: hardware_bridge', level,
        out.faults[0] if out.faults else 'ok', 'can',
        (('cycles', d.cycles), ('frames_received', sum(d.frames_received.values())),
         ('frames_sent', d.frames_sent), ('frames_lost', sum(d.frames_lost.values())),
         ('bus_errors', d.bus_errors), ('active_faults', '; '.join(d.active_faults)),
         ('latched_fault', d.latched_fault), ('command_rejects', d.command_rejects),
         ('dac_ack_lag', d.dac_ack_lag)))
    state = str(cmd.state)
    slevel = DIAG_ERROR if state in ('fault', 'estop') else DIAG_OK
    sup = DiagnosticData(
        'biped_balance: balance', slevel, state if not cmd.reason else
        f'{state}: {cmd.reason}', '',
        (('state', state), ('reason', cmd.reason),
         ('sagittal_torque_nm', cmd.sagittal_torque_nm),
         ('frontal_torque_nm', cmd.frontal_torque_nm),
         ('sagittal_integral', cmd.sagittal_integral),
         ('frontal_integral', cmd.frontal_integral),
         ('transitions', len(supervisor.transitions)),
         *margin_diagnostics(supervisor.margin)))
    ticks = max(1, tick)
    values: list[tuple[str, Any]] = [('tick', tick), ('sim_time_s', t)]
    if stage_ns is not None:
        values += [(f'{s}_us_per_tick', stage_ns[s] / ticks * 1e-3) for s in STAGES]
    lock = DiagnosticData('biped_balance: lockstep', DIAG_OK, 'running', '', tuple(values))
    return diagnostic_array(types, t, (bridge, sup, lock))
