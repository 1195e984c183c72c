"""The mock robot's environment: ground pitch/roll and pushes as piecewise-linear profiles."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from biped_common.model.loads import PiecewiseLinearProfile
from biped_common.validation import check_finite, check_real
from hardware_bridge.mock.errors import MockConfigError


class PiecewiseLinear(PiecewiseLinearProfile):
    """The model's `PiecewiseLinearProfile`, held to what a mock scenario may contain.

    Linear between breakpoints, constant outside them; two breakpoints may share a time (a
    step): just before it the first value holds, from it on the second one. Stricter than
    the model's profile: every breakpoint is an int or a float, at most two share a time,
    and a bad profile raises MockConfigError.

    Args:
        times_s: breakpoint times, s, non-decreasing; at most two equal in a row.
        values: the function's values at the breakpoints (same length, finite).
        name: used in error messages.

    Raises:
        MockConfigError: empty, length mismatch, not numbers, non-finite or decreasing times.
    """

    def __init__(self, times_s: Sequence[float], values: Sequence[float],
                 name: str = 'profile') -> None:
        times = tuple(check_real(f'{name}: time', t, error=MockConfigError, expected='a number')
                      for t in times_s)
        vals = tuple(check_real(f'{name}: value', v, error=MockConfigError, expected='a number')
                     for v in values)
        try:
            super().__init__(times, vals, name)
        except ValueError as exc:
            raise MockConfigError(str(exc)) from None
        for k in range(2, len(times)):
            if times[k] == times[k - 1] == times[k - 2]:
                msg = f'{name}: three breakpoints at the same time {times[k]}'
                raise MockConfigError(msg)


#: Profiles a scenario holds, with the unit of their values.
PROFILE_UNITS: dict[str, str] = {
    'ground_pitch': 'rad',
    'ground_roll': 'rad',
    'push_x': 'n',
    'push_y': 'n',
    'push_z': 'n',
}

#: Largest ground tilt accepted, rad (the plant's contact model is meant for gentle slopes).
MAX_GROUND_TILT_RAD = 0.6

#: Largest push accepted, N (10x the robot's weight).
MAX_PUSH_N = 400.0


@dataclass(frozen=True)
class Scenario:
    """The environment the mock robot stands in, as functions of time.

    Ground angles are REP-103 rotations of the ground plane under the robot (base_footprint
    axes): `ground_pitch` about +y, positive = toe down (a downhill slope for a robot facing
    +x; the paper's *upward* 0.11 rad slope is `ground_pitch = -0.11`), `ground_roll` about
    +x, positive = left side up. Pushes are forces on the body at its centre of mass, in
    base_footprint axes (x forward, y left, z up), N.

    Attributes:
        ground_pitch: ground pitch, rad.
        ground_roll: ground roll, rad.
        push_x: push along +x, N.
        push_y: push along +y, N.
        push_z: push along +z, N.
    """

    ground_pitch: PiecewiseLinear = field(
        default_factory=lambda: PiecewiseLinear.constant(0.0, 'ground_pitch'))
    ground_roll: PiecewiseLinear = field(
        default_factory=lambda: PiecewiseLinear.constant(0.0, 'ground_roll'))
    push_x: PiecewiseLinear = field(
        default_factory=lambda: PiecewiseLinear.constant(0.0, 'push_x'))
    push_y: PiecewiseLinear = field(
        default_factory=lambda: PiecewiseLinear.constant(0.0, 'push_y'))
    push_z: PiecewiseLinear = field(
        default_factory=lambda: PiecewiseLinear.constant(0.0, 'push_z'))

    def __post_init__(self) -> None:
        for name in PROFILE_UNITS:
            profile = getattr(self, name)
            if not isinstance(profile, PiecewiseLinear):
                msg = f'scenario.{name} must be a PiecewiseLinear, got {type(profile).__name__}'
                raise MockConfigError(msg)
            limit = MAX_GROUND_TILT_RAD if name.startswith('ground') else MAX_PUSH_N
            worst = max(abs(v) for v in profile.values)
            if worst > limit:
                msg = f'scenario.{name}: |value| {worst} exceeds the limit {limit}'
                raise MockConfigError(msg)

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Scenario:
        """Build a scenario from the YAML form.

        Each profile is a mapping `{times_s: [...], values_<unit>: [...]}` (unit `rad` for the
        ground, `n` for pushes), or a single number for a constant.

        Args:
            data: e.g. `{'ground_pitch': {'times_s': [0, 10, 10.5],
                'values_rad': [-0.11, -0.11, 0.0]}}`.

        Raises:
            MockConfigError: unknown profile or key, bad numbers.
        """
        if not isinstance(data, Mapping):
            msg = f'scenario must be a mapping, got {type(data).__name__}'
            raise MockConfigError(msg)
        kwargs: dict[str, PiecewiseLinear] = {}
        for name, spec in data.items():
            if name not in PROFILE_UNITS:
                msg = f'scenario: unknown profile {name!r} (known: {", ".join(PROFILE_UNITS)})'
                raise MockConfigError(msg)
            kwargs[name] = _profile_from(name, spec)
        return cls(**kwargs)


def _profile_from(name: str, spec: object) -> PiecewiseLinear:
    where = f'scenario.{name}'
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return PiecewiseLinear.constant(
            check_finite(where, spec, error=MockConfigError, expected='a number'), where)
    if not isinstance(spec, Mapping):
        msg = f'{where} must be a number or a mapping with times_s and values, got {spec!r}'
        raise MockConfigError(msg)
    values_key = f'values_{PROFILE_UNITS[name]}'
    extra = set(spec) - {'times_s', values_key}
    if extra:
        msg = f'{where}: unknown key(s) {sorted(extra)} (expected times_s, {values_key})'
        raise MockConfigError(msg)
    for key in ('times_s', values_key):
        if key not in spec:
            msg = f'{where}: missing {key}'
            raise MockConfigError(msg)
        if not isinstance(spec[key], Sequence) or isinstance(spec[key], str):
            msg = f'{where}.{key} must be a list of numbers, got {spec[key]!r}'
            raise MockConfigError(msg)
    return PiecewiseLinear(spec['times_s'], spec[values_key], where)
