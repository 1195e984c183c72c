"""The configurations a replay runs: the recorded run's, or a parameters file's on top."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import yaml

from balance_controller.control_law import BalanceLaw, LawKind
from balance_controller.cop_estimator import CopEstimatorConfig
from balance_controller.supervisor import PLANES, SupervisorConfig
from balance_controller.supervisor.parameters import GAIN_PARAMETERS, MODEL_PARAMETERS
from biped_balance.lab.replay_read import ReplayError
from biped_common.model import PlaneParams

#: The SupervisorConfig options a parameters file may set besides gains and model.
OPTION_FIELDS: Final[tuple[str, ...]] = (
    'hold_duration_s', 'hold_kp_nm_per_rad', 'hold_kd_nms_per_rad', 'hip_kp_nm_per_rad',
    'hip_kd_nms_per_rad', 'auto_start', 'max_input_age_s', 'max_clock_step_s',
    'fall_angle_limit_rad', 'unstable_gains')


def _law(data: Mapping[str, Any]) -> BalanceLaw:
    """The BalanceLaw of one plane's run_info entry."""
    return BalanceLaw(kind=LawKind(data['law']), kd=float(data['kd']), kp=float(data['kp']),
                      kf=float(data['kf']), pd_m=float(data.get('pd_m', 0.0)),
                      dalpha_rad=float(data.get('dalpha_rad', 0.0)))


def recorded_configs(info: Mapping[str, Any]) -> tuple[SupervisorConfig, CopEstimatorConfig]:
    """The supervisor's and the estimator's configurations of a recorded run.

    From run_info: the laws, the model, the hold duration; the supervisor's other options
    at their defaults (run_info does not carry them); the estimator of the shipped bridge
    file's cells and, with the mock, the mock robot's soles (`core_defaults`).

    Raises:
        ReplayError: no run_info (a ``ros2 bag record`` without /run_info: give --params).
    """
    from biped_balance.lockstep.scenarios import RunSpec
    from biped_balance.loop import core_defaults, load_bridge

    if not info or 'laws' not in info or 'model' not in info:
        msg = ('the bag carries no run_info (the run\'s laws and model): record /run_info '
               'too, or give --params FILE')
        raise ReplayError(msg)
    try:
        laws = {p: _law(info['laws'][p]) for p in PLANES}
        init = {f.name for f in dataclasses.fields(PlaneParams) if f.init}
        model = {p: PlaneParams(**{k: v for k, v in info['model'][p].items() if k in init})
                 for p in PLANES}
        config = SupervisorConfig(
            sagittal_law=laws['sagittal'], frontal_law=laws['frontal'],
            sagittal_params=model['sagittal'], frontal_params=model['frontal'],
            hold_duration_s=float(info.get('hold_duration_s', 2.0)))
    except (KeyError, TypeError, ValueError) as exc:
        msg = f'the bag\'s run_info does not give a configuration: {exc}'
        raise ReplayError(msg) from None
    mock = 'mock' in info or info.get('description') != 'robot (no mock)'
    overrides = dict((info.get('mock') or {}).get('overrides') or {})
    run = RunSpec('replay', mock=overrides) if mock else None
    estimator = core_defaults(load_bridge('hardware_bridge.yaml'), run).estimator
    return config, estimator


def apply_parameters(config: SupervisorConfig, path: str | Path) -> SupervisorConfig:
    """The configuration with a parameters file's balance values (tune's output layout).

    Gains (`<plane>.kd` ...), `<plane>.law`, the model (`<plane>.body_mass_kg` ...) and the
    supervisor's options of the ``/**/balance`` (or ``balance``) key; validated as the node
    validates them at start-up (`SupervisorConfig`).

    Raises:
        ReplayError: unreadable, no balance parameters, an unknown name, or refused.
    """
    from biped_balance.lab.tune import range_refusal

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding='utf8'))
    except (OSError, yaml.YAMLError) as exc:
        msg = f'cannot read {path}: {str(exc).splitlines()[0]}'
        raise ReplayError(msg) from None
    blocks = [v['ros__parameters'] for k, v in (data or {}).items()
              if isinstance(v, dict) and isinstance(v.get('ros__parameters'), dict)
              and str(k).rstrip('/').rsplit('/', 1)[-1] == 'balance'] \
        if isinstance(data, dict) else []
    if not blocks:
        msg = f'{path}: no balance node parameters (a `/**/balance: ros__parameters:` key)'
        raise ReplayError(msg)
    laws = {p: config.sagittal_law if p == 'sagittal' else config.frontal_law for p in PLANES}
    law_changes: dict[str, dict[str, Any]] = {p: {} for p in PLANES}
    model_changes: dict[str, dict[str, float]] = {p: {} for p in PLANES}
    options: dict[str, Any] = {}
    for name, value in blocks[0].items():
        plane, _, fld = str(name).partition('.')
        if plane in PLANES and fld == 'law':
            law_changes[plane]['kind'] = LawKind(value)
        elif plane in PLANES and fld in (*GAIN_PARAMETERS, *MODEL_PARAMETERS):
            reason = range_refusal(str(name), float(value))
            if reason is not None:
                raise ReplayError(f'{path}: {reason}')
            target = law_changes if fld in GAIN_PARAMETERS else model_changes
            target[plane][fld] = float(value)
        elif name in OPTION_FIELDS:
            options[name] = value
        # other balance parameters (the estimator's soles, ...) are not the supervisor's
    try:
        kwargs: dict[str, Any] = {}
        for p in PLANES:
            kwargs[f'{p}_law'] = dataclasses.replace(laws[p], **law_changes[p])
            kwargs[f'{p}_params'] = dataclasses.replace(config.params(p), **model_changes[p])
        return dataclasses.replace(config, **kwargs, **options)
    except (TypeError, ValueError) as exc:
        msg = f'{path}: the balance node would refuse it: {exc}'
        raise ReplayError(msg) from None
