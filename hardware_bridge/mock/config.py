"""The loader of config/mock_hardware.yaml: the mock's parameters from a file or a mapping.

The parameter dataclasses are `hardware_bridge.mock.params`'s, re-exported here (their
first home).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Final

from biped_common.joints import JOINT_NAMES
from hardware_bridge.codec.layout import layout_from_params
from hardware_bridge.codec.params import ConfigError, Params, find_config_file
from hardware_bridge.mock.errors import MockConfigError, check_section
from hardware_bridge.mock.faults import FaultSpec
from hardware_bridge.mock.params import (
    DEFAULT_JOINTS,
    NODE_NAME,
    JointParams,
    LoadCellParams,
    MockConfig,
    MotorParams,
    RobotParams,
    default_layout,
)
from hardware_bridge.mock.scenario import Scenario

__all__ = [
    'DEFAULT_JOINTS',
    'NODE_NAME',
    'JointParams',
    'LoadCellParams',
    'MockConfig',
    'MotorParams',
    'RobotParams',
    'default_layout',
    'load_mock_config',
    'mock_config_from_dict',
]

_LAYOUT_KEYS: Final[frozenset[str]] = frozenset(('dbc_file', 'loop_rate_hz', 'bus_names', 'buses'))
_TOP_KEYS: Final[frozenset[str]] = frozenset(
    ('seed', 'robot', 'load_cells', 'motors', 'joints', 'scenario', 'faults', *_LAYOUT_KEYS)
)


def _section(cls: type, where: str, data: object, base: object | None = None) -> Any:
    """Build a frozen dataclass from a mapping, refusing unknown keys (named)."""
    if data is None:
        data = {}
    check_section(where, data, {f.name for f in fields(cls)})
    try:
        if base is not None:
            return replace(base, **dict(data))
        return cls(**dict(data))
    except MockConfigError as exc:
        text = str(exc)
        msg = text if text.startswith(where) else f'{where}: {text}'
        raise MockConfigError(msg) from None
    except TypeError as exc:
        msg = f'{where}: {exc}'
        raise MockConfigError(msg) from None


def mock_config_from_dict(values: Mapping[str, Any], source: str = '<dict>') -> MockConfig:
    """Build a MockConfig from the `ros__parameters` mapping of `mock_hardware`.

    Keys absent from the mapping keep their defaults. The bus layout keys (`dbc_file`,
    `loop_rate_hz`, `bus_names`, `buses`) follow the bridge's format; when none is given the
    default FD layout is used.

    Raises:
        MockConfigError: an unknown key or a bad value, named with its dotted path.
    """
    if not isinstance(values, Mapping):
        msg = f'{source}: ros__parameters must be a mapping'
        raise MockConfigError(msg)
    extra = sorted(set(values) - _TOP_KEYS)
    if extra:
        msg = f'{source}: unknown parameter(s) {extra} (known: {sorted(_TOP_KEYS)})'
        raise MockConfigError(msg)
    try:
        joints_raw = values.get('joints') or {}
        if not isinstance(joints_raw, Mapping):
            msg = f'joints must be a mapping of joint name -> settings, got {joints_raw!r}'
            raise MockConfigError(msg)
        unknown = sorted(set(joints_raw) - set(JOINT_NAMES))
        if unknown:
            msg = f'joints: unknown joint(s) {unknown} (known: {", ".join(JOINT_NAMES)})'
            raise MockConfigError(msg)
        joints = {
            name: _section(JointParams, f'joints.{name}', joints_raw.get(name),
                           DEFAULT_JOINTS[name])
            for name in JOINT_NAMES
        }
        faults_raw = values.get('faults') or {}
        if not isinstance(faults_raw, Mapping):
            msg = f'faults must be a mapping of fault name -> settings, got {faults_raw!r}'
            raise MockConfigError(msg)
        faults = tuple(FaultSpec.from_dict(str(k), v) for k, v in faults_raw.items())
        scenario = Scenario.from_dict(values.get('scenario') or {})
        layout = None
        if any(k in values for k in _LAYOUT_KEYS):
            layout_values = {k: values[k] for k in _LAYOUT_KEYS if k in values}
            try:
                layout = layout_from_params(Params(layout_values, source, NODE_NAME))
            except ConfigError as exc:
                raise MockConfigError(str(exc)) from exc
        config = MockConfig(
            seed=values.get('seed', 0),
            robot=_section(RobotParams, 'robot', values.get('robot')),
            load_cells=_section(LoadCellParams, 'load_cells', values.get('load_cells')),
            motors=_section(MotorParams, 'motors', values.get('motors')),
            joints=joints,
            scenario=scenario,
            faults=faults,
            layout=layout,
        )
    except MockConfigError as exc:
        text = str(exc)
        if text.startswith(source):
            raise
        msg = f'{source}: {text}'
        raise MockConfigError(msg) from None
    return config


def load_mock_config(path: str | Path = 'mock_hardware.yaml') -> MockConfig:
    """Load and validate the mock's ROS 2 parameter YAML (`mock_hardware: ros__parameters:`).

    Args:
        path: a file path, or a bare name looked up in the config directories
            (`$BIPED_BALANCE_CONFIG_DIR`, the repository's config/, the installed share).

    Raises:
        MockConfigError: missing file, invalid YAML, missing section, unknown key, bad value.
    """
    try:
        file = find_config_file(str(path))
        params = Params.load(file, NODE_NAME).values
    except ConfigError as exc:
        raise MockConfigError(str(exc)) from exc
    layout_base = file.parent
    if 'dbc_file' in params:
        dbc = Path(str(params['dbc_file']))
        if not dbc.is_absolute():  # beside the YAML only, never a shipped namesake
            params = {**params, 'dbc_file': str(layout_base / dbc)}
    return mock_config_from_dict(params, str(file))
