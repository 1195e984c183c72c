"""Stage 1c of the bridge cycle: load-cell samples checked, tared, turned into foot wrenches.

Per accepted frame (`take`): the counts, and per cell the runs at the rails and unchanged.
Per cycle: the plausibility checks (`check`: a dead cell at a rail, a stuck cell while the
others vary, a frozen board whose cells are all unchanged while its counter advances), the
tare (only on unloaded, healthy cells), the known-weight scale calibration's stances (on
healthy cells with the torque off, `hardware_bridge.calibration.scale`), and the calibrated
forces and wrenches.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Final, NamedTuple

from biped_common.faults import LOAD_CELL_FAULT_KINDS, Fault, FaultKind
from hardware_bridge.bridge.config import BridgeConfig
from hardware_bridge.bridge.frames import RxMessage
from hardware_bridge.calibration import LoadCellCalibration, TareAccumulator, wrench_sums
from hardware_bridge.calibration.calfile import LoadCellCalibrationRecord, utc_now_iso
from hardware_bridge.calibration.scale import ScaleCalibrationError, Stance, solve_scale

#: Standard gravity, m/s² (the known mass's weight on the cells).
GRAVITY_M_S2: Final[float] = 9.80665


class StanceRequest(NamedTuple):
    """A scale stance asked for: the mass on the cells, its CoP if known, the cells' places."""

    mass_kg: float
    cop_in_base_m: tuple[float, float] | None
    cell_positions_in_base_m: tuple[tuple[float, float], ...]


class CellStage:
    """The load cells' counts, checks, tare and calibration.

    Args:
        config: the bridge configuration.
        rx_messages: the received messages (those with cells are this stage's).
    """

    def __init__(self, config: BridgeConfig, rx_messages: Sequence[RxMessage]) -> None:
        self.config = config
        lc = config.load_cells
        m = len(config.cell_names)
        self._n_cells = m
        self.cal = LoadCellCalibration(lc.newtons_per_count, lc.offset_counts)
        # Until the first A/D frame the counts sit at the offsets, so the (invalid,
        # `sensors_valid` False) outputs read 0 N rather than -offset N.
        self.counts: list[int] = [round(o) for o in lc.offset_counts]
        self.seen = [False] * m
        self._same_run = [0] * m
        self._dead_run = [0] * m
        left = [i for i, c in enumerate(config.cell_names) if c.startswith('left_')]
        right = [i for i, c in enumerate(config.cell_names) if c.startswith('right_')]
        self._left_tab = tuple((i, lc.x_in_sole_m[i], lc.y_in_sole_m[i]) for i in left)
        self._right_tab = tuple((i, lc.x_in_sole_m[i], lc.y_in_sole_m[i]) for i in right)
        # rail zones of the dead check (a cell at or beyond them counts as at the rail)
        self._dead_lo = lc.dead_low_counts + lc.rail_margin_counts
        self._dead_hi = lc.dead_high_counts - lc.rail_margin_counts
        self._cell_msgs = [r for r in rx_messages if r.cells]
        self.tare: TareAccumulator | None = None
        self._tare_check_force = True
        # known-weight scale calibration: the stance being averaged, its request, the
        # stances kept for the solve, the calibration in use and its revision
        self.stance: TareAccumulator | None = None
        self._stance_request: StanceRequest | None = None
        self._stances: list[Stance] = []
        #: The calibration in use (the configured one until a tare, a scale or a file).
        self.calibration_record = LoadCellCalibrationRecord(
            tuple(config.cell_names), tuple(lc.newtons_per_count), tuple(lc.offset_counts))
        #: Incremented by every change of the calibration in use (tare, scale, set).
        self.calibration_revision = 0
        #: The last scale calibration's outcome ('' before any).
        self.scale_status = ''
        self.total_force_n = 0.0  # both feet, last cycle, current calibration
        # what a cell fault names: the cell messages and their boards
        self._cell_sources = frozenset({r.name for r in self._cell_msgs}
                                       | {r.board for r in self._cell_msgs})
        self.fresh = False  # a cell frame was taken this cycle

    def take(self, rx: RxMessage, values: tuple[int, ...]) -> None:
        """Apply an accepted frame's cell counts (rail and unchanged runs per cell)."""
        self.fresh = True
        lo, hi = self._dead_lo, self._dead_hi
        counts = self.counts
        seen = self.seen
        same = self._same_run
        dead = self._dead_run
        for i, s in rx.cells:
            c = values[s]
            same[i] = same[i] + 1 if (seen[i] and c == counts[i]) else 0
            dead[i] = dead[i] + 1 if (c <= lo or c >= hi) else 0
            counts[i] = c
            seen[i] = True

    def check(self, faults: list[Fault]) -> None:
        """The plausibility checks, run when a cell sat at a rail or unchanged long enough."""
        lc = self.config.load_cells
        if max(self._dead_run) >= lc.dead_cycles or max(self._same_run) >= lc.stuck_cycles:
            self._check_cells(faults)

    def start_tare(self, n_samples: int | None, unloaded_confirmed: bool,
                   active_faults: Sequence[Fault], torque_enabled: bool) -> None:
        """Start a tare of `n_samples` samples (see `BridgeCore.start_tare`).

        Raises:
            ValueError: n_samples < 1.
            RuntimeError: the tare is refused (the reason is in the message).
        """
        n = self.config.load_cells.tare_samples if n_samples is None else int(n_samples)
        accumulator = TareAccumulator(self._n_cells, n)
        self._tare_check_force = not unloaded_confirmed
        reason = self.tare_refusal(active_faults, torque_enabled)
        if reason:
            msg = f'tare refused: {reason}'
            raise RuntimeError(msg)
        self.tare = accumulator

    def tare_refusal(self, faults: Sequence[Fault], torque_enabled: bool) -> str:
        """Why a tare must not run now ('' when it may).

        A load-cell fault is one of `LOAD_CELL_FAULT_KINDS` (latched or not), or an active
        (not latched) fault about a load-cell frame or its board (its `subjects`).
        """
        if torque_enabled:
            return 'the torque is enabled (disable the outputs first)'
        sources = self._cell_sources
        for f in faults:
            if f.kind in LOAD_CELL_FAULT_KINDS or (
                not f.latched and any(s in sources for s in f.subjects)
            ):
                return f'a load-cell fault is active ({f})'
        if not all(self.seen):
            return 'no sample of every load cell yet'
        limit = self.config.load_cells.tare_max_force_n
        if self._tare_check_force and abs(self.total_force_n) > limit:
            return (
                f'total measured force {self.total_force_n:.1f} N > {limit:.1f} N '
                '(unload the feet, or start_tare(unloaded_confirmed=True) if they are)'
            )
        return ''

    def tare_step(self, faults: Sequence[Fault], torque_enabled: bool, ready: bool,
                  events: list[str]) -> None:
        """A running tare: aborted if it must not run, else this cycle's sample added."""
        tare = self.tare
        if tare is None:
            return
        reason = self.tare_refusal(faults, torque_enabled)
        if reason:
            self.tare = None
            events.append(f'tare_aborted: {reason}')
            return
        if self.fresh and ready and tare.add(self.counts):
            self.cal.set_offsets(tare.offsets())
            self.tare = None
            self._calibration_changed('tare', {'samples': tare.count})
            events.append('tare_done: new load-cell offsets stored')

    # -- known-weight scale calibration ---------------------------------------------------

    def start_stance(self, mass_kg: float,
                     cell_positions_in_base_m: Sequence[tuple[float, float]],
                     cop_in_base_m: Sequence[float] | None, n_samples: int | None,
                     active_faults: Sequence[Fault], torque_enabled: bool) -> None:
        """Start a scale stance (see `BridgeCore.start_scale_stance`).

        Raises:
            ValueError: a bad mass, CoP, positions or sample count.
            RuntimeError: refused now (the reason is in the message).
        """
        if isinstance(mass_kg, bool) or not isinstance(mass_kg, numbers.Real) or not (
                math.isfinite(mass_kg) and mass_kg > 0.0):
            msg = f'scale calibration needs the mass on the cells > 0 kg, got {mass_kg!r}'
            raise ValueError(msg)
        positions = tuple((float(x), float(y)) for x, y in cell_positions_in_base_m)
        if len(positions) != self._n_cells:
            msg = f'{len(positions)} cell positions for {self._n_cells} cells'
            raise ValueError(msg)
        cop: tuple[float, float] | None = None
        if cop_in_base_m is not None and len(cop_in_base_m) > 0:
            values = tuple(float(v) for v in cop_in_base_m)
            if len(values) != 2 or not all(math.isfinite(v) for v in values):
                msg = f'the known CoP must be two finite numbers (x, y) in m, got {values!r}'
                raise ValueError(msg)
            cop = (values[0], values[1])
        n = self.config.load_cells.tare_samples if n_samples is None else int(n_samples)
        accumulator = TareAccumulator(self._n_cells, n)
        self._stance_request = StanceRequest(float(mass_kg), cop, positions)
        reason = self.stance_refusal(active_faults, torque_enabled)
        if reason:
            msg = f'scale calibration refused: {reason}'
            raise RuntimeError(msg)
        self.stance = accumulator
        self.scale_status = f'collecting {n} samples of a stance with {mass_kg:g} kg'

    def clear_stances(self) -> int:
        """Forget the stances kept for the next solve; return how many there were."""
        n = len(self._stances)
        self._stances.clear()
        return n

    @property
    def stances_kept(self) -> int:
        """Stances kept for the next solve."""
        return len(self._stances)

    def set_calibration(self, record: LoadCellCalibrationRecord, torque_enabled: bool
                        ) -> None:
        """Use a stored calibration (see `BridgeCore.set_calibration`).

        Raises:
            ValueError: other cells than the bridge's.
            RuntimeError: the torque is enabled, or a tare or a stance is running.
        """
        if tuple(record.cell_names) != tuple(self.config.cell_names):
            msg = (f'calibration cells {list(record.cell_names)} are not the bridge\'s '
                   f'{list(self.config.cell_names)} (in order)')
            raise ValueError(msg)
        if torque_enabled:
            msg = 'calibration refused: the torque is enabled (disable the outputs first)'
            raise RuntimeError(msg)
        if self.tare is not None or self.stance is not None:
            msg = 'calibration refused: a tare or a scale stance is running'
            raise RuntimeError(msg)
        self.cal = LoadCellCalibration(record.newtons_per_count, record.offset_counts)
        self.calibration_record = record
        self.calibration_revision += 1

    def stance_refusal(self, faults: Sequence[Fault], torque_enabled: bool) -> str:
        """Why a scale stance must not run now ('' when it may).

        As a tare's refusal without its force guard (the robot stands on the cells), and
        while a tare runs or the measured load is not the known weight within 50 %.
        """
        if self.tare is not None:
            return 'a tare is running'
        check, self._tare_check_force = self._tare_check_force, False
        try:
            reason = self.tare_refusal(faults, torque_enabled)  # torque, cell faults, seen
        finally:
            self._tare_check_force = check
        if reason:
            return reason
        req = self._stance_request
        if req is not None:
            weight_n = req.mass_kg * GRAVITY_M_S2
            if not 0.5 * weight_n <= self.total_force_n <= 1.5 * weight_n:
                return (f'the measured load {self.total_force_n:.1f} N is not the weight of '
                        f'{req.mass_kg:g} kg ({weight_n:.1f} N) within 50 % (robot on its '
                        'feet? tared?)')
        return ''

    def stance_step(self, faults: Sequence[Fault], torque_enabled: bool, ready: bool,
                    events: list[str]) -> None:
        """A running stance: aborted if it must not run, else this cycle's sample added.

        A complete stance is kept and the gains solved from every stance kept
        (`scale_calibration_done` / `scale_calibration_failed`); an abort is
        `scale_stance_aborted`.
        """
        stance = self.stance
        if stance is None:
            return
        reason = self.stance_refusal(faults, torque_enabled)
        if reason:
            self.stance = None
            self.scale_status = f'stance aborted: {reason}'
            events.append(Fault(FaultKind.SCALE_STANCE_ABORTED, reason))
            return
        if self.fresh and ready and stance.add(self.counts):
            self.stance = None
            events.append(self._finish_stance(stance))

    def _finish_stance(self, accumulator: TareAccumulator) -> Fault:
        """A stance is in: keep it, solve, apply if identified; the warning."""
        assert self._stance_request is not None
        mass, cop, positions = self._stance_request
        self._stances.append(Stance(accumulator.offsets(), mass, cop, accumulator.count))
        cal = self.cal
        try:
            sol = solve_scale(self._stances, cal.newtons_per_count, cal.offset_counts,
                              positions)
        except ScaleCalibrationError as exc:
            self.scale_status = f'not applied ({len(self._stances)} stance(s) kept): {exc}'
            return Fault(FaultKind.SCALE_CALIBRATION_FAILED, str(exc))
        self.cal = LoadCellCalibration(sol.newtons_per_count, cal.offset_counts)
        self._stances.clear()
        self._calibration_changed('scale', {
            'mass_kg': mass, 'known_cop_in_base_m': list(cop) if cop else None,
            'stances': sol.stances, 'rank': sol.rank, 'unknowns': sol.unknowns,
            'residual_rms_n': sol.residual_rms_n, 'relative_change': list(sol.relative_change),
            'samples': accumulator.count})
        change = max(abs(u - 1.0) for u in sol.relative_change)
        self.scale_status = (f'applied: gains from {sol.stances} stance(s), largest change '
                             f'{change:.2%}, residual {sol.residual_rms_n:.3g} N')
        return Fault(FaultKind.SCALE_CALIBRATION_DONE, self.scale_status)

    def _calibration_changed(self, method: str, details: Mapping[str, object]) -> None:
        """The calibration in use changed (a tare, a scale): a new record and revision."""
        self.calibration_record = LoadCellCalibrationRecord(
            tuple(self.config.cell_names), self.cal.newtons_per_count, self.cal.offset_counts,
            utc_now_iso(), method, details)
        self.calibration_revision += 1

    def wrenches(self) -> tuple[list[float], tuple[float, float, float],
                                tuple[float, float, float]]:
        """The calibrated cell forces, N, and each foot's (Fz, Mx, My) about its sole centre."""
        forces = self.cal.forces_n(self.counts)
        return forces, wrench_sums(forces, self._left_tab), wrench_sums(forces, self._right_tab)

    def _check_cells(self, faults: list[Fault]) -> None:
        lc = self.config.load_cells
        names = self.config.cell_names
        same = self._same_run
        for i in range(self._n_cells):
            if self._dead_run[i] >= lc.dead_cycles:
                faults.append(Fault(
                    FaultKind.LOAD_CELL_DEAD,
                    f'{names[i]} at {self.counts[i]} counts for {self._dead_run[i]} samples '
                    f'(rail zones <= {self._dead_lo}, >= {self._dead_hi})'
                ))
            if same[i] >= lc.stuck_cycles:
                others = min(same[k] for k in range(self._n_cells) if k != i)
                if others < lc.stuck_cycles:
                    faults.append(Fault(
                        FaultKind.LOAD_CELL_STUCK,
                        f'{names[i]} frozen at {self.counts[i]} counts for {same[i]} samples '
                        'while other cells vary'
                    ))
        # A frozen board (or frame): every cell of a frame identical while its counter
        # advances; real converters always show some noise.
        for rx in self._cell_msgs:
            run = min(same[i] for i, _ in rx.cells)
            if run >= lc.stuck_cycles:
                faults.append(Fault(
                    FaultKind.LOAD_CELLS_FROZEN,
                    f'all {len(rx.cells)} cells of {rx.name} ({rx.board}) unchanged for {run} '
                    'samples while its counter advanced', subjects=(rx.name, rx.board)))
