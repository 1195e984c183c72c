"""The lockstep runner's scenarios (the paper's Sec. 4 experiments and two more) and their YAML.

One import place for the three modules that hold them: `run_spec` (the law per plane, one
run, a scenario), `builtin_scenarios` (the built-ins by name) and `scenario_file` (a built-in
with a YAML file's overrides, every key checked).
"""

from __future__ import annotations

from biped_balance.lockstep.builtin_scenarios import (
    FIG14_FLATTENINGS,
    FIG14_LAW,
    FLATTEN_SPEED_S,
    GC_LAWS,
    SCENARIOS,
    SEC43_SLOPES_DEG,
    SEC44_SLOPE_DEG,
    builtin_scenario,
)
from biped_balance.lockstep.run_spec import (
    FRONTAL_COP_GAINS,
    PILOT_GAINS,
    PILOT_SLOPE_RAD,
    SEC33_DEMO_GAINS,
    SEC43_GAINS,
    PlaneGains,
    RunSpec,
    ScenarioSpec,
)
from biped_balance.lockstep.scenario_file import load_scenario, scenario_from_mapping

__all__ = [
    'FIG14_FLATTENINGS',
    'FIG14_LAW',
    'FLATTEN_SPEED_S',
    'FRONTAL_COP_GAINS',
    'GC_LAWS',
    'PILOT_GAINS',
    'PILOT_SLOPE_RAD',
    'SCENARIOS',
    'SEC33_DEMO_GAINS',
    'SEC43_GAINS',
    'SEC43_SLOPES_DEG',
    'SEC44_SLOPE_DEG',
    'PlaneGains',
    'RunSpec',
    'ScenarioSpec',
    'builtin_scenario',
    'load_scenario',
    'scenario_from_mapping',
]
