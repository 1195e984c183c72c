"""The per-lane inputs of a batch: how many lanes, each lane's loads, sampled per group.

A load (slope, push) is shared by all lanes (a number, a profile) or given per lane; the
lanes with the same three profiles are one group, sampled once per step (`LaneLoads`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from biped_common.model.loads import PiecewiseLinearProfile, as_profile


def lane_count(lanes: Mapping[str, Any], loads: Mapping[str, Any]) -> int:
    """The number of lanes the per-lane values and loads give (1 when none is per lane).

    Raises:
        ValueError: a lane value that is not 1-D, per-lane sequences of different lengths,
            or no lane.
    """
    counts = set()
    for name, values in lanes.items():
        arr = np.asarray(values, dtype=float)
        if arr.ndim != 1:
            msg = f'lane values of {name!r} must be a 1-D sequence, got shape {arr.shape}'
            raise ValueError(msg)
        counts.add(arr.shape[0])
    for name, value in loads.items():
        if _is_per_lane(value):
            counts.add(len(value))
        del name
    if len(counts) > 1:
        msg = f'per-lane sequences have different lengths: {sorted(counts)}'
        raise ValueError(msg)
    n = counts.pop() if counts else 1
    if n < 1:
        msg = 'a batch needs at least one lane'
        raise ValueError(msg)
    return n


def lane_column(values: Sequence[float]) -> float | np.ndarray:
    """A per-lane constant: a plain float when all lanes share it (cheaper to broadcast)."""
    arr = np.asarray(values, dtype=float)
    if arr.size and np.all(arr == arr[0]):
        return float(arr[0])
    return arr


def _is_per_lane(value: Any) -> bool:
    """The load value is a sequence with one entry per lane (not one shared profile)."""
    if isinstance(value, (int, float, PiecewiseLinearProfile)):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 1
    if isinstance(value, Sequence) and value:
        first = value[0]
        return isinstance(first, (int, float, PiecewiseLinearProfile, np.floating)) or (
            isinstance(first, Sequence) and len(first) > 0 and not isinstance(first[0], float)
            and isinstance(first[0], Sequence))
    return False


def lane_profiles(value: Any, name: str, n: int) -> list[PiecewiseLinearProfile]:
    """One load profile per lane: a shared value n times, or each lane's own."""
    if _is_per_lane(value):
        return [as_profile(v if not isinstance(v, np.floating) else float(v), f'{name}[{i}]')
                for i, v in enumerate(value)]
    profile = as_profile(value, name)
    return [profile] * n


class LaneLoads:
    """Per-lane body loads, sampled once per distinct (slope, push_x, push_z) triple."""

    def __init__(self, slopes: list[PiecewiseLinearProfile],
                 pushes_x: list[PiecewiseLinearProfile],
                 pushes_z: list[PiecewiseLinearProfile], weight: float | np.ndarray) -> None:
        groups: dict[tuple, int] = {}
        index = np.empty(len(slopes), dtype=np.intp)
        for lane, key in enumerate(zip(slopes, pushes_x, pushes_z, strict=True)):
            index[lane] = groups.setdefault(key, len(groups))
        self.groups = list(groups)
        self.index = index
        self.weight = weight
        #: One group and one weight: the loads are plain floats per step (cheapest).
        self.shared = len(self.groups) == 1 and not isinstance(weight, np.ndarray)

    def sample(self, t: np.ndarray, left: bool, ids: np.ndarray) -> tuple[Any, Any]:
        """(fx, fy) at times t for lanes ids: float lists if shared, else (len(t), len(ids))."""
        weight = self.weight
        if isinstance(weight, np.ndarray):
            weight = weight[ids]
        per_lane_weight = isinstance(weight, np.ndarray)
        fxs, fys = [], []
        for slope, px, pz in self.groups:
            alpha = slope.sample(t, left=left)
            if per_lane_weight:
                fxs.append(np.sin(alpha))
                fys.append(1.0 - np.cos(alpha))
            else:
                fxs.append(weight * np.sin(alpha) + px.sample(t, left=left))
                fys.append(weight * (1.0 - np.cos(alpha)) + pz.sample(t, left=left))
        if self.shared:
            return fxs[0].tolist(), fys[0].tolist()
        idx = self.index[ids]
        # np.take keeps the result C-ordered: each step reads one contiguous row (fancy
        # indexing [:, idx] would give a column-major array and strided rows).
        fx = np.take(np.stack(fxs, axis=1), idx, axis=1)
        fy = np.take(np.stack(fys, axis=1), idx, axis=1)
        if per_lane_weight:
            px = np.take(np.stack([g[1].sample(t, left=left) for g in self.groups], axis=1),
                         idx, axis=1)
            pz = np.take(np.stack([g[2].sample(t, left=left) for g in self.groups], axis=1),
                         idx, axis=1)
            fx = weight * fx + px
            fy = weight * fy + pz
        return fx, fy
