"""Stage 1c of the bridge cycle: load-cell samples checked, tared, turned into foot wrenches.

Per accepted frame (`take`): the counts, and per cell the runs at the rails and unchanged.
Per cycle: the plausibility checks (`check`: a dead cell at a rail, a stuck cell while the
others vary, a frozen board whose cells are all unchanged while its counter advances), the
tare (only on unloaded, healthy cells), and the calibrated forces and wrenches.
"""

from __future__ import annotations

from collections.abc import Sequence

from biped_common.faults import LOAD_CELL_FAULT_KINDS, Fault, FaultKind
from hardware_bridge.bridge.config import BridgeConfig
from hardware_bridge.bridge.frames import RxMessage
from hardware_bridge.calibration import LoadCellCalibration, TareAccumulator, wrench_sums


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
        self.total_force_n = 0.0  # both feet, last cycle, current calibration
        # what a cell fault names: the cell messages and their boards
        self._cell_sources = frozenset({r.name for r in self._cell_msgs}
                                       | {r.board for r in self._cell_msgs})
        self.fresh = False  # a cell frame was taken this cycle

    def take(self, rx: RxMessage, values: tuple[int | float, ...]) -> None:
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
            counts[i] = c  # type: ignore[call-overload]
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
            events.append('tare_done: new load-cell offsets stored')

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
