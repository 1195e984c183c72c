"""positional_maker: the same instances as the frozen dataclasses' own __init__."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from balance_controller.cop_estimator import CopEstimate
from balance_controller.fast_init import positional_maker
from balance_controller.supervisor import SupervisorCommand, SupervisorInputs


@pytest.mark.parametrize('cls', [CopEstimate, SupervisorCommand, SupervisorInputs])
def test_the_instance_is_the_constructors(cls) -> None:
    names = [f.name for f in dataclasses.fields(cls)]
    values = [f'value of {n}' for n in names]  # distinct: a field out of order shows
    made = positional_maker(cls)(*values)
    ref = cls(*values)
    assert type(made) is cls
    assert made == ref and hash(made) == hash(ref) and repr(made) == repr(ref)
    assert dataclasses.asdict(made) == dict(zip(names, values, strict=True))
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.stamp_s = 1.0  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(made)) == ref
    assert dataclasses.replace(made, stamp_s=2.0) == dataclasses.replace(ref, stamp_s=2.0)


def test_every_value_must_be_given() -> None:
    with pytest.raises(TypeError):
        positional_maker(SupervisorInputs)(1.0)


@dataclasses.dataclass(frozen=True)
class _NoSlots:
    a: int


@dataclasses.dataclass(slots=True)
class _NotFrozen:
    a: int


@dataclasses.dataclass(frozen=True, slots=True)
class _PostInit:
    a: int

    def __post_init__(self) -> None:
        object.__setattr__(self, 'a', int(self.a))


@dataclasses.dataclass(frozen=True, slots=True)
class _NotInInit:
    a: int
    b: int = dataclasses.field(default=0, init=False)


@dataclasses.dataclass(frozen=True, slots=True)
class _KeywordOnly:
    a: int
    b: int = dataclasses.field(kw_only=True)


@pytest.mark.parametrize('cls', [int, _NoSlots, _NotFrozen, _PostInit, _NotInInit,
                                 _KeywordOnly])
def test_refuses_what_init_does_more_for(cls) -> None:
    with pytest.raises(ValueError, match='positional_maker'):
        positional_maker(cls)
