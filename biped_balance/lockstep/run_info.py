"""A lockstep run's description (written to the bag as run_info) and its topics' recording rates."""

from __future__ import annotations

from dataclasses import asdict
from importlib.metadata import PackageNotFoundError, version
from typing import Any, Final

from biped_balance.lockstep.scenarios import RunSpec
from biped_common.messages import TOPIC_BY_NAME

#: The lockstep tick, s (the bridge's 1 kHz loop).
DT_S: Final[float] = 0.001


def package_version() -> str:
    """The installed biped_balance version ('unknown' when not installed)."""
    try:
        return version('biped_balance')
    except PackageNotFoundError:
        return 'unknown'


def topic_every(spec: RunSpec) -> dict[str, int]:
    """Every topic's recording period in ticks (0: not recorded; 1: every tick or on change)."""
    every = {}
    for name, topic in TOPIC_BY_NAME.items():
        rate = spec.rates_hz.get(name, topic.rate_hz)
        if name in spec.rates_hz and rate <= 0.0:
            every[name] = 0  # not recorded
        elif rate <= 0.0:
            every[name] = 1  # on change (balance/state) or once (run_info)
        else:
            every[name] = max(1, round(1.0 / (rate * DT_S)))
    return every


def run_info(spec: RunSpec, scenario: str, supervisor_config: Any, bridge_config: Any,
             mock: Any, mock_config: Any, every: dict[str, int]) -> dict[str, Any]:
    """The run's description: its laws, environment, faults, model, mock, calibration, rates.

    Args:
        spec: the run.
        scenario: the scenario the run belongs to.
        supervisor_config: the cycle's supervisor configuration.
        bridge_config: the bridge's configuration (its calibration).
        mock: the simulated boards (their physics' plane parameters).
        mock_config: the mock's configuration (`spec.mock_config()`).
        every: the topics' recording periods in ticks (`topic_every`).
    """
    cfg = supervisor_config
    bc = bridge_config
    return {
        'scenario': scenario,
        'run': spec.name,
        'description': spec.description,
        'package_version': package_version(),
        'duration_s': spec.duration_s,
        'tick_s': DT_S,
        'disturbance_s': spec.disturbance_time_s(),
        'laws': {p: {'law': g.law, 'kd': g.kd, 'kp': g.kp, 'kf': g.kf,
                     'equation': {'gc-cop': 20, 'gc': 2, 'no-gc': 1}[g.law]}
                 for p, g in (('sagittal', spec.sagittal), ('frontal', spec.frontal))},
        'hold_duration_s': cfg.hold_duration_s,
        'control_law': cfg.control_law,
        'cop_margin_m': cfg.cop_margin_m,
        'constrained_damping_ratio': cfg.constrained_damping_ratio,
        'constrained_damping_deadband_radps': cfg.constrained_damping_deadband_radps,
        'ground_observer': cfg.ground_observer,
        'push_observer': cfg.push_observer,
        'push_cell_bandwidth_radps': cfg.push_cell_bandwidth_radps,
        'environment': spec.mock_scenario(),
        'faults': dict(spec.faults),
        'model': {p: asdict(mock.physics.plane_params[p]) for p in ('sagittal', 'frontal')},
        'mock': {'seed': spec.seed, 'robot': asdict(mock_config.robot),
                 'overrides': dict(spec.mock)},
        'calibration': {
            'joint_names': list(bc.joint_names),
            'encoder_zero_offset_rad': [e.zero_offset_rad for e in bc.encoders],
            'encoder_zero': 'the mock initial pose (the known set-up pose)',
            'cell_names': list(bc.cell_names),
            'cell_offset_counts': list(bc.load_cells.offset_counts),
            'cell_newtons_per_count': list(bc.load_cells.newtons_per_count),
        },
        'bridge': {'source': bc.source, 'board_silent_cycles': bc.board_silent_cycles,
                   'command_timeout_s': bc.command_timeout_s},
        'rates_hz': {k: (0.0 if not v or TOPIC_BY_NAME[k].rate_hz == 0.0 else 1.0 / (v * DT_S))
                     for k, v in every.items()},
        'recorded': sorted(k for k, v in every.items() if v),
    }
