"""The live ROS graph at 1 kHz, composed and distributed, against a plain sleep loop.

The implementation is bench/ros_loop.py (also runnable alone); this module puts its figures
in bench/run.py's scheme.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def _ros_loop():
    path = Path(__file__).resolve().parent / 'ros_loop.py'
    spec = importlib.util.spec_from_file_location('biped_balance_bench_ros_loop', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def run(quick: bool) -> list[dict]:
    """Rows ros.<mode>.<figure> for baseline, composed and distributed (3 s each if quick)."""
    return _ros_loop().run(quick)


if __name__ == '__main__':
    for row in run(quick='--quick' in sys.argv):
        print(f"{row['name']:<44} {row['value']:>14.6g} {row['unit']}")
