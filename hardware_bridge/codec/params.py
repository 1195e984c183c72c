"""Typed, validated access to a ROS 2 parameter YAML (`node: ros__parameters:`), naming bad keys."""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import yaml

from biped_common.config_files import CONFIG_DIR_ENV  # noqa: F401  (re-exported)
from biped_common.config_files import config_search_dirs as _search_dirs

#: Parameters every ROS 2 node may be given; never refused as unknown.
ROS_COMMON_KEYS: Final[tuple[str, ...]] = (
    'use_sim_time',
    'qos_overrides',
    'start_type_description_service',
)


class ConfigError(ValueError):
    """A configuration file or key is missing or invalid.

    Attributes:
        key: the offending dotted key ('' when the whole file is at fault).
    """

    def __init__(self, message: str, key: str = '') -> None:
        super().__init__(message)
        self.key = key


def config_search_dirs() -> list[Path]:
    """Return the directories searched for config files, in order.

    `biped_common.config_files.config_search_dirs` from this package's location:
    $BIPED_BALANCE_CONFIG_DIR, the repository's config/, the install prefix's, each
    $AMENT_PREFIX_PATH entry's and sys.prefix's share/biped_balance/config.
    """
    return _search_dirs(Path(__file__).resolve().parents[2])


def has_directory_part(name: str | os.PathLike[str]) -> bool:
    """Return whether a file name, as typed, names a directory ('./x.yaml', 'a/x', '/x').

    Decided on the text: `Path('./x.yaml')` drops the './' and reads as the bare name.
    """
    text = os.fspath(name)
    seps = (os.sep, os.altsep) if os.altsep else (os.sep,)
    return os.path.isabs(text) or any(sep in text for sep in seps)


def find_config_file(name: str) -> Path:
    """Locate a config file (YAML or DBC) by name, or return an existing path unchanged.

    A name with a directory part as typed ('./x.yaml', 'cfg/x.yaml', an absolute path) is
    used as given, relative to the current directory; only a bare name ('x.yaml') is
    looked up in `config_search_dirs()`. Pass the string as typed: `Path('./x.yaml')` has
    already lost its './'.

    Raises:
        ConfigError: the file is in none of `config_search_dirs()`.
    """
    path = Path(name)
    if has_directory_part(name):
        if path.is_file():
            return path
        msg = f'config file not found: {path}'
        raise ConfigError(msg)
    for d in config_search_dirs():
        if (d / name).is_file():
            return d / name
    msg = f'config file {name!r} not found in {[str(d) for d in config_search_dirs()]}'
    raise ConfigError(msg)


def yaml_error_line(path: str | Path, exc: yaml.YAMLError) -> str:
    """One line for a YAML error: `file:line:column: invalid YAML: problem (context)`.

    Line and column are 1-based (as editors count); PyYAML's own text spans several
    lines with a quoted excerpt of the file.
    """
    mark = getattr(exc, 'problem_mark', None) or getattr(exc, 'context_mark', None)
    where = f'{path}:{mark.line + 1}:{mark.column + 1}' if mark is not None else str(path)
    problem = getattr(exc, 'problem', None) or str(exc)
    context = getattr(exc, 'context', None)
    text = f'{problem} ({context})' if context else str(problem)
    return f'{where}: invalid YAML: {" ".join(text.split())}'


class Params:
    """The `ros__parameters` mapping of one node, with typed getters that name the key.

    Args:
        values: the node's parameters (nested dicts allowed, addressed with dotted keys).
        source: where they came from, for error messages.
        node: node name, for error messages.
    """

    def __init__(self, values: dict[str, object], source: str = '<dict>', node: str = '') -> None:
        self.values = values
        self.source = source
        self.node = node
        self.used: set[str] = set()
        self.asked: set[str] = set()  # every key looked up, present or not

    @classmethod
    def load(cls, path: str | Path, node: str) -> Params:
        """Read a ROS 2 parameter YAML and return the node's `ros__parameters`.

        Raises:
            ConfigError: missing file, YAML error, or no `<node>: ros__parameters:` section.
        """
        path = Path(path)
        if not path.is_file():
            msg = f'config file not found: {path}'
            raise ConfigError(msg)
        try:
            doc = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(yaml_error_line(path, exc)) from exc
        if not isinstance(doc, dict) or not isinstance(doc.get(node), dict):
            msg = f'{path}: no top-level {node!r} section'
            raise ConfigError(msg, node)
        params = doc[node].get('ros__parameters')
        if not isinstance(params, dict):
            msg = f'{path}: no {node}.ros__parameters mapping'
            raise ConfigError(msg, f'{node}.ros__parameters')
        return cls(params, str(path), node)

    def _fail(self, key: str, reason: str) -> ConfigError:
        full = f'{self.node}.ros__parameters.{key}' if self.node else key
        return ConfigError(f'{self.source}: parameter {full!r}: {reason}', key)

    def has(self, key: str) -> bool:
        """True when the dotted key is present."""
        try:
            self._lookup(key)
        except KeyError:
            return False
        return True

    def _lookup(self, key: str) -> object:
        node: object = self.values
        for part in key.split('.'):
            if not isinstance(node, dict) or part not in node:
                raise KeyError(key)
            node = node[part]
        return node

    def raw(self, key: str, default: object = ...) -> object:
        """Return the value at a dotted key (or `default` when given and absent).

        Raises:
            ConfigError: the key is absent and no default was given.
        """
        self.asked.add(key)
        try:
            value = self._lookup(key)
        except KeyError:
            if default is ...:
                raise self._fail(key, 'missing') from None
            return default
        self.used.add(key)
        return value

    def get_str(self, key: str, default: object = ..., choices: Sequence[str] | None = None) -> str:
        """Return a non-empty string parameter."""
        value = self.raw(key, default)
        if not isinstance(value, str) or not value:
            raise self._fail(key, f'expected a non-empty string, got {value!r}')
        if choices is not None and value not in choices:
            raise self._fail(key, f'{value!r} is not one of {list(choices)}')
        return value

    def get_bool(self, key: str, default: object = ...) -> bool:
        """Return a boolean parameter."""
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self._fail(key, f'expected true/false, got {value!r}')
        return value

    def _number(self, key: str, value: object, lo: float | None, hi: float | None) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self._fail(key, f'expected a number, got {value!r}')
        x = float(value)
        if not math.isfinite(x):
            raise self._fail(key, f'{x} is not finite')
        if lo is not None and x < lo:
            raise self._fail(key, f'{x} is below the minimum {lo}')
        if hi is not None and x > hi:
            raise self._fail(key, f'{x} is above the maximum {hi}')
        return x

    def get_float(
        self, key: str, default: object = ..., lo: float | None = None, hi: float | None = None
    ) -> float:
        """Return a finite float parameter within [lo, hi]."""
        return self._number(key, self.raw(key, default), lo, hi)

    def get_positive(self, key: str, default: object = ...) -> float:
        """Return a finite float parameter > 0."""
        x = self.get_float(key, default)
        if x <= 0:
            raise self._fail(key, f'{x} must be > 0')
        return x

    def get_int(
        self, key: str, default: object = ..., lo: int | None = None, hi: int | None = None
    ) -> int:
        """Return an integer parameter within [lo, hi]."""
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self._fail(key, f'expected an integer, got {value!r}')
        self._number(key, value, lo, hi)
        return value

    def get_floats(
        self,
        key: str,
        length: int,
        default: object = ...,
        lo: float | None = None,
        hi: float | None = None,
    ) -> tuple[float, ...]:
        """Return a list parameter of `length` finite floats within [lo, hi].

        A scalar is accepted and broadcast to `length` entries.
        """
        value = self.raw(key, default)
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = [value] * length
        if not isinstance(value, list | tuple) or len(value) != length:
            raise self._fail(key, f'expected a list of {length} numbers, got {value!r}')
        return tuple(self._number(f'{key}[{i}]', v, lo, hi) for i, v in enumerate(value))

    def get_strs(self, key: str, default: object = ...,
                 length: int | None = None) -> tuple[str, ...]:
        """Return a list parameter of non-empty strings (of `length` entries when given)."""
        value = self.raw(key, default)
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) and v for v in value):
            raise self._fail(key, f'expected a list of strings, got {value!r}')
        if length is not None and len(value) != length:
            raise self._fail(key, f'expected {length} entries, got {len(value)}')
        return tuple(value)

    def unused_keys(self) -> list[str]:
        """Return the dotted leaf keys of the file that no getter read (sorted).

        A leaf is a non-mapping value or an empty mapping; reading a mapping (e.g. to check
        its type) does not count as reading the keys inside it. The ROS 2 parameters of
        every node (`ROS_COMMON_KEYS`) are never unused.
        """
        out: list[str] = []

        def walk(prefix: str, node: dict[str, object]) -> None:
            for k, v in node.items():
                key = f'{prefix}{k}'
                if not prefix and k in ROS_COMMON_KEYS:
                    continue
                if isinstance(v, dict) and v:
                    walk(f'{key}.', v)
                elif key not in self.used:
                    out.append(key)

        walk('', self.values)
        return sorted(out)

    def refuse_unused(self) -> None:
        """Refuse a key the loader did not read (a misspelt or unknown parameter).

        Raises:
            ConfigError: naming the first unused key (and the closest known key, if any).
        """
        unused = self.unused_keys()
        if not unused:
            return
        key = unused[0]
        reason = 'unknown parameter'
        close = difflib.get_close_matches(key, sorted(self.asked - self.used), n=1, cutoff=0.75)
        if close:
            reason += f', did you mean {close[0]!r}?'
        if len(unused) > 1:
            reason += f' (also unknown: {", ".join(unused[1:])})'
        raise self._fail(key, reason)

    def fail(self, key: str, reason: str) -> ConfigError:
        """Build (not raise) a ConfigError naming the key, for checks done by the caller."""
        return self._fail(key, reason)
