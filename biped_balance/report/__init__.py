"""Bag analysis: from rosbag2 bags of the robot or the simulator to the paper's figures.

The names below are imported on first use, so `biped-balance --help` stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    'AlignInput': 'align', 'Aligned': 'align', 'align': 'align', 'mean_band': 'align',
    'resample': 'align',
    'Bag': 'bagio', 'BagError': 'bagio', 'open_bag': 'bagio',
    'ReportOptions': 'document', 'build_report': 'document',
    'MetricOptions': 'metrics', 'run_metrics': 'metrics',
    'list_runs': 'runs',
    'RunSeries': 'series', 'load_series': 'series',
    'SyntheticRun': 'synthetic', 'write_synthetic_bag': 'synthetic',
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        msg = f'module {__name__!r} has no attribute {name!r}'
        raise AttributeError(msg)
    return getattr(importlib.import_module(f'{__name__}.{module}'), name)
