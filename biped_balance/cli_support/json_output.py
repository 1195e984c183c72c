"""Strict JSON output: non-finite numbers written as null, their paths listed."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def json_safe(obj: Any) -> tuple[Any, dict[str, str]]:
    """Return a strict-JSON copy of obj and where its non-finite numbers were.

    numpy scalars and arrays become Python numbers and lists, tuples become lists, and a
    NaN or an infinity becomes null; the second result maps its path ('tau_f_eq',
    'figures.0.curves.2.gain_margin') to what it was: 'nan', 'inf' or '-inf'.

    Args:
        obj: numbers, strings, bools, None, numpy values, nested dicts/lists/tuples of them.

    Returns:
        (the JSON-safe copy, {path: 'nan' | 'inf' | '-inf'}).
    """
    found: dict[str, str] = {}

    def walk(value: Any, path: str) -> Any:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            found[path] = 'nan' if math.isnan(value) else ('inf' if value > 0 else '-inf')
            return None
        if isinstance(value, dict):
            return {k: walk(v, f'{path}.{k}' if path else str(k)) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [walk(v, f'{path}.{i}' if path else str(i)) for i, v in enumerate(value)]
        return value

    return walk(obj, ''), found


#: The key `json_dumps` adds to a top-level object: {path: 'nan' | 'inf' | '-inf'}.
NON_FINITE_KEY = 'non_finite'


def json_dumps(obj: dict[str, Any], **kwargs: Any) -> str:
    """Serialise a result object as strict JSON: non-finite numbers are null, and why.

    The object gains a key `non_finite` ({} when every number is finite) mapping each null
    that stands for a non-finite number to 'nan', 'inf' or '-inf' (see `json_safe`).

    Args:
        obj: the result object (a dict; it must not have a `non_finite` key already).
        **kwargs: passed to json.dumps (indent, ...).

    Returns:
        The JSON text (never NaN or Infinity, which strict JSON parsers refuse).
    """
    if NON_FINITE_KEY in obj:
        msg = f'the result already has a {NON_FINITE_KEY!r} key'
        raise ValueError(msg)
    safe, found = json_safe(obj)
    safe[NON_FINITE_KEY] = found
    return json.dumps(safe, allow_nan=False, **kwargs)
