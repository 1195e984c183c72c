"""Build frozen slotted dataclass instances fast: the cycle's CopEstimate and commands."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar('T')


def positional_maker(cls: type[T]) -> Callable[..., T]:
    """Return ``make(*values)``: an instance of `cls`, the values in field order, all given.

    A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__`` (the
    frozen ``__setattr__`` refuses), which costs a call per field: a 19-field CopEstimate
    takes ~2 µs. `make` fills a plain twin class with the same slots by ordinary
    attribute stores, then gives the object the class `cls` (``__class__`` assignment,
    allowed by the interpreter only between classes of the same layout, checked here once).
    The result is the same as ``cls(*values)``: same type, fields, equality, hash, frozen.

    Only for what ``__init__`` would do nothing more than store: `cls` must be a frozen
    dataclass with ``slots=True``, no ``__post_init__``, every field in ``__init__`` and
    positional.

    Raises:
        ValueError: `cls` is not such a dataclass.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        msg = f'positional_maker needs a dataclass, got {cls!r}'
        raise ValueError(msg)
    fields = dataclasses.fields(cls)
    names = tuple(f.name for f in fields)
    if not cls.__dataclass_params__.frozen or cls.__dict__.get('__slots__') != names:  # type: ignore[attr-defined]
        msg = f'positional_maker needs a frozen dataclass with slots=True, got {cls.__name__}'
        raise ValueError(msg)
    if (hasattr(cls, '__post_init__') or not all(f.init for f in fields)
            or any(f.kw_only for f in fields)):
        msg = (f'positional_maker: {cls.__name__} has a __post_init__, a field outside '
               "__init__ or a keyword-only one: it is not __init__'s positional store")
        raise ValueError(msg)
    twin = type(f'_{cls.__name__}Fill', (), {'__slots__': names})
    body = ''.join(f'    obj.{name} = {name}\n' for name in names)
    source = (f'def make({", ".join(names)}):\n    obj = twin()\n{body}'
              '    obj.__class__ = cls\n    return obj\n')
    namespace: dict[str, Any] = {'twin': twin, 'cls': cls}
    exec(source, namespace)  # generated from the field names only
    make = namespace['make']
    make.__doc__ = f'Return {cls.__name__}({", ".join(names)}) (no checks, all given).'
    make(*(None,) * len(names))  # the layout check happens here, not in the cycle
    return make
