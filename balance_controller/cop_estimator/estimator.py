"""Centre-of-pressure estimator core: per-foot and whole-robot CoP, trust, clipping, margin.

`CopEstimator.update` runs every cycle and stays one function (its locals, one finiteness
test for the common case, no calls it can avoid: the cycle's budget); the polygon geometry
it calls is `polygon`'s. Its names (`convex_hull`, `signed_edge_distance_m`, `edge_table`,
`inside_margin_m`, `edge_distance_m`, `Point`, `EdgeTable`) are importable from here too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from balance_controller.cop_estimator.polygon import (
    EdgeTable,
    Point,
    convex_hull,
    edge_distance_m,
    edge_table,
    inside_margin_m,
    signed_edge_distance_m,
)
from balance_controller.fast_init import positional_maker
from biped_common.joints import CELL_NAMES
from biped_common.validation import check_finite, check_non_negative, check_positive
from biped_common.wrench import wrench_sums

#: The cells of each foot in the sole frame, as `config/hardware_bridge.yaml` places them
#: (CELL_NAMES order: front-left, front-right, rear-left, rear-right; left foot first).
DEFAULT_CELL_X_IN_SOLE_M: tuple[float, ...] = (0.07, 0.07, -0.07, -0.07) * 2
DEFAULT_CELL_Y_IN_SOLE_M: tuple[float, ...] = (0.04, -0.04, 0.04, -0.04) * 2

_NAN = math.nan
_ISFINITE = math.isfinite
_NAN_POINT: Point = (_NAN, _NAN)
_N_CELLS = len(CELL_NAMES)
_CELLS_PER_FOOT = _N_CELLS // 2


def _check_values(name: str, value: object, length: int) -> tuple[float, ...]:
    """Return `value` as `length` finite floats, else raise ValueError naming the field."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        msg = f'{name} must be a sequence of {length} numbers, got {value!r}'
        raise ValueError(msg)
    if len(value) != length:
        msg = f'{name}: expected {length} values, got {len(value)}'
        raise ValueError(msg)
    return tuple(check_finite(f'{name}[{i}]', v) for i, v in enumerate(value))


def _check_point(name: str, value: object) -> Point:
    """Return `value` as a finite (x, y) pair, else raise ValueError naming the field."""
    x, y = _check_values(name, value, 2)
    return (x, y)


@dataclass(frozen=True, slots=True)
class CopEstimatorConfig:
    """Geometry and trust thresholds of the CoP estimator (validated on construction).

    The soles are taken parallel to base_footprint (no yaw joint), so a point (x, y) in a
    sole frame is (sole_x + x, sole_y + y) in base_footprint.

    Attributes:
        left_sole_in_base_m: left sole centre (x, y) in base_footprint, m.
        right_sole_in_base_m: right sole centre (x, y) in base_footprint, m.
        cell_x_in_sole_m: x of the 8 cells in their sole frame (CELL_NAMES order), m.
        cell_y_in_sole_m: y of the 8 cells in their sole frame, m.
        min_foot_force_n: a foot is in contact (its CoP trusted, its cells part of the
            support polygon) when its Fz is at least this, N (> 0).
        min_total_force_n: the whole CoP is trusted when the feet in contact carry at least
            this in total, N (> 0).
        edge_warning_m: `at_edge` is set when the whole CoP's margin to the polygon edge
            is at most this, m (>= 0): the supervisor's fall-detection hint.

    Raises:
        ValueError: naming the field: a non-finite or out-of-range value, a wrong count,
            or a foot whose cells span no area.
    """

    left_sole_in_base_m: Point = (0.0, 0.075)
    right_sole_in_base_m: Point = (0.0, -0.075)
    cell_x_in_sole_m: tuple[float, ...] = DEFAULT_CELL_X_IN_SOLE_M
    cell_y_in_sole_m: tuple[float, ...] = DEFAULT_CELL_Y_IN_SOLE_M
    min_foot_force_n: float = 2.0
    min_total_force_n: float = 5.0
    edge_warning_m: float = 0.005

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, 'left_sole_in_base_m', _check_point('left_sole_in_base_m',
                                                    self.left_sole_in_base_m))
        s(self, 'right_sole_in_base_m', _check_point('right_sole_in_base_m',
                                                     self.right_sole_in_base_m))
        for name in ('cell_x_in_sole_m', 'cell_y_in_sole_m'):
            s(self, name, _check_values(name, getattr(self, name), _N_CELLS))
        s(self, 'min_foot_force_n', check_positive('min_foot_force_n', self.min_foot_force_n))
        s(self, 'min_total_force_n', check_positive('min_total_force_n',
                                                    self.min_total_force_n))
        s(self, 'edge_warning_m', check_non_negative('edge_warning_m', self.edge_warning_m))
        for foot in ('left', 'right'):
            if len(self.foot_polygon_in_sole_m(foot)) < 3:
                msg = (f'cell_x_in_sole_m/cell_y_in_sole_m: the {foot} foot cells '
                       f'{self.foot_cells_in_sole_m(foot)} span no area')
                raise ValueError(msg)

    def foot_cells_in_sole_m(self, foot: str) -> tuple[Point, ...]:
        """Return the 4 cell positions (x, y) of `foot` ('left'/'right') in its sole frame."""
        first = 0 if foot == 'left' else _CELLS_PER_FOOT
        idx = range(first, first + _CELLS_PER_FOOT)
        return tuple((self.cell_x_in_sole_m[i], self.cell_y_in_sole_m[i]) for i in idx)

    def foot_polygon_in_sole_m(self, foot: str) -> tuple[Point, ...]:
        """Return the convex hull of `foot`'s cells in its sole frame, counter-clockwise."""
        return convex_hull(self.foot_cells_in_sole_m(foot))


@dataclass(frozen=True, slots=True)
class CopEstimate:
    """One cycle's CoP estimate. Values that are not trusted are NaN (check the flags).

    Attributes:
        stamp_s: the sample time the wrenches were measured at, s.
        valid: the whole CoP is trusted (finite input, the feet in contact carry at least
            `min_total_force_n`).
        reason: '' when valid, else 'kind: detail' (kinds: non_finite_input, bad_input,
            low_force).
        cop_x_in_base_m: whole-robot CoP x in base_footprint (forward), m, clipped to the
            support polygon.
        cop_y_in_base_m: whole-robot CoP y in base_footprint (left), m, clipped.
        clipped: the measured whole CoP lay outside the support polygon and was clipped.
        margin_m: signed distance of the measured (unclipped) whole CoP to the polygon
            edge, m: > 0 inside (the stability margin), < 0 outside by that much.
        at_edge: the whole CoP is valid and `margin_m <= edge_warning_m` (fall hint).
        left_cop_in_sole_m: left foot CoP (x, y) in `left_sole`, m, clipped to its cells.
        right_cop_in_sole_m: right foot CoP (x, y) in `right_sole`, m, clipped.
        left_valid: the left foot CoP is trusted (finite, Fz >= `min_foot_force_n`).
        right_valid: the right foot CoP is trusted.
        left_clipped: the left foot CoP was outside its cells' polygon and was clipped.
        right_clipped: the right foot CoP was clipped.
        left_contact: the left foot is in contact (= `left_valid`): its cells are part of
            the support polygon and its wrench of the whole CoP.
        right_contact: the right foot is in contact.
        left_force_z_n: left foot Fz, N (NaN if non-finite).
        right_force_z_n: right foot Fz, N.
        total_force_z_n: left + right Fz, N (both feet, in contact or not).
    """

    stamp_s: float
    valid: bool
    reason: str
    cop_x_in_base_m: float
    cop_y_in_base_m: float
    clipped: bool
    margin_m: float
    at_edge: bool
    left_cop_in_sole_m: Point
    right_cop_in_sole_m: Point
    left_valid: bool
    right_valid: bool
    left_clipped: bool
    right_clipped: bool
    left_contact: bool
    right_contact: bool
    left_force_z_n: float
    right_force_z_n: float
    total_force_z_n: float

    @property
    def sagittal_p_cop_m(self) -> float:
        """The paper's P_CoP of the sagittal plane: the whole CoP x (+ = toe), m."""
        return self.cop_x_in_base_m

    @property
    def frontal_p_cop_m(self) -> float:
        """The paper's P_CoP of the frontal plane: the whole CoP y (+ = left), m."""
        return self.cop_y_in_base_m

    @property
    def support(self) -> str:
        """'double', 'left', 'right' or 'none': the feet in contact."""
        if self.left_contact:
            return 'double' if self.right_contact else 'left'
        return 'right' if self.right_contact else 'none'


#: CopEstimate(*fields) without the frozen __init__'s per-field cost (the cycle's path).
_make_estimate = positional_maker(CopEstimate)


class CopEstimator:
    """Whole-robot and per-foot CoP from the two feet's wrenches, one `update` per cycle.

    Per foot, with the wrench (Fz, Mx, My) about the sole centre, the CoP in the sole
    frame is (-My/Fz, Mx/Fz); it is trusted when Fz >= `min_foot_force_n` (the foot is
    then in contact) and clipped to the convex hull of that foot's cells. The whole CoP
    in base_footprint is the force-weighted mean over the feet in contact,
    x = sum(Fz*sx - My)/sum(Fz), y = sum(Fz*sy + Mx)/sum(Fz) (sx, sy = sole centre), trusted
    when those feet carry at least `min_total_force_n` and clipped to the convex hull of
    their cells in base_footprint.

    Pure: no clock, no threads, no state between cycles. `update` never raises on a
    measurement; a non-finite or malformed input gives an invalid estimate with the
    reason. The configuration is validated at construction (ValueError).

    Args:
        config: geometry and thresholds (defaults: config/hardware_bridge.yaml's cells).
    """

    def __init__(self, config: CopEstimatorConfig | None = None) -> None:
        config = CopEstimatorConfig() if config is None else config
        if not isinstance(config, CopEstimatorConfig):
            msg = f'config must be a CopEstimatorConfig, got {type(config).__name__}'
            raise ValueError(msg)
        self.config = config
        self._min_foot = config.min_foot_force_n
        self._left_sole = config.left_sole_in_base_m
        self._right_sole = config.right_sole_in_base_m
        self._min_total = config.min_total_force_n
        self._edge = config.edge_warning_m
        self._left_poly = config.foot_polygon_in_sole_m('left')
        self._right_poly = config.foot_polygon_in_sole_m('right')
        self._left_cells = config.foot_cells_in_sole_m('left')
        self._right_cells = config.foot_cells_in_sole_m('right')
        self._polygons = {
            key: self._support_polygon(key[0], key[1],
                                       config.left_sole_in_base_m, config.right_sole_in_base_m)
            for key in ((True, True), (True, False), (False, True))
        }
        # The edge tables of the fast inside test, per polygon.
        self._left_edges = edge_table(self._left_poly)
        self._right_edges = edge_table(self._right_poly)
        self._polygon_edges = {key: (poly, edge_table(poly))
                               for key, poly in self._polygons.items()}

    @property
    def uses_edge_tables(self) -> bool:
        """Margins inside a polygon take the fast path (`inside_margin_m` on edge tables).

        False when a polygon has no edge table (degenerate): its margins all go through
        `signed_edge_distance_m`.
        """
        return (self._left_edges is not None and self._right_edges is not None
                and all(edges is not None for _, edges in self._polygon_edges.values()))

    def support_polygon_in_base_m(self, left_contact: bool, right_contact: bool
                                  ) -> tuple[Point, ...]:
        """Return the support polygon (counter-clockwise) for the given feet in contact."""
        if not (left_contact or right_contact):
            return ()
        return self._polygons[(bool(left_contact), bool(right_contact))]

    def _support_polygon(self, left: bool, right: bool, left_sole: Point, right_sole: Point
                         ) -> tuple[Point, ...]:
        pts: list[Point] = []
        if left:
            pts += [(left_sole[0] + x, left_sole[1] + y) for x, y in self._left_cells]
        if right:
            pts += [(right_sole[0] + x, right_sole[1] + y) for x, y in self._right_cells]
        return convex_hull(pts)

    def update(self, stamp_s: float, left_wrench: Sequence[float],
               right_wrench: Sequence[float], *, left_sole_in_base_m: Point | None = None,
               right_sole_in_base_m: Point | None = None) -> CopEstimate:
        """Estimate the CoP of one sample.

        Args:
            stamp_s: the sample time of the wrenches, s (copied into the estimate).
            left_wrench: left foot (Fz N, Mx N·m, My N·m) about the left sole centre.
            right_wrench: right foot (Fz, Mx, My) about the right sole centre.
            left_sole_in_base_m: the left sole centre (x, y) in base_footprint this
                cycle, m; default the configured one.
            right_sole_in_base_m: the right sole centre this cycle; default configured.

        Returns:
            The estimate; never raises on a bad measurement (invalid, with the reason).
        """
        # map(float, ...) converts in order and unpacks exactly as a generator would.
        field = 'left_wrench'
        try:
            lf, lmx, lmy = map(float, left_wrench)
            field = 'right_wrench'
            rf, rmx, rmy = map(float, right_wrench)
            field = 'stamp_s'
            stamp = float(stamp_s)
            field = 'left_sole_in_base_m'
            lsx, lsy = (self._left_sole if left_sole_in_base_m is None
                        else map(float, left_sole_in_base_m))
            field = 'right_sole_in_base_m'
            rsx, rsy = (self._right_sole if right_sole_in_base_m is None
                        else map(float, right_sole_in_base_m))
        except (TypeError, ValueError, OverflowError) as exc:  # an int too large for a float
            return self._invalid(stamp_s, f'bad_input: {field}: {exc}')
        fin = _ISFINITE
        # A finite sum has finite terms: one test in the common case.
        if fin(lf + lmx + lmy + rf + rmx + rmy + stamp + lsx + lsy + rsx + rsy):
            left_ok = right_ok = True
            reason = ''
        else:
            left_ok = fin(lf) and fin(lmx) and fin(lmy)
            right_ok = fin(rf) and fin(rmx) and fin(rmy)
            bad = [name for name, v in (
                ('stamp_s', stamp), ('left Fz', lf), ('left Mx', lmx), ('left My', lmy),
                ('right Fz', rf), ('right Mx', rmx), ('right My', rmy),
                ('left_sole x', lsx), ('left_sole y', lsy),
                ('right_sole x', rsx), ('right_sole y', rsy)) if not fin(v)]
            reason = f'non_finite_input: {", ".join(bad)}' if bad else ''

        try:
            left_contact = left_ok and lf >= self._min_foot
            right_contact = right_ok and rf >= self._min_foot
            left_cop, left_clipped = self._foot_cop(left_contact, lf, lmx, lmy, self._left_poly,
                                                    self._left_edges)
            right_cop, right_clipped = self._foot_cop(right_contact, rf, rmx, rmy,
                                                      self._right_poly, self._right_edges)

            x = y = margin = _NAN
            clipped = at_edge = False
            load = (lf if left_contact else 0.0) + (rf if right_contact else 0.0)
            if not reason:
                if load < self._min_total:
                    reason = (f'low_force: feet in contact carry {load:.3g} N < '
                              f'min_total_force_n {self._min_total:g} N')
                else:
                    mx_sum = my_sum = 0.0
                    if left_contact:
                        mx_sum += lf * lsy + lmx
                        my_sum += lf * lsx - lmy
                    if right_contact:
                        mx_sum += rf * rsy + rmx
                        my_sum += rf * rsx - rmy
                    x, y = my_sum / load, mx_sum / load
                    if left_sole_in_base_m is None and right_sole_in_base_m is None:
                        poly, edges = self._polygon_edges[(left_contact, right_contact)]
                        margin, (cx, cy) = edge_distance_m(poly, edges, x, y)
                    else:
                        poly = self._support_polygon(left_contact, right_contact,
                                                     (lsx, lsy), (rsx, rsy))
                        margin, (cx, cy) = signed_edge_distance_m(poly, x, y)
                    clipped = margin < 0.0
                    x, y = cx, cy
                    at_edge = margin <= self._edge

            # CopEstimate's fields in order (stamp_s, valid, reason, cop x, y, clipped, margin,
            # at_edge, foot CoPs, foot valid, foot clipped, foot contact, forces).
            return _make_estimate(
                stamp, not reason, reason, x, y, clipped, margin, at_edge, left_cop, right_cop,
                left_contact, right_contact, left_clipped, right_clipped, left_contact,
                right_contact, lf if left_ok else _NAN, rf if right_ok else _NAN, lf + rf)
        except OverflowError as exc:  # finite but huge moments: a CoP beyond any float
            return self._invalid(stamp, f'bad_input: CoP out of range: {exc}')

    def update_from_cells(self, stamp_s: float, cell_forces_n: Sequence[float], *,
                          left_sole_in_base_m: Point | None = None,
                          right_sole_in_base_m: Point | None = None) -> CopEstimate:
        """Estimate the CoP from the 8 cell forces (CELL_NAMES order, N) of one sample.

        Each foot's wrench is built from its cells at the configured positions
        (Fz = sum f, Mx = sum y f, My = -sum x f), then `update` runs. Never raises on a
        bad measurement (a wrong count or a non-number is an invalid estimate).
        """
        try:
            forces = [float(f) for f in cell_forces_n]
        except (TypeError, ValueError, OverflowError) as exc:  # OverflowError: a huge int
            return self._invalid(stamp_s, f'bad_input: cell_forces_n: {exc}')
        if len(forces) != _N_CELLS:
            return self._invalid(stamp_s, f'bad_input: cell_forces_n: expected {_N_CELLS} '
                                          f'values, got {len(forces)}')
        cx, cy = self.config.cell_x_in_sole_m, self.config.cell_y_in_sole_m
        wrenches = [
            wrench_sums(forces, [(i, cx[i], cy[i]) for i in range(first, first + _CELLS_PER_FOOT)])
            for first in (0, _CELLS_PER_FOOT)
        ]
        return self.update(stamp_s, wrenches[0], wrenches[1],
                           left_sole_in_base_m=left_sole_in_base_m,
                           right_sole_in_base_m=right_sole_in_base_m)

    @staticmethod
    def _foot_cop(contact: bool, fz: float, mx: float, my: float,
                  poly: tuple[Point, ...], edges: EdgeTable | None) -> tuple[Point, bool]:
        if not contact:
            return _NAN_POINT, False
        x, y = -my / fz + 0.0, mx / fz + 0.0
        if edges is not None and inside_margin_m(edges, x, y) >= 0.0:
            return (x, y), False
        margin, cop = signed_edge_distance_m(poly, x, y)
        return cop, margin < 0.0

    @staticmethod
    def _invalid(stamp_s: object, reason: str) -> CopEstimate:
        try:
            stamp = float(stamp_s)  # type: ignore[arg-type]
        except (TypeError, ValueError, OverflowError):
            stamp = _NAN
        return CopEstimate(
            stamp_s=stamp, valid=False, reason=reason, cop_x_in_base_m=_NAN,
            cop_y_in_base_m=_NAN, clipped=False, margin_m=_NAN, at_edge=False,
            left_cop_in_sole_m=_NAN_POINT, right_cop_in_sole_m=_NAN_POINT,
            left_valid=False, right_valid=False, left_clipped=False, right_clipped=False,
            left_contact=False, right_contact=False, left_force_z_n=_NAN,
            right_force_z_n=_NAN, total_force_z_n=_NAN,
        )
