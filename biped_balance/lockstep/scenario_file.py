"""A scenario YAML file: a built-in scenario with the file's overrides, every key checked."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Final

import yaml

from biped_balance.lockstep.builtin_scenarios import builtin_scenario
from biped_balance.lockstep.run_spec import PlaneGains, RunSpec, ScenarioSpec, did_you_mean

_RUN_KEYS: Final[frozenset[str]] = frozenset(f.name for f in fields(RunSpec)) - {'name'}
_FILE_KEYS: Final[frozenset[str]] = _RUN_KEYS | {'scenario', 'runs'}
_GAIN_KEYS: Final[frozenset[str]] = frozenset(f.name for f in fields(PlaneGains))


def _check_keys(where: str, data: Mapping[str, Any], known: frozenset[str]) -> None:
    for key in data:
        if key not in known:
            msg = (f'{where}: unknown key {key!r}{did_you_mean(key, known)} '
                   f'(known: {", ".join(sorted(known))})')
            raise ValueError(msg)


def _apply(run: RunSpec, where: str, data: Mapping[str, Any]) -> RunSpec:
    """`run` with the overrides of a YAML mapping (keys checked, gains merged)."""
    if not isinstance(data, Mapping):
        msg = f'{where}: expected a mapping, got {data!r}'
        raise ValueError(msg)
    _check_keys(where, data, _RUN_KEYS)
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key in ('sagittal', 'frontal'):
            if not isinstance(value, Mapping):
                msg = f'{where}.{key}: expected a mapping of law, kd, kp, kf, got {value!r}'
                raise ValueError(msg)
            _check_keys(f'{where}.{key}', value, _GAIN_KEYS)
            try:
                changes[key] = replace(getattr(run, key), **value)
            except (TypeError, ValueError) as exc:
                msg = f'{where}.{key}.{exc}'
                raise ValueError(msg) from None
        elif key in ('faults', 'mock', 'rates_hz') and value is not None:
            if not isinstance(value, Mapping):
                msg = f'{where}.{key}: expected a mapping, got {value!r}'
                raise ValueError(msg)
            changes[key] = dict(value)
        else:
            changes[key] = value
    try:
        return replace(run, **changes)
    except TypeError as exc:
        msg = f'{where}: {exc}'
        raise ValueError(msg) from None
    except ValueError as exc:
        msg = f'{where}: {exc}'
        raise ValueError(msg) from None


def scenario_from_mapping(data: Mapping[str, Any], name: str | None = None,
                          source: str = '<mapping>') -> ScenarioSpec:
    """A built-in scenario with the overrides of a scenario file's mapping.

    Top-level keys (any RunSpec field but `name`) apply to every run; `runs: {run name:
    {...}}` overrides single runs; `scenario:` names the built-in to start from (or `name`).

    Raises:
        ValueError: unknown key (with the closest known one), unknown run or scenario, bad
            value (named with its place in the file).
    """
    if not isinstance(data, Mapping):
        msg = f'{source}: a scenario file holds a mapping, got {type(data).__name__}'
        raise ValueError(msg)
    _check_keys(source, data, _FILE_KEYS)
    base_name = name or data.get('scenario')
    if not base_name:
        msg = f'{source}: no scenario named (give --scenario or a scenario: key)'
        raise ValueError(msg)
    base = builtin_scenario(str(base_name))
    common = {k: v for k, v in data.items() if k not in ('scenario', 'runs')}
    per_run = data.get('runs') or {}
    if not isinstance(per_run, Mapping):
        msg = f'{source}: runs must map run names to overrides, got {per_run!r}'
        raise ValueError(msg)
    names = [r.name for r in base.runs]
    for run_name in per_run:
        if run_name not in names:
            msg = (f'{source}: runs: no run {run_name!r} in {base.name}'
                   f'{did_you_mean(run_name, names)} (runs: {", ".join(names)})')
            raise ValueError(msg)
    runs = []
    for run in base.runs:
        run = _apply(run, source, common)
        if run.name in per_run:
            run = _apply(run, f'{source}: runs.{run.name}', per_run[run.name])
        runs.append(run)
    return replace(base, runs=tuple(runs))


def load_scenario(name: str | None, path: str | Path | None = None) -> ScenarioSpec:
    """A built-in scenario, overridden by a scenario YAML file if given.

    Raises:
        ValueError: bad name, unreadable or invalid file (the reason names the key).
    """
    if path is None:
        if not name:
            msg = 'no scenario given (--scenario NAME)'
            raise ValueError(msg)
        return builtin_scenario(name)
    path = Path(path)
    try:
        text = path.read_text(encoding='utf8')
    except OSError as exc:
        msg = f'--scenario-file: cannot read {path}: {exc.strerror or exc}'
        raise ValueError(msg) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        msg = f'{path}: invalid YAML: {str(exc).splitlines()[0]}'
        raise ValueError(msg) from None
    return scenario_from_mapping(data or {}, name, str(path))
